"""The GitHub workflows, checked here since they have not run on hosted runners: each validates against GitHub's
workflow schema (check-jsonschema's vendored copy, `--builtin-schema vendor.github-workflows`, which runs
offline), and every script and file a step names exists in the repository."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
WORKFLOWS = sorted((ROOT / ".github" / "workflows").glob("*.yml"))
#: A path of the repository as a step writes it: under one of its top folders, or a file at its root.
NAMED = re.compile(r"(?<![\w./$-])((?:scripts|tests|python|src|\.ci|docs)/[\w./-]*\w|Cargo\.lock|Cargo\.toml)")


def test_both_workflows_are_there():
    assert {w.name for w in WORKFLOWS} >= {"platforms.yml", "release.yml"}


@pytest.mark.parametrize("workflow", WORKFLOWS, ids=lambda w: w.name)
def test_the_workflow_validates_against_githubs_schema(workflow):
    tool = Path(sys.executable).parent / "check-jsonschema"
    run = subprocess.run([str(tool), "--builtin-schema", "vendor.github-workflows", str(workflow)],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stdout + run.stderr


@pytest.mark.parametrize("workflow", WORKFLOWS, ids=lambda w: w.name)
def test_every_script_and_file_a_step_names_exists(workflow):
    steps = [line for line in workflow.read_text().splitlines()
             if re.match(r"\s*(-\s+)?(run|key|path):", line) or "hashFiles" in line]
    named = sorted({m for line in steps for m in NAMED.findall(line)})
    assert named, f"{workflow.name} names no file of the repository"
    missing = [n for n in named if not (ROOT / n).exists()]
    assert not missing, f"{workflow.name} names {missing}, which do not exist"


def test_a_missing_script_would_be_found():
    # The pattern finds what a step names, so the check above cannot pass by finding nothing.
    line = "      - run: bash scripts/nowhere.sh && python tests/bundle/check_bundle.py dist/x.zip"
    assert NAMED.findall(line) == ["scripts/nowhere.sh", "tests/bundle/check_bundle.py"]
