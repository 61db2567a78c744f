"""The study tool's benchmark (not a test): runs per second of the paper's scenario, side by side in one run, so
that all see the same machine load:

- a plain C loop over the packed FMU's binary through the FMI C API (plain_loop.c, compiled here with the
  machine's `cc -O2`): the floor a master cannot go below, on one core;
- the native engine (`segway-fmu runs`, the default) in this process, and on a LocalCluster (its runs per
  second per worker beside the C loop's: the aim is at least 80 % of it);
- the fmpy engine in this process.

Each is measured `--repeat` times, in rounds (the four one after the other in each round); the ratios to the C
loop are taken within each round, which saw one machine load, and their median is reported, with the median
rates. The CPU time per run (this process, its workers and the native masters they drive) depends far less on
what else the machine runs.
`bash scripts/study.sh bench [--runs N] [--workers N]`.
"""

from __future__ import annotations

import json
import os
import subprocess
import tempfile
import time
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
from fmpy import platform, read_model_description

from . import cluster, native
from .runner import Scenario
from .tasks import job_for, run_batch

PLAIN_LOOP = Path(__file__).with_name("plain_loop.c")


def runs_of(n: int) -> list[dict]:
    """n runs of the paper's scenario over tilts from 0.05 to 0.6 rad and holds from 1 to 6 s."""
    rng = np.random.default_rng(0)
    return [{"theta_i": float(a), "t_hold": float(b)} for a, b in zip(rng.uniform(0.05, 0.6, n), rng.uniform(1, 6, n))]


class PlainLoop:
    """plain_loop.c compiled and pointed at the FMU's binary, unpacked in `work`."""

    def __init__(self, fmu: Path, work: Path, scenario: Scenario):
        program = work / "plain_loop"
        subprocess.run(["cc", "-O2", "-o", str(program), str(PLAIN_LOOP), "-ldl", "-lm"], check=True)
        unpacked = work / "fmu"
        with zipfile.ZipFile(fmu) as archive:
            archive.extractall(unpacked)
        description = read_model_description(str(unpacked))
        identifier = description.coSimulation.modelIdentifier
        vr = {v.name: v.valueReference for v in description.modelVariables}
        names = ("theta_i", "t_hold", "x", "v", "theta", "omega", "torque")
        self.command = [str(program), str(unpacked / "binaries" / platform / f"{identifier}.so"), description.guid,
                        (unpacked / "resources").as_uri(), repr(scenario.step), repr(scenario.stop_time),
                        *(str(vr[n]) for n in names)]

    def run(self, runs: list[dict]) -> tuple[float, float, float]:
        """(wall seconds, CPU seconds, sum of the final x) of the runs."""
        text = "".join(f"{r['theta_i']!r} {r['t_hold']!r}\n" for r in runs)
        out = subprocess.run(self.command, input=text, capture_output=True, text=True, check=True).stdout.split()
        assert int(out[0]) == len(runs), out
        return float(out[1]), float(out[2]), float(out[3])


def _cpu_with_masters() -> float:
    """This process's CPU seconds and those of the native masters it drives."""
    return time.process_time() + native.masters_cpu_seconds()


def main(args, scenario: Scenario) -> int:
    runs, fmpy_runs = runs_of(args.runs), runs_of(args.fmpy_runs)
    native_job = job_for(args.fmu, "native", args.master, scenario, runs)
    fmpy_job = job_for(args.fmu, "fmpy", args.master, scenario, fmpy_runs)
    warm_up = lambda job, n: replace(job, runs=job.runs[:n])
    workers = args.workers or os.cpu_count() or 1
    load_before = os.getloadavg()
    measured: dict[str, list[tuple[float, float]]] = {k: [] for k in ("plain", "native", "cluster", "fmpy")}
    with tempfile.TemporaryDirectory(prefix="segway-bench-") as work, \
            cluster.client_for(args.scheduler, workers) as client:
        plain = PlainLoop(args.fmu, Path(work), scenario)
        workers = cluster.worker_count(client)
        # The FMU and the program go to the workers once, as in a study; the rounds then time the runs alone, as
        # the C loop's own clock does (its program's start and dlopen are not in its figure either).
        start = time.perf_counter()
        shipped = cluster.ship(client, native_job)
        client.gather([client.submit(run_batch, shipped, i, i + 1, workers=[address], pure=False)
                       for i, address in enumerate(client.scheduler_info(n_workers=-1)["workers"])])
        ship_seconds = time.perf_counter() - start
        # Warm up: every worker has written the FMU and the program and started its master; this process too.
        cluster.run_here(warm_up(native_job, 2))
        cluster.run_here(warm_up(fmpy_job, 2))
        workers_cpu = lambda: sum(client.run(_cpu_with_masters).values())
        check = {}
        for _ in range(args.repeat):
            wall, cpu, check["plain"] = plain.run(runs)
            measured["plain"].append((len(runs) / wall, cpu / len(runs)))

            start, cpu = time.perf_counter(), _cpu_with_masters()
            sums = []
            cluster.run_here(native_job, sink=lambda work, rows: sums.extend(r["x_final"] for _, r in rows))
            measured["native"].append((len(runs) / (time.perf_counter() - start),
                                       (_cpu_with_masters() - cpu) / len(runs)))
            check["native"] = sum(sums)  # in the order of the runs, as the C loop adds them

            before = workers_cpu()
            start, cpu = time.perf_counter(), time.process_time()
            sums = []
            cluster.run_on_client(client, native_job, size=args.batch_size, shipped=shipped,
                                  sink=lambda work, rows: sums.extend(r["x_final"] for _, r in rows))
            seconds = time.perf_counter() - start
            spent = workers_cpu() - before + time.process_time() - cpu
            measured["cluster"].append((len(runs) / seconds, spent / len(runs)))
            check["cluster"] = sum(sums)

            start, cpu = time.perf_counter(), time.process_time()
            cluster.run_here(fmpy_job)
            measured["fmpy"].append((len(fmpy_runs) / (time.perf_counter() - start),
                                     (time.process_time() - cpu) / len(fmpy_runs)))
    load_after = os.getloadavg()
    median = lambda values: float(np.median(values))
    best = {k: median([r for r, _ in v]) for k, v in measured.items()}
    cpu = {k: median([c for _, c in v]) for k, v in measured.items()}
    plain_rate = best["plain"]
    # Per round, each engine's runs per second per core against the C loop's of the same round.
    of_plain = {k: median([r / p / (workers if k == "cluster" else 1)
                           for (r, _), (p, _) in zip(v, measured["plain"])]) for k, v in measured.items()}
    report = {
        "runs": len(runs), "fmpy_runs": len(fmpy_runs), "workers": workers, "cores": os.cpu_count(),
        "batch_size": args.batch_size or cluster.batch_size(len(runs), workers, "native"),
        "ship_and_warm_up_seconds": round(ship_seconds, 3),
        "runs_per_s": {k: [round(r, 1) for r, _ in v] for k, v in measured.items()},
        "cpu_ms_per_run": {k: round(1e3 * c, 3) for k, c in cpu.items()},
        "per_core_of_plain_loop_median_of_rounds": {k: round(v, 3) for k, v in of_plain.items()},
        "cpu_of_plain_loop": {k: round(cpu["plain"] / c, 3) for k, c in cpu.items()},
        "sum_of_x_final": {k: check[k] for k in ("plain", "native", "cluster")},
        "load_average_before": [round(v, 2) for v in load_before],
        "load_average_after": [round(v, 2) for v in load_after],
    }
    print(json.dumps(report, indent=2))
    sums = report["sum_of_x_final"]
    print(f"the sums of the runs' final x: the C loop's {sums['plain']!r}; the native engine's in this process and "
          f"on the cluster {'equal to it bit for bit' if sums['plain'] == sums['native'] == sums['cluster'] else 'DIFFERENT: ' + repr(sums)}")
    where = f"cluster at {args.scheduler}" if args.scheduler else "LocalCluster"
    rows = [
        ("plain C loop over the FMU's C API, one core", best["plain"], best["plain"], cpu["plain"]),
        ("native engine, this process", best["native"], best["native"], cpu["native"]),
        (f"native engine, {where} of {workers} workers", best["cluster"], best["cluster"] / workers, cpu["cluster"]),
        ("fmpy engine, this process", best["fmpy"], best["fmpy"], cpu["fmpy"]),
    ]
    print(f"\n{'':52} {'runs/s':>9} {'per core':>9} {'of the C loop':>14} {'CPU per run':>12} {'C loop CPU':>11}")
    for key, (name, rate, per_core, cpu_per_run) in zip(("plain", "native", "cluster", "fmpy"), rows):
        print(f"{name:52} {rate:9.1f} {per_core:9.1f} {100 * of_plain[key]:12.0f} % {1e3 * cpu_per_run:9.3f} ms "
              f"{100 * cpu['plain'] / cpu_per_run:9.0f} %")
    print(f"(medians of {args.repeat} rounds, the ratio to the C loop per round; {len(runs)} runs, fmpy "
          f"{len(fmpy_runs)}; load average {load_before[0]:.2f} before, {load_after[0]:.2f} after, on "
          f"{os.cpu_count()} cores; the aim: the native engine at >= 80 % of the C loop per core)")
    return 0 if sums["plain"] == sums["native"] == sums["cluster"] else 1
