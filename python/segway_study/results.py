"""A study's results: runs.csv (floats written as the shortest text that reads back to the same bits, Python's
repr, so a row can be compared bit for bit with the same run done elsewhere) or a Parquet dataset (runs.parquet/,
one part per batch, written by the worker that ran it), study.json, and what is counted as the rows stream past:
how many failed or toppled, and the best and the worst run (`Tally`). Nothing keeps every row in memory: the
pictures read the figures back from the written results as columns."""

from __future__ import annotations

import csv
import json
import math
import os
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .runner import METRICS

CSV = "runs.csv"
PARQUET = "runs.parquet"


def columns(varied: list[str]) -> list[str]:
    return ["run", *varied, *METRICS]


def _text(value) -> str:
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    return str(value)


class CsvWriter:
    """runs.csv, written row by row in the order of the study; `append`: after the rows already in the file (a
    study resumed), without a header again."""

    def __init__(self, path: Path, varied: list[str], append: bool = False):
        self.varied = varied
        self.file = open(path, "a" if append else "w", newline="")
        self.writer = csv.writer(self.file)
        if not append:
            self.writer.writerow(columns(varied))

    def write(self, index: int, values: dict, result: dict):
        self.writer.writerow([index, *(_text(values[n]) for n in self.varied), *(_text(result[m]) for m in METRICS)])

    def flush(self):
        """A batch's rows in the file (a study stopped after this keeps them)."""
        self.file.flush()

    def close(self):
        self.file.close()


def value_of(text: str):
    """A value of runs.csv back to its type: Boolean, integer, float, else text."""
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
        return [{k: (v if k == "error" else value_of(v)) for k, v in row.items()} for row in csv.DictReader(f)]


def write_part(dataset: Path, varied: list[str], batch: list[tuple[int, dict]], rows: list[tuple[int, dict]]):
    """One batch's rows as a part of the Parquet dataset, named by the batch's first run: written to a temporary
    name and renamed, so that a batch run again (its worker died) replaces its part whole and a reader never sees
    half of one."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    values = dict(batch)
    data = {"run": pa.array([i for i, _ in rows], pa.int64())}
    for name in varied:
        data[name] = pa.array([values[i][name] for i, _ in rows])
    for metric in METRICS:
        kind = pa.bool_() if metric == "toppled" else pa.string() if metric == "error" else pa.float64()
        data[metric] = pa.array([r[metric] for _, r in rows], kind)
    dataset.mkdir(parents=True, exist_ok=True)
    path = dataset / f"part-{rows[0][0]:010d}.parquet"
    partial = dataset / f".{path.name}.{os.getpid()}.{threading.get_ident()}.partial"
    pq.write_table(pa.table(data), partial)
    partial.replace(path)


def read_parquet(dataset: Path) -> list[dict]:
    """The rows of a runs.parquet dataset in the order of the study (as read_csv gives them)."""
    table = read_columns(dataset)
    names = list(table)
    return [{n: _plain(table[n][i]) for n in names} for i in range(len(table["run"]))]


def _plain(value):
    return value.item() if hasattr(value, "item") else value


def read_columns(path: Path) -> dict[str, np.ndarray]:
    """The results as one array per column, in the order of the study: from runs.csv or runs.parquet/."""
    path = Path(path)
    if path.is_dir():
        import pyarrow.dataset as ds

        table = ds.dataset(str(path), format="parquet").to_table()
        table = table.sort_by("run")
        return {name: np.asarray(table.column(name).to_numpy(zero_copy_only=False)) for name in table.column_names}
    with open(path, newline="") as f:
        reader = csv.reader(f)
        header = next(reader)
        found: dict[str, list] = {name: [] for name in header}
        for row in reader:
            for name, text in zip(header, row):
                found[name].append(text if name == "error" else value_of(text))
    out = {}
    for name, values in found.items():
        out[name] = np.array(values, dtype=object if name == "error" else None)
    order = np.argsort(out["run"], kind="stable")
    return {name: values[order] for name, values in out.items()}


def write_json(path: Path, content: dict):
    path.write_text(json.dumps(content, indent=2, default=str) + "\n")


def _stop_distance(row: dict) -> float:
    return abs(row["stop_error"]) if math.isfinite(row["stop_error"]) else math.inf


def _worst_key(row: dict) -> tuple:
    theta = row["max_abs_theta"] if math.isfinite(row["max_abs_theta"]) else -math.inf
    return (bool(row["toppled"]), theta if row["toppled"] else _stop_distance(row))


@dataclass
class Tally:
    """What is counted as rows stream past, in any order and in pieces that merge (a worker tallies its batch):
    runs, failed, toppled (and completed), and the best and the worst completed run. The best stops closest to
    its target among those that move and come to rest (a run that never moves, theta_i = 0, shows nothing of
    the controller), or among all completed runs when none does; the worst is a toppled run (the largest tilt),
    or else the one that stops farthest from its target. Ties go to the lower run."""

    runs: int = 0
    failed: int = 0
    toppled: int = 0
    best_resting: tuple | None = None  # (distance, run)
    best_any: tuple | None = None
    worst: tuple | None = None  # (key, -run)

    def add(self, index: int, row: dict):
        self.runs += 1
        if row["error"]:
            self.failed += 1
            return
        if row["toppled"]:
            self.toppled += 1
        candidate = (_stop_distance(row), index)
        self.best_any = min(filter(None, (self.best_any, candidate)))
        if not row["toppled"] and row["peak_torque"] > 0:
            self.best_resting = min(filter(None, (self.best_resting, candidate)))
        self.worst = max(filter(None, (self.worst, (_worst_key(row), -index))))

    def merge(self, other: "Tally"):
        self.runs += other.runs
        self.failed += other.failed
        self.toppled += other.toppled
        for name, pick in (("best_resting", min), ("best_any", min), ("worst", max)):
            found = [t for t in (getattr(self, name), getattr(other, name)) if t is not None]
            setattr(self, name, pick(found) if found else None)

    def picked(self) -> list[tuple[str, int]]:
        """The two runs the trajectories picture shows, each with why it was picked (the study's main figure, the
        stop error, or the tilt of a run that toppled): the run closest to its target and the worst."""
        best = self.best_resting or self.best_any
        if best is None:
            return []
        (toppled, figure), worst = self.worst[0], -self.worst[1]
        if toppled:
            why = f"toppled, the largest |theta| {figure:.3g} rad"
        else:
            why = f"the farthest from its target, |stop error| {figure:.2g} m"
        return [(f"the closest to its target, |stop error| {best[0]:.2g} m", best[1]), (why, worst)]
