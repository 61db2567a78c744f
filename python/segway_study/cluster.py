"""Where the runs go: a Dask cluster (a LocalCluster of one worker process per core by default, or an existing
scheduler), in batches, with a progress bar; or this process alone (`workers=0`, the benchmark's baseline).

Nothing is lost: the FMU travels to the workers once (scattered to all of them); the runs go in batches, each a
task that Dask reschedules on another worker when its worker dies (and retries twice if it raises); a batch
that still cannot complete becomes error rows that say why.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import time
from dataclasses import dataclass
from typing import Callable, Iterator

from .runner import FmuPackage, Scenario, failed, run_batch

# Runs per batch, by default: about eight batches per worker (so the last ones balance the load) and at most
# this many runs (a run takes about 10 ms, so a batch stays under a few seconds and a dead worker costs little).
MAX_BATCH = 200


@dataclass
class Outcome:
    results: list[dict]  # per run, in the order of the study
    seconds: float
    workers: int

    @property
    def failed(self) -> int:
        return sum(1 for r in self.results if r["error"])

    @property
    def rate(self) -> float:
        return len(self.results) / self.seconds if self.seconds > 0 else math.inf


def batch_size(runs: int, workers: int) -> int:
    return max(1, min(MAX_BATCH, math.ceil(runs / (8 * max(1, workers)))))


def batches(runs: list[dict], size: int) -> list[list[tuple[int, dict]]]:
    indexed = list(enumerate(runs))
    return [indexed[i:i + size] for i in range(0, len(indexed), size)]


class ProgressBar:
    """A one-line progress bar on stderr (a line per tenth when stderr is not a terminal)."""

    def __init__(self, total: int, stream=sys.stderr, enabled: bool = True):
        self.total, self.stream, self.enabled = total, stream, enabled
        self.done = self.failed = 0
        self.start = time.perf_counter()
        self.tty = hasattr(stream, "isatty") and stream.isatty()
        self._last_tenth = -1

    def update(self, rows: list[dict]):
        self.done += len(rows)
        self.failed += sum(1 for r in rows if r["error"])
        if not self.enabled:
            return
        elapsed = time.perf_counter() - self.start
        rate = self.done / elapsed if elapsed > 0 else 0.0
        left = (self.total - self.done) / rate if rate > 0 else math.inf
        width = 30
        filled = round(width * self.done / self.total) if self.total else width
        line = (f"[{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total} runs, {self.failed} failed, "
                f"{rate:.0f} runs/s, {left:.0f} s left")
        if self.tty:
            self.stream.write("\r" + line + ("\n" if self.done >= self.total else ""))
            self.stream.flush()
        else:
            tenth = 10 * self.done // max(1, self.total)
            if tenth != self._last_tenth:
                self._last_tenth = tenth
                print(line, file=self.stream, flush=True)


@contextlib.contextmanager
def client_for(scheduler: str | None, workers: int | None) -> Iterator:
    """A Dask client: of the scheduler at `scheduler`, or of a new LocalCluster with `workers` worker processes
    of one thread each (one per core by default)."""
    from dask.distributed import Client, LocalCluster

    if scheduler:
        with Client(scheduler) as client:
            yield client
        return
    import logging

    n = workers or os.cpu_count() or 1
    with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=logging.ERROR) as cluster, Client(cluster) as client:
        yield client


def worker_count(client) -> int:
    return sum(w.get("nthreads", 1) for w in client.scheduler_info(n_workers=-1)["workers"].values())


def run_on_client(client, runs: list[dict], package: FmuPackage, scenario: Scenario, size: int | None = None,
                  progress: ProgressBar | None = None,
                  on_batch: Callable[[list[tuple[int, dict]]], None] | None = None) -> list[dict]:
    from dask.distributed import as_completed

    client.wait_for_workers(1, timeout=120)  # an existing cluster may still be starting its workers
    workers = worker_count(client)
    size = size or batch_size(len(runs), workers)
    shipped = client.scatter(package, broadcast=True, hash=False)
    work = batches(runs, size)
    futures = {client.submit(run_batch, shipped, scenario, batch, retries=2, pure=False): batch for batch in work}
    results: list[dict | None] = [None] * len(runs)
    for future in as_completed(futures):
        try:
            done = future.result()
        except Exception as e:  # the batch could not complete even after Dask's retries: say so in its rows
            done = [(index, failed(f"the batch failed on the cluster: {type(e).__name__}: {e}"))
                    for index, _ in futures[future]]
        for index, row in done:
            results[index] = row
        if progress:
            progress.update([row for _, row in done])
        if on_batch:
            on_batch(done)
    missing = [i for i, r in enumerate(results) if r is None]
    assert not missing, f"runs {missing} came back from no batch"
    return results


def run_here(runs: list[dict], package: FmuPackage, scenario: Scenario, progress: ProgressBar | None = None,
             size: int = 50) -> list[dict]:
    """The same batches, one after another in this process."""
    results: list[dict] = []
    for batch in batches(runs, size):
        done = run_batch(package, scenario, batch)
        results += [row for _, row in done]
        if progress:
            progress.update([row for _, row in done])
    return results


def run(runs: list[dict], package: FmuPackage, scenario: Scenario, *, scheduler: str | None = None,
        workers: int | None = None, size: int | None = None, show_progress: bool = True,
        on_batch=None) -> Outcome:
    """Every run, on the cluster asked for (`workers=0`: in this process), timed from the first submission."""
    progress = ProgressBar(len(runs), enabled=show_progress)
    if workers == 0 and not scheduler:
        start = time.perf_counter()
        results = run_here(runs, package, scenario, progress)
        return Outcome(results, time.perf_counter() - start, 0)
    with client_for(scheduler, workers) as client:
        progress.start = start = time.perf_counter()
        results = run_on_client(client, runs, package, scenario, size, progress, on_batch)
        return Outcome(results, time.perf_counter() - start, worker_count(client))
