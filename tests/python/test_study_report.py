"""DIR/report.html in a real browser: headless Chromium (Debian's `chromium`) loads the report of docs/studies.md's
tilt x hold grid and of a Monte Carlo with no console message, and its screenshot shows the pictures (its
coloured pixels, which a copy of the page without its pictures lacks); the same check catches a script error in
a copy of the page. The report's tables against the rows, computed here with numpy: the summary of each figure
and the worst runs by the stop error."""

from __future__ import annotations

import html.parser
import math
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from conftest import fmu_path, report

from segway_study import cli
from segway_study.results import read_columns

CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--enable-logging=stderr", "--v=0", "--window-size=1280,4000")
FIGURES = ("x_final", "x_target", "stop_error", "settling_time", "peak_torque", "max_abs_theta", "peak_jerk")


# Debian's Chromium (scripts/prerequisites.sh installs it), else Google Chrome where a machine has it instead.
BROWSERS = ("chromium", "chromium-browser", "google-chrome", "chrome",
            "/Applications/Google Chrome.app/Contents/MacOS/Google Chrome",
            "C:/Program Files/Google/Chrome/Application/chrome.exe")


def in_chromium(page: Path, work: Path) -> tuple[list[str], np.ndarray]:
    """The console messages Chromium printed while loading `page` (it prints each as a line with CONSOLE), and
    the screenshot's pixels (RGB in [0, 1])."""
    chromium = next(filter(None, map(shutil.which, BROWSERS)), None)
    assert chromium, "headless Chromium is missing: source scripts/prerequisites.sh && require chromium"
    shot = work / f"{page.stem}.png"
    process = subprocess.run([chromium, *CHROMIUM_FLAGS, f"--user-data-dir={work / ('profile-' + page.stem)}",
                              f"--screenshot={shot}", page.as_uri()], capture_output=True, text=True, timeout=180)
    assert process.returncode == 0 and shot.exists(), process.stderr[-2000:]
    import matplotlib.image

    console = [line for line in process.stderr.splitlines() if ":CONSOLE" in line]
    return console, matplotlib.image.imread(shot)[..., :3]


def coloured(pixels: np.ndarray) -> float:
    """The fraction of the screenshot in clear colours (text and rules are black, grey or white)."""
    return float(((pixels.max(axis=-1) - pixels.min(axis=-1)) > 0.2).mean())


class Tables(html.parser.HTMLParser):
    """Every table of a page as rows of cell texts."""

    def __init__(self):
        super().__init__()
        self.tables, self.cell = [], None

    def handle_starttag(self, tag, attrs):
        if tag == "table":
            self.tables.append([])
        elif tag == "tr":
            self.tables[-1].append([])
        elif tag in ("td", "th"):
            self.cell = ""

    def handle_endtag(self, tag):
        if tag in ("td", "th"):
            self.tables[-1][-1].append(self.cell)
            self.cell = None

    def handle_data(self, data):
        if self.cell is not None:
            self.cell += data


def tables_of(page: Path) -> dict[str, list[list[str]]]:
    """The page's tables by the text of their first header cell."""
    parser = Tables()
    parser.feed(page.read_text())
    return {table[0][0]: table for table in parser.tables}


def shown(value: float) -> str:
    return "nan" if math.isnan(value) else f"{value:.6g}"


def check_tables(out: Path, varied: list[str]):
    """The summary and the worst runs of report.html, against the rows read back and computed here."""
    found = read_columns(out / ("runs.parquet" if (out / "runs.parquet").exists() else "runs.csv"))
    tables = tables_of(out / "report.html")
    ok = np.array([e == "" for e in found["error"]])
    summary = {row[0]: row for row in tables["figure"][1:]}
    for name in FIGURES:
        values = np.asarray(found[name], dtype=float)[ok]
        values = values[np.isfinite(values)]
        want = [str(values.size), shown(values.min()), shown(np.median(values)), shown(values.max())]
        got = summary[name]
        assert [got[2], got[3], got[5], got[6]] == want, (name, got, want)
    # The worst run: a toppled one with the largest max |theta|, or the one that stops farthest from its target.
    toppled = np.asarray(found["toppled"], dtype=bool) & ok
    if toppled.any():
        worst = int(found["run"][toppled][np.argmax(np.asarray(found["max_abs_theta"])[toppled])])
    else:
        worst = int(found["run"][ok][np.argmax(np.abs(np.asarray(found["stop_error"], dtype=float)[ok]))])
    worst_table = tables["run"]
    assert worst_table[0] == ["run", *varied, *FIGURES, "toppled"]
    assert int(worst_table[1][0]) == worst and len(worst_table) == 11


@pytest.fixture(scope="module")
def studies(tmp_path_factory):
    base = tmp_path_factory.mktemp("reported")
    fmu = ["--fmu", str(fmu_path("Segway")), "--quiet", "--workers", "0"]
    assert cli.main(["grid", "theta_i=0:0.61:36", "t_hold=1:6:11", "--out", str(base / "grid"), *fmu]) == 0
    assert cli.main(["montecarlo", "--samples", "400", "--format", "parquet", "--out", str(base / "montecarlo"),
                     *fmu]) == 0
    return base


@pytest.mark.parametrize("kind, varied, pictures", [
    ("grid", ["theta_i", "t_hold"], ["heatmaps.png", "scatter.png", "trajectories.png"]),
    ("montecarlo", ["rod_mass", "torque_ratio", "rod_length"], ["histograms.png", "scatter.png", "trajectories.png"]),
])
def test_the_report_loads_in_chromium_with_no_console_message_and_shows_its_pictures(
        tmp_path, studies, kind, varied, pictures):
    out = studies / kind
    page = out / "report.html"
    text = page.read_text()
    assert re.findall(r'<img src="data:image/png;base64,[A-Za-z0-9+/=]+" alt="([a-z]+\.png)"', text) == pictures
    assert not re.search(r'(src|href)="(?!data:)', text), "self-contained: nothing fetched"
    console, pixels = in_chromium(page, tmp_path)
    assert console == [], console
    # The same page without its pictures: the coloured part of the screenshot was theirs.
    bare = tmp_path / "bare.html"
    bare.write_text(re.sub(r'<img src="data:[^"]*"', '<img src=""', text))
    _, bare_pixels = in_chromium(bare, tmp_path)
    shown_part, bare_part = coloured(pixels), coloured(bare_pixels)
    assert shown_part > 0.01 and shown_part > 20 * bare_part, (shown_part, bare_part)
    check_tables(out, varied)
    report(f"report.html of the {kind} ({page.stat().st_size / 1024:.0f} KiB, pictures {', '.join(pictures)}): "
           f"Chromium printed no console message; {100 * shown_part:.1f} % of its 1280x4000 screenshot in colour "
           f"({100 * bare_part:.3f} % without the pictures)")


def test_the_browser_check_catches_a_script_error(tmp_path, studies):
    """The check above is not blind: a copy of the report whose script calls a function that does not exist."""
    broken = tmp_path / "broken.html"
    broken.write_text((studies / "grid" / "report.html").read_text().replace(
        "<script>", "<script>sortTheTable();", 1))
    console, _ = in_chromium(broken, tmp_path)
    assert len(console) == 1 and "Uncaught ReferenceError: sortTheTable is not defined" in console[0], console
