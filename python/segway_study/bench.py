"""The study tool's benchmark (not a test): runs per second of the same runs in this process and on a
LocalCluster, measured alternately in one run (so that both see the same machine load), against the ideal, the
serial rate times the number of workers. `bash scripts/study.sh bench [--runs N] [--workers N]`."""

from __future__ import annotations

import json
import os
import time

import numpy as np

from . import cluster
from .runner import FmuPackage, Scenario, run_batch


def runs_of(n: int) -> list[dict]:
    """n runs of the paper's scenario over tilts from 0.05 to 0.6 rad and holds from 1 to 6 s."""
    rng = np.random.default_rng(0)
    return [{"theta_i": float(a), "t_hold": float(b)} for a, b in zip(rng.uniform(0.05, 0.6, n), rng.uniform(1, 6, n))]


def main(args, scenario: Scenario) -> int:
    package = FmuPackage.read(args.fmu)
    runs = runs_of(args.runs)
    workers = args.workers or os.cpu_count() or 1
    load_before = os.getloadavg()
    serial, parallel, serial_cpu, parallel_cpu, worker_share = [], [], [], [], []
    with cluster.client_for(args.scheduler, workers) as client:
        workers = cluster.worker_count(client)
        # Warm up: every worker extracts the FMU and loads it; this process too.
        cluster.run_on_client(client, runs[: 2 * workers], package, scenario, size=1)
        run_batch(package, scenario, list(enumerate(runs[:2])))
        # CPU seconds do not depend on what else the machine runs: the cluster's (its workers' and this
        # process's, where the LocalCluster's scheduler lives) against the serial run's say what Dask costs.
        worker_cpu = lambda: sum(client.run(time.process_time).values())
        for _ in range(args.repeat):
            start, cpu = time.perf_counter(), time.process_time()
            cluster.run_here(runs, package, scenario)
            serial.append(len(runs) / (time.perf_counter() - start))
            serial_cpu.append((time.process_time() - cpu) / len(runs))
            before = worker_cpu()
            start, cpu = time.perf_counter(), time.process_time()
            cluster.run_on_client(client, runs, package, scenario, size=args.batch_size)
            parallel.append(len(runs) / (time.perf_counter() - start))
            local = time.process_time() - cpu
            on_workers = worker_cpu() - before
            parallel_cpu.append((on_workers + local) / len(runs))
            worker_share.append(on_workers / len(runs))
    load_after = os.getloadavg()
    best_serial, best_parallel = max(serial), max(parallel)
    ideal = best_serial * workers
    report = {
        "runs": len(runs), "workers": workers, "cores": os.cpu_count(),
        "batch_size": args.batch_size or cluster.batch_size(len(runs), workers),
        "serial_runs_per_s": [round(r, 1) for r in serial], "cluster_runs_per_s": [round(r, 1) for r in parallel],
        "best_serial": round(best_serial, 1), "best_cluster": round(best_parallel, 1), "ideal": round(ideal, 1),
        "efficiency": round(best_parallel / ideal, 3),
        "cpu_ms_per_run_serial": round(1e3 * min(serial_cpu), 3),
        "cpu_ms_per_run_cluster": round(1e3 * min(parallel_cpu), 3),
        "cpu_ms_per_run_cluster_workers_only": round(1e3 * min(worker_share), 3),
        "cpu_overhead_of_the_cluster": round(min(parallel_cpu) / min(serial_cpu) - 1, 3),
        "load_average_before": [round(v, 2) for v in load_before],
        "load_average_after": [round(v, 2) for v in load_after],
    }
    print(json.dumps(report, indent=2))
    print(f"one process: {best_serial:.1f} runs/s; {'cluster at ' + args.scheduler if args.scheduler else 'LocalCluster'}"
          f" of {workers} workers: {best_parallel:.1f} runs/s = {100 * best_parallel / ideal:.0f} % of the ideal "
          f"{ideal:.1f} (serial x {workers}); the aim is >= 85 %; load average {load_before[0]:.2f} before, "
          f"{load_after[0]:.2f} after, on {os.cpu_count()} cores")
    print(f"CPU per run: {1e3 * min(serial_cpu):.2f} ms in one process, {1e3 * min(parallel_cpu):.2f} ms on the "
          f"cluster (workers, scheduler and client; {1e3 * min(worker_share):.2f} ms on the workers alone): Dask adds "
          f"{100 * (min(parallel_cpu) / min(serial_cpu) - 1):.1f} %")
    return 0
