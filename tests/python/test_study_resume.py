"""A study's folder against the same study run without a stop: a client killed with SIGKILL at several points
(before its first batch's rows, mid-study, after its last rows but before the completion mark), on a LocalCluster
and on a real `dask scheduler`, then resumed with --resume: the rows equal the uninterrupted run's bit for bit,
the resumed run runs only the batches whose rows were missing, and the completion mark is written once. A resume
refused when the folder's study differs, naming the difference, with nothing in the folder changed. `status`."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import fmu_path, report

from segway_study import cli, folder
from segway_study.results import read_csv, read_parquet
from test_study import dask_cluster, worker_killer  # noqa: F401 (dask_cluster: a fixture)

# 12 runs in 6 batches of 2 (a kill lands between batches, or in the middle of one).
GRID = ("grid", "theta_i=0.05:0.6:6", "t_hold=1:4:2", "--batch-size", "2")
MONTECARLO = ("montecarlo", "--samples", "6", "--seed", "3", "--batch-size", "2")
RUNS, SIZE = 12, 2

# Runs a study in a new process group and kills the whole group (the client, its LocalCluster's workers and their
# native masters, as a closed laptop would) with SIGKILL at a point of the study: `begin` once study.json is
# written and before any batch runs; `rows` after the k-th batch's rows are handed on; `cut` in the middle of the
# CSV rows of batch k+1, its first row and half of the next flushed to the file; `complete` when every row, the
# pictures and the report are written, before the completion mark. `self` kills the client alone (a cluster at
# --scheduler lives on).
KILLER = """
import os, signal, sys
from segway_study import cli, cluster, folder, results


def main():

    point, k, whom = sys.argv[1], int(sys.argv[2]), sys.argv[3]
    argv = sys.argv[4:]

    def die():
        if whom == "group":
            os.killpg(0, signal.SIGKILL)
        os.kill(os.getpid(), signal.SIGKILL)

    def after(cls, name, calls):
        original = getattr(cls, name)
        seen = [0]
        def wrapped(self, *a, **kw):
            result = original(self, *a, **kw)
            seen[0] += 1
            if seen[0] == calls:
                die()
            return result
        setattr(cls, name, wrapped)

    if point == "begin":
        after(folder.Folder, "begin", 1)
    elif point == "rows":
        after(cluster.Collector, "in_order", k)
    elif point == "cut":
        original = results.CsvWriter.write
        count = [0]
        def write(self, *a):
            original(self, *a)
            count[0] += 1
            if count[0] == 2 * k + 1:
                self.file.flush()
                os.write(self.file.fileno(), b"%d,0.4" % count[0])
                die()
        results.CsvWriter.write = write
    elif point == "complete":
        folder.Folder.complete = lambda self, record: die()
    sys.exit(cli.main(argv))


if __name__ == "__main__":  # the LocalCluster's worker processes import this module again
    main()
"""


def fmu_args() -> list[str]:
    return ["--fmu", str(fmu_path("Segway")), "--quiet"]


def killed(tmp_path: Path, point: str, k: int, argv: list[str], whom: str = "group") -> int:
    script = tmp_path / "killer.py"
    script.write_text(KILLER)
    process = subprocess.run([sys.executable, str(script), point, str(k), whom, *argv, *fmu_args()],
                             start_new_session=True, capture_output=True, text=True, timeout=300)
    assert process.returncode == -signal.SIGKILL, process.stderr[-3000:]
    return process.returncode


def snapshot(path: Path) -> dict:
    """Every file under `path`: its bytes and its modification time."""
    return {str(p.relative_to(path)): (p.read_bytes(), p.stat().st_mtime_ns) for p in sorted(path.rglob("*"))
            if p.is_file()}


def rows_of(out: Path, fmt: str) -> list[dict]:
    return read_parquet(out / "runs.parquet") if fmt == "parquet" else read_csv(out / "runs.csv")


def whole_batches_written(out: Path, fmt: str, runs: int = RUNS) -> set[int]:
    """The batches whose rows are in the folder, counted here from the files: a part with the batch's rows, or
    the whole batches at the head of runs.csv.partial (these rows have no newline inside a field)."""
    if fmt == "parquet":
        import pyarrow.parquet as pq

        dataset = out / "runs.parquet"
        return {int(p.name[5:15]) for p in dataset.glob("part-*.parquet")
                if pq.read_metadata(p).num_rows == min(SIZE, runs - int(p.name[5:15]))}
    partial = out / "runs.csv.partial"
    if not partial.exists():
        return set(range(0, runs, SIZE)) if (out / "runs.csv").exists() else set()
    lines = partial.read_bytes().split(b"\n")[1:-1]  # after the header; the last piece has no newline
    return set(range(0, len(lines) - len(lines) % SIZE, SIZE))


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    """The grid run without a stop, in this process, in both formats, at a communication step (made once each)."""
    base = tmp_path_factory.mktemp("uninterrupted")

    def at(step: str) -> Path:
        out = base / step
        if not out.exists():
            for fmt in ("csv", "parquet"):
                assert cli.main([*GRID, "--step", step, "--workers", "0", "--no-plots", "--format", fmt,
                                 "--out", str(out / fmt), *fmu_args()]) == 0
        return out

    return at


def resume(out: Path, fmt: str, *extra: str, on_batch=None):
    """The grid resumed into `out` in this process's client, counting the completion marks written."""
    args = cli.parser().parse_args([*GRID, "--format", fmt, "--out", str(out), "--resume", *extra, *fmu_args()])
    marks = []
    original = folder.Folder.complete

    def complete(self, record):
        marks.append(record)
        original(self, record)

    folder.Folder.complete = complete
    try:
        outcome = cli.conduct(args, cli.make_study(args), cli.scenario_of(args), on_batch=on_batch)
    finally:
        folder.Folder.complete = original
    return outcome, marks


# The Parquet parts are written by the workers as they end their batches, ahead of the client: at communication
# steps of 0.2 ms a batch takes a good part of a second, so that the kill after the first batch's rows lands
# mid-study.
@pytest.mark.parametrize("fmt, point, k, step", [
    ("csv", "begin", 0, "0.01"), ("parquet", "begin", 0, "0.01"),
    ("csv", "cut", 2, "0.01"), ("parquet", "rows", 1, "0.0002"),
    ("csv", "complete", 0, "0.01"), ("parquet", "complete", 0, "0.01"),
])
def test_a_killed_client_resumed_gives_the_uninterrupted_rows_running_only_the_missing_batches(
        tmp_path, uninterrupted, fmt, point, k, step):
    out = tmp_path / "study"
    argv = [*GRID, "--step", step, "--workers", "2", "--format", fmt, "--no-plots", "--out", str(out)]
    assert killed(tmp_path, point, k, argv) == -signal.SIGKILL
    record = json.loads((out / "study.json").read_text())
    assert record["complete"] is False and record["runs"] == RUNS and record["batch_size"] == SIZE
    assert not (out / "runs.csv").exists() or point == "complete", "no partial runs.csv"
    assert cli.main(["status", str(out)]) == 1, "status says unfinished"
    written = whole_batches_written(out, fmt)
    before = {name: stamp for name, stamp in snapshot(out).items() if name.startswith("runs.parquet/part-")}

    outcome, marks = resume(out, fmt, "--step", step, "--workers", "2")
    missing = sorted(set(range(0, RUNS, SIZE)) - written)
    assert (0 < len(missing) < RUNS // SIZE) == (point in ("cut", "rows")), f"killed at {point}: {missing} missing"
    assert outcome.batches == len(missing), f"ran {outcome.batches} batches for {missing} missing"
    assert outcome.tally.runs == SIZE * len(missing)
    assert len(marks) == 1 and marks[0]["complete"] is False and json.loads(
        (out / "study.json").read_text())["complete"] is True, "the completion mark, written once, last"
    after = snapshot(out)
    assert all(after[name] == stamp for name, stamp in before.items()), "no part written before was written again"
    assert not any(name.endswith(".partial") for name in after), "no temporary file left"
    want = uninterrupted(step)
    assert rows_of(out, fmt) == rows_of(want / fmt, fmt) == read_csv(want / "csv" / "runs.csv")
    if fmt == "csv":
        assert (out / "runs.csv").read_bytes() == (want / "csv" / "runs.csv").read_bytes(), "bit for bit"
    for picture in ("heatmaps.png", "scatter.png", "trajectories.png", "report.html"):
        assert (out / picture).exists(), picture
    assert cli.main(["status", str(out)]) == 0
    report(f"study killed ({point}, {fmt}) with {len(written)} of 6 batches written, resumed: ran {outcome.batches}, "
           f"rows equal to the uninterrupted run's")


@pytest.mark.parametrize("fmt", ["parquet", "csv"])
def test_a_killed_client_on_a_scheduler_resumed_while_a_worker_dies_gives_the_uninterrupted_rows(
        tmp_path, dask_cluster, fmt):
    from dask.distributed import Client

    scheduler_file, workers = dask_cluster
    out = tmp_path / "study"
    grid, runs = (*GRID[:2], "t_hold=1:4:4", *GRID[3:]), 24  # 12 batches
    # Communication steps of 0.1 ms: a batch of two runs takes a good fraction of a second, so that the kills land
    # while batches are running.
    step = ("--step", "0.0001")
    with Client(scheduler_file=str(scheduler_file), timeout=60) as observer:
        observer.wait_for_workers(2, timeout=60)
        address = observer.scheduler.address
        argv = [*grid, *step, "--scheduler", address, "--format", fmt, "--no-plots", "--out", str(out)]
        assert killed(tmp_path, "rows", 1, argv, whom="self") == -signal.SIGKILL
        # The batches the dead client left running end on the workers (their parts are written): wait for them.
        deadline = time.monotonic() + 60
        while any(observer.processing().values()):
            assert time.monotonic() < deadline
            time.sleep(0.2)
        time.sleep(0.5)
        written = whole_batches_written(out, fmt, runs)
        died = {}
        kill_one_worker = worker_killer(observer, workers[0], died)

        args = cli.parser().parse_args([*grid, *step, "--scheduler", address, "--format", fmt, "--no-plots",
                                        "--out", str(out), "--resume", *fmu_args()])
        outcome = cli.conduct(args, cli.make_study(args), cli.scenario_of(args), on_batch=kill_one_worker)
    missing = set(range(0, runs, SIZE)) - written
    assert len(missing) >= 4, f"the client was killed mid-study ({written} written)"
    assert outcome.batches == len(missing) and outcome.workers == 1, "only the missing batches, one worker left"
    assert json.loads((out / "study.json").read_text())["complete"] is True
    reference = tmp_path / "reference"
    assert cli.main([*grid, *step, "--workers", "0", "--no-plots", "--out", str(reference), *fmu_args()]) == 0
    assert rows_of(out, fmt) == read_csv(reference / "runs.csv")
    if fmt == "csv":
        assert (out / "runs.csv").read_bytes() == (reference / "runs.csv").read_bytes(), "bit for bit"
    report(f"study ({fmt}) on a dask scheduler, client killed with {len(written)} of 12 batches written, resumed while a worker "
           f"was killed ({len(died['running'])} batch(es) running on it): {outcome.batches} batches run, rows bit for "
           f"bit the runs in one process")


@pytest.fixture(scope="module")
def unfinished(tmp_path_factory):
    """An unfinished grid and an unfinished Monte Carlo (killed in this process after two of their batches)."""
    base = tmp_path_factory.mktemp("unfinished")
    for name, argv in (("grid", GRID), ("montecarlo", MONTECARLO)):
        assert killed(base, "rows", 2, [*argv, "--workers", "0", "--out", str(base / name)]) == -signal.SIGKILL
    return base


def copy_of(unfinished: Path, name: str, tmp_path: Path) -> Path:
    import shutil

    return Path(shutil.copytree(unfinished / name, tmp_path / name))


def altered(path: Path, tmp_path: Path) -> Path:
    """A copy of the file with bytes added at its end (a zip archive and an ELF program still work)."""
    copy = tmp_path / f"altered-{path.name}"
    copy.write_bytes(path.read_bytes() + b"\0altered")
    copy.chmod(0o755)
    return copy


@pytest.mark.parametrize("name, argv, words", [
    ("montecarlo", ["montecarlo", "--samples", "6", "--seed", "4", "--batch-size", "2"],
     ["seed: the folder's study has 3, this command 4"]),
    ("montecarlo", ["montecarlo", "--samples", "6", "--seed", "3", "--dist", "rod_mass=normal:2:0.2"],
     ["distributions:", "rod_mass"]),
    ("grid", ["grid", "theta_i=0.05:0.6:7", "t_hold=1:4:2"], ["axes:", "0.05"]),
    ("grid", [*GRID[:3], "--set", "rod_mass=2.5"], ["set: the folder's study has {}", "2.5"]),
    ("grid", [*GRID, "--step", "0.02"], ["step: the folder's study has 0.01, this command 0.02"]),
    ("grid", [*GRID, "--format", "parquet"], ["format: the folder's study has csv, this command parquet"]),
    ("grid", [*GRID, "--engine", "fmpy"], ["engine:", "the native engine's program differs"]),
    ("grid", [*GRID[:3], "--batch-size", "3"], ["--batch-size: the folder's study has 2, this command 3"]),
    ("grid", [*GRID, "--fmu", "ALTERED_FMU"], ["the FMU differs: SHA-256"]),
    ("grid", [*GRID, "--master", "ALTERED_MASTER"], ["the native engine's program differs: SHA-256"]),
    ("montecarlo", GRID, ["the folder holds a montecarlo study, this command makes a grid one"]),
    ("not-a-study", GRID, ["not a study (it has no study.json)"]),
    ("no-folder", GRID, ["no such folder"]),
])
def test_a_resume_that_would_not_make_the_same_runs_is_refused_naming_it_and_changes_nothing(
        tmp_path, capsys, unfinished, name, argv, words):
    if name == "not-a-study":
        out = tmp_path / name
        out.mkdir()
        (out / "notes.txt").write_text("something else\n")
    elif name == "no-folder":
        out = tmp_path / name
    else:
        out = copy_of(unfinished, name, tmp_path)
    argv = [a.replace("ALTERED_FMU", str(altered(fmu_path("Segway"), tmp_path)))
            .replace("ALTERED_MASTER", str(altered(cli.DEFAULT_MASTER, tmp_path))) for a in argv]
    before = snapshot(out) if out.exists() else None
    fmu = [] if "--fmu" in argv else ["--fmu", str(fmu_path("Segway"))]
    assert cli.main([*argv, "--workers", "0", "--resume", "--out", str(out), *fmu, "--quiet"]) == 2
    message = capsys.readouterr().err
    assert "refused before any run" in message
    for word in words:
        assert word in message, f"{word!r} not in {message!r}"
    assert (snapshot(out) if out.exists() else None) == before, "nothing in the folder changed"


def test_a_new_study_into_an_unfinished_one_is_refused_and_status_tells_what_is_written(
        tmp_path, capsys, unfinished):
    out = copy_of(unfinished, "grid", tmp_path)
    before = snapshot(out)
    assert cli.main(["status", str(out)]) == 1
    said = capsys.readouterr().out
    assert "UNFINISHED" in said and "2 of 6 batches written (4 of 12 runs)" in said and "--resume" in said
    assert cli.main([*GRID, "--workers", "0", "--out", str(out), *fmu_args()]) == 2
    message = capsys.readouterr().err
    assert "holds an unfinished grid study (2 of 6 batches written); give --resume" in message
    assert snapshot(out) == before, "nothing in the folder changed"
    assert cli.main(["status", str(tmp_path)]) == 2, "not a study"
    # The same command with --resume finishes it; again, there is nothing left to run.
    assert cli.main([*GRID, "--workers", "0", "--out", str(out), "--resume", "--no-plots", *fmu_args()]) == 0
    assert cli.main(["status", str(out)]) == 0
    finished = snapshot(out)
    assert cli.main([*GRID, "--workers", "0", "--out", str(out), "--resume", "--no-plots", *fmu_args()]) == 0
    assert "complete already" in capsys.readouterr().out and snapshot(out) == finished


def test_no_module_of_the_package_imports_the_command_line():
    """cli.py is the top of the package: the benchmark and the rest take what they share from the modules below
    it (read from the sources' import statements)."""
    import ast

    package = Path(cli.__file__).parent
    for source in sorted(package.glob("*.py")):
        if source.name in ("cli.py", "__main__.py"):
            continue
        imported = set()
        for node in ast.walk(ast.parse(source.read_text())):
            if isinstance(node, ast.ImportFrom):
                imported |= {node.module or ""} | {f"{node.module or ''}.{a.name}" for a in node.names}
                if node.level and not node.module:
                    imported |= {a.name for a in node.names}
            elif isinstance(node, ast.Import):
                imported |= {a.name for a in node.names}
        assert not {"cli", "segway_study.cli", ".cli"} & imported and not any(
            name.endswith(".cli") or name == "cli" for name in imported), f"{source.name} imports cli"
