"""The study tool (python/segway_study) against the same runs done one by one with fmpy here: a grid on a
LocalCluster of two workers with either engine, and on a real `dask scheduler` with two `dask worker` processes,
one of them killed mid-study; the native engine's rows against the fmpy engine's (docs/studies.md's grid, a Monte
Carlo); the Parquet dataset against runs.csv; bad input refused before any run, impossible values and a crashed
native master as error rows; the Monte Carlo reproducible by its seed and, with the plant equal to its design,
the nominal run.

The reference runs below use conftest's Slave (fmpy's FMU2Slave on a fresh instance) and compute the figures
from the definitions of docs/studies.md with plain loops, not with the tool's code."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import Slave, fmu_path, report

# Installed into .venv by scripts/test.sh (pip install -e python/).
from segway_study import cli
from segway_study.results import read_csv, read_parquet

H, STOP = 0.01, 20.0
FIGURES = ("x_final", "x_target", "stop_error", "settling_time", "peak_torque", "max_abs_theta", "peak_jerk",
           "toppled")


def direct(h: float = H, **values) -> dict:
    """The paper's scenario with `values` set, stepped here by fmpy at communication steps h, and its figures
    (docs/studies.md)."""
    with Slave("Segway") as segway:
        segway.initialize(stop_time=STOP, **values)
        t_hold = segway.get("t_hold")
        samples, jerks = [], []
        n = round(STOP / h)
        for k in range(n + 1):
            t = k * h
            samples.append((t, *segway.get("x", "v", "theta", "omega", "torque")))
            if t_hold <= t + 1e-9 and t <= t_hold + 1.0 + 1e-9:
                jerks.append(segway.fmu.getRealOutputDerivatives([segway.vr["v"]], [2])[0])
            if k < n:
                segway.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        x_target = segway.get("x_target")
    settling = samples[0][0]
    for i, (t, x, v, theta, omega, torque) in enumerate(samples):
        if not (abs(v) < 0.01 and abs(theta) < 0.01 and abs(omega) < 0.01):
            settling = samples[i + 1][0] if i + 1 < len(samples) else math.nan
    max_theta = max(abs(s[3]) for s in samples)
    x_final = samples[-1][1]
    return {
        "x_final": x_final, "x_target": x_target, "stop_error": x_final - x_target, "settling_time": settling,
        "peak_torque": max(abs(s[5]) for s in samples), "max_abs_theta": max_theta, "peak_jerk": max(map(abs, jerks)),
        "toppled": max_theta > math.pi / 2 or math.isnan(settling),
    }


def same(got: dict, want: dict) -> bool:
    """Bit for bit (NaN equal to NaN)."""
    return all(got[k] == want[k] or (isinstance(want[k], float) and math.isnan(want[k]) and math.isnan(got[k]))
               for k in FIGURES)


def study(*argv: str) -> int:
    return cli.main([*argv, "--fmu", str(fmu_path("Segway")), "--quiet"])


@pytest.mark.parametrize("engine", ["native", "fmpy"])
def test_grid_on_a_local_cluster_of_two_workers_is_bit_for_bit_the_direct_runs(tmp_path, engine):
    out = tmp_path / "grid"
    started = time.perf_counter()
    assert study("grid", "theta_i=0.1:0.6:3", "t_hold=2:4:2", "--workers", "2", "--batch-size", "1",
                 "--engine", engine, "--out", str(out)) == 0
    seconds = time.perf_counter() - started
    rows = read_csv(out / "runs.csv")
    assert [(r["run"], r["theta_i"], r["t_hold"]) for r in rows] == [
        (0, 0.1, 2.0), (1, 0.1, 4.0), (2, 0.35, 2.0), (3, 0.35, 4.0), (4, 0.6, 2.0), (5, 0.6, 4.0)]
    for row in rows:
        want = direct(theta_i=row["theta_i"], t_hold=row["t_hold"])
        assert row["error"] == "" and same(row, want), f"{row} vs {want}"
    # The paper's Figure 9 direction: a larger tilt goes farther and jerks harder at the switch.
    assert rows[4]["x_final"] > rows[2]["x_final"] > rows[0]["x_final"]
    assert rows[4]["peak_jerk"] > rows[2]["peak_jerk"] > rows[0]["peak_jerk"]
    for picture in ("heatmaps.png", "scatter.png", "trajectories.png"):
        assert (out / picture).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", picture
    assert read_json(out)["engine"] == engine
    report(f"study grid of 6 runs, {engine} engine, on a LocalCluster of 2 workers: bit for bit the direct fmpy runs "
           f"({seconds:.1f} s with the cluster's start and the pictures)")


def read_json(out: Path) -> dict:
    import json

    return json.loads((out / "study.json").read_text())


def test_the_engines_give_the_same_rows_for_the_readmes_grid(tmp_path):
    """The tilt x hold grid of docs/studies.md (396 runs): the native engine's rows equal the fmpy engine's, bit for bit,
    errors and all (both make the same FMI calls in the same order)."""
    grid = ("theta_i=0:0.61:36", "t_hold=1:6:11")
    timings = {}
    for engine, workers in (("native", "0"), ("fmpy", "2")):
        started = time.perf_counter()
        assert study("grid", *grid, "--engine", engine, "--workers", workers, "--no-plots",
                     "--out", str(tmp_path / engine)) == 0
        timings[engine] = time.perf_counter() - started
    native, fmpy = (read_csv(tmp_path / e / "runs.csv") for e in ("native", "fmpy"))
    assert len(native) == 396 and native == fmpy
    assert all(r["error"] == "" for r in native)
    report(f"the grid of docs/studies.md, 396 runs: native engine (one process) == fmpy engine (2 workers), bit for bit "
           f"({timings['native']:.1f} s against {timings['fmpy']:.1f} s)")


def test_the_engines_give_the_same_rows_for_a_montecarlo_with_the_nominal_design(tmp_path):
    """Booleans (design_for_plant), Reals (the design_* and the drawn plant) and the default distributions."""
    for engine in ("native", "fmpy"):
        assert study("montecarlo", "--samples", "40", "--engine", engine, "--workers", "0", "--no-plots",
                     "--out", str(tmp_path / engine)) == 0
    native, fmpy = (read_csv(tmp_path / e / "runs.csv") for e in ("native", "fmpy"))
    assert len(native) == 40 and native == fmpy


def test_a_parquet_study_is_written_by_the_workers_and_holds_the_csv_rows(tmp_path):
    grid = ("theta_i=0.1:0.5:5", "t_hold=2:3:3")
    assert study("grid", *grid, "--workers", "2", "--batch-size", "4", "--format", "parquet",
                 "--out", str(tmp_path / "parquet")) == 0
    assert study("grid", *grid, "--workers", "0", "--no-plots", "--out", str(tmp_path / "csv")) == 0
    dataset = tmp_path / "parquet" / "runs.parquet"
    parts = sorted(p.name for p in dataset.iterdir())
    assert parts == [f"part-{i:010d}.parquet" for i in range(0, 15, 4)], "one part per batch, no partial one"
    assert not (tmp_path / "parquet" / "runs.csv").exists()
    assert read_parquet(dataset) == read_csv(tmp_path / "csv" / "runs.csv")
    assert read_json(tmp_path / "parquet")["format"] == "parquet"
    for picture in ("heatmaps.png", "scatter.png", "trajectories.png"):
        assert (tmp_path / "parquet" / picture).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", picture


@pytest.fixture
def dask_cluster(tmp_path):
    """A `dask scheduler` and two `dask worker` processes (no nanny: a killed worker stays dead) on 127.0.0.1."""
    scheduler_file = tmp_path / "scheduler.json"
    dask = [sys.executable, "-m", "dask"]
    logs = open(tmp_path / "dask.log", "w")
    processes = [subprocess.Popen([*dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                   "--scheduler-file", str(scheduler_file)], stdout=logs, stderr=logs)]
    deadline = time.monotonic() + 60
    while not scheduler_file.exists():
        assert time.monotonic() < deadline, (tmp_path / "dask.log").read_text()
        time.sleep(0.1)
    for _ in range(2):
        processes.append(subprocess.Popen([*dask, "worker", "--scheduler-file", str(scheduler_file), "--host",
                                           "127.0.0.1", "--nthreads", "1", "--no-nanny", "--no-dashboard"],
                                          stdout=logs, stderr=logs))
    try:
        yield scheduler_file, processes[1:]
    finally:
        for p in reversed(processes):
            if p.poll() is None:
                p.terminate()
        for p in processes:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
        logs.close()


def worker_killer(observer, victim: subprocess.Popen, killed: dict):
    """An on_batch callback that kills the worker process `victim` with SIGKILL when the first batch comes in,
    noting in `killed["running"]` what the scheduler saw it running then."""
    pids = observer.run(os.getpid)
    address = next(a for a, pid in pids.items() if pid == victim.pid)

    def kill_one_worker(done):
        if not killed:
            killed["running"] = observer.processing(workers=[address]).get(address, ())
            os.kill(victim.pid, signal.SIGKILL)
            victim.wait()

    return kill_one_worker


def test_a_worker_killed_mid_study_loses_no_run(tmp_path, dask_cluster):
    from dask.distributed import Client

    scheduler_file, workers = dask_cluster
    # At communication steps of 0.1 ms a batch of two runs takes a good fraction of a second in the native engine:
    # the kill lands while the victim is running one (checked below, from the scheduler).
    ranges, step = ("theta_i=0.05:0.6:6", "t_hold=1:4:2"), "0.0001"
    with Client(scheduler_file=str(scheduler_file), timeout=60) as observer:
        observer.wait_for_workers(2, timeout=60)
        args = cli.parser().parse_args(["grid", *ranges, "--scheduler", observer.scheduler.address, "--batch-size",
                                        "2", "--step", step, "--out", str(tmp_path / "cluster"), "--fmu",
                                        str(fmu_path("Segway")), "--quiet", "--no-plots"])
        killed = {}
        kill_one_worker = worker_killer(observer, workers[0], killed)
        outcome = cli.conduct(args, cli.make_study(args), cli.scenario_of(args), on_batch=kill_one_worker)
    assert killed["running"], "the killed worker was running a batch"
    assert outcome.workers == 1, "the killed worker stayed dead"
    assert study("grid", *ranges, "--step", step, "--workers", "0", "--no-plots", "--out", str(tmp_path / "here")) == 0
    on_cluster, here = read_csv(tmp_path / "cluster" / "runs.csv"), read_csv(tmp_path / "here" / "runs.csv")
    assert len(on_cluster) == 12 and on_cluster == here, "every row present, bit for bit the runs in one process"
    assert all(r["error"] == "" for r in on_cluster)
    assert read_json(tmp_path / "cluster")["engine"] == "native"
    row = on_cluster[-1]
    assert same(row, direct(h=0.0001, theta_i=row["theta_i"], t_hold=row["t_hold"]))
    report(f"study (native engine) on a dask scheduler + 2 workers, one killed while running "
           f"{len(killed['running'])} batch(es): 12 of 12 rows, bit for bit the runs in one process "
           f"({outcome.seconds:.1f} s)")


@pytest.mark.parametrize("argv, words", [
    (["grid", "theta_j=0:1:3"], ["unknown parameter 'theta_j'", "theta_i"]),
    (["grid", "theta_i=0:1"], ["'theta_i=0:1'", "START:STOP:COUNT"]),
    (["grid", "theta_i=0:1:0"], ["'theta_i=0:1:0'", "COUNT"]),
    (["grid", "theta_i=a:1:3"], ["'theta_i=a:1:3'", "finite"]),
    (["grid", "t_hold=0:1:2.5"], ["'t_hold=0:1:2.5'", "COUNT"]),
    (["grid", "theta_i=nan:1:3"], ["'theta_i=nan:1:3'", "finite"]),
    (["grid", "dynamics=1:2:3"], ["dynamics", "Enumeration", "1.5"]),
    (["grid", "theta_i=0:1:3", "theta_i=0:1:2"], ["theta_i is given twice"]),
    (["grid", "theta_i=0:1:3", "--set", "theta_i=1"], ["theta_i is also varied"]),
    (["grid", "theta_i=0:1:3", "bogus=1:2:2", "--set", "rod_mas=1"], ["'rod_mas'", "'bogus'"]),
    (["montecarlo", "--samples", "0"], ["--samples 0"]),
    (["montecarlo", "--samples", "3", "--dist", "rod_mass=gauss:2:1"], ["'rod_mass=gauss:2:1'", "normal:MEAN:SD"]),
    (["montecarlo", "--samples", "3", "--dist", "rod_mass=normal:2:-1"], ["standard deviation"]),
    (["montecarlo", "--samples", "3", "--dist", "rod_mass=uniform:2:1"], ["LOW must not exceed HIGH"]),
    (["montecarlo", "--samples", "3", "--dist", "wheel=normal:2:1"], ["unknown parameter 'wheel'"]),
    (["grid", "theta_i=0:1:3", "--step", "-0.01"], ["--step -0.01"]),
    (["grid", "theta_i=0:1:3", "--master", "/nonexistent/segway-fmu"], ["--master /nonexistent", "--engine fmpy"]),
])
def test_bad_input_is_refused_before_any_run_naming_it(tmp_path, capsys, argv, words):
    out = tmp_path / "never"
    assert study(*argv, "--out", str(out)) == 2
    message = capsys.readouterr().err
    assert "refused before any run" in message
    for word in words:
        assert word in message, f"{word!r} not in {message!r}"
    assert not out.exists(), "nothing was run or written"


@pytest.mark.parametrize("argv, words", [
    (["--runs", "0"], ["--runs 0", ">= 1"]),
    (["--fmpy-runs", "-3"], ["--fmpy-runs -3"]),
    (["--repeat", "0"], ["--repeat 0"]),
    (["--workers", "0"], ["--workers 0", "LocalCluster"]),
])
def test_bench_refuses_bad_input_before_measuring(capsys, argv, words):
    assert study("bench", *argv) == 2
    message = capsys.readouterr()
    assert "refused before any run" in message.err and message.out == "", "nothing measured"
    for word in words:
        assert word in message.err, f"{word!r} not in {message.err!r}"


def test_bench_runs_the_same_runs_as_the_plain_c_loop(capsys):
    """The benchmark's measurements are of the same work: the C loop (plain_loop.c, which computes nothing of the
    tool's), the native engine in this process and on a LocalCluster of 2 give the same final x for every run,
    so the same sum bit for bit. (Its timings are printed, never asserted.)"""
    assert study("bench", "--runs", "24", "--fmpy-runs", "2", "--repeat", "1", "--workers", "2") == 0
    out = capsys.readouterr().out
    report_json = json.loads(out[:out.index("\n}\n") + 2])
    sums = report_json["sum_of_x_final"]
    assert sums["plain"] == sums["native"] == sums["cluster"], sums
    # Each final x near the paper's stop (x_target is within a few metres for these tilts and holds).
    assert 24 * 1.0 < sums["plain"] < 24 * 20.0, sums
    assert set(report_json["runs_per_s"]) == {"plain", "native", "cluster", "fmpy"}
    assert "equal to it bit for bit" in out


def test_default_batches_keep_to_their_bounds_and_balance_the_workers():
    """The native engine's default batches: within the bounds, and dealt to the workers so that the busiest does
    no more than its share of the runs but for rounding (the study ends when its last batch does)."""
    from segway_study.cluster import BATCH_BOUNDS, batch_size
    for engine in ("native", "fmpy"):
        least, most = BATCH_BOUNDS[engine]
        for workers in (1, 2, 3, 16):
            for runs in (1, 7, 396, 999, 2001, 4000, 12345, 1000003):
                size = batch_size(runs, workers, engine)
                assert min(least, math.ceil(runs / workers)) <= size <= most, (engine, workers, runs, size)
                if engine == "native":
                    per_worker = math.ceil(math.ceil(runs / size) / workers)
                    share = math.ceil(runs / workers)
                    assert per_worker * size <= share + per_worker, (workers, runs, size)


@pytest.mark.parametrize("engine", ["native", "fmpy"])
def test_impossible_values_are_error_rows_and_the_study_completes(tmp_path, engine):
    assert study("grid", "rod_mass=-1:1:3", "--engine", engine, "--workers", "0", "--no-plots",
                 "--out", str(tmp_path)) == 0
    rows = read_csv(tmp_path / "runs.csv")
    assert len(rows) == 3
    for row, value in zip(rows[:2], ("-1", "0")):
        assert row["error"].startswith("fmi2ExitInitializationMode failed with status 3 (error). [logStatusError]")
        assert f"rod_mass = {value} is not allowed" in row["error"]
        assert math.isnan(row["x_final"])
    assert rows[2]["error"] == "" and same(rows[2], direct(rod_mass=1.0))


def test_a_crashed_native_master_is_a_row_with_its_reason_and_the_study_goes_on(tmp_path):
    """A master that dies (here a stand-in program that kills itself with SIGSEGV on its third run): the run it
    was running is a row saying so, with what it wrote on stderr; a new master takes the others."""
    real = cli.DEFAULT_MASTER
    crashing = tmp_path / "crashing-master"
    crashing.write_text(f"""#!{sys.executable}
import os, signal, subprocess, sys
lines = []
for line in sys.stdin:
    lines.append(line)
    if line == "end\\n":
        break
runs = [l for l in lines if l.startswith("run\\t")]
crash_at = next((k for k, l in enumerate(runs) if l.split("\\t")[1] == "2"), None)
names = [l for l in lines if l.startswith("names")][-1]
served = subprocess.run([{str(real)!r}, *sys.argv[1:]], input=names + "".join(runs[:crash_at]) + "end\\n",
                        capture_output=True, text=True).stdout
if crash_at is None:
    sys.stdout.write(served)
    sys.stdout.flush()
    sys.exit(0)
sys.stdout.write(served.removesuffix("end\\n"))
sys.stdout.flush()
print("stand-in master: crashing now", file=sys.stderr, flush=True)
os.kill(os.getpid(), signal.SIGSEGV)
""")
    crashing.chmod(0o755)
    assert study("grid", "theta_i=0.1:0.5:5", "--master", str(crashing), "--workers", "0", "--no-plots",
                 "--out", str(tmp_path / "out")) == 0
    rows = read_csv(tmp_path / "out" / "runs.csv")
    assert [r["run"] for r in rows] == [0, 1, 2, 3, 4], "every row present"
    assert "killed by signal SIGSEGV" in rows[2]["error"] and "stand-in master: crashing now" in rows[2]["error"]
    assert math.isnan(rows[2]["x_final"])
    for row in rows[:2] + rows[3:]:
        assert row["error"] == "" and same(row, direct(theta_i=row["theta_i"])), row


def montecarlo(out: Path, *argv: str) -> list[dict]:
    assert study("montecarlo", *argv, "--workers", "0", "--no-plots", "--out", str(out)) == 0
    return read_csv(out / "runs.csv")


def test_montecarlo_is_reproducible_by_its_seed(tmp_path):
    first = montecarlo(tmp_path / "a", "--samples", "4", "--seed", "7")
    again = montecarlo(tmp_path / "b", "--samples", "4", "--seed", "7")
    other = montecarlo(tmp_path / "c", "--samples", "4", "--seed", "8")
    assert first == again
    assert [r["rod_mass"] for r in first] != [r["rod_mass"] for r in other]
    assert list(first[0])[:4] == ["run", "rod_mass", "torque_ratio", "rod_length"], "the default distributions"
    # docs/studies.md: the Segway stops within millimetres of wherever its target is.
    assert all(r["error"] == "" and not r["toppled"] and abs(r["stop_error"]) < 0.01 for r in first), first
    # Each drawn plant runs under the controller designed for the nominal one.
    row = first[0]
    plant = {name: row[name] for name in ("rod_mass", "torque_ratio", "rod_length")}
    assert same(row, direct(**plant, design_for_plant=False))
    assert not same(row, direct(**plant)), "a controller designed for the drawn plant stops elsewhere"


def test_montecarlo_with_the_plant_equal_to_its_design_is_the_nominal_run(tmp_path):
    rows = montecarlo(tmp_path, "--samples", "3", "--dist", "rod_mass=normal:2:0", "--dist",
                      "torque_ratio=uniform:6:6", "--dist", "rod_length=normal:2:0")
    nominal = direct()
    assert all(r["rod_mass"] == 2.0 and r["error"] == "" and same(r, nominal) for r in rows), (rows, nominal)
    # docs/model.md's reference figures of the paper's scenario.
    assert abs(nominal["x_target"] - 14.27834) < 1e-5 and abs(nominal["x_final"] - 14.27733) < 1e-5


def test_grid_with_the_nominal_design_varies_the_plant_only(tmp_path):
    assert study("grid", "rod_mass=3:3:1", "--design", "nominal", "--workers", "0", "--no-plots",
                 "--out", str(tmp_path / "nominal")) == 0
    assert study("grid", "rod_mass=3:3:1", "--workers", "0", "--no-plots", "--out", str(tmp_path / "plant")) == 0
    [nominal], [plant] = read_csv(tmp_path / "nominal" / "runs.csv"), read_csv(tmp_path / "plant" / "runs.csv")
    assert same(nominal, direct(rod_mass=3.0, design_for_plant=False))
    assert same(plant, direct(rod_mass=3.0)) and not same(plant, nominal)
