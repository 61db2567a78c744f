"""The command line: `python -m segway_study grid|montecarlo|status|bench ...` (scripts/study.sh runs it in the
project's virtualenv). `python -m segway_study grid --help` tells every option."""

from __future__ import annotations

import argparse
import io
import os
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

from fmpy import read_model_description

from . import bench, cluster, folder, plots, report, results, spec, tasks
from .runner import Scenario

REPO_ROOT = Path(__file__).resolve().parents[2]


def _default_fmu() -> Path:
    """The Segway.fmu the main command packs in a clone; installed from the release wheel, the one it carries."""
    packed = REPO_ROOT / "target" / "fmu" / "Segway.fmu"
    if packed.is_file():
        return packed
    try:
        import segway_fmu
    except ImportError:
        return packed
    return Path(segway_fmu.path("Segway"))


DEFAULT_FMU = _default_fmu()
# The native engine's program: the project's binary, which the README's main command builds.
DEFAULT_MASTER = REPO_ROOT / "target" / "release" / "segway-fmu"


def _common(p: argparse.ArgumentParser):
    p.add_argument("--out", type=Path, required=True, help="the folder for runs.csv, study.json and the pictures")
    p.add_argument("--set", dest="fixed", action="append", default=[], metavar="NAME=VALUE",
                   help="a parameter fixed for every run (repeatable), e.g. --set t_hold=3")
    p.add_argument("--format", choices=("csv", "parquet"), default="csv",
                   help="the rows as DIR/runs.csv (default), or as the Parquet dataset DIR/runs.parquet/, one part "
                        "per batch written by the worker that ran it (DIR must then be on a file system the "
                        "workers share)")
    _execution(p)
    p.add_argument("--resume", action="store_true",
                   help="finish the unfinished study in --out: run only the batches whose rows are missing (refused, "
                        "naming the difference, unless this command makes the same runs with the same FMU and "
                        "engine program)")
    p.add_argument("--no-plots", action="store_true", help="write the rows and study.json only (no pictures, no "
                                                           "report.html)")


def _execution(p: argparse.ArgumentParser):
    p.add_argument("--fmu", type=Path, default=DEFAULT_FMU, help="the packed Segway FMU (default: %(default)s)")
    p.add_argument("--engine", choices=tasks.ENGINES, default="native",
                   help="native (default): each batch runs in the project's own FMI master in Rust (segway-fmu "
                        "runs), sent to the workers with the FMU; fmpy: each run stepped from Python by fmpy")
    p.add_argument("--master", type=Path, default=DEFAULT_MASTER,
                   help="the native engine's program (default: %(default)s, built by cargo run --release)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="an existing Dask scheduler (tcp://host:8786; its workers need this package installed); "
                        "default: a LocalCluster on this machine")
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes of the LocalCluster (default: one per core; 0: no Dask, in this process)")
    p.add_argument("--batch-size", type=int, default=None,
                   help=f"runs per Dask task (default, native engine: up to {cluster.NATIVE_BATCHES_PER_WORKER} equal "
                        f"tasks per worker of {cluster.BATCH_BOUNDS['native'][0]} to {cluster.MAX_BATCH} runs; "
                        f"fmpy engine: about 8 per worker of at most "
                        f"{cluster.BATCH_BOUNDS['fmpy'][1]})")
    p.add_argument("--step", type=float, default=0.01, help="communication step, s (default: %(default)s)")
    p.add_argument("--stop-time", type=float, default=20.0, help="length of each run, s (default: %(default)s)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def parser() -> argparse.ArgumentParser:
    top = argparse.ArgumentParser(prog="study.sh", description=__doc__.splitlines()[0])
    sub = top.add_subparsers(dest="command", required=True)
    g = sub.add_parser("grid", help="every point of a grid over parameters of Segway.fmu",
                       description="Every point of a grid over parameters of Segway.fmu, each the paper's scenario.")
    g.add_argument("ranges", nargs="+", metavar="NAME=START:STOP:COUNT",
                   help="COUNT evenly spaced values of the parameter NAME from START to STOP, both included")
    g.add_argument("--design", choices=("plant", "nominal"), default="plant",
                   help="the controller designed for each run's plant (default, the FMU's own default) or for the "
                        "nominal one (the FMU's start values and --set), whatever the grid varies")
    _common(g)
    m = sub.add_parser("montecarlo", help="the plant's parameters drawn from distributions",
                       description="The plant's parameters drawn from distributions, the controller designed for "
                                   "the nominal plant. Default distributions: " + " ".join(spec.DEFAULT_DISTRIBUTIONS))
    m.add_argument("--samples", type=int, required=True, help="how many runs")
    m.add_argument("--dist", action="append", default=[], metavar="NAME=normal:MEAN:SD|NAME=uniform:LOW:HIGH",
                   help="a parameter's distribution (repeatable; any given replace the defaults)")
    m.add_argument("--seed", type=int, default=1, help="the random generator's seed (default: %(default)s)")
    m.add_argument("--design", choices=("nominal", "plant"), default="nominal",
                   help="the controller designed for the nominal plant (default) or for each drawn one")
    _common(m)
    st = sub.add_parser("status", help="whether the study in a folder is whole, or how much of it is written",
                        description="Whether the study in DIR is complete, or how many of its batches and runs are "
                                    "written. Exit status 0: complete; 1: unfinished; 2: not a study.")
    st.add_argument("dir", type=Path, metavar="DIR")
    b = sub.add_parser("bench", help="runs per second of the engines against a plain C loop over the FMU",
                       description="Runs per second, side by side in one run: a plain C loop over the FMU's C API "
                                   "(compiled here with cc), the native engine in this process and on a "
                                   "LocalCluster, and the fmpy engine in this process.")
    b.add_argument("--runs", type=int, default=8000,
                   help="runs per measurement of the native engine and the C loop (default: %(default)s)")
    b.add_argument("--fmpy-runs", type=int, default=200,
                   help="runs per measurement of the fmpy engine (default: %(default)s)")
    b.add_argument("--repeat", type=int, default=5,
                   help="rounds of measurements, the medians reported (default: %(default)s)")
    _execution(b)
    return top


def scenario_of(args) -> Scenario:
    problems = []
    if not (args.step > 0 and args.step < float("inf")):
        problems.append(f"--step {args.step}: must be positive")
    if not (args.stop_time > 0 and args.stop_time < float("inf")):
        problems.append(f"--stop-time {args.stop_time}: must be positive")
    if args.workers is not None and args.workers < 0:
        problems.append(f"--workers {args.workers}: must be >= 0")
    if args.batch_size is not None and args.batch_size < 1:
        problems.append(f"--batch-size {args.batch_size}: must be >= 1")
    if args.command == "bench":
        for option in ("runs", "fmpy_runs", "repeat"):
            if getattr(args, option) < 1:
                problems.append(f"--{option.replace('_', '-')} {getattr(args, option)}: must be >= 1")
        if args.workers == 0:
            problems.append("--workers 0: the benchmark measures a LocalCluster beside this process; give >= 1")
    if not args.fmu.is_file():
        problems.append(f"--fmu {args.fmu}: no such file (pack the FMUs: cargo run --release -- pack)")
    if (args.engine == "native" or args.command == "bench") and not os.access(args.master, os.X_OK):
        problems.append(f"--master {args.master}: no such program (build it: cargo build --release; or take "
                        "--engine fmpy)")
    if problems:
        raise spec.StudyInputError(problems)
    return Scenario(stop_time=args.stop_time, step=args.step)


def make_study(args) -> spec.Study:
    known = spec.parameters(read_model_description(str(args.fmu)))
    if args.command == "grid":
        return spec.grid(args.ranges, args.fixed, args.design, known)
    return spec.montecarlo(args.samples, args.dist, args.seed, args.fixed, args.design, known)


def where(args, outcome) -> str:
    if outcome.workers == 0:
        return "in this process"
    return f"{outcome.workers} workers at {args.scheduler}" if args.scheduler else f"LocalCluster of {outcome.workers} workers"


def shown_path(path: Path) -> str:
    """The path relative to the repository when it is inside it (study.json travels with the pictures)."""
    try:
        return str(path.resolve().relative_to(REPO_ROOT))
    except ValueError:
        return str(path)


def job_of(args, scenario: Scenario, study: spec.Study) -> tasks.Job:
    dataset = args.out / results.PARQUET if args.format == "parquet" else None
    return tasks.job_for(args.fmu, args.engine, args.master, scenario, study.runs, dataset, study.varied)


def summary(tally: results.Tally, outcome: cluster.Outcome, where: str) -> str:
    before = tally.runs - outcome.tally.runs
    resumed = f" ({before} written before, {outcome.tally.runs} run now)" if before else ""
    ran = (f"{outcome.seconds:.1f} s, {outcome.rate:.1f} runs/s ({where})" if outcome.batches
           else "no batch left to run")
    return f"{tally.runs} runs{resumed}, {tally.failed} failed, {tally.toppled} toppled or not at rest, {ran}"


def identity(args, study: spec.Study, scenario: Scenario, job: tasks.Job) -> dict:
    """What a folder must record for this command to resume its study there."""
    return {"specification": folder.specification(study.kind, study.definition, scenario.step, scenario.stop_time,
                                                  args.engine, args.format),
            "fmu_sha256": job.fmu.digest, "master_sha256": job.program.digest if job.program else None}


def admit(args, place: folder.Folder, wanted: dict) -> tuple[dict | None, folder.Written | None]:
    """The folder's study and what of it is written when this command resumes it (None, None for a new study);
    refused (StudyInputError, before anything in the folder changes) when it cannot."""
    if not args.resume:
        unfinished = place.unfinished()
        if unfinished is None:
            return None, None
        written = place.scan(unfinished)
        raise spec.StudyInputError([
            f"--out {args.out}: holds an unfinished {unfinished['specification']['kind']} study "
            f"({len(written.done)} of {len(written.starts)} batches written); give --resume to run only the "
            f"missing ones, or remove the folder to start anew"])
    record = place.record()
    if record is None:
        raise spec.StudyInputError([place.not_a_study()])
    differs = folder.differences(record, wanted)
    if args.batch_size is not None and args.batch_size != record["batch_size"]:
        differs.append(f"--batch-size: the folder's study has {record['batch_size']}, this command {args.batch_size}")
    if differs:
        raise spec.StudyInputError([f"--out {args.out}: not the same study, so not resumed:", *differs])
    return record, place.scan(record)


def conduct(args, study: spec.Study, scenario: Scenario, on_batch=None) -> cluster.Outcome:
    """Runs the study (or, with --resume, the batches of it that the folder lacks) and writes DIR/runs.csv (or
    DIR/runs.parquet/), DIR/study.json, the pictures and DIR/report.html, marking the study complete last."""
    job = job_of(args, scenario, study)
    place = folder.Folder(args.out)
    wanted = identity(args, study, scenario, job)
    before, written = admit(args, place, wanted)
    if before is not None and before.get("complete"):
        print(f"{args.out}: the study is complete already ({before['runs']} runs); nothing to run")
        return cluster.Outcome(written.tally, 0.0, 0, 0, before["batch_size"])
    started_at = datetime.now(timezone.utc).isoformat(timespec="seconds")
    record = dict(before or {})
    writer: list[results.CsvWriter] = []

    def plan(size: int) -> list[int]:
        if before is not None:
            place.take_up(written)
            starts = written.missing
            if not args.quiet:
                print(f"resuming {args.out}: {len(written.done)} of {len(written.starts)} batches are written; "
                      f"running the other {len(starts)}", file=sys.stderr)
        else:
            place.clear_rows()
            record.update({folder.TOOL: 1, "command": study.kind, **study.settings, **wanted,
                           "engine": args.engine, "format": args.format, "fmu": shown_path(args.fmu),
                           "step": scenario.step, "stop_time": scenario.stop_time, "varied": study.varied,
                           "runs": len(study.runs), "batch_size": size,
                           "batches": len(folder.starts_of(len(study.runs), size)), "sittings": []})
            place.begin(record)
            starts = folder.starts_of(len(study.runs), size)
        if job.dataset is None and starts:
            resumed = written is not None and written.csv_rows_end is not None
            writer.append(results.CsvWriter(args.out / folder.PARTIAL_CSV, study.varied, append=resumed))
        return starts

    def sink(work, rows):
        for index, row in rows:
            writer[0].write(index, study.rows[index], row)
        writer[0].flush()

    try:
        if before is not None and not written.missing:
            # Every row was written before the study stopped: what is left is the pictures, the report and the mark.
            plan(before["batch_size"])
            outcome = cluster.Outcome(results.Tally(), 0.0, 0, 0, before["batch_size"])
        else:
            outcome = cluster.run(job, scheduler=args.scheduler, workers=args.workers,
                                  size=before["batch_size"] if before else args.batch_size,
                                  show_progress=not args.quiet, on_batch=on_batch,
                                  sink=sink if job.dataset is None else None, plan=plan)
    finally:
        for w in writer:
            w.close()
    place.finish_rows()
    tally = written.tally if written else results.Tally()
    tally.merge(outcome.tally)
    here = where(args, outcome)
    line = summary(tally, outcome, here)
    sittings = [*record.get("sittings", []), {
        "started": started_at, "batches": outcome.batches, "runs": outcome.tally.runs,
        "seconds": round(outcome.seconds, 3), "where": here, "load_average": os.getloadavg()}]
    # Over the sittings that ended (one killed records nothing: its rows are counted where they were written).
    seconds, ran = sum(s["seconds"] for s in sittings), sum(s["runs"] for s in sittings)
    record.update({"sittings": sittings, "failed": tally.failed, "toppled": tally.toppled,
                   "seconds": round(seconds, 3), "runs_per_second": round(ran / seconds, 2) if seconds else None,
                   "where": here, "load_average": os.getloadavg(), "summary": line})
    if not args.no_plots:
        found = results.read_columns(args.out / (results.PARQUET if job.dataset else results.CSV))
        pictures = draw(args.out, study, tally, job, found)
        report.write(args.out / folder.REPORT, record, found, pictures, read_model_description(str(args.fmu)),
                     shown_path(args.out))
    place.complete(record)
    print(line)
    return outcome


def draw(out: Path, study: spec.Study, tally, job: tasks.Job, found: dict) -> list[str]:
    """The pictures of the study, from its rows as columns; their file names."""
    drawn = []
    units = plots.parameter_units(read_model_description(io.BytesIO(job.fmu.data)))  # for the axes
    if study.kind == "grid" and len(study.varied) == 2:
        plots.heatmaps(out / "heatmaps.png", study.varied, found, units)
        drawn.append("heatmaps.png")
    if study.kind == "montecarlo":
        plots.histograms(out / "histograms.png", found)
        drawn.append("histograms.png")
    name = "scatter.png" if study.kind == "montecarlo" or len(study.varied) > 1 else "curves.png"
    plots.curves(out / name, study.kind, study.varied, found, units)
    drawn.append(name)
    runs = tally.picked()
    if not runs:
        return drawn
    # Only the figures travel back from the workers: the two trajectories are run again here, through the same
    # engine (the same calls: the same bits).
    picked = []
    for why, i in runs:
        shown = ", ".join(f"{k} = {v:.4g}" for k, v in study.rows[i].items())
        picked.append((f"run {i} ({shown}): {why}", tasks.trajectory(job, study.runs[i])))
    plots.trajectories(out / "trajectories.png", picked)
    return [*drawn, "trajectories.png"]


def status(path: Path) -> int:
    """What `status DIR` prints; 0 when the study is complete, 1 when unfinished, 2 when DIR holds none."""
    place = folder.Folder(path)
    record = place.record()
    if record is None:
        print(place.not_a_study().replace("--out ", "").replace(" to resume", ""), file=sys.stderr)
        return 2
    kind = record["specification"]["kind"]
    if record.get("complete"):
        print(f"{path}: complete: a {kind} study of {record['runs']} runs ({record['failed']} failed, "
              f"{record['toppled']} toppled or not at rest); {record.get('summary', '')}")
        return 0
    written = place.scan(record)
    rows = written.tally.runs
    print(f"{path}: UNFINISHED: a {kind} study of {record['runs']} runs, {len(written.done)} of "
          f"{len(written.starts)} batches written ({rows} of {record['runs']} runs); its rows are not the study. "
          f"Run the same command again with --resume to run the {len(written.missing)} missing batches.")
    return 1


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    if args.command == "status":
        return status(args.dir)
    try:
        scenario = scenario_of(args)
        if args.command == "bench":
            return bench.main(args, scenario)
        study = make_study(args)
        started = time.perf_counter()
        conduct(args, study, scenario)
    except spec.StudyInputError as e:
        print("study.sh: refused before any run:\n  " + "\n  ".join(e.problems), file=sys.stderr)
        return 2
    if not args.quiet:
        print(f"wrote {args.out}/ in {time.perf_counter() - started:.1f} s in all (cluster start and pictures "
              "included)")
    return 0
