"""A study's folder (DIR): what says whether it is whole, and how an unfinished one is taken up again.

- `study.json` is written before the first batch runs: the study's specification (its kind and definition, the
  scenario, the engine and the format), the SHA-256 of the FMU and of the native engine's program, the batch
  size, the number of runs, and `"complete": false`. It is written again with `"complete": true` and the outcome
  last of all, once every row, the pictures and the report are written. Each write goes to a temporary name that
  is then renamed, so that a reader sees the old file or the new one, never half of one.
- The rows: the Parquet parts (`runs.parquet/part-NNNNNNNNNN.parquet`, one per batch, named by its first run,
  each written under a temporary name and renamed by the worker that ran it), or `runs.csv.partial`, written in
  the order of the study and flushed after each batch, renamed `runs.csv` when it holds every row.

A folder whose study.json says `"complete": false` is unfinished, whatever its rows: `Folder.scan` tells which
batches are written (a part present with the batch's number of rows; for CSV, the whole batches at the head of
runs.csv.partial), and a study resumed there runs the others only. It is resumed only when what the folder
records makes the same runs (`differences`): the same kind and definition (ranges, distributions, samples,
seed, fixed values, design), scenario (step, stop time), engine, format, FMU and engine program, and batches.
"""

from __future__ import annotations

import csv
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

from . import results
from .results import CSV, PARQUET, Tally

STUDY_JSON = "study.json"
PARTIAL_CSV = CSV + ".partial"
REPORT = "report.html"
PICTURES = ("heatmaps.png", "curves.png", "scatter.png", "histograms.png", "trajectories.png")
# The key of study.json that tells this tool's studies from other JSON files: what every check reads first.
TOOL = "segway_study"


def specification(kind: str, definition: dict, step: float, stop_time: float, engine: str, fmt: str) -> dict:
    """What the runs are made of and where their rows go, as study.json records it (through JSON and back, so
    that one read from the folder compares equal to one made by a command)."""
    return json.loads(json.dumps({"kind": kind, **definition, "step": step, "stop_time": stop_time,
                                  "engine": engine, "format": fmt}))


def write_json_atomically(path: Path, content: dict):
    partial = path.with_name(f".{path.name}.{os.getpid()}.partial")
    partial.write_text(json.dumps(content, indent=2, default=str) + "\n")
    partial.replace(path)


def starts_of(runs: int, size: int) -> list[int]:
    return list(range(0, runs, size))


def _shown(value) -> str:
    return json.dumps(value) if not isinstance(value, str) else value


def differences(recorded: dict, wanted: dict) -> list[str]:
    """What differs between the study a folder records and the one a command makes, each naming the setting
    with both values: nothing when the command would make the same runs into the same kind of rows."""
    found = []
    spec_then, spec_now = recorded.get("specification", {}), wanted["specification"]
    if spec_then.get("kind") != spec_now["kind"]:
        return [f"the folder holds a {spec_then.get('kind')} study, this command makes a {spec_now['kind']} one"]
    for key in sorted(set(spec_then) | set(spec_now)):
        if spec_then.get(key) != spec_now.get(key):
            found.append(f"{key}: the folder's study has {_shown(spec_then.get(key))}, this command "
                         f"{_shown(spec_now.get(key))}")
    for key, what in (("fmu_sha256", "the FMU"), ("master_sha256", "the native engine's program")):
        if recorded.get(key) != wanted[key]:
            found.append(f"{what} differs: SHA-256 {recorded.get(key)} in the folder, {wanted[key]} given")
    return found


@dataclass
class Written:
    """What an unfinished folder holds: the batches whose rows are written, and their tally."""

    starts: list[int]  # every batch's first run
    done: set[int] = field(default_factory=set)
    tally: Tally = field(default_factory=Tally)
    # For CSV: the file the rows are in, and the byte where its header and whole batches end (None: no header).
    csv_source: Path | None = None
    csv_rows_end: int | None = None

    @property
    def missing(self) -> list[int]:
        return [s for s in self.starts if s not in self.done]


class Folder:
    """DIR and what it records of its study."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.json = self.path / STUDY_JSON

    def record(self) -> dict | None:
        """The folder's study.json when it is one of this tool's studies with a specification, else None."""
        try:
            content = json.loads(self.json.read_text())
        except (OSError, ValueError):
            return None
        return content if isinstance(content, dict) and content.get(TOOL) and "specification" in content else None

    def not_a_study(self) -> str:
        if not self.path.is_dir():
            return f"--out {self.path}: no such folder, so no study to resume"
        if not self.json.exists():
            return f"--out {self.path}: not a study (it has no {STUDY_JSON})"
        return (f"--out {self.path}: its {STUDY_JSON} is not a study this tool can resume (unreadable, or from a "
                f"version that recorded no specification)")

    def unfinished(self) -> dict | None:
        record = self.record()
        return record if record is not None and not record.get("complete") else None

    # --- what is written ------------------------------------------------------------------------------------

    def scan(self, record: dict) -> Written:
        """The batches of the folder's study whose rows are written, and their tally (read back one batch at a
        time: memory stays that of a batch)."""
        size, runs = record["batch_size"], record["runs"]
        written = Written(starts_of(runs, size))
        if record["specification"]["format"] == "parquet":
            self._scan_parts(written, size, runs)
        else:
            self._scan_csv(written, size, runs)
        return written

    def _scan_parts(self, written: Written, size: int, runs: int):
        import pyarrow.parquet as pq

        dataset = self.path / PARQUET
        for start in written.starts:
            part = dataset / f"part-{start:010d}.parquet"
            if not part.exists():
                continue
            try:
                table = pq.read_table(part)
            except Exception:
                continue  # not a part this tool wrote whole: its batch runs again and replaces it
            if table.num_rows != min(size, runs - start):
                continue
            rows = table.to_pylist()
            if [r["run"] for r in rows] != list(range(start, start + table.num_rows)):
                continue
            for row in rows:
                written.tally.add(row["run"], row)
            written.done.add(start)

    def _scan_csv(self, written: Written, size: int, runs: int):
        whole, partial = self.path / CSV, self.path / PARTIAL_CSV
        # runs.csv is renamed only when it holds every row (the study stopped after that, before its mark).
        source = whole if whole.exists() else partial if partial.exists() else None
        if source is None:
            return
        with open(source, "rb") as f:
            self._scan_csv_lines(written, size, runs, source, f)

    def _scan_csv_lines(self, written: Written, size: int, runs: int, source: Path, f):
        end = 0  # the byte after the last whole line read

        def feed():  # whole lines only (one cut short by the stop is no row); csv.reader takes just a record's
            nonlocal end
            for line in f:
                if not line.endswith(b"\n"):
                    return
                end += len(line)
                yield line.decode("utf-8", "replace")

        # strict: a quoted field (an error message with a newline) cut short by the stop is an error, not a row.
        reader = csv.reader(feed(), strict=True)
        try:
            header = next(reader, None)
        except csv.Error:
            header = None
        if not header or header[0] != "run":
            return  # no header written: the rows start anew
        written.csv_source, written.csv_rows_end = source, end
        batch_tally, expected = Tally(), 0
        while True:
            try:
                fields = next(reader)
            except (StopIteration, csv.Error):
                break
            if len(fields) != len(header) or fields[0] != str(expected):
                break
            batch_tally.add(expected, {name: (text if name == "error" else results.value_of(text))
                                       for name, text in zip(header, fields)})
            expected += 1
            if expected % size == 0 or expected == runs:  # a whole batch
                written.done.add(expected - 1 - (expected - 1) % size)
                written.tally.merge(batch_tally)
                batch_tally = Tally()
                written.csv_rows_end = end

    # --- writing --------------------------------------------------------------------------------------------

    def clear_rows(self):
        """An earlier study's rows, pictures and report: gone before a new study writes its own."""
        import shutil

        for name in (CSV, PARTIAL_CSV, REPORT, *PICTURES):
            (self.path / name).unlink(missing_ok=True)
        shutil.rmtree(self.path / PARQUET, ignore_errors=True)

    def take_up(self, written: Written):
        """Before a resumed study runs: runs.csv.partial cut after its whole batches (a batch half written when
        the study stopped runs again whole), and the temporary files of parts that were being written."""
        if written.csv_rows_end is not None and written.missing:
            partial = self.path / PARTIAL_CSV
            if written.csv_source != partial:
                written.csv_source.replace(partial)
            with open(partial, "r+b") as f:
                f.truncate(written.csv_rows_end)
        dataset = self.path / PARQUET
        if dataset.is_dir():
            for stale in dataset.glob(".*.partial"):
                stale.unlink(missing_ok=True)

    def begin(self, record: dict):
        """study.json before the first batch: what is run, and that it is not complete."""
        self.path.mkdir(parents=True, exist_ok=True)
        write_json_atomically(self.json, {**record, "complete": False})

    def finish_rows(self):
        """Every row is written: runs.csv.partial becomes runs.csv (for CSV)."""
        partial = self.path / PARTIAL_CSV
        if partial.exists():
            partial.replace(self.path / CSV)

    def complete(self, record: dict):
        """The completion mark, written last."""
        write_json_atomically(self.json, {**record, "complete": True})
