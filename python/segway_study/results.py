"""runs.csv and study.json: one row per run, floats written as the shortest text that reads back to the same
bits (Python's repr), so a row can be compared bit for bit with the same run done elsewhere."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

from .runner import METRICS


def columns(varied: list[str]) -> list[str]:
    return ["run", *varied, *METRICS]


def _text(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def write_csv(path: Path, varied: list[str], rows: list[dict], results: list[dict]):
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(columns(varied))
        for i, (row, result) in enumerate(zip(rows, results)):
            writer.writerow([i, *(_text(row[n]) for n in varied), *(_text(result[m]) for m in METRICS)])


def _value(text: str):
    if text in ("true", "false"):
        return text == "true"
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def read_csv(path: Path) -> list[dict]:
    """The rows of a runs.csv, each value back to its type (error stays text; an empty error is "")."""
    with open(path, newline="") as f:
        return [{k: (v if k == "error" else _value(v)) for k, v in row.items()} for row in csv.DictReader(f)]


def write_json(path: Path, content: dict):
    path.write_text(json.dumps(content, indent=2, default=str) + "\n")


def summary(outcome, where: str) -> str:
    toppled = sum(1 for r in outcome.results if r["toppled"] and not r["error"])
    return (f"{len(outcome.results)} runs, {outcome.failed} failed, {toppled} toppled or not at rest, "
            f"{outcome.seconds:.1f} s, {outcome.rate:.1f} runs/s ({where})")


def finite(values) -> list[float]:
    return [v for v in values if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)]
