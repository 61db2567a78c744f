"""The README's and the docs pages' snippets, run exactly as printed: every fenced ```python block with this
virtualenv's Python and every ```sh block with bash (this virtualenv's bin/ first on PATH, as an activated virtualenv
has it), each in a fresh folder that sees the packed FMUs as target/fmu/ (the snippets are written for the
repository root). Each runnable block is followed by a ```text block, the output it prints: the snippet must print
exactly that (a line "..." stands for any lines, for what depends on the machine, such as the platforms packed).
A snippet fails its test when it fails, prints something else, does not write the file it says it writes, or
writes anything anywhere else in the folder, so the pages cannot drift from the FMUs. Commands that are shown but
not run here (they build, install or take minutes) are indented blocks, not fenced ones.

The links between the pages are checked too: every relative link names a file of the repository, and every
#anchor a heading of the page it points to."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import FMU_DIR, REPO_ROOT, packed_fmus

README = REPO_ROOT / "README.md"
DOCS = REPO_ROOT / "docs"
PAGES = [README, *sorted(DOCS.rglob("*.md"))]
# The pages for people who work on the project, under docs/dev/, which its index links; the README links that index.
DEV_INDEX = DOCS / "dev" / "README.md"
# The user guide the README's first snippet leads to, where the rest of the FMUs' use from fmpy is shown.
USER_GUIDE = DOCS / "using-fmpy.md"
FENCE = re.compile(r"^```(\w*)\n(.*?)^```$", re.M | re.S)
RUNNABLE = {"python", "sh"}
# What a snippet names as written: savefig("FILE"), fmpy's --output-file FILE, python -m zipfile -e FMU FOLDER.
WRITES = re.compile(r"savefig\(\"([^\"]+)\"\)|--output-file (\S+)|zipfile -e \S+ (\S+)")


def page_name(page: Path) -> str:
    return page.relative_to(REPO_ROOT).as_posix()


def snippets() -> list[tuple[str, str, str, str | None]]:
    """(id, language, code, expected output or None) of each runnable block of every page, in order; the id names
    the page and the heading the block sits under."""
    found = []
    for page in PAGES:
        text = page.read_text(encoding="utf-8")
        blocks = list(FENCE.finditer(text))
        for i, match in enumerate(blocks):
            language = match.group(1)
            if language not in RUNNABLE:
                continue
            heading = re.findall(r"^#+ (.*)$", text[: match.start()], re.M)
            title = re.sub(r"\W+", "-", heading[-1] if heading else "intro").strip("-").lower()
            expected = None
            following = blocks[i + 1] if i + 1 < len(blocks) else None
            # The output block follows its snippet, with at most a short line ("prints", what may vary) between them.
            if following is not None and following.group(1) == "text" \
                    and len(text[match.end():following.start()].strip()) <= 80:
                expected = following.group(2)
            found.append((f"{page.stem}-{len(found) + 1}-{title}", language, match.group(2), expected))
    return found


SNIPPETS = snippets()
FRONT_SNIPPETS = [s for s in SNIPPETS if s[0].startswith(("README-", f"{USER_GUIDE.stem}-"))]


def matches(printed: str, expected: str) -> bool:
    """Whether `printed` is `expected` line by line (trailing blanks ignored), a line "..." matching any lines."""
    pattern = "".join(r"(?:.*\n)*?" if line.strip() == "..." else re.escape(line.rstrip()) + r"[ \t]*\n"
                      for line in expected.strip("\n").split("\n"))
    return re.fullmatch(pattern, "\n".join(line.rstrip() for line in printed.strip("\n").split("\n")) + "\n") \
        is not None


def test_the_readme_and_the_user_guide_show_the_fmus_in_use():
    assert any(name.startswith("README-") for name, _, _, _ in FRONT_SNIPPETS), "the README shows no snippet"
    languages = [language for _, language, _, _ in FRONT_SNIPPETS]
    assert languages.count("python") >= 5 and languages.count("sh") >= 1, languages
    code = "\n".join(code for _, _, code, _ in FRONT_SNIPPETS)
    for must in ("simulate_fmu", "FMU2Slave", "simulate_ssp", "fmpy simulate", "fmpy info", "documentation/index.html",
                 'fmi_type="ModelExchange"', "relative_tolerance=", "1e-10", "target/fmu/fmi3/", "input="):
        assert must in code, f"no snippet of the README or {page_name(USER_GUIDE)} uses {must}"


def test_every_snippet_shows_its_output():
    missing = [name for name, _, _, expected in SNIPPETS if not expected or not expected.strip()]
    assert not missing, f"snippets without a ```text block of their output right after them: {missing}"


def files_under(folder: Path) -> set[Path]:
    """Every file and folder under `folder`, not following symbolic links (target/fmu is one)."""
    return {Path(root, name).relative_to(folder) for root, dirs, files in os.walk(folder) for name in dirs + files}


@pytest.mark.parametrize("language,code,expected", [(lang, code, out) for _, lang, code, out in SNIPPETS],
                         ids=[name for name, _, _, _ in SNIPPETS])
def test_snippet_runs_as_printed(language, code, expected, tmp_path):
    packed_fmus()  # fails with a clear message when the FMUs are not packed
    (tmp_path / "target").mkdir()
    (tmp_path / "target" / "fmu").symlink_to(FMU_DIR, target_is_directory=True)
    before = files_under(tmp_path)
    env = dict(os.environ, MPLBACKEND="Agg", PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}")
    command = [sys.executable, "-c", code] if language == "python" else ["bash", "-euo", "pipefail", "-c", code]
    run = subprocess.run(command, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, f"the snippet failed ({run.returncode}):\n{run.stdout}\n{run.stderr}"
    assert run.stdout.strip(), "the snippet printed nothing"
    assert expected is not None and matches(run.stdout, expected), \
        f"the snippet printed\n{run.stdout}\ninstead of\n{expected}"
    # The files a snippet says it writes are there, and it writes nothing else.
    written = [Path(next(w for w in names if w)) for names in WRITES.findall(code)]
    for name in written:
        assert (tmp_path / name).exists() and (tmp_path / name).stat().st_size > 0, f"{name} was not written"
    others = {path for path in files_under(tmp_path) - before
              if not any(path == name or name in path.parents or path in name.parents for name in written)}
    assert not others, f"the snippet wrote what it does not say: {sorted(map(str, others))}"


def test_matches_takes_the_output_exactly_but_for_the_ellipsis():
    assert matches("a\nb 1\n", "a\nb 1")
    assert not matches("a\nb 2\n", "a\nb 1")
    assert matches("head\nx\ny\ntail\n", "head\n...\ntail")
    assert not matches("head\nx\n", "head\n...\ntail")
    assert not matches("a\nb\n", "a")


LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")


def anchors(page: Path) -> set[str]:
    """GitHub's anchors of a page's headings: lower case, punctuation but hyphens dropped, spaces as hyphens."""
    headings = re.findall(r"^#+ (.*)$", FENCE.sub("", page.read_text(encoding="utf-8")), re.M)
    return {re.sub(r"[^\w\- ]", "", heading.lower()).replace(" ", "-") for heading in headings}


@pytest.mark.parametrize("page", PAGES, ids=page_name)
def test_every_link_of_the_page_resolves(page):
    broken = []
    for target in LINK.findall(FENCE.sub("", page.read_text(encoding="utf-8"))):
        if re.match(r"\w+://|mailto:", target):
            continue
        path, _, anchor = target.partition("#")
        linked = (page.parent / path).resolve() if path else page
        if not linked.exists():
            broken.append(f"{target}: no file {path}")
        elif anchor and linked.suffix == ".md" and anchor not in anchors(linked):
            broken.append(f"{target}: no heading #{anchor} in {page_name(linked)}")
    assert not broken, broken


def test_the_readme_links_every_user_page_and_the_developer_index():
    text = README.read_text(encoding="utf-8")
    users = [page for page in PAGES[1:] if DEV_INDEX.parent not in page.parents]
    unlinked = [page_name(page) for page in [*users, DEV_INDEX] if f"({page_name(page)}" not in text]
    assert not unlinked, f"docs pages the README does not link: {unlinked}"


def test_the_developer_index_links_every_developer_page():
    text = DEV_INDEX.read_text(encoding="utf-8")
    pages = [page for page in PAGES if DEV_INDEX.parent in page.parents and page != DEV_INDEX]
    assert pages, "no developer pages found"
    unlinked = [page_name(page) for page in pages if f"({page.relative_to(DEV_INDEX.parent).as_posix()}" not in text]
    assert not unlinked, f"developer pages {page_name(DEV_INDEX)} does not link: {unlinked}"
