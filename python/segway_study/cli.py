"""The command line: `python -m segway_study grid|montecarlo|bench ...` (scripts/study.sh runs it in the project's
virtualenv). `python -m segway_study grid --help` tells every option."""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import time
from pathlib import Path

from fmpy import read_model_description

from . import cluster, plots, results, spec, tasks
from .runner import Package, Scenario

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
    p.add_argument("--no-plots", action="store_true", help="write the rows and study.json only")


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


def job_of(args, scenario: Scenario, runs, study: spec.Study | None = None) -> tasks.Job:
    program = Package.read(args.master) if args.engine == "native" else None
    dataset = None
    if study is not None and getattr(args, "format", "csv") == "parquet":
        dataset = str((args.out / results.PARQUET).resolve())
    return tasks.Job(runs, Package.read(args.fmu), scenario, args.engine, program, dataset,
                     tuple(study.varied) if study else ())


def summary(outcome: cluster.Outcome, where: str) -> str:
    t = outcome.tally
    return (f"{t.runs} runs, {t.failed} failed, {t.toppled} toppled or not at rest, {outcome.seconds:.1f} s, "
            f"{outcome.rate:.1f} runs/s ({where})")


def conduct(args, study: spec.Study, scenario: Scenario, on_batch=None) -> cluster.Outcome:
    """Runs the study and writes DIR/runs.csv (or DIR/runs.parquet/), DIR/study.json and the pictures."""
    job = job_of(args, scenario, study.runs, study)
    args.out.mkdir(parents=True, exist_ok=True)
    # The rows of an earlier study in DIR would mix with these: gone first.
    (args.out / results.CSV).unlink(missing_ok=True)
    shutil.rmtree(args.out / results.PARQUET, ignore_errors=True)
    writer = None
    if job.dataset is None:
        writer = results.CsvWriter(args.out / results.CSV, study.varied)

        def sink(work, rows):
            for index, row in rows:
                writer.write(index, study.rows[index], row)
    try:
        outcome = cluster.run(job, scheduler=args.scheduler, workers=args.workers,
                              size=args.batch_size, show_progress=not args.quiet, on_batch=on_batch,
                              sink=sink if writer else None)
    finally:
        if writer:
            writer.close()
    line = summary(outcome, where(args, outcome))
    results.write_json(args.out / "study.json", {
        "command": study.kind, **study.settings, "engine": args.engine, "format": args.format,
        "fmu": shown_path(args.fmu), "fmu_sha256": job.fmu.digest,
        "master_sha256": job.program.digest if job.program else None,
        "step": scenario.step, "stop_time": scenario.stop_time, "runs": len(study.runs), "failed": outcome.failed,
        "seconds": round(outcome.seconds, 3), "runs_per_second": round(outcome.rate, 2), "where": where(args, outcome),
        "load_average": os.getloadavg(), "summary": line,
    })
    if not args.no_plots:
        draw(args.out, study, outcome.tally, job)
    print(line)
    return outcome


def draw(out: Path, study: spec.Study, tally, job: tasks.Job):
    found = results.read_columns(out / (results.PARQUET if job.dataset else results.CSV))
    if study.kind == "grid" and len(study.varied) == 2:
        plots.heatmaps(out / "heatmaps.png", study.varied, found)
    if study.kind == "montecarlo":
        plots.histograms(out / "histograms.png", found)
    plots.curves(out / ("scatter.png" if study.kind == "montecarlo" or len(study.varied) > 1 else "curves.png"),
                 study.kind, study.varied, found)
    best, worst = tally.best_and_worst()
    if best is None:
        return
    # Only the figures travel back from the workers: the two trajectories are run again here, through the same
    # engine (the same calls: the same bits).
    picked = []
    for label, i in (("best", best), ("worst", worst)):
        shown = ", ".join(f"{k} = {v:.4g}" for k, v in study.rows[i].items())
        picked.append((f"{label}: run {i} ({shown})", tasks.trajectory(job, study.runs[i])))
    plots.trajectories(out / "trajectories.png", picked)


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        scenario = scenario_of(args)
        if args.command == "bench":
            from . import bench

            return bench.main(args, scenario)
        study = make_study(args)
    except spec.StudyInputError as e:
        print("study.sh: refused before any run:\n  " + "\n  ".join(e.problems), file=sys.stderr)
        return 2
    started = time.perf_counter()
    conduct(args, study, scenario)
    if not args.quiet:
        print(f"wrote {args.out}/ in {time.perf_counter() - started:.1f} s in all (cluster start and pictures "
              "included)")
    return 0
