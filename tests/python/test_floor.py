"""Host mode's floor (tests/python/floor.py, which scripts/test.sh applies to pytest's log): MIN_TESTS less the
tests that SEGWAY_PLATFORMS=host skips, so that host mode passes and a vanished suite still fails it; and every test
that skips in host mode says so with the reason the floor counts."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import floor

ROOT = Path(__file__).resolve().parents[2]
REASON = "SEGWAY_PLATFORMS=host: only the host platform is built and tested"


def log(passed, skipped_lines, skipped=0):
    return "".join(f"SKIPPED [{n}] tests/python/test_platforms.py:{i}: {reason}\n"
                   for i, (n, reason) in enumerate(skipped_lines)) + f"{passed} passed, {skipped} skipped in 90.0s\n"


def test_host_mode_is_held_to_the_floor_less_what_it_skips():
    # The case: 234 a full run, 17 platform tests skipped by host mode.
    assert floor.floor_of(log(217, [(12, REASON), (5, REASON)], 17), 234) == (217, 217, 17)
    assert floor.floor_of(log(234, []), 234) == (234, 234, 0)


def test_a_vanished_suite_still_falls_below_the_floor_in_host_mode():
    # 30 tests gone (a module that no longer collects): they are not skipped with host mode's reason.
    passed, limit, _ = floor.floor_of(log(187, [(17, REASON)], 17), 234)
    assert passed < limit
    # Skips for other reasons (a tool missing) lower nothing.
    passed, limit, _ = floor.floor_of(log(232, [(2, "fmusim is not installed")], 2), 234)
    assert (passed, limit) == (232, 234)


def test_the_script_fails_below_the_floor_and_passes_at_it(tmp_path):
    minimum = tmp_path / "MIN_TESTS"
    minimum.write_text("# a comment\n234\n")
    for passed, status in ((217, 0), (216, 1)):
        (tmp_path / "pytest.log").write_text(log(passed, [(17, REASON)], 17))
        run = subprocess.run([sys.executable, str(ROOT / "tests/python/floor.py"), str(tmp_path / "pytest.log"),
                              str(minimum)], capture_output=True, text=True)
        assert run.returncode == status, run.stdout + run.stderr
        assert "floor of 217" in run.stderr if status else "floor: 217" in run.stdout


def test_host_mode_skips_every_platform_and_bundle_test_with_the_counted_reason():
    files = ["tests/python/test_platforms.py", "tests/python/test_bundle.py"]
    pytest = [sys.executable, "-m", "pytest", "-q", "-rs", "-p", "no:cacheprovider", *files]
    collected = subprocess.run([*pytest, "--collect-only"], cwd=ROOT, capture_output=True, text=True)
    total = int(re.search(r"(\d+) tests? collected", collected.stdout).group(1))
    run = subprocess.run(pytest, cwd=ROOT, env={**os.environ, "SEGWAY_PLATFORMS": "host"},
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stdout + run.stderr
    assert floor.count(run.stdout, "skipped") == floor.host_skipped(run.stdout) == total >= 17
    assert floor.count(run.stdout, "passed") == 0


def test_the_test_command_applies_this_floor():
    script = (ROOT / "scripts" / "test.sh").read_text()
    assert 'tests/python/floor.py "$LOG_DIR/pytest.log" tests/python/MIN_TESTS' in script
    assert "-rs" in script.split("-m pytest tests/python", 1)[1].splitlines()[0], "pytest prints skip reasons"
