"""The FMUs as Model Exchange FMUs, driven by solvers no one here wrote: fmpy's CVode and Euler through
fmpy.simulate_fmu, and scipy's DOP853 calling fmi2GetDerivatives through fmpy's FMU2Model, against the independent
references of the other test files (the paper's pair of equations in scipy, docs/model.md's table) and against the
Co-Simulation FMUs."""

from __future__ import annotations

import math
from ctypes import c_double

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.fmi2 import FMU2Model
from scipy.integrate import solve_ivp

from conftest import FMU_DIR, fmu_path, model_description, report, unzipped
from test_plant import TILT, reference

STATE = ("x", "v", "theta", "omega")
T_HOLD = 3.0
# docs/model.md, "Reference figures" and its sample rows: (t, x, v, theta, omega, torque).
SAMPLE_ROWS = [
    (1.0, 1.734048839, 2.338117454, 0.2617993878, 0.0, 0.2770693405),
    (3.1, 6.839444977, 3.310935914, 0.2323499306, -0.4818299568, 1.294796391),
    (5.0, 12.16770279, 1.55896555, -0.1674409318, 0.0507843499, -0.4190516173),
    (10.0, 14.12609553, 0.07188075899, -0.004823444599, 0.001741277369, -0.01071871554),
]


def model(identifier: str, name: str) -> FMU2Model:
    """An instantiated Model Exchange instance of a packed FMU."""
    description = model_description(identifier)
    fmu = FMU2Model(guid=description.guid, unzipDirectory=unzipped(identifier), instanceName=name,
                    modelIdentifier=description.modelExchange.modelIdentifier)
    fmu.instantiate()
    return fmu


def vrs(identifier: str, *names: str) -> list[int]:
    by_name = {v.name: v.valueReference for v in model_description(identifier).modelVariables}
    return [by_name[n] for n in names]


def test_every_fmu_offers_both_interfaces_under_one_identifier():
    for identifier, states, indicators in (("SegwayPlant", 4, 2), ("SegwayController", 0, 2), ("Segway", 4, 2)):
        description = model_description(identifier)  # fmpy validates it against the FMI 2.0 schema
        assert description.modelExchange.modelIdentifier == description.coSimulation.modelIdentifier == identifier
        assert len(description.derivatives) == states
        assert description.numberOfEventIndicators == indicators


def segway_cs_trajectory(times):
    """The Co-Simulation Segway (exact switch; 1e-12 against an independent integration, tests/closed_loop.rs).
    It is this crate's own FMU: a comparison with it checks that the two interfaces agree, and is no independent
    reference; those are docs/model.md's table (test_segway_under_cvode_reproduces_the_reference_table) and the paper's
    pair of equations (test_plant_under_scipy_dop853_follows_the_paper_pair)."""
    result = simulate_fmu(str(fmu_path("Segway")), fmi_type="CoSimulation", stop_time=20.0, output_interval=0.01,
                          output=list(STATE) + ["torque"])
    index = [int(round(t / 0.01)) for t in times]
    return result[index]


def test_segway_under_cvode_reproduces_the_reference_table():
    result = simulate_fmu(str(fmu_path("Segway")), fmi_type="ModelExchange", solver="CVode", relative_tolerance=1e-10,
                          stop_time=20.0, output_interval=0.01, output=list(STATE) + ["torque", "x_target", "mode"])
    at = lambda t: result[np.argmin(np.abs(result["time"] - t))]
    worst = 0.0
    for t, *values in SAMPLE_ROWS:
        row = at(t)
        for name, want in zip(STATE + ("torque",), values):
            worst = max(worst, abs(row[name] - want) / max(abs(want), 1.0))
    for t, name, want in ((T_HOLD, "x", 6.544749), (T_HOLD, "v", 2.416747), (20.0, "x", 14.27733),
                          (20.0, "x_target", 14.27834)):
        worst = max(worst, abs(at(t)[name] - want) / max(abs(want), 1.0))
    assert at(20.0)["mode"] == 2
    # Against the Co-Simulation FMU at every output point after the release.
    times = [t for t in np.arange(3.1, 20.0, 0.1)]
    cs = segway_cs_trajectory(times)
    # fmpy records the event at t_hold twice (before and after): the row of a time is its last.
    me = result[[int(np.searchsorted(result["time"], t + 1e-9)) - 1 for t in times]]
    gap = max(float(np.max(np.abs(me[n] - cs[n]))) for n in STATE)
    report(f"Segway as ME under fmpy's CVode (rtol 1e-10): docs/model.md's table within {worst:.1e} relative (its "
           f"values have 7 to 10 digits); {gap:.1e} from the CS FMU over 3.1-20 s")
    assert worst <= 1e-5  # docs/model.md's digits
    assert gap <= 5e-8


def test_segway_under_euler_converges_at_first_order_to_the_co_simulation_segway():
    errors = []
    for h in (2e-3, 1e-3):
        # fmpy's Euler takes one step per output interval, whatever step_size says.
        result = simulate_fmu(str(fmu_path("Segway")), fmi_type="ModelExchange", solver="Euler", step_size=h,
                              stop_time=6.0, output_interval=h, output=list(STATE))
        cs = segway_cs_trajectory([6.0])[0]
        errors.append(max(abs(result[-1][n] - cs[n]) for n in STATE))
    ratio = errors[0] / errors[1]
    report(f"Segway as ME under fmpy's Euler: error at t = 6 s {errors[0]:.2e} (h = 2 ms), {errors[1]:.2e} "
           f"(h = 1 ms): ratio {ratio:.3f} (first order: 2)")
    assert 1.8 <= ratio <= 2.2


def set_states(fmu: FMU2Model, s) -> None:
    fmu.setContinuousStates((c_double * len(s))(*s), len(s))


def derivatives(fmu: FMU2Model, n: int) -> list[float]:
    dx = (c_double * n)()
    fmu.getDerivatives(dx, n)
    return list(dx)


def event_iteration(fmu: FMU2Model):
    """fmi2NewDiscreteStates until the FMU needs no more; returns (states changed, next time event or None)."""
    changed = False
    while True:
        needed, terminate, _, values_changed, time_defined, next_time = fmu.newDiscreteStates()
        assert not terminate
        changed |= values_changed
        if not needed:
            return changed, (next_time if time_defined else None)


@pytest.mark.parametrize("s0,torque,t_end", [
    ((0.0, 0.0, TILT, 0.0), 1.0, 1.0),             # the paper's Figure 2
    ((0.3, -1.2, 0.05, 0.4), -0.7, 2.0),
    ((1.0, 2.0, 1.2, 3.0), 0.5, 0.8),              # near the horizontal, turning fast
])
def test_plant_under_scipy_dop853_follows_the_paper_pair(s0, torque, t_end):
    plant = model("SegwayPlant", "plant")
    try:
        plant.setupExperiment(startTime=0.0)
        plant.enterInitializationMode()
        plant.setReal(vrs("SegwayPlant", *STATE), list(s0))
        plant.setReal(vrs("SegwayPlant", "torque"), [torque])
        plant.exitInitializationMode()
        assert event_iteration(plant) == (False, None)
        plant.enterContinuousTimeMode()

        def rhs(t, s):
            plant.setTime(t)
            set_states(plant, s)
            return derivatives(plant, 4)

        sol = solve_ivp(rhs, (0.0, t_end), list(s0), method="DOP853", rtol=1e-12, atol=1e-12)
        assert sol.success, sol.message
    finally:
        plant.terminate()
        plant.freeInstance()
    want = reference(s0, torque, t_end).y[:, -1]
    worst = float(np.max(np.abs(sol.y[:, -1] - want) / np.maximum(np.abs(want), 1.0)))
    report(f"SegwayPlant as ME under scipy DOP853 from {s0}, T = {torque}: {worst:.1e} from the paper pair at "
           f"t = {t_end}")
    # Ten times the measured 2.5e-15.
    assert worst <= 2.5e-14


def test_plant_and_controller_in_one_solver_agree_with_the_co_simulation_segway_without_sampling_error():
    """The two FMUs as Model Exchange in one loop written here: scipy's DOP853 integrates the plant, the
    controller's torque is evaluated at every derivative evaluation (direct feed-through), the release is the
    controller's time event, and the controller's hold reaches the plant in Event Mode."""
    plant, controller = model("SegwayPlant", "plant"), model("SegwayController", "controller")
    measured = vrs("SegwayController", *STATE)
    torque_in, hold_in = vrs("SegwayPlant", "torque"), vrs("SegwayPlant", "hold")
    torque_out, hold_out = vrs("SegwayController", "torque"), vrs("SegwayController", "hold")
    times = np.arange(0.0, 20.0 + 1e-9, 0.5)
    try:
        for fmu in (plant, controller):
            fmu.setupExperiment(startTime=0.0)
            fmu.enterInitializationMode()
        s = [0.0, 0.0, TILT, 0.0]
        controller.setReal(measured, s)
        plant.setBoolean(hold_in, controller.getBoolean(hold_out))
        plant.setReal(torque_in, controller.getReal(torque_out))
        for fmu in (plant, controller):
            fmu.exitInitializationMode()
        _, release = event_iteration(controller)
        plant.setBoolean(hold_in, controller.getBoolean(hold_out))
        event_iteration(plant)
        assert release == T_HOLD

        def rhs(t, x):
            for fmu in (plant, controller):
                fmu.setTime(t)
            set_states(plant, x)
            controller.setReal(measured, list(x))
            plant.setReal(torque_in, controller.getReal(torque_out))
            return derivatives(plant, 4)

        rows = []
        for start, end in ((0.0, release), (release, 20.0)):
            for fmu in (plant, controller):
                fmu.enterContinuousTimeMode()
            inside = times[(times >= start) & (times <= end)]
            sol = solve_ivp(rhs, (start, end), s, method="DOP853", rtol=1e-12, atol=1e-12, t_eval=inside)
            assert sol.success, sol.message
            rows += [(t, *sol.y[:, k]) for k, t in enumerate(sol.t) if not rows or t > rows[-1][0]]
            s = list(sol.y[:, -1])
            # The time event: both in Event Mode at the release, the controller latches its target from the
            # state there and lets go, and the plant is told.
            for fmu in (plant, controller):
                fmu.setTime(end)
            set_states(plant, s)
            controller.setReal(measured, s)
            for fmu in (plant, controller):
                fmu.enterEventMode()
            _, release = event_iteration(controller)
            plant.setBoolean(hold_in, controller.getBoolean(hold_out))
            assert event_iteration(plant) == (False, None)
        assert release is None and controller.getInteger(vrs("SegwayController", "mode")) == [2]
    finally:
        for fmu in (plant, controller):
            fmu.terminate()
            fmu.freeInstance()
    me = np.array(rows)
    cs = segway_cs_trajectory(me[:, 0])
    worst = max(float(np.max(np.abs(me[:, 1 + i] - cs[name]))) for i, name in enumerate(STATE))
    # The independent reference: the continuous closed loop integrated here (test_controller's plant equations and
    # gains designed with numpy, the switch exactly at t_hold), no code of the crate.
    independent = continuous_closed_loop(me[:, 0])
    apart = float(np.max(np.abs(me[:, 1:5] - independent)))
    # The same two FMUs in Co-Simulation at h = 10 ms: the controller samples, the torque is held.
    drift = cs_loop_drift(0.01)
    report(f"SegwayPlant + SegwayController as ME in one DOP853 loop over 20 s: {apart:.1e} from the continuous "
           f"closed loop integrated independently, {worst:.1e} from the Co-Simulation Segway FMU (the CS loop at "
           f"h = 10 ms: {drift:.1e} in x(20))")
    # Each held at ten times what is measured, so that a loss shows.
    assert apart <= 10 * INDEPENDENT_MEASURED and worst <= 1.5e-8


# What the loop above measured against the independent continuous closed loop (which is itself 4.7e-11 from the
# Co-Simulation Segway at these times).
INDEPENDENT_MEASURED = 1.4e-9


def continuous_closed_loop(times):
    """The states (x, v, theta, omega) of the continuous closed loop at `times`: test_controller's plant equations
    and numpy-designed gains, integrated by DOP853 at rtol 1e-13 with the switch exactly at t_hold."""
    from test_controller import K1, K2, THETA_I, V_REF, plant_rhs
    s = [0.0, 0.0, THETA_I, 0.0]
    held = solve_ivp(lambda _, y: plant_rhs(y, float(K1 @ (y - [0, V_REF, THETA_I, 0])), True), (0.0, T_HOLD), s,
                     method="DOP853", rtol=1e-13, atol=1e-14, dense_output=True)
    target = held.y[0, -1] + 3.2 * held.y[1, -1]
    free = solve_ivp(lambda _, y: plant_rhs(y, float(-K2 @ (y - [target, 0, 0, 0])), False), (T_HOLD, 20.0),
                     held.y[:, -1], method="DOP853", rtol=1e-13, atol=1e-14, dense_output=True)
    return np.array([held.sol(t) if t <= T_HOLD else free.sol(t) for t in times])


def cs_loop_drift(h: float) -> float:
    """|x(20)| of the two Co-Simulation FMUs wired by a fixed-step loop, less the continuous x(20)."""
    from conftest import Slave
    with Slave("SegwayPlant") as plant, Slave("SegwayController") as controller:
        plant.initialize()
        controller.initialize()
        for _ in range(int(round(20.0 / h))):
            controller.set(**dict(zip(STATE, plant.get(*STATE))))
            plant.set(torque=controller.get("torque"), hold=controller.get("hold"))
            controller.step(h)
            plant.step(h)
        x = plant.get("x")
    return abs(x - float(segway_cs_trajectory([20.0])[0]["x"]))


def checker_loop(h: float) -> tuple[np.ndarray, list[float], int]:
    """SegwayPlant's Model Exchange cross-check case run as the FMU Compliance Checker runs it: explicit Euler at
    the step h, the inputs of the tree's SegwayPlant_in.csv set in Continuous-Time Mode at every step (the Boolean
    hold too, between events), an event wherever fmi2CompletedIntegratorStep asks for one. Returns the state at
    the stop time, the reference's state there (SegwayPlant_ref.csv), and the number of step events."""
    from fmpy.cross_check.validate_vendor_repo import read_csv
    folder = next((FMU_DIR / "cross-check" / "fmus").glob("2.0/me/*/*/*/SegwayPlant"))
    inputs = read_csv(folder / "SegwayPlant_in.csv")
    ref = read_csv(folder / "SegwayPlant_ref.csv")
    stop = float(ref["time"][-1])
    torque_vr, hold_vr = vrs("SegwayPlant", "torque", "hold")
    fmu = model("SegwayPlant", f"checker-{h}")

    def set_inputs(t: float) -> None:
        # As the cross-check rules read the file: the Real interpolated, the Boolean the last row at or before t.
        last = np.nonzero(inputs["time"] <= t)[0][-1]
        fmu.setReal([torque_vr], [float(np.interp(t, inputs["time"], inputs["torque"]))])
        fmu.setBoolean([hold_vr], [bool(inputs["hold"][last])])

    try:
        fmu.setupExperiment(startTime=0.0, stopTime=stop)
        fmu.enterInitializationMode()
        set_inputs(0.0)
        fmu.exitInitializationMode()
        event_iteration(fmu)
        fmu.enterContinuousTimeMode()
        x = (c_double * 4)()
        fmu.getContinuousStates(x, 4)
        t, events = 0.0, 0
        while t < stop:
            dx = derivatives(fmu, 4)
            next_t = stop if t + h > stop - h / 1e16 else t + h
            step, t = next_t - t, next_t
            fmu.setTime(t)
            set_inputs(t)
            for i in range(4):
                x[i] += step * dx[i]
            fmu.setContinuousStates(x, 4)
            enter, terminate = fmu.completedIntegratorStep()
            assert not terminate
            if enter:
                events += 1
                fmu.enterEventMode()
                if event_iteration(fmu)[0]:
                    fmu.getContinuousStates(x, 4)
                fmu.enterContinuousTimeMode()
        want = [float(ref[n][-1]) for n in STATE]
        return np.array(list(x)), want, events
    finally:
        fmu.terminate()
        fmu.freeInstance()


def test_a_checkers_loop_that_sets_hold_between_events_follows_the_cross_check_reference_to_order_h():
    # FMI 2.0.4, 3.2.3: "Calling sequences not accepted by the state chart are not supported by the FMI. The
    # behavior of an FMU is undefined for such a calling sequence." The checker sets hold between events; the FMU
    # takes the release at 1.5 s at the step event it asks for right after the set (fmi2Warning), so the loop
    # follows the reference to within its own first-order error.
    errors = []
    for h in (1e-2, 1e-3):
        got, want, events = checker_loop(h)
        errors.append(float(np.max(np.abs(got - want))))
        assert events == 1, "one step event: the release"
        report(f"FMU Compliance Checker's ME loop (Euler, hold set between events) at h = {h}: x(2.5) = "
               f"{got[0]:.5f} against the reference {want[0]:.5f}, largest state error {errors[-1]:.2e}")
    # Euler's own error, first order: about 11 h (tests/conformance.rs measures it down to h = 1e-4); while the set
    # was ignored, x(2.5) was 3.7747, 0.2 off whatever the step.
    for h, error in zip((1e-2, 1e-3), errors):
        assert error <= 15 * h, errors


def test_a_restart_on_an_indicators_zero_and_a_step_past_the_stop_time_as_fmpy_sees_them():
    # (fmpy 0.3.32 reads no reinit attribute: tests/conformance.rs checks the descriptions, and fmpy's validation of
    # them, which passes, their schema.)
    from fmpy.fmi1 import FMICallException
    # 3.2.2: "The FMU must guarantee that at an event restart z_j != 0": the rod exactly horizontal at a restart.
    fmu = model("SegwayPlant", "restart")
    try:
        fmu.setupExperiment(startTime=0.0, stopTime=1.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        event_iteration(fmu)
        fmu.enterContinuousTimeMode()
        set_states(fmu, (0.0, 0.0, math.pi / 2, 0.0))
        fmu.enterEventMode()
        event_iteration(fmu)
        fmu.enterContinuousTimeMode()
        z = (c_double * 2)()
        fmu.getEventIndicators(z, 2)
        assert 0 < z[0] <= 1e-8 and abs(z[1] - math.pi) <= 1e-8, list(z)
        # 2.1.6: "if the environment tries to compute past stopTime the FMU has to return fmi2Error": a step
        # completed past it (fmi2SetTime alone may be a solver's look-ahead).
        fmu.setTime(1.5)
        with pytest.raises(FMICallException):
            fmu.completedIntegratorStep()
    finally:
        fmu.freeInstance()


def test_the_tolerance_the_readme_gives_for_model_exchange():
    """The README's Model Exchange snippet: the Segway under fmpy's CVode at fmpy's default relative tolerance (1e-5)
    and at 1e-10, against the Co-Simulation Segway, which is the continuous closed loop to about 1e-10 (an
    independent Runge-Kutta integration in tests/closed_loop.rs), at the snippet's settings."""
    fmu = str(fmu_path("Segway"))
    cs = simulate_fmu(fmu, stop_time=20.0, output_interval=0.01, output=["x"])
    errors = {}
    for tolerance in (None, 1e-10):
        me = simulate_fmu(fmu, fmi_type="ModelExchange", relative_tolerance=tolerance, stop_time=20.0,
                          output_interval=0.01, output=["x"])
        errors[tolerance] = abs(me["x"][-1] - cs["x"][-1])
    report(f"Segway as Model Exchange under fmpy's CVode, |x(20) - Co-Simulation's|: {errors[None]:.1e} m at fmpy's "
           f"default tolerance, {errors[1e-10]:.1e} m at relative_tolerance=1e-10")
    # Measured 3.8e-4 and 3.6e-9 (the README's figures): within ten times them either way, so that the README's
    # advice (the default is too loose, 1e-10 is tight) and its figures hold.
    assert 3.8e-5 <= errors[None] <= 3.8e-3, errors
    assert errors[1e-10] <= 3.6e-8, errors
