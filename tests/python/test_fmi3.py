"""The FMI 3.0 archives (target/fmu/fmi3/), driven by fmpy's FMI 3.0 masters (simulate_fmu, FMU3Slave,
FMU3Model): fmpy's FMI 3.0 validation, the same description as FMI 2.0's in the terms of FMI 3.0, the FMI 2.0
Co-Simulation trajectory to the same bits, docs/model.md's reference figures, the plant's open-loop reference (scipy's
DOP853, test_plant.py), Model Exchange under CVode, and the FMI 3.0 pitfalls (C bool, the logger that is not
variadic, enumerations as Int64, the native resource path)."""

from __future__ import annotations

import math
from ctypes import c_double, c_uint32
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, platform_tuple, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import (FMU3Model, FMU3Slave, fmi3ClockUpdateCallback, fmi3IntermediateUpdateCallback,
                       fmi3LockPreemptionCallback, fmi3LogMessageCallback, fmi3UnlockPreemptionCallback)
from fmpy.validation import validate_fmu

from conftest import FMU_DIR, PACK_HINT, fmu_path, model_description, probe, refused, report
from test_controller import REFERENCE_ROWS
from test_model_exchange import SAMPLE_ROWS
from test_plant import STATE, TILT, reference, relative_error

MODELS = ("SegwayPlant", "SegwayController", "Segway")
STEPS = (0.001, 0.01, 0.1)


def fmu3_path(identifier: str):
    path = FMU_DIR / "fmi3" / f"{identifier}.fmu"
    if not path.is_file():
        pytest.fail(f"{path} is missing: {PACK_HINT}", pytrace=False)
    return path


def description3(identifier: str):
    return read_model_description(str(fmu3_path(identifier)))


@pytest.mark.parametrize("identifier", MODELS)
def test_fmpy_validates_every_fmi3_fmu_with_no_problem(identifier):
    problems = validate_fmu(str(fmu3_path(identifier)))
    assert problems == [], "\n".join(problems)


# Every function of the FMI 3.0 API (fmi3Functions.h of the standard), in its order.
FMI3_FUNCTIONS = """
    GetVersion SetDebugLogging InstantiateModelExchange InstantiateCoSimulation InstantiateScheduledExecution
    FreeInstance EnterInitializationMode ExitInitializationMode EnterEventMode Terminate Reset
    GetFloat32 GetFloat64 GetInt8 GetUInt8 GetInt16 GetUInt16 GetInt32 GetUInt32 GetInt64 GetUInt64 GetBoolean
    GetString GetBinary GetClock SetFloat32 SetFloat64 SetInt8 SetUInt8 SetInt16 SetUInt16 SetInt32 SetUInt32
    SetInt64 SetUInt64 SetBoolean SetString SetBinary SetClock GetNumberOfVariableDependencies
    GetVariableDependencies GetFMUState SetFMUState FreeFMUState SerializedFMUStateSize SerializeFMUState
    DeserializeFMUState GetDirectionalDerivative GetAdjointDerivative EnterConfigurationMode ExitConfigurationMode
    GetIntervalDecimal GetIntervalFraction GetShiftDecimal GetShiftFraction SetIntervalDecimal SetIntervalFraction
    SetShiftDecimal SetShiftFraction EvaluateDiscreteStates UpdateDiscreteStates EnterContinuousTimeMode
    CompletedIntegratorStep SetTime SetContinuousStates GetContinuousStateDerivatives GetEventIndicators
    GetContinuousStates GetNominalsOfContinuousStates GetNumberOfEventIndicators GetNumberOfContinuousStates
    EnterStepMode GetOutputDerivatives DoStep ActivateModelPartition
""".split()


@pytest.mark.parametrize("identifier", MODELS)
def test_the_binary_exports_every_fmi3_function_beside_the_fmi2_ones(identifier):
    import ctypes
    binary = Path(extract(str(fmu3_path(identifier)))) / "binaries" / platform_tuple / f"{identifier}.so"
    library = ctypes.CDLL(str(binary))
    assert len(FMI3_FUNCTIONS) == 75
    missing = [f for f in FMI3_FUNCTIONS if not hasattr(library, f"fmi3{f}")]
    assert missing == [], missing
    assert hasattr(library, "fmi2DoStep") and hasattr(library, "fmi2Instantiate")
    library.fmi3GetVersion.restype = ctypes.c_char_p
    assert library.fmi3GetVersion() == b"3.0"


FMI3_TYPE = {"Real": "Float64", "Integer": "Int32", "Enumeration": "Enumeration", "Boolean": "Boolean"}


@pytest.mark.parametrize("identifier", MODELS)
def test_the_fmi3_description_is_the_fmi2_one_in_fmi3_terms(identifier):
    two, three = model_description(identifier), description3(identifier)
    assert three.fmiVersion == "3.0" and three.guid != two.guid, "its own instantiation token"
    assert three.coSimulation.modelIdentifier == three.modelExchange.modelIdentifier == identifier
    by_vr = {v.valueReference: v for v in three.modelVariables}
    for v in two.modelVariables:
        w = by_vr[v.valueReference]
        # FMI 3.0 declares a unit as Reference-FMUs do, through the variable's declaredType (a Float64Type), not with
        # a unit attribute of its own, which some importers' schemas do not know (fmi-schema, the fmi crate's).
        assert w.unit is None, v.name
        unit = w.declaredType.unit if w.type == "Float64" and w.declaredType is not None else None
        assert (w.name, w.causality, w.variability, w.initial, unit) == (v.name, v.causality, v.variability,
                                                                        v.initial, v.unit), v.name
        assert w.type == FMI3_TYPE[v.type], v.name
        assert w.start == v.start or str(w.start).lower() == str(v.start).lower(), v.name
    rows = len(two.modelVariables)
    time = by_vr[rows]
    assert (time.name, time.causality) == ("time", "independent")
    assert [u.variable.valueReference for u in three.eventIndicators] == [rows + 1 + k for k in range(two.numberOfEventIndicators)]

    def structure(unknowns):
        return {u.variable.valueReference: sorted(d.valueReference for d in u.dependencies or []) for u in unknowns}

    assert structure(three.outputs) == structure(two.outputs)
    assert structure(three.derivatives) == structure(two.derivatives)
    assert structure(three.initialUnknowns) == structure(two.initialUnknowns)
    for d3 in three.derivatives:
        state = d3.variable.derivative
        assert state is not None and state.valueReference in by_vr


def cs(path, h, **kwargs):
    return simulate_fmu(str(path), fmi_type="CoSimulation", stop_time=20.0, output_interval=h, **kwargs)


@pytest.mark.parametrize("h", STEPS)
def test_segway_cs_is_the_fmi2_trajectory_to_the_bit_and_meets_the_reference(h):
    two, three = cs(fmu_path("Segway"), h), cs(fmu3_path("Segway"), h)
    names = [n for n in two.dtype.names if n != "time"]
    assert set(names) <= set(three.dtype.names)
    assert np.array_equal(two["time"], three["time"])
    for n in names:
        assert np.ascontiguousarray(two[n]).tobytes() == np.ascontiguousarray(three[n]).tobytes(), f"{n} differs (h = {h})"
    worst = 0.0
    for t, want in REFERENCE_ROWS.items():
        row = three[int(round(t / h))]
        assert abs(row["time"] - t) < 1e-9
        for name, w in zip(STATE + ("torque",), want):
            worst = max(worst, abs(row[name] - w))
    report(f"FMI 3.0 Segway CS at h = {h}: the FMI 2.0 trajectory to the bit ({len(three)} rows, "
           f"{len(names)} outputs); max |diff| to docs/model.md's sample rows {worst:.1e}")
    # Ten times the measured 3.3e-9.
    assert worst < 3.3e-8


def test_plant_open_loop_step_meets_the_dop853_reference():
    t_end, interval = 1.0, 1e-3
    result = simulate_fmu(str(fmu3_path("SegwayPlant")), fmi_type="CoSimulation",
                          start_values={"torque": 1.0, "theta": TILT}, stop_time=t_end, output_interval=interval,
                          output=list(STATE))
    ref = reference([0.0, 0.0, TILT, 0.0], 1.0, t_end, t_eval=result["time"])
    got = np.array([result[name] for name in STATE])
    along = relative_error(got, ref.y)
    report(f"FMI 3.0 plant, Figure 2 open-loop step (h = 1e-3) vs DOP853: {along:.1e} relative along the run")
    # Ten times the measured 5.1e-12.
    assert along <= 5e-11


def test_segway_me_under_cvode_meets_the_reference_table():
    result = simulate_fmu(str(fmu3_path("Segway")), fmi_type="ModelExchange", solver="CVode",
                          relative_tolerance=1e-10, stop_time=20.0, output_interval=0.01,
                          output=list(STATE) + ["torque", "mode"])
    at = lambda t: result[np.argmin(np.abs(result["time"] - t))]
    worst = 0.0
    for t, *values in SAMPLE_ROWS:
        for name, want in zip(STATE + ("torque",), values):
            worst = max(worst, abs(at(t)[name] - want) / max(abs(want), 1.0))
    assert at(20.0)["mode"] == 2
    report(f"FMI 3.0 Segway ME under fmpy's CVode (rtol 1e-10): docs/model.md's table within {worst:.1e} relative")
    # Ten times the measured 8.4e-9.
    assert worst <= 8.4e-8


# --------------------------------------------------------------------------------------------------------------
# One instance through fmpy's FMU3Slave and FMU3Model
# --------------------------------------------------------------------------------------------------------------


class Instance:
    """An FMI 3.0 instance whose log messages are collected (category, status, message)."""

    def __init__(self, identifier, interface=FMU3Slave, logging=True, event_mode=False):
        path = fmu3_path(identifier)
        self.description = description3(identifier)
        self.vr = {v.name: v.valueReference for v in self.description.modelVariables}
        self.messages = []
        self.fmu = interface(guid=self.description.guid, unzipDirectory=extract(str(path)),
                             modelIdentifier=identifier, instanceName=identifier)

        def log(_env, status, category, message):
            self.messages.append((category.decode(), status, message.decode()))

        self.callback = log
        extra = dict(eventModeUsed=True) if event_mode else {}
        self.fmu.instantiate(loggingOn=logging, logMessage=log, **extra)

    def initialize(self, **start):
        for name, value in start.items():
            self.fmu.setFloat64([self.vr[name]], [value])
        self.fmu.enterInitializationMode(startTime=0.0)
        self.fmu.exitInitializationMode()

    def refused(self, call, *words, status="error", unread=None):
        """conftest's `refused` on this instance: the status, the message, nothing changed."""
        count = len(self.messages)
        refused(self, call, *words, status=status, unread=unread)
        return " ".join(self.texts(count))

    def texts(self, since=0):
        """The text of every message logged from the `since`-th on."""
        return [m for _, _, m in self.messages[since:]]

    def snapshot(self):
        """Every variable's value by type (the time among the Float64s), as the instance reads them now; None
        where it cannot be read (before initialization)."""
        by_type = {}
        for v in self.description.modelVariables:
            by_type.setdefault(v.type, []).append(v.valueReference)
        return probe(self, lambda: {
            "Float64": list(self.fmu.getFloat64(by_type.get("Float64", []))),
            "Int32": list(self.fmu.getInt32(by_type.get("Int32", []))),
            "Enumeration": list(self.fmu.getInt64(by_type.get("Enumeration", []))),
            "Boolean": list(self.fmu.getBoolean(by_type.get("Boolean", []))),
        })

    def close(self):
        self.fmu.freeInstance()


def test_instantiation_logs_the_native_resource_path_and_the_logger_is_not_variadic():
    plant = Instance("SegwayPlant")
    try:
        events = [m for c, _, m in plant.messages if c == "logEvents"]
        assert any("resources in " in m and m.rstrip(")").split("resources in ")[1].split(" ")[0].endswith("/")
                   for m in events), events
        # A '%' in a message reaches the master as it is: the logger is not printf-like.
        plant.refused(lambda: plant.fmu.setDebugLogging(True, ["%s%n%d"]), "'%s%n%d'")
        plant.fmu.reset()
        plant.initialize()
        plant.refused(lambda: plant.fmu.setFloat64([plant.vr["torque"]], [float("nan")]), "torque", "NaN")
        assert not any(m.startswith("fmi2") for _, _, m in plant.messages), "no FMI 2.0 name in an FMI 3.0 log"
    finally:
        plant.close()


def test_enumerations_are_int64_and_booleans_c_bool():
    plant = Instance("SegwayPlant")
    try:
        dynamics, hold, torque = plant.vr["dynamics"], plant.vr["hold"], plant.vr["torque"]
        plant.fmu.setInt64([dynamics], [2])
        plant.fmu.setBoolean([hold], [True])
        plant.fmu.enterInitializationMode()
        assert plant.fmu.getInt64([dynamics]) == [2]
        assert plant.fmu.getBoolean([hold]) == [True]
        plant.fmu.exitInitializationMode()
        plant.fmu.setBoolean([hold], [False])
        assert plant.fmu.getBoolean([hold]) == [False]
        # Each refusal below puts the instance in the error state; a reset brings it back.
        for call, words in (
            (lambda: plant.fmu.getInt32([dynamics], 1), ("Enumeration", "Int64")),
            (lambda: plant.fmu.setInt64([dynamics], [7]), ("dynamics", "out of range")),
            (lambda: plant.fmu.setInt64([dynamics], [2**40]), ("no item",)),
            (lambda: plant.fmu.getInt64([torque]), ("not an Enumeration",)),
        ):
            plant.fmu.reset()
            plant.fmu.enterInitializationMode()
            plant.refused(call, *words)
    finally:
        plant.close()


def test_bad_arguments_are_refused_with_a_message_and_change_nothing():
    plant = Instance("SegwayPlant")
    try:
        torque, x = plant.vr["torque"], plant.vr["x"]
        time = len(plant.description.modelVariables) - 1 - 2  # after the table's rows; the two indicators follow
        fmu = plant.fmu
        for call, words in (
            (lambda: fmu.getFloat64([10_000]), ("unknown value reference 10000",)),
            (lambda: fmu.setFloat64([time], [1.0]), ("independent variable 'time'",)),
            (lambda: fmu.setFloat64([time + 1], [1.0]), ("event_indicator_1",)),
            (lambda: fmu.setFloat64([torque], [float("nan")]), ("torque", "NaN")),
            (lambda: fmu.doStep(0.0, -0.1), ("step size", "-0.1")),
            (lambda: fmu.doStep(0.0, float("nan")), ("step size", "NaN")),
            (lambda: fmu.doStep(0.5, 0.1), ("communication point",)),
            (lambda: fmu.fmi3DoStep(fmu.component, 0.0, 0.1, False, None, None, None, None), ("the eventHandlingNeeded argument is NULL",)),
            (lambda: fmu.enterInitializationMode(), ("not allowed in Step Mode",)),
            (lambda: fmu.fmi3EnterConfigurationMode(fmu.component), ("structural parameters",)),
            (lambda: fmu.getFloat32([x]), ("no Float32 variable",)),
            (lambda: fmu.fmi3GetFloat64(fmu.component, None, 1, None, 1), ("valueReferences is NULL",)),
            (lambda: fmu.fmi3EnterContinuousTimeMode(fmu.component), ("Model Exchange function",)),
            (lambda: fmu.fmi3EnterEventMode(fmu.component), ("eventModeUsed = false",)),
        ):
            fmu.reset()
            plant.initialize(theta=TILT)
            fmu.doStep(0.0, 0.1)
            before = fmu.getFloat64([x, time])
            plant.refused(call, *words)
            # After an error only reading, restoring, reset and freeing are left; the values are as they were.
            assert fmu.getFloat64([x, time]) == before and before[1] == pytest.approx(0.1, abs=1e-15)
            plant.refused(lambda: fmu.doStep(0.1, 0.1), "not allowed in the error state")
    finally:
        plant.close()


def test_model_exchange_event_iteration_and_states():
    segway = Instance("Segway", interface=FMU3Model)
    try:
        segway.initialize()
        update = segway.fmu.updateDiscreteStates()
        next_event_defined, next_event = update[4], update[5]
        assert next_event_defined and next_event == pytest.approx(3.0)
        segway.fmu.enterContinuousTimeMode()
        n = 4
        x = (c_double * n)()
        segway.fmu.getContinuousStates(x, n)
        assert list(x) == pytest.approx([0.0, 0.0, math.pi / 12, 0.0])
        dx = (c_double * n)()
        segway.fmu.getContinuousStateDerivatives(dx, n)
        assert dx[0] == 0.0 and dx[2] == 0.0  # held: at rest, theta fixed
        segway.refused(lambda: segway.fmu.enterInitializationMode(), "not allowed in Continuous-Time Mode")
    finally:
        segway.close()


def test_intermediate_update_and_scheduled_execution_are_refused_with_a_message():
    description = description3("SegwayPlant")
    messages = []
    callback = fmi3LogMessageCallback(lambda _env, _status, _category, message: messages.append(message.decode()))
    fmu = FMU3Slave(guid=description.guid, unzipDirectory=extract(str(fmu3_path("SegwayPlant"))),
                    modelIdentifier="SegwayPlant", instanceName="plant")
    resources = b"/nowhere/resources/"
    args = (b"plant", description.guid.encode(), resources, False, True)
    no_update = fmi3IntermediateUpdateCallback()
    required = (c_uint32 * 1)(0)
    assert not fmu.fmi3InstantiateCoSimulation(*args, False, False, required, 1, None, callback, no_update)
    assert "providesIntermediateUpdate = false" in messages[-1]
    assert not fmu.fmi3InstantiateScheduledExecution(*args, None, callback, fmi3ClockUpdateCallback(),
                                                   fmi3LockPreemptionCallback(), fmi3UnlockPreemptionCallback())
    assert "Scheduled Execution" in messages[-1]
    assert not fmu.fmi3InstantiateCoSimulation(b"plant", model_description("SegwayPlant").guid.encode(), resources,
                                               False, True, False, False, None, 0, None, callback, no_update)
    assert "is not the token of any FMU" in messages[-1], "an FMI 2.0 GUID instantiates nothing through FMI 3.0"
    instance = fmu.fmi3InstantiateCoSimulation(*args, False, False, None, 0, None, callback, no_update)
    assert instance
    fmu.fmi3FreeInstance(instance)


# --------------------------------------------------------------------------------------------------------------
# Co-Simulation with Event Mode (eventModeUsed)
# --------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("h", (0.01, 0.1, 0.7))
def test_segway_reports_its_switch_as_an_event_and_otherwise_steps_as_without_event_mode(h):
    plain = cs(fmu3_path("Segway"), h)
    evented = cs(fmu3_path("Segway"), h, use_event_mode=True)
    # fmpy records the outputs once more after each Event Mode it enters: exactly one, at the first
    # communication point at or after t_hold = 3 s, where the mode is already 2.
    repeated = np.flatnonzero(evented["time"][1:] == evented["time"][:-1])
    first_after_hold = plain["time"][np.argmax(plain["time"] >= 3.0 - 1e-9)]
    assert len(repeated) == 1 and evented["time"][repeated[0]] == first_after_hold, evented["time"][repeated]
    assert evented["mode"][repeated[0] - 1] == 1 and evented["mode"][repeated[0]] == 2
    keep = np.ones(len(evented), bool)
    keep[repeated[0]] = False
    for n in plain.dtype.names:
        assert np.ascontiguousarray(plain[n]).tobytes() == np.ascontiguousarray(evented[keep][n]).tobytes(), n


def controller_loop(event_mode: bool, h: float = 0.05, t_end: float = 8.0):
    """SegwayPlant and SegwayController wired in a Co-Simulation loop written here; with `event_mode`, the
    controller is instantiated with eventModeUsed and each event it reports is handled in Event Mode, where its
    inputs are set from the plant at that instant. Returns the rows and the times of the events."""
    plant = Instance("SegwayPlant", logging=False)
    controller = Instance("SegwayController", logging=False, event_mode=event_mode)
    try:
        pv, cv = plant.vr, controller.vr
        states = [pv[n] for n in STATE]
        sensed = [cv[n] for n in STATE]
        plant.initialize(theta=math.pi / 12)
        controller.fmu.setFloat64(sensed, plant.fmu.getFloat64(states))
        controller.fmu.enterInitializationMode()
        controller.fmu.exitInitializationMode()
        if event_mode:
            controller.fmu.updateDiscreteStates()
            controller.fmu.enterStepMode()
        rows, events = [], []
        for k in range(round(t_end / h)):
            t = k * h
            controller.fmu.setFloat64(sensed, plant.fmu.getFloat64(states))
            torque = controller.fmu.getFloat64([cv["torque"]])
            hold = controller.fmu.getBoolean([cv["hold"]])
            plant.fmu.setFloat64([pv["torque"]], torque)
            plant.fmu.setBoolean([pv["hold"]], hold)
            rows.append(plant.fmu.getFloat64(states) + torque + controller.fmu.getFloat64([cv["x_target"]]))
            plant.fmu.doStep(t, h)
            event, terminate, early, last = controller.fmu.doStep(t, h)
            assert not terminate and not early and last == pytest.approx(t + h, abs=1e-12)
            if event:
                events.append(t + h)
                controller.fmu.enterEventMode()
                controller.fmu.setFloat64(sensed, plant.fmu.getFloat64(states))
                controller.fmu.updateDiscreteStates()
                controller.fmu.enterStepMode()
        return np.array(rows), events
    finally:
        plant.close()
        controller.close()


def test_the_controllers_release_is_an_event_handled_in_event_mode():
    plain, none = controller_loop(event_mode=False)
    evented, events = controller_loop(event_mode=True)
    assert none == []
    assert events == [pytest.approx(3.0, abs=1e-9)], events
    # The release handled in Event Mode latches the stop target from the inputs of that instant, as the
    # communication point does without Event Mode: the same loop, to the bit.
    assert evented.tobytes() == plain.tobytes()
    assert plain[-1][5] != plain[0][5], "x_target latched at the release"


def test_a_discarded_step_leaves_the_fmu_as_it_was_and_a_smaller_step_from_the_same_time_goes_on():
    # FMI 3.0.2, 2.2.4: fmi3Discard: "The call was not successful and the FMU is in the same state as before the
    # call." 4.2.1: "the function can return with fmi3Discard, if the FMU is in the same state as before the call,
    # i.e. the output argument values are undefined, but the computation may continue."
    def fresh():
        plant = Instance("SegwayPlant", logging=False)
        plant.initialize(torque=1e3)
        return plant

    plant, other = fresh(), fresh()
    try:
        outputs = [plant.vr[n] for n in STATE] + [plant.vr["time"]]
        before = plant.fmu.getFloat64(outputs)
        with pytest.raises(FMICallException) as refused:
            plant.fmu.doStep(0.0, 10.0)
        assert refused.value.status == 2, "fmi3Discard"
        assert plant.fmu.getFloat64(outputs) == before
        h = 10.0
        while True:
            h /= 2
            try:
                event, terminate, early, last = plant.fmu.doStep(0.0, h)
                break
            except FMICallException as discarded:
                assert discarded.status == 2 and plant.fmu.getFloat64(outputs) == before
        assert (event, terminate, early, last) == (False, False, False, h)
        other.fmu.doStep(0.0, h)
        after = plant.fmu.getFloat64(outputs)
        assert after == other.fmu.getFloat64(outputs), "the retry ends where a fresh instance's step ends"
        report(f"FMI 3.0 plant, torque 1e3 N.m: fmi3DoStep(0, 10) discarded with every output as before; the retry "
               f"with h = {h} ends at theta = {after[2]:.4f} rad, the bits of a fresh instance's step")
    finally:
        plant.close()
        other.close()


def test_logging_off_calls_no_callback_and_a_parameter_set_in_continuous_time_mode_is_an_error():
    # FMI 3.0.2, 2.3.1: "If loggingOn = fmi3False, then any logging is disabled and the logMessage callback function
    # must not be called by the FMU." 2.2.4: "When detecting illegal arguments or a function call not allowed in the
    # current state according to the respective state machine, the FMU must return fmi3Error."
    plant = Instance("SegwayPlant", interface=FMU3Model, logging=False)
    try:
        plant.initialize()
        plant.fmu.updateDiscreteStates()
        plant.fmu.enterContinuousTimeMode()
        hold, rod_mass = plant.vr["hold"], plant.vr["rod_mass"]
        plant.fmu.setBoolean([hold], [False])  # the value in force: fmpy sets every input at every evaluation
        plant.fmu.setBoolean([hold], [True])  # the documented leniency: fmi3Warning, taken at the next event
        assert plant.fmu.getBoolean([hold]) == [False], "fixed until the event"
        with pytest.raises(FMICallException) as refused:
            plant.fmu.setFloat64([rod_mass], [3.0])
        assert refused.value.status == 3 and plant.fmu.getFloat64([rod_mass]) == [2.0]
        assert plant.messages == [], "nothing logged, not the warning, not even the error"
        plant.fmu.setDebugLogging(True, ["logStatusError"])
        with pytest.raises(FMICallException):
            plant.fmu.setFloat64([rod_mass], [3.0])
        # (the instance is in the error state now, which the message says)
        assert [c for c, _, _ in plant.messages] == ["logStatusError"] and "error state" in plant.messages[0][2]
    finally:
        plant.close()


HOLD_RELEASED_AT_1S = np.array([(0.0, 1.0, True), (1.0, 1.0, True), (1.0, 1.0, False), (2.0, 1.0, False)],
                               dtype=[("time", float), ("torque", float), ("hold", bool)])


def test_fmpys_model_exchange_sets_a_changed_hold_in_continuous_time_mode_which_both_standards_take_at_the_event():
    """docs/fmi3.md, "fmpy's Model Exchange and a changing Boolean input": fmpy 0.3.32's CVode loop applies every input
    (discrete ones too) at each evaluation of the event indicators, so while it closes in on the release at 1 s it
    sets hold = false in Continuous-Time Mode, which FMI 3.0 forbids (3.2: "All discrete-time variables are
    fixed"). The plant of either standard keeps hold fixed, takes the change at the next event and warns (the
    documented leniency), so fmpy's Model Exchange run of either ends where Co-Simulation ends; and either
    standard's Co-Simulation plant takes the input signals to the same bits."""
    me = {standard: simulate_fmu(str(path), fmi_type="ModelExchange", relative_tolerance=1e-10,
                                 input=HOLD_RELEASED_AT_1S, stop_time=2.0, output_interval=0.01, output=["x", "theta"])
          for standard, path in (("FMI 3.0", fmu3_path("SegwayPlant")), ("FMI 2.0", fmu_path("SegwayPlant")))}
    fmi3_cs, fmi2_cs = (simulate_fmu(str(path), input=HOLD_RELEASED_AT_1S, stop_time=2.0, output_interval=0.01,
                                     output=["x", "theta"]) for path in (fmu3_path("SegwayPlant"), fmu_path("SegwayPlant")))
    assert fmi3_cs["x"].tobytes() == fmi2_cs["x"].tobytes() and fmi3_cs["theta"].tobytes() == fmi2_cs["theta"].tobytes()
    # Let go from the still rod at pi/12 under 1 N.m: one second later theta is the paper's Figure 2 value at 1 s.
    assert abs(fmi3_cs["theta"][-1] - (-0.6582)) < 5e-5
    gaps = {standard: max(abs(r["x"][-1] - fmi2_cs["x"][-1]), abs(r["theta"][-1] - fmi2_cs["theta"][-1]))
            for standard, r in me.items()}
    # Held for the first second in both: theta stays at pi/12 until the release.
    for standard, r in me.items():
        assert abs(r["theta"][50] - math.pi / 12) < 1e-9, (standard, r["theta"][50])
    report("SegwayPlant, hold released at 1 s under 1 N.m, Model Exchange under fmpy (rtol 1e-10) against "
           "Co-Simulation at t = 2 s: " + ", ".join(f"{standard} {gap:.1e}" for standard, gap in gaps.items()))
    gap = max(gaps.values())
    # Measured 1.0e-8 (the release taken at the event fmpy's CVode reaches): ten times that.
    assert gap <= 1e-7, gap
