"""One run of the paper's scenario through fmpy (the fmpy engine, the reference the native engine is compared
with), on whatever process it lands: a Dask worker or this one; and the files a study sends to its workers.

A study sends the FMU itself (its bytes, `Package`) to the workers once; each worker process extracts it once
and keeps one loaded instance per thread (`runner_for`), which it resets between runs (`fmi2Reset`), so that a
run costs its 2000 steps and nothing else. A run never raises: whatever goes wrong (parameters the FMU refuses
at initialization, an `fmi2Error` or `fmi2Discard` in a step) becomes the run's `error`, with the messages the
FMU logged, and the instance is made anew for the next run.
"""

from __future__ import annotations

import atexit
import hashlib
import math
import shutil
import tempfile
import threading
from ctypes import byref, c_void_p
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.logging import addLoggerProxy

# The outputs read at every communication point, in this order.
OUTPUTS = ("x", "v", "theta", "omega", "torque")

# At rest: |v|, |theta| and |omega| below these (m/s, rad, rad/s).
REST_TOLERANCE = {"v": 0.01, "theta": 0.01, "omega": 0.01}

# The columns a run produces, after the varied parameters.
METRICS = ("x_final", "x_target", "stop_error", "settling_time", "peak_torque", "max_abs_theta", "peak_jerk",
           "toppled", "error")


@dataclass(frozen=True)
class Scenario:
    """How each run is simulated: the paper's 20 s at the Segway FMU's default communication step. The FMU
    integrates the loop continuously with the switch exactly at t_hold, so the step only sets where the
    trajectory is sampled. `jerk_window` is how long after the release the wheel's jerk is watched."""

    stop_time: float = 20.0
    step: float = 0.01
    jerk_window: float = 1.0

    @property
    def steps(self) -> int:
        return round(self.stop_time / self.step)


@dataclass(frozen=True)
class Package:
    """A file a study sends to its workers (the packed FMU, the native master's program) as bytes, named by their
    SHA-256 (so that a worker writes or extracts each once)."""

    digest: str
    data: bytes
    name: str = "file"

    @staticmethod
    def read(path: str | Path) -> "Package":
        data = Path(path).read_bytes()
        return Package(hashlib.sha256(data).hexdigest(), data, Path(path).name)


@dataclass
class Trajectory:
    """The sampled run: time and the outputs at every communication point, and the wheel's jerk (d²v/dt², exact
    from fmi2GetRealOutputDerivatives) at those of the window after the release."""

    t: np.ndarray
    outputs: np.ndarray  # one column per name of OUTPUTS
    jerk: np.ndarray
    x_target: float
    t_hold: float

    def column(self, name: str) -> np.ndarray:
        return self.outputs[:, OUTPUTS.index(name)]


def metrics(trajectory: Trajectory) -> dict:
    """The figures of one run (docs/studies.md defines each)."""
    x, v, theta, omega, torque = (trajectory.column(n) for n in OUTPUTS)
    at_rest = ((np.abs(v) < REST_TOLERANCE["v"]) & (np.abs(theta) < REST_TOLERANCE["theta"])
               & (np.abs(omega) < REST_TOLERANCE["omega"]))
    moving = np.flatnonzero(~at_rest)
    if moving.size == 0:
        settling_time = float(trajectory.t[0])
    elif moving[-1] == len(at_rest) - 1:
        settling_time = math.nan  # not at rest at the end
    else:
        settling_time = float(trajectory.t[moving[-1] + 1])
    max_abs_theta = float(np.max(np.abs(theta)))
    x_final = float(x[-1])
    return {
        "x_final": x_final,
        "x_target": trajectory.x_target,
        "stop_error": x_final - trajectory.x_target,
        "settling_time": settling_time,
        "peak_torque": float(np.max(np.abs(torque))),
        "max_abs_theta": max_abs_theta,
        "peak_jerk": float(np.max(np.abs(trajectory.jerk))) if trajectory.jerk.size else math.nan,
        "toppled": bool(max_abs_theta > math.pi / 2 or math.isnan(settling_time)),
        "error": "",
    }


def failed(message: str, max_abs_theta: float = math.nan) -> dict:
    """The row of a run that could not be completed."""
    row = {name: math.nan for name in METRICS}
    row["max_abs_theta"] = max_abs_theta  # of what was computed before the failure
    row["toppled"] = bool(max_abs_theta > math.pi / 2)
    row["error"] = message
    return row


class RunError(Exception):
    """A run that failed, with what is known of it."""

    def __init__(self, message: str, max_abs_theta: float = math.nan):
        super().__init__(message)
        self.max_abs_theta = max_abs_theta


class SegwayRunner:
    """One instance of the Segway FMU, extracted in `unzip_dir`, run after run."""

    def __init__(self, unzip_dir: str):
        self.description = read_model_description(unzip_dir)
        self.variables = {v.name: v for v in self.description.modelVariables}
        self.output_vrs = [self.variables[n].valueReference for n in OUTPUTS]
        self.v_vr = self.variables["v"].valueReference
        self.x_target_vr = self.variables["x_target"].valueReference
        self.unzip_dir = unzip_dir
        self.messages: list[str] = []
        # The FMU logs through fmpy's process-wide native proxy, which formats the message and calls this
        # callback; kept on the runner so that it lives as long as the instance.
        self._logger = fmi2CallbackLoggerTYPE(self._log)
        self._callbacks = self._point_proxy_here()
        self.fmu: FMU2Slave | None = None
        self.fresh = False

    def _log(self, _environment, _instance, _status, category, message):
        decode = lambda b: b.decode("utf-8", "replace") if b is not None else ""
        self.messages.append(f"[{decode(category)}] {decode(message)}")

    def _point_proxy_here(self) -> fmi2CallbackFunctions:
        """Callbacks whose logger is fmpy's native proxy (it formats the variadic message), the proxy pointed at
        this runner's callback. addLoggerProxy takes the Python callback from the struct and puts the proxy in its
        place, so each call needs a new struct."""
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = self._logger
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        callbacks.componentEnvironment = c_void_p(0)
        addLoggerProxy(byref(callbacks))
        return callbacks

    def _instance(self) -> FMU2Slave:
        # Someone else in this process may have pointed the proxy at their own callback: point it back.
        self._point_proxy_here()
        if self.fmu is None:
            fmu = FMU2Slave(guid=self.description.guid, unzipDirectory=self.unzip_dir,
                            modelIdentifier=self.description.coSimulation.modelIdentifier,
                            instanceName=f"study{threading.get_ident()}")
            fmu.instantiate(callbacks=self._callbacks, loggingOn=False)
            self.fmu, self.fresh = fmu, True
        elif not self.fresh:
            self.fmu.reset()
        self.fresh = False
        return self.fmu

    def _discard(self):
        """After a failure: free the instance (and its library handle); the next run makes a new one."""
        if self.fmu is not None:
            try:
                self.fmu.freeInstance()
            except Exception:
                pass
            self.fmu = None

    def set(self, fmu: FMU2Slave, values: dict):
        for name, value in values.items():
            variable = self.variables[name]
            vr = [variable.valueReference]
            if variable.type == "Real":
                fmu.setReal(vr, [float(value)])
            elif variable.type in ("Integer", "Enumeration"):
                fmu.setInteger(vr, [int(value)])
            else:
                fmu.setBoolean(vr, [bool(value)])

    def trajectory(self, values: dict, scenario: Scenario) -> Trajectory:
        """Runs the scenario with `values` set before initialization; raises RunError on any failure."""
        self.messages.clear()
        n, h = scenario.steps, scenario.step
        outputs = np.full((n + 1, len(OUTPUTS)), math.nan)
        try:
            fmu = self._instance()
            fmu.setupExperiment(startTime=0.0, stopTime=scenario.stop_time)
            self.set(fmu, values)
            fmu.enterInitializationMode()
            fmu.exitInitializationMode()
            t_hold = fmu.getReal([self.variables["t_hold"].valueReference])[0]
            jerk = []
            for k in range(n + 1):
                t = k * h  # from the step count: no drift of the clock
                outputs[k] = fmu.getReal(self.output_vrs)
                if t_hold <= t + 1e-9 and t <= t_hold + scenario.jerk_window + 1e-9:
                    jerk.append(fmu.getRealOutputDerivatives([self.v_vr], [2])[0])
                if k < n:
                    fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            x_target = fmu.getReal([self.x_target_vr])[0]
        except Exception as e:
            self._discard()
            logged = "; ".join(self.messages)
            theta = np.abs(outputs[:, OUTPUTS.index("theta")])
            seen = float(np.nanmax(theta)) if not np.all(np.isnan(theta)) else math.nan
            raise RunError(f"{e}" + (f" {logged}" if logged else ""), seen) from None
        return Trajectory(np.arange(n + 1) * h, outputs, np.array(jerk), x_target, t_hold)

    def run(self, values: dict, scenario: Scenario) -> dict:
        try:
            return metrics(self.trajectory(values, scenario))
        except RunError as e:
            return failed(str(e), e.max_abs_theta)


# This process's extracted FMUs (by digest) and runners (by digest and thread). A Dask worker may run several
# threads; FMU instances share no state, but one instance serves one thread at a time.
_EXTRACTED: dict[str, str] = {}
_RUNNERS = threading.local()
_LOCK = threading.Lock()
_TEMP = Path(tempfile.mkdtemp(prefix="segway-study-"))
atexit.register(shutil.rmtree, _TEMP, True)


def written(package: Package, executable: bool = False) -> str:
    """The path of `package` as a file of this process's (written on first use, under its own name)."""
    with _LOCK:
        path = _TEMP / "files" / package.digest / package.name
        if not path.exists():
            path.parent.mkdir(parents=True, exist_ok=True)
            partial = path.with_name(path.name + ".partial")
            partial.write_bytes(package.data)
            if executable:
                partial.chmod(0o755)
            partial.replace(path)
        return str(path)


def runner_for(package: Package) -> SegwayRunner:
    with _LOCK:
        unzip_dir = _EXTRACTED.get(package.digest)
        if unzip_dir is None:
            archive = _TEMP / f"{package.digest}.fmu"
            archive.write_bytes(package.data)
            unzip_dir = extract(str(archive), unzipdir=str(_TEMP / package.digest))
            _EXTRACTED[package.digest] = unzip_dir
    runners = getattr(_RUNNERS, "by_digest", None)
    if runners is None:
        runners = _RUNNERS.by_digest = {}
    runner = runners.get(package.digest)
    if runner is None:
        runner = runners[package.digest] = SegwayRunner(unzip_dir)
    return runner


def run_batch(package: Package, scenario: Scenario, batch: list[tuple[int, dict]]) -> list[tuple[int, dict]]:
    """The fmpy engine's runs of `batch`, each (index, values to set), into (index, figures)."""
    runner = runner_for(package)
    return [(index, runner.run(values, scenario)) for index, values in batch]
