"""Where the runs go: a Dask cluster (a LocalCluster of one worker process per core by default, or an existing
scheduler), in batches, with a progress bar; or this process alone (`workers=0`, the benchmark's baseline).

Nothing is lost: the FMU (and the native engine's program) travel to the workers once (scattered to all of
them); the runs go in batches, each a task that Dask reschedules on another worker when its worker dies (and
retries twice if it raises); a batch that still cannot complete becomes error rows that say why. Memory stays
bounded whatever the study's size: batches are made as they are submitted, at most a window of them is in
flight, and their rows are handed on in the order of the study as soon as the batches before them are in.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator

from .results import Tally, write_part
from .runner import failed
from .tasks import Job, run_batch

# Runs per batch, by default, within bounds per engine. The fmpy engine takes about 20 ms a run: about eight
# batches per worker (so that the last ones balance the load), at most 200 runs each, keep a batch under a few
# seconds, so a dead worker costs little. The native engine takes about 1.2 ms a run, and Dask costs some 11 ms of
# CPU per task (measured on an idle LocalCluster of 2: about 6 ms in the client's process, scheduler included, and
# 5 ms in the worker): each worker gets equal batches of at least 500 runs (a task costs under 2 % of its runs),
# up to four of them where there are enough (so that a worker slowed by something else on its machine is made up
# for by the others), and more only to keep each within 2000 runs (some 2.5 s).
BATCH_BOUNDS = {"fmpy": (1, 200), "native": (500, 2000)}
NATIVE_BATCHES_PER_WORKER = 4
MAX_BATCH = BATCH_BOUNDS["native"][1]

# Batches in flight on the cluster, per worker, ahead of the first one whose rows are still to come: it bounds
# what waits to be written in the order of the study (and what the scheduler holds) whatever the study's size.
WINDOW_PER_WORKER = 4

# What this tool's own LocalCluster does not need of Dask's housekeeping, which runs on the cores the runs need
# (a cluster at `--scheduler` keeps its own configuration). Measured on an idle LocalCluster of 2 on 2 cores, the
# client's process (scheduler and nannies) and the two workers spent 107 ms of CPU per second with Dask's
# defaults and 17 ms with these: the event loops' 20 ms tick (only a watch for a blocked loop), the system
# monitor's 500 ms samples and the nannies' 100 ms memory checks (for a dashboard this cluster does not have, and
# for spilling, which rows of a few hundred bytes never need; the memory limit is still enforced, within 1 s),
# and the workers' statistical profiler, which samples their threads' stacks every 10 ms.
QUIET_LOCAL_CLUSTER = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.admin.system-monitor.gil.enabled": False,
    "distributed.worker.memory.monitor-interval": "1s",
}

# Called with the batch (index, values) and its rows (index, figures), in the order of the study.
RowSink = Callable[[list[tuple[int, dict]], list[tuple[int, dict]]], None]
# Called with the batch size once it is known (the cluster's workers are up), before the first batch is submitted:
# the first runs of the batches to run (a resumed study leaves out those written before).
Plan = Callable[[int], list[int]]


@dataclass
class Outcome:
    """What one call of `run` did: the tally of the runs it ran, in how long, on how many workers, in how many
    batches of how many runs."""

    tally: Tally
    seconds: float
    workers: int
    batches: int = 0
    size: int = 0

    @property
    def failed(self) -> int:
        return self.tally.failed

    @property
    def rate(self) -> float:
        return self.tally.runs / self.seconds if self.seconds > 0 else math.inf


def batch_size(runs: int, workers: int, engine: str = "native") -> int:
    least, most = BATCH_BOUNDS[engine]
    workers = max(1, workers)
    if engine == "native":
        per_worker = max(1, math.ceil(runs / workers))
        batches = max(1, math.ceil(per_worker / most), min(NATIVE_BATCHES_PER_WORKER, per_worker // least))
        return math.ceil(per_worker / batches)
    return max(least, min(most, math.ceil(runs / (8 * workers))))


class ProgressBar:
    """A one-line progress bar on stderr (a line per tenth when stderr is not a terminal)."""

    def __init__(self, total: int, stream=sys.stderr, enabled: bool = True):
        self.total, self.stream, self.enabled = total, stream, enabled
        self.done = self.failed = 0
        self.start = time.perf_counter()
        self.tty = hasattr(stream, "isatty") and stream.isatty()
        self._last_tenth = -1

    def update(self, runs: int, failed: int):
        self.done += runs
        self.failed += failed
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

    import dask

    n = workers or os.cpu_count() or 1
    with dask.config.set(QUIET_LOCAL_CLUSTER), \
            LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                         silence_logs=logging.ERROR) as cluster, Client(cluster) as client:
        yield client


def worker_count(client) -> int:
    return sum(w.get("nthreads", 1) for w in client.scheduler_info(n_workers=-1)["workers"].values())


class Collector:
    """Where each batch's outcome goes, in the order of the study: its rows to the sink (and, for a Parquet study,
    the rows of a batch that failed on the cluster to its part), its tally to the study's."""

    def __init__(self, job: Job, sink: RowSink | None, progress: ProgressBar | None):
        self.job, self.sink, self.progress = job, sink, progress
        self.tally = Tally()

    def received(self, work: list[tuple[int, dict]], done) -> Tally:
        """A batch's outcome as it arrives: its tally (the progress bar counts it)."""
        if isinstance(done, Tally):
            tally = done
        else:
            tally = Tally()
            for index, row in done:
                tally.add(index, row)
        if self.progress:
            self.progress.update(tally.runs, tally.failed)
        return tally

    def in_order(self, work: list[tuple[int, dict]], done, tally: Tally):
        self.tally.merge(tally)
        if isinstance(done, Tally):
            return
        if self.job.dataset is not None:
            write_part(Path(self.job.dataset), list(self.job.varied), work, done)
        elif self.sink:
            self.sink(work, done)


def failed_batch(work: list[tuple[int, dict]], error: Exception) -> list[tuple[int, dict]]:
    """The rows of a batch that could not complete even after Dask's retries: each says why."""
    return [(index, failed(f"the batch failed on the cluster: {type(error).__name__}: {error}")) for index, _ in work]


def ship(client, job: Job):
    """The job on every worker (the FMU's and the program's bytes travel once per worker, not per task)."""
    return client.scatter(job, broadcast=True, hash=False)


def every_batch(job: Job) -> Plan:
    return lambda size: list(range(0, len(job.runs), size))


def run_on_client(client, job: Job, size: int | None = None, progress: ProgressBar | None = None,
                  on_batch: Callable | None = None, sink: RowSink | None = None, shipped=None,
                  plan: Plan | None = None) -> tuple[Tally, int, int]:
    """The runs of the job on the cluster (every batch, or those `plan` gives), in batches, at most a window of
    them in flight; the rows go to `sink` in the order of the study. `on_batch` sees each batch's outcome as it
    arrives (rows, or a Parquet part's tally). A task is the job (scattered once) and its range of runs: nothing
    per run travels to the scheduler. `shipped`: the job as `ship` scattered it already (the benchmark ships it
    once for all its rounds). Returns the tally, the batches run and their size."""
    from dask.distributed import as_completed

    client.wait_for_workers(1, timeout=120)  # an existing cluster may still be starting its workers
    workers = worker_count(client)
    size = size or batch_size(len(job.runs), workers, job.engine)
    starts = (plan or every_batch(job))(size)
    if progress:
        progress.total = sum(len(range(start, min(start + size, len(job.runs)))) for start in starts)
    shipped = shipped if shipped is not None else ship(client, job)
    window = WINDOW_PER_WORKER * max(1, workers)
    collector = Collector(job, sink, progress)
    in_flight: dict = {}  # future -> (batch number, batch)
    arrived: dict[int, tuple] = {}  # batch number -> (batch, outcome, tally), until its turn
    pending = as_completed()
    submitted = written = 0

    def submit_up_to(limit: int):
        nonlocal submitted
        while submitted < min(len(starts), limit):
            start = starts[submitted]
            future = client.submit(run_batch, shipped, start, start + size, retries=2, pure=False)
            in_flight[future] = (submitted, start)
            pending.add(future)
            submitted += 1

    submit_up_to(window)
    for future in pending:
        number, start = in_flight.pop(future)
        work = job.batch(start, start + size)
        try:
            done = future.result()
        except Exception as e:
            done = failed_batch(work, e)
        arrived[number] = (work, done, collector.received(work, done))
        if on_batch:
            on_batch(done)
        while written in arrived:
            collector.in_order(*arrived.pop(written))
            written += 1
        submit_up_to(written + window)
    assert written == len(starts), f"{len(starts) - written} batches came back from nowhere"
    return collector.tally, len(starts), size


def run_here(job: Job, progress: ProgressBar | None = None, size: int = 200,
             sink: RowSink | None = None, plan: Plan | None = None) -> tuple[Tally, int]:
    """The same batches, one after another in this process. Returns the tally and the batches run."""
    collector = Collector(job, sink, progress)
    starts = (plan or every_batch(job))(size)
    if progress:
        progress.total = sum(len(job.batch(start, start + size)) for start in starts)
    for start in starts:
        work = job.batch(start, start + size)
        done = run_batch(job, start, start + size)
        collector.in_order(work, done, collector.received(work, done))
    return collector.tally, len(starts)


def run(job: Job, *, scheduler: str | None = None, workers: int | None = None, size: int | None = None,
        show_progress: bool = True, on_batch=None, sink: RowSink | None = None, plan: Plan | None = None) -> Outcome:
    """Every run (or the batches `plan` gives), on the cluster asked for (`workers=0`: in this process), timed
    from the first submission."""
    progress = ProgressBar(len(job.runs), enabled=show_progress)
    if workers == 0 and not scheduler:
        size = size or BATCH_BOUNDS[job.engine][1]
        start = time.perf_counter()
        tally, batches = run_here(job, progress, size, sink, plan)
        return Outcome(tally, time.perf_counter() - start, 0, batches, size)
    with client_for(scheduler, workers) as client:
        progress.start = start = time.perf_counter()
        tally, batches, size = run_on_client(client, job, size, progress, on_batch, sink, plan=plan)
        return Outcome(tally, time.perf_counter() - start, worker_count(client), batches, size)
