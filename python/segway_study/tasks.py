"""The task a worker runs: one batch of runs through the study's engine, its rows returned to the client or, for
a Parquet study, written by the worker as its own part of the dataset (only the batch's tally travels back)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from . import native, results
from .runner import Package, Scenario, Trajectory, run_batch as run_with_fmpy, runner_for, written

ENGINES = ("native", "fmpy")


@dataclass(frozen=True)
class Job:
    """What every batch of a study shares (scattered to the workers once): the runs (a study's are made when asked
    for, from its axes or drawn vectors, so a task is only its range of runs, whatever the study's size), the FMU,
    the scenario, the engine and, for the native engine, the program that runs it (`segway-fmu`, built by
    `cargo run --release`); for a Parquet study, where the parts go and the varied parameters they hold."""

    runs: Sequence[dict]
    fmu: Package
    scenario: Scenario
    engine: str = "native"
    program: Package | None = None
    dataset: str | None = None
    varied: tuple[str, ...] = ()

    def batch(self, start: int, stop: int) -> list[tuple[int, dict]]:
        """Runs start to stop (excluded), each (index, values to set)."""
        return [(i, self.runs[i]) for i in range(start, min(stop, len(self.runs)))]


def job_for(fmu: Path, engine: str, master: Path, scenario: Scenario, runs: Sequence[dict],
            dataset: Path | None = None, varied: Sequence[str] = ()) -> Job:
    """A study's job from the files on this machine: the FMU, and for the native engine its program."""
    program = Package.read(master) if engine == "native" else None
    return Job(runs, Package.read(fmu), scenario, engine, program, str(dataset.resolve()) if dataset else None,
               tuple(varied))


def _master(job: Job, trajectory: bool = False) -> native.NativeMaster:
    return native.master_for(written(job.program, executable=True), written(job.fmu), job.scenario, trajectory)


def rows_of(job: Job, batch: list[tuple[int, dict]]) -> list[tuple[int, dict]]:
    """The runs of `batch`, each (index, values to set), into (index, figures)."""
    if job.engine == "fmpy":
        return run_with_fmpy(job.fmu, job.scenario, batch)
    return _master(job).run(batch)


class Rows(list):
    """A batch's rows, (index, figures) each, as they travel from a worker to the client. Dask serializes a plain
    list item by item (it looks into lists, tuples and dicts for what it has serializers of): measured on a
    LocalCluster of 2 (load average 5), batches of 500 rows cost 29 us per row in the client and 42 us in the
    worker beyond an empty task's, a few per cent of the native engine's runs; as a list of its own type, which
    Dask pickles whole, 4 us and 6 us."""

    __slots__ = ()


def run_batch(job: Job, start: int, stop: int) -> Rows | results.Tally:
    """Runs start to stop (excluded): their rows, or for a Parquet study the tally of the part written."""
    batch = job.batch(start, stop)
    rows = rows_of(job, batch)
    if job.dataset is None:
        return Rows(rows)
    results.write_part(Path(job.dataset), list(job.varied), batch, rows)
    tally = results.Tally()
    for index, row in rows:
        tally.add(index, row)
    return tally


def trajectory(job: Job, values: dict) -> Trajectory:
    """One run's trajectory, through the study's engine (the same calls as its row: the same bits)."""
    if job.engine == "fmpy":
        return runner_for(job.fmu).trajectory(values, job.scenario)
    return _master(job, trajectory=True).trajectory(values, job.scenario)
