"""Shared fixtures and helpers of the fmpy tests.

The FMUs under test are the packed archives in target/fmu/, which scripts/test.sh writes before pytest runs
(`cargo run --release`). Every test fails with a clear message when they are missing.

Helpers for test files (import them with `from conftest import ...`):

- `fmu_path(identifier)`: the packed .fmu of a model; `packed_fmus()`: all of them.
- `model_description(identifier)`: its description, as fmpy reads it (cached).
- `unzipped(identifier)`: the folder it was extracted to, once per session.
- `Slave(identifier, ...)`: one instance through fmpy's FMU2Slave, whose log messages are collected in
  `slave.messages` and the statuses its stepFinished callback received in `slave.steps_finished`; `slave.set(name=value)`, `slave.get("x", "v")`, `slave.initialize()`, `slave.step(h)`.
- `refused(instance, call, *words, status="error", unread=None)`: assert that an FMI call fails with the status
  the standard gives it, logs a message naming the problem, and leaves every variable and the time as they
  were (both read before and after, unless `unread` says why none can be).
- `report(text)`: a measured figure, printed in a "measured figures" section at the end of the run.

Logging: fmpy formats the FMU's printf-like messages through one process-wide native proxy that forwards to one
Python callback. The callback below is registered once and routes each message to its instance by the
`componentEnvironment` pointer. Do not pass `logger=` to `fmpy.simulate_fmu` in these tests: fmpy would re-point
the proxy at a callback that is freed when the call returns. Create a `Slave` instead.
"""

from __future__ import annotations

import itertools
import shutil
import tempfile
from ctypes import byref, c_void_p
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Callable

import pytest
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2StepFinishedTYPE,
    printLogMessage,
)
from fmpy.logging import addLoggerProxy

# fmi2StatusKind fmi2LastSuccessfulTime, from the standard's header.
LAST_SUCCESSFUL_TIME = 2

REPO_ROOT = Path(__file__).resolve().parents[2]
FMU_DIR = REPO_ROOT / "target" / "fmu"
PACK_HINT = "run `bash scripts/test.sh`, or pack them with `cargo build --release && cargo run --release`"

# fmi2Status
OK, WARNING, DISCARD, ERROR, FATAL = range(5)


def packed_fmus() -> list[Path]:
    """Every packed .fmu in target/fmu/, sorted by name; fails the test if there is none."""
    fmus = sorted(FMU_DIR.glob("*.fmu"))
    if not fmus:
        pytest.fail(f"no packed FMU in {FMU_DIR}: {PACK_HINT}", pytrace=False)
    return fmus


def fmu_path(identifier: str) -> Path:
    """The packed .fmu of the model `identifier`; fails the test with a clear message if it is missing."""
    path = FMU_DIR / f"{identifier}.fmu"
    if not path.is_file():
        present = ", ".join(p.stem for p in sorted(FMU_DIR.glob("*.fmu"))) or "none"
        pytest.fail(f"{path} is missing (packed FMUs: {present}): {PACK_HINT}", pytrace=False)
    return path


@lru_cache(maxsize=None)
def model_description(identifier: str):
    return read_model_description(str(fmu_path(identifier)))


_EXTRACTED = Path(tempfile.mkdtemp(prefix="segway-fmu-tests-"))


@lru_cache(maxsize=None)
def unzipped(identifier: str) -> str:
    """The folder the FMU was extracted to (once per session; removed when the session ends)."""
    return extract(str(fmu_path(identifier)), unzipdir=str(_EXTRACTED / identifier))


_FIGURES: list[str] = []


def report(text: str):
    """Keep a measured figure (an accuracy, a count) to print at the end of the run; never asserted on."""
    _FIGURES.append(text)


def pytest_terminal_summary(terminalreporter):
    if _FIGURES:
        terminalreporter.section("measured figures")
        for line in _FIGURES:
            terminalreporter.write_line(line)


@pytest.fixture(scope="session", autouse=True)
def fmu_dir():
    """target/fmu/ with at least one packed FMU; removes the extracted copies at the end of the session."""
    packed_fmus()
    yield FMU_DIR
    shutil.rmtree(_EXTRACTED, ignore_errors=True)


@dataclass(frozen=True)
class LogMessage:
    instance: str
    status: int
    category: str
    message: str

    def __str__(self) -> str:
        return f"[{self.instance}|{self.category}|status {self.status}] {self.message}"


# componentEnvironment value -> the message list of the instance that was given it.
_ROUTES: dict[int, list[LogMessage]] = {}
# componentEnvironment value -> the statuses stepFinished received for that instance.
_STEP_ROUTES: dict[int, list[int]] = {}
_environments = itertools.count(1)


def _route(environment, instance_name, status, category, message):
    messages = _ROUTES.get(environment or 0)
    if messages is None:
        # An instance made elsewhere (fmpy's default callbacks): print, as fmpy would.
        printLogMessage(environment, instance_name, status, category, message)
        return
    decode = lambda b: b.decode("utf-8", "replace") if b is not None else ""
    messages.append(LogMessage(decode(instance_name), status, decode(category), decode(message)))


# Kept alive for the life of the process: the native proxy holds a pointer to it.
_ROUTER = fmi2CallbackLoggerTYPE(_route)


def _route_step_finished(environment, status):
    _STEP_ROUTES.setdefault(environment or 0, []).append(status)


_STEP_FINISHED = fmi2StepFinishedTYPE(_route_step_finished)


def _callbacks(environment: int) -> fmi2CallbackFunctions:
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = _ROUTER
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    callbacks.stepFinished = _STEP_FINISHED
    callbacks.componentEnvironment = c_void_p(environment)
    # Points the process-wide proxy at the router (again: someone may have re-pointed it) and puts the proxy,
    # which formats the variadic arguments, in the struct.
    addLoggerProxy(byref(callbacks))
    return callbacks


class InstantiationError(Exception):
    """fmi2Instantiate returned NULL; `messages` holds what the FMU logged."""

    def __init__(self, messages: list[LogMessage]):
        super().__init__("fmi2Instantiate returned NULL: " + "; ".join(m.message for m in messages))
        self.messages = messages


class Slave:
    """One co-simulation instance of a packed FMU through fmpy's FMU2Slave; every message it logs is collected.

    `guid` overrides the description's GUID (to test refusals); `logging_on` is fmi2Instantiate's loggingOn.
    Raises InstantiationError if fmi2Instantiate returns NULL. Use it as a context manager, or call close().
    """

    def __init__(self, identifier: str, *, guid: str | None = None, instance_name: str | None = None,
                 logging_on: bool = False):
        self.identifier = identifier
        self.description = model_description(identifier)
        self.variables = {v.name: v for v in self.description.modelVariables}
        self.vr = {name: v.valueReference for name, v in self.variables.items()}
        self.messages: list[LogMessage] = []
        self.time = 0.0
        environment = next(_environments)
        _ROUTES[environment] = self.messages
        self.steps_finished: list[int] = []
        _STEP_ROUTES[environment] = self.steps_finished
        self._callbacks = _callbacks(environment)
        self.fmu = FMU2Slave(
            guid=self.description.guid if guid is None else guid,
            unzipDirectory=unzipped(identifier),
            modelIdentifier=self.description.coSimulation.modelIdentifier,
            instanceName=instance_name or f"{identifier}_{environment}",
        )
        try:
            self.fmu.instantiate(callbacks=self._callbacks, loggingOn=logging_on)
        except Exception:
            self.fmu.freeLibrary()
            raise InstantiationError(self.messages) from None
        self._open = True

    def __enter__(self) -> "Slave":
        return self

    def __exit__(self, *_):
        self.close()

    def close(self):
        """Terminate (if the state allows it) and free the instance and its library handle."""
        if self._open:
            self._open = False
            try:
                self.fmu.terminate()
            except FMICallException:
                pass
            self.fmu.freeInstance()

    def set(self, **values):
        """Set variables by name, each with the setter of its type (Real, Integer/Enumeration, Boolean)."""
        for name, value in values.items():
            vr = [self.vr[name]]
            kind = self.variables[name].type
            if kind == "Real":
                self.fmu.setReal(vr, [float(value)])
            elif kind in ("Integer", "Enumeration"):
                self.fmu.setInteger(vr, [int(value)])
            elif kind == "Boolean":
                self.fmu.setBoolean(vr, [bool(value)])
            else:
                raise TypeError(f"{name}: variables of type {kind} are not supported by this helper")

    def get(self, *names):
        """The values of the named variables (one value for one name, else a list)."""
        values = []
        for name in names:
            vr = [self.vr[name]]
            kind = self.variables[name].type
            if kind == "Real":
                values += self.fmu.getReal(vr)
            elif kind in ("Integer", "Enumeration"):
                values += self.fmu.getInteger(vr)
            else:
                values += [bool(b) for b in self.fmu.getBoolean(vr)]
        return values[0] if len(values) == 1 else values

    def initialize(self, start_time: float = 0.0, stop_time: float | None = None, tolerance: float | None = None,
                   **start_values):
        """setupExperiment, the given start values, enter and exit initialization mode."""
        self.fmu.setupExperiment(tolerance=tolerance, startTime=start_time, stopTime=stop_time)
        self.set(**start_values)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.time = start_time

    def step(self, h: float):
        """One fmi2DoStep from the current communication point; the point advances by float addition, as
        masters do."""
        self.fmu.doStep(currentCommunicationPoint=self.time, communicationStepSize=h)
        self.time += h

    def log_text(self) -> str:
        return "\n".join(str(m) for m in self.messages)

    def texts(self, since: int = 0) -> list[str]:
        """The text of every message logged from the `since`-th on."""
        return [m.message for m in self.messages[since:]]

    def snapshot(self) -> dict[str, list] | None:
        """Every variable's value by type, and the last successful time where the instance tells it, as it reads
        them now; None where it cannot be read (before initialization)."""
        by_type: dict[str, list[int]] = {}
        for v in self.description.modelVariables:
            by_type.setdefault("Integer" if v.type == "Enumeration" else v.type, []).append(v.valueReference)
        values = probe(self, lambda: {
            "Real": list(self.fmu.getReal(by_type.get("Real", []))),
            "Integer": list(self.fmu.getInteger(by_type.get("Integer", []))),
            "Boolean": list(self.fmu.getBoolean(by_type.get("Boolean", []))),
        })
        time = probe(self, lambda: self.fmu.getRealStatus(LAST_SUCCESSFUL_TIME))
        if values is not None and time is not None:
            values["time"] = [time]
        return values


def probe(instance, read):
    """`read()` on an instance that may refuse it (a read before initialization): read in Initialization Mode
    entered for it where the instance was not yet there, None where that fails too; the FMU state taken first is
    restored after a refusal (which would have put the instance in the error state) and after the detour; what
    the probe logged is dropped. `instance` has `fmu` (fmpy's FMU2Slave or FMU3Slave) and `messages`."""
    fmu = instance.fmu
    get, put, free = ((fmu.getFMUstate, fmu.setFMUstate, fmu.freeFMUstate) if hasattr(fmu, "getFMUstate")
                      else (fmu.getFMUState, fmu.setFMUState, fmu.freeFMUState))
    count = len(instance.messages)
    state = get()
    try:
        try:
            return read()
        except FMICallException:
            put(state)
        # Before initialization the standards let no value be read (FMI 2.0, 4.2.4; FMI 3.0, 2.3.2): read them
        # in the Initialization Mode entered from here, which changes no variable, and go back.
        try:
            fmu.enterInitializationMode()
            return read()
        except FMICallException:
            return None
        finally:
            put(state)
    finally:
        free(state)
        del instance.messages[count:]


def _same(a, b) -> bool:
    """Equal value lists, a NaN equal to a NaN."""
    return len(a) == len(b) and all(x == y or (x != x and y != y) for x, y in zip(a, b))


def refused(instance, call: Callable[[], object], *words: str, status: str = "error",
            unread: str | None = None) -> FMICallException:
    """Assert that `call()` fails through fmpy with an exception of the status `status` ("error" or "discard", as
    the standard says for the call), that a message logged during the call contains every one of `words`
    (case-insensitive), and that nothing the call could have touched changed: every variable the instance can
    read, and its time, read as before (`instance.snapshot()`; before initialization, in an Initialization Mode
    entered for the reading, see `probe`). Both snapshots must be taken: where none can be, the caller says why
    in `unread` and nothing is compared. The one value not compared otherwise is an FMI 2.0 Co-Simulation
    instance's time after an error: fmi2GetRealStatus is not allowed in the error state (FMI 2.0, 4.2.4's
    table) and nothing else tells it (the refusal check of the Rust tests, tests/common, compares the time field
    of the FMU state there). A discarded FMI 2.0 step keeps the part of the step it computed (FMI 2.0, 4.2.2), so
    only there the values may differ. `instance` is a `Slave` or an FMI 3.0 `Instance` (test_fmi3.py). Returns
    the exception."""
    want = {"error": 3, "discard": 2}[status]
    before = instance.snapshot()
    count = len(instance.messages)
    with pytest.raises(FMICallException) as failure:
        call()
    new = instance.texts(count)
    assert failure.value.status == want, f"{failure.value}: status {failure.value.status}, expected {status}; {new}"
    assert new, f"{failure.value}: the FMU logged nothing"
    wanted = [w.lower() for w in words]
    assert any(all(w in m.lower() for w in wanted) for m in new), (
        f"{failure.value}: no message names {words}; the FMU logged:\n" + "\n".join(new)
    )
    after = instance.snapshot()
    partial_step = status == "discard" and isinstance(instance, Slave) and "doStep" in str(failure.value)
    if unread is not None or partial_step:
        return failure.value
    assert before is not None and after is not None, (
        f"{failure.value}: nothing to compare (before: {before is not None}, after: {after is not None}); "
        "a call where no value can be read says why in `unread`")
    missing = set(before) ^ set(after)
    # The time after an FMI 2.0 error, and nothing else, may be missing (see above).
    assert missing <= {"time"} and ("time" not in missing or (status == "error" and "time" in before)), (
        f"{failure.value}: read before but not after, or after but not before: {missing}")
    changed = [name for name in before if name in after and not _same(before[name], after[name])]
    assert not changed, f"{failure.value}: the refused call changed {changed}: {[(before[n], after.get(n)) for n in changed]}"
    return failure.value
