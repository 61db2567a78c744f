"""The README's section "Use the FMUs", run exactly as printed: every fenced code block of that section, ```python
blocks with this virtualenv's Python and ```sh blocks with bash (this virtualenv's bin/ first on PATH, as an
activated virtualenv has it), each in a fresh folder that sees the packed FMUs as target/fmu/ (the snippets are
written for the repository root). A snippet that fails, prints nothing, or does not write the file it says it
writes fails its test, so the README cannot drift from the FMUs."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import FMU_DIR, REPO_ROOT, packed_fmus

README = REPO_ROOT / "README.md"
SECTION = "## Use the FMUs"
FENCE = re.compile(r"^```(\w+)\n(.*?)^```$", re.M | re.S)


def snippets() -> list[tuple[str, str, str]]:
    """(id, language, code) of each fenced block of the section, in order; the id names its subsection."""
    text = README.read_text(encoding="utf-8")
    start = text.index(SECTION)
    end = text.find("\n## ", start + len(SECTION))
    section = text[start:end if end != -1 else len(text)]
    found = []
    for match in FENCE.finditer(section):
        heading = re.findall(r"^### (.*)$", section[: match.start()], re.M)
        title = re.sub(r"\W+", "-", heading[-1] if heading else "intro").strip("-").lower()
        found.append((f"{len(found) + 1}-{title}", match.group(1), match.group(2)))
    return found


SNIPPETS = snippets()


def test_the_section_shows_the_fmus_in_use():
    languages = [language for _, language, _ in SNIPPETS]
    assert languages.count("python") >= 3 and languages.count("sh") >= 1, languages
    assert set(languages) <= {"python", "sh"}, f"only python and sh blocks can be run: {languages}"
    code = "\n".join(code for _, _, code in SNIPPETS)
    for must in ("simulate_fmu", "FMU2Slave", "simulate_ssp", "fmpy simulate", "fmpy info", "documentation/index.html"):
        assert must in code, f"no snippet uses {must}"


@pytest.mark.parametrize("language,code", [(lang, code) for _, lang, code in SNIPPETS],
                         ids=[name for name, _, _ in SNIPPETS])
def test_snippet_runs_as_printed(language, code, tmp_path):
    packed_fmus()  # fails with a clear message when the FMUs are not packed
    (tmp_path / "target").mkdir()
    (tmp_path / "target" / "fmu").symlink_to(FMU_DIR, target_is_directory=True)
    env = dict(os.environ, MPLBACKEND="Agg", PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}")
    command = [sys.executable, "-c", code] if language == "python" else ["bash", "-euo", "pipefail", "-c", code]
    run = subprocess.run(command, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, f"the snippet failed ({run.returncode}):\n{run.stdout}\n{run.stderr}"
    assert run.stdout.strip(), "the snippet printed nothing"
    # The files a snippet says it writes (savefig, --output-file) are there.
    for written in re.findall(r"savefig\(\"([^\"]+)\"\)|--output-file (\S+)", code):
        name = next(w for w in written if w)
        assert (tmp_path / name).stat().st_size > 0, f"{name} was not written"
