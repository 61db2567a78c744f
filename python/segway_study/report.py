"""DIR/report.html: one page a person opens in a browser, self-contained (the pictures embedded as data: URIs, no
file or network fetched): what was run (the specification, the FMU's identity and SHA-256, the number of runs,
failed and toppled), the summary statistics of each figure, the pictures, the worst runs by the study's main
figure with their parameters, and how to load the rows. Its one script sorts a table by the column clicked."""

from __future__ import annotations

import base64
import html
import json
import math
from pathlib import Path

import numpy as np

from .runner import METRICS

# Each figure's unit (docs/studies.md defines them).
UNITS = {"x_final": "m", "x_target": "m", "stop_error": "m", "settling_time": "s", "peak_torque": "N·m",
         "max_abs_theta": "rad", "peak_jerk": "m/s³"}
FIGURES = tuple(UNITS)
# The main figure of a study: how far from its target the Segway stops (a toppled run is worse than any that
# stops, and among toppled ones the larger tilt is worse), as the worst run of the pictures is chosen.
MAIN_FIGURE = "stop_error"
WORST_SHOWN = 10

STYLE = """
body { font-family: sans-serif; margin: 2em auto; max-width: 72em; padding: 0 1em; color: #222; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em; }
th, td { border: 1px solid #ccc; padding: 0.2em 0.6em; text-align: right; }
th { background: #eee; }
table.sortable th { cursor: pointer; }
td.text, th.text { text-align: left; }
figure { margin: 1em 0; }
img { max-width: 100%; border: 1px solid #ddd; }
div.wide { overflow-x: auto; }
pre { background: #f6f6f6; padding: 0.8em; overflow-x: auto; }
.complete { color: #060; }
"""

# Click a header of a sortable table: its rows ordered by that column (numbers as numbers), again to reverse.
SCRIPT = """
document.querySelectorAll("table.sortable th").forEach(function (header) {
  header.addEventListener("click", function () {
    var body = header.closest("table").tBodies[0];
    var column = header.cellIndex;
    var descending = header.dataset.order !== "descending";
    header.dataset.order = descending ? "descending" : "ascending";
    var key = function (row) {
      var text = row.cells[column].textContent;
      var number = parseFloat(text);
      return isNaN(number) ? text : number;
    };
    Array.from(body.rows).sort(function (a, b) {
      var x = key(a), y = key(b);
      return (x < y ? -1 : x > y ? 1 : 0) * (descending ? -1 : 1);
    }).forEach(function (row) { body.appendChild(row); });
  });
});
"""


def _e(value) -> str:
    return html.escape(str(value))


def _number(value) -> str:
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (float, np.floating)):
        return "nan" if math.isnan(value) else f"{float(value):.6g}"
    return str(value)


def _table(header: list[str], rows: list[list], sortable: bool = False, text_columns: int = 1) -> str:
    def cell(tag, value, i):
        kind = ' class="text"' if i < text_columns else ""
        return f"<{tag}{kind}>{_e(value)}</{tag}>"

    head = "".join(cell("th", h, i) for i, h in enumerate(header))
    body = "\n".join("<tr>" + "".join(cell("td", v, i) for i, v in enumerate(row)) + "</tr>" for row in rows)
    kind = ' class="sortable"' if sortable else ""
    return f"<table{kind}><thead><tr>{head}</tr></thead><tbody>\n{body}\n</tbody></table>"


def statistics(found: dict) -> list[list]:
    """Per figure of the completed runs: its unit, how many runs have a value, min, mean, median, max, std."""
    completed = np.array([not e for e in found["error"]], dtype=bool)
    rows = []
    for name in FIGURES:
        values = np.asarray(found[name], dtype=float)[completed]
        values = values[np.isfinite(values)]
        if values.size:
            shown = [values.min(), values.mean(), np.median(values), values.max(), values.std()]
        else:
            shown = [math.nan] * 5
        rows.append([name, UNITS[name], values.size, *(_number(v) for v in shown)])
    return rows


def worst_runs(found: dict, varied: list[str], count: int = WORST_SHOWN) -> list[int]:
    """The positions of the worst completed runs by the main figure: toppled ones first (the larger max |theta|
    first), then the farthest from their target; ties to the lower run."""
    completed = np.flatnonzero([not e for e in found["error"]])
    toppled = np.asarray(found["toppled"], dtype=bool)[completed]
    theta = np.nan_to_num(np.asarray(found["max_abs_theta"], dtype=float)[completed], nan=-np.inf)
    distance = np.nan_to_num(np.abs(np.asarray(found[MAIN_FIGURE], dtype=float)[completed]), nan=np.inf)
    severity = np.where(toppled, theta, distance)
    order = np.lexsort((np.asarray(found["run"])[completed], -severity, ~toppled))
    return [int(completed[i]) for i in order[:count]]


def _specification_rows(record: dict, description) -> list[list]:
    spec = record["specification"]
    rows = [["study", spec["kind"]]]
    for key, value in spec.items():
        if key == "axes":
            value = "; ".join(f"{name}: {len(values)} values from {values[0]} to {values[-1]}"
                              for name, values in value.items())
        if key != "kind":
            rows.append([key, value if isinstance(value, str) else json.dumps(value)])
    rows += [
        ["FMU", f"{record.get('fmu', '')}: {description.modelName} (FMI {description.fmiVersion}), "
                f"{description.generationTool or 'unknown tool'}"
                + (f", generated {description.generationDateAndTime}" if description.generationDateAndTime else "")],
        ["FMU SHA-256", record["fmu_sha256"]],
        ["engine program SHA-256", record.get("master_sha256") or "(the fmpy engine: none)"],
        ["runs", record["runs"]],
        ["failed", record["failed"]],
        ["toppled or not at rest", record["toppled"]],
        ["batches", f"{record['batches']} of {record['batch_size']} runs"],
        ["time", f"{record['seconds']} s of runs in {len(record['sittings'])} sitting(s) that ended (a client "
                 f"killed records none), the last {record['where']}; {record['runs_per_second']} runs/s"],
    ]
    return rows


def _loading(rows_path: str, fmt: str) -> str:
    if fmt == "parquet":
        code = (f'import pyarrow.dataset as ds\nrows = ds.dataset("{rows_path}/runs.parquet").to_table()\n\n'
                f'import pandas\nrows = pandas.read_parquet("{rows_path}/runs.parquet").sort_values("run")')
        said = ("The rows are the Parquet dataset <code>runs.parquet/</code>, one part per batch (the same "
                "columns, typed: floats, <code>toppled</code> Boolean, <code>error</code> text).")
    else:
        code = (f'import pandas\nrows = pandas.read_csv("{rows_path}/runs.csv", keep_default_na=False, '
                f'na_values=["nan"])\n\n'
                f'from segway_study.results import read_csv\nrows = read_csv("{rows_path}/runs.csv")  '
                f'# each value back to its type, floats bit for bit')
        said = ("The rows are <code>runs.csv</code>, one per run; floats are written as the shortest text that "
                "reads back to the same bits.")
    return (f"<p>{said} Check first that <code>study.json</code> says <code>\"complete\": true</code> "
            f"(<code>bash scripts/study.sh status {_e(rows_path)}</code>): the rows of an unfinished study are "
            f"not the study.</p>\n<pre>{_e(code)}</pre>")


def write(path: Path, record: dict, found: dict, pictures: list[str], description, rows_path: str):
    """The report of the study `record` (study.json's content) over its rows `found` (as columns), with the
    pictures of its folder."""
    out = Path(path).parent
    varied = list(record["varied"])
    worst = worst_runs(found, varied)
    failed = [i for i, e in enumerate(found["error"]) if e][:WORST_SHOWN]
    figures = [m for m in METRICS if m != "error"]
    worst_rows = [[int(found["run"][i]), *(_number(found[n][i]) for n in varied),
                   *(_number(found[m][i]) for m in figures)] for i in worst]
    images = []
    for name in pictures:
        data = base64.b64encode((out / name).read_bytes()).decode("ascii")
        images.append(f'<figure><img src="data:image/png;base64,{data}" alt="{_e(name)}">'
                      f"<figcaption>{_e(name)}</figcaption></figure>")
    # Written only once every row is, just before study.json's completion mark.
    state = '<p class="complete">Complete: every row of the study is written.</p>'
    parts = [
        "<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
        f"<title>Segway study: {_e(record['specification']['kind'])} of {record['runs']} runs</title>",
        f"<style>{STYLE}</style></head><body>",
        f"<h1>Segway study: {_e(record['specification']['kind'])} of {record['runs']} runs</h1>", state,
        f"<p>{_e(record.get('summary', ''))}</p>",
        "<h2>What was run</h2>", _table(["setting", "value"], _specification_rows(record, description),
                                        text_columns=2),
        "<h2>Summary of each figure</h2>",
        "<p>Over the completed runs (a failed run has no figures); click a header to sort.</p>",
        _table(["figure", "unit", "runs", "min", "mean", "median", "max", "std"], statistics(found),
               sortable=True, text_columns=2),
        "<h2>Pictures</h2>", *images,
        f"<h2>The worst runs by {MAIN_FIGURE}</h2>",
        f"<p>The {len(worst)} worst completed runs: toppled ones first (the largest max |theta| first), then "
        f"those that stop farthest from their target (|{MAIN_FIGURE}|); click a header to sort.</p>",
        '<div class="wide">', _table(["run", *varied, *figures], worst_rows, sortable=True, text_columns=0), "</div>",
    ]
    if failed:
        parts += [f"<h2>Failed runs ({record['failed']}, the first {len(failed)} shown)</h2>",
                  _table(["run", *varied, "error"], [[int(found["run"][i]), *(_number(found[n][i]) for n in varied),
                                                      found["error"][i]] for i in failed], text_columns=0)]
    parts += ["<h2>How to load the rows</h2>", _loading(rows_path, record["specification"]["format"]),
              f"<script>{SCRIPT}</script>", "</body></html>"]
    partial = out / f".{Path(path).name}.partial"
    partial.write_text("\n".join(parts) + "\n", encoding="utf-8")
    partial.replace(path)
