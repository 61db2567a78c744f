"""The command line: `python -m segway_study grid|montecarlo|bench ...` (scripts/study.sh runs it in the project's
virtualenv). `python -m segway_study grid --help` tells every option."""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from fmpy import read_model_description

from . import cluster, plots, results, spec
from .runner import FmuPackage, Scenario, SegwayRunner, runner_for

REPO_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_FMU = REPO_ROOT / "target" / "fmu" / "Segway.fmu"


def _common(p: argparse.ArgumentParser):
    p.add_argument("--out", type=Path, required=True, help="the folder for runs.csv, study.json and the pictures")
    p.add_argument("--set", dest="fixed", action="append", default=[], metavar="NAME=VALUE",
                   help="a parameter fixed for every run (repeatable), e.g. --set t_hold=3")
    _execution(p)
    p.add_argument("--no-plots", action="store_true", help="write runs.csv and study.json only")


def _execution(p: argparse.ArgumentParser):
    p.add_argument("--fmu", type=Path, default=DEFAULT_FMU, help="the packed Segway FMU (default: %(default)s)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="an existing Dask scheduler (tcp://host:8786; its workers need this package installed); "
                        "default: a LocalCluster on this machine")
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes of the LocalCluster (default: one per core; 0: no Dask, in this process)")
    p.add_argument("--batch-size", type=int, default=None,
                   help=f"runs per Dask task (default: about 8 tasks per worker, at most {cluster.MAX_BATCH})")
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
    b = sub.add_parser("bench", help="runs per second: a LocalCluster against one process",
                       description="Runs per second of the same runs in this process and on a LocalCluster, side "
                                   "by side in one run, against the ideal (the serial rate times the workers).")
    b.add_argument("--runs", type=int, default=400, help="runs per measurement (default: %(default)s)")
    b.add_argument("--repeat", type=int, default=3, help="measurements of each, the best kept (default: %(default)s)")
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
    if not args.fmu.is_file():
        problems.append(f"--fmu {args.fmu}: no such file (pack the FMUs: cargo run --release -- pack)")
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


def conduct(args, study: spec.Study, scenario: Scenario, on_batch=None) -> cluster.Outcome:
    """Runs the study and writes DIR/runs.csv, DIR/study.json and the pictures."""
    package = FmuPackage.read(args.fmu)
    args.out.mkdir(parents=True, exist_ok=True)
    outcome = cluster.run(study.runs, package, scenario, scheduler=args.scheduler, workers=args.workers,
                          size=args.batch_size, show_progress=not args.quiet, on_batch=on_batch)
    results.write_csv(args.out / "runs.csv", study.varied, study.rows, outcome.results)
    line = results.summary(outcome, where(args, outcome))
    results.write_json(args.out / "study.json", {
        "command": study.kind, **study.settings, "fmu": shown_path(args.fmu), "fmu_sha256": package.digest,
        "step": scenario.step, "stop_time": scenario.stop_time, "runs": len(study.runs), "failed": outcome.failed,
        "seconds": round(outcome.seconds, 3), "runs_per_second": round(outcome.rate, 2), "where": where(args, outcome),
        "load_average": os.getloadavg(), "summary": line,
    })
    if not args.no_plots:
        draw(args.out, study, outcome.results, package, scenario)
    print(line)
    return outcome


def draw(out: Path, study: spec.Study, found: list[dict], package: FmuPackage, scenario: Scenario):
    if study.kind == "grid" and len(study.varied) == 2:
        plots.heatmaps(out / "heatmaps.png", study, found)
    if study.kind == "montecarlo":
        plots.histograms(out / "histograms.png", found)
    plots.curves(out / ("scatter.png" if study.kind == "montecarlo" or len(study.varied) > 1 else "curves.png"),
                 study, found)
    best, worst = plots.best_and_worst(found)
    if best is None:
        return
    # Only the figures travel back from the workers: the two trajectories are run again here (the same bits).
    runner: SegwayRunner = runner_for(package)
    picked = []
    for label, i in (("best", best), ("worst", worst)):
        shown = ", ".join(f"{k} = {v:.4g}" for k, v in study.rows[i].items())
        picked.append((f"{label}: run {i} ({shown})", runner.trajectory(study.runs[i], scenario)))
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
