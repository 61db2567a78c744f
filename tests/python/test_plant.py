"""SegwayPlant.fmu through fmpy: validation, the paper's Figure 2 open-loop step, the step accuracy of fmi2DoStep,
the rider's hold, the linear and small-angle variants, bad calls, and many instances in one process.

The references are written here from docs/model.md, independently of the Rust code: the paper's pair of equations
solved for the accelerations at every evaluation (numpy), integrated by scipy's DOP853 at rtol = atol = 1e-12,
and the matrix exponential for the linear state space.
"""

from __future__ import annotations

import math
import re

import fmpy
from fmpy.validation import validate_fmu
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from conftest import InstantiationError, Slave, fmu_path, packed_fmus, refused, report

PLANT = "SegwayPlant"
TILT = math.pi / 12
STATE = ("x", "v", "theta", "omega")
DEFAULTS = dict(wheel_mass=3.5, rod_mass=2.0, wheel_radius=0.05, wheel_inertia=0.004375, rod_inertia=0.02667,
                rod_length=2.0, gravity=9.81, torque_ratio=6.0)
NONLINEAR, LINEAR, SMALL_ANGLE = 1, 2, 3

# The accuracy promised for one fmi2DoStep (issue 2): 1e-9 relative plus 1e-12 absolute.
STEP_RTOL, STEP_ATOL = 1e-9, 1e-12


# --------------------------------------------------------------------------------------------------------------
# Independent references (docs/model.md)
# --------------------------------------------------------------------------------------------------------------

def coefficients(p=DEFAULTS):
    M, m, R = p["wheel_mass"], p["rod_mass"], p["wheel_radius"]
    Iw, Ir, l, g = p["wheel_inertia"], p["rod_inertia"], p["rod_length"], p["gravity"]
    return dict(k1=(M + m) * R + Iw / R, k2=m * l * R, k3=m * l, k4=Ir + m * l * l, k5=m * g * l, k6=M * l * R,
                K=p["torque_ratio"])


def paper_pair_rhs(T, p=DEFAULTS, small_angle=False):
    """s' for the paper's pair  k1 x'' + k2 C th'' = T + k6 S w^2,  k3 C x'' + k4 th'' = k5 S - K T,
    solved for (x'', th'') as a 2x2 linear system at every evaluation. small_angle: S -> th, C -> 1 (the
    th*w^2 terms kept)."""
    c = coefficients(p)

    def rhs(_t, s):
        _x, v, th, w = s
        S, C = (th, 1.0) if small_angle else (math.sin(th), math.cos(th))
        lhs = np.array([[c["k1"], c["k2"] * C], [c["k3"] * C, c["k4"]]])
        acc = np.linalg.solve(lhs, [T + c["k6"] * S * w * w, c["k5"] * S - c["K"] * T])
        return [v, acc[0], w, acc[1]]

    return rhs


def _held_acc(c, S, C, T):
    """v' with the rod held (docs/model.md: the nonlinear v' at fixed theta, omega = 0)."""
    D = c["k1"] * c["k4"] - c["k2"] * c["k3"] * C * C
    return ((c["k4"] + c["K"] * c["k2"] * C) * T - c["k2"] * c["k5"] * S * C) / D


def reference(s0, T, t_end, p=DEFAULTS, small_angle=False, t_eval=None):
    sol = solve_ivp(paper_pair_rhs(T, p, small_angle), (0.0, t_end), list(s0), method="DOP853",
                    rtol=1e-12, atol=1e-12, t_eval=t_eval)
    assert sol.success, sol.message
    return sol


def linear_matrices(p=DEFAULTS):
    c = coefficients(p)
    delta = c["k1"] * c["k4"] - c["k2"] * c["k3"]
    A = np.zeros((4, 4))
    A[0, 1] = A[2, 3] = 1.0
    A[1, 2] = -c["k2"] * c["k5"] / delta
    A[3, 2] = c["k1"] * c["k5"] / delta
    B = np.array([0.0, (c["K"] * c["k2"] + c["k4"]) / delta, 0.0, -(c["K"] * c["k1"] + c["k3"]) / delta])
    return A, B


def linear_exact(s0, T, t):
    """s(t) = e^{At} s0 + (integral_0^t e^{A tau} d tau) B T, from the exponential of the augmented matrix."""
    A, B = linear_matrices()
    aug = np.zeros((5, 5))
    aug[:4, :4] = A
    aug[:4, 4] = B * T
    return (expm(aug * t) @ np.append(s0, 1.0))[:4]


def bar_ratio(got, want):
    """Worst |got - want| / (STEP_RTOL |want| + STEP_ATOL) over the components: <= 1 meets the bar."""
    got, want = np.asarray(got), np.asarray(want)
    return float(np.max(np.abs(got - want) / (STEP_RTOL * np.abs(want) + STEP_ATOL)))


def relative_error(got, want, floor=1.0):
    got, want = np.asarray(got), np.asarray(want)
    return float(np.max(np.abs(got - want) / np.maximum(np.abs(want), floor)))


def test_reference_linear_matrices_are_model_md():
    # A check of this file's formulas against docs/model.md's printed values (and the sign of the paper's typo).
    A, B = linear_matrices()
    assert A[1, 2] == pytest.approx(-3.720016830, abs=1e-9)
    assert A[3, 2] == pytest.approx(6.742530504, abs=1e-9)
    assert B[1] == pytest.approx(4.373517798, abs=1e-9)
    assert B[3] == pytest.approx(-2.927001010, abs=1e-9)


# --------------------------------------------------------------------------------------------------------------
# fmpy: validation and simulate_fmu
# --------------------------------------------------------------------------------------------------------------

def test_every_packed_fmu_validates():
    for path in packed_fmus():
        problems = validate_fmu(str(path))
        assert problems == [], f"{path.name}: " + "\n".join(problems)


def test_figure_2_open_loop_step_through_simulate_fmu():
    t_end, interval = 1.0, 1e-3
    result = fmpy.simulate_fmu(str(fmu_path(PLANT)), start_values={"torque": 1.0, "theta": TILT}, stop_time=t_end,
                               output_interval=interval, output=list(STATE))
    times = result["time"]
    assert times[0] == 0.0 and times[-1] == pytest.approx(t_end, abs=1e-12)
    assert len(times) == round(t_end / interval) + 1, "one row per communication step of output_interval"
    final = [result[name][-1] for name in STATE]
    # docs/model.md, "Open-loop step (paper Figure 2)", to the printed digits.
    assert [round(value, 4) for value in final] == [1.8473, 3.6751, -0.6582, -2.4942]

    ref = reference([0.0, 0.0, TILT, 0.0], 1.0, t_end, t_eval=times)
    got = np.array([result[name] for name in STATE])
    error = np.max(np.abs(got - ref.y) / np.maximum(np.abs(ref.y), 1e-300), axis=1)
    worst = float(np.max(np.abs(got - ref.y) / (1e-8 * np.abs(ref.y) + 1e-12)))
    along = relative_error(got, ref.y)
    at_end = max(abs(g - r) / abs(r) for g, r in zip(final, ref.y[:, -1]))
    report(f"Figure 2 via simulate_fmu (h = 1e-3) vs DOP853: worst |error|/max(|ref|, 1) along the run "
           f"{along:.1e}; relative errors at t = 1 s " + ", ".join(
               f"{n} {abs(g - r) / abs(r):.1e}" for n, g, r in zip(STATE, final, ref.y[:, -1])))
    assert worst <= 1.0, f"relative errors per variable {error}"
    # The figures of docs/accuracy.md, measured 5.1e-12 along the run and 1.3e-12 at t = 1 s: ten times them.
    assert along <= 5.1e-11 and at_end <= 1.3e-11, (along, at_end)


# --------------------------------------------------------------------------------------------------------------
# fmi2DoStep accuracy
# --------------------------------------------------------------------------------------------------------------

STEP_SIZES = [1e-4, 1e-3, 1e-2, 0.1, 0.5, 1.0]
# (initial state, held torque): the paper's tilt under the Figure 2 torque, a state in motion with a negative
# torque, an almost upright rod without torque, a rod near the horizontal turning fast.
STEP_CASES = [
    ([0.0, 0.0, TILT, 0.0], 1.0),
    ([1.0, 2.0, -0.3, 1.5], -2.0),
    ([0.0, 0.0, 0.05, 0.0], 0.0),
    ([-3.0, -1.0, 1.2, -2.0], 0.5),
]


def test_one_step_of_any_size_meets_the_accuracy_bar():
    worst = (0.0, None)
    worst_relative = 0.0
    for s0, T in STEP_CASES:
        for h in STEP_SIZES:
            with Slave(PLANT) as plant:
                plant.initialize(torque=T, **dict(zip(STATE, s0)))
                plant.step(h)
                got = plant.get(*STATE)
            want = reference(s0, T, h).y[:, -1]
            ratio = bar_ratio(got, want)
            worst_relative = max(worst_relative, relative_error(got, want, floor=1e-3))
            if ratio > worst[0]:
                worst = (ratio, (s0, T, h))
            assert ratio <= 1.0, (f"s0 = {s0}, T = {T}, h = {h}: {got} vs reference {want}, "
                                  f"{ratio:.2f} times the bar of {STEP_RTOL} relative + {STEP_ATOL} absolute")
    report(f"one fmi2DoStep, h = 1e-4 .. 1 s, 4 states: worst error {worst[0]:.3f} of the bar "
           f"(1e-9 rel + 1e-12 abs) at s0, T, h = {worst[1]}; worst |error|/max(|ref|, 1e-3) {worst_relative:.1e}")
    # The bar is the stepper's promise; docs/accuracy.md also quotes what is measured (0.052 of it, and 5.4e-11):
    # ten times those.
    assert worst[0] <= 0.5 and worst_relative <= 5e-10, (worst, worst_relative)


def test_many_steps_follow_the_reference():
    # 1000 steps of 1e-3 s accumulated by float addition, as masters do: the communication points drift.
    s0, T = [0.0, 0.0, TILT, 0.0], 1.0
    with Slave(PLANT) as plant:
        plant.initialize(torque=T)
        rows = []
        for _ in range(1000):
            plant.step(1e-3)
            rows.append(plant.get(*STATE))
    assert plant.time != 1.0, "the accumulated communication point drifts from 1.0"
    times = np.arange(1, 1001) * 1e-3
    ref = reference(s0, T, times[-1], t_eval=times)
    assert bar_ratio(np.array(rows).T, ref.y) <= 1000.0  # 1000 steps: at most 1000 times the one-step bar


def test_variable_step_sizes():
    s0, T = [0.0, 0.0, TILT, 0.0], 1.0
    steps = [1e-3, 0.25, 1e-4, 0.1, 0.3, 0.0489, 0.3]
    with Slave(PLANT) as plant:
        plant.initialize(torque=T)
        for h in steps:
            plant.step(h)
        got = plant.get(*STATE)
    want = reference(s0, T, sum(steps)).y[:, -1]
    assert bar_ratio(got, want) <= len(steps)


def test_parameters_reach_the_physics():
    params = dict(DEFAULTS, wheel_mass=5.0, rod_mass=1.2, wheel_radius=0.1, rod_length=0.8, gravity=1.62,
                  torque_ratio=2.5, wheel_inertia=0.02, rod_inertia=0.05)
    s0, T, h = [0.0, 0.5, 0.4, -0.2], 0.3, 0.5
    with Slave(PLANT) as plant:
        plant.initialize(torque=T, **params, **dict(zip(STATE, s0)))
        plant.step(h)
        got = plant.get(*STATE)
    assert bar_ratio(got, reference(s0, T, h, p=params).y[:, -1]) <= 1.0
    assert bar_ratio(got, reference(s0, T, h).y[:, -1]) > 1e6, "the default parameters give another motion"


# --------------------------------------------------------------------------------------------------------------
# The rider's hold
# --------------------------------------------------------------------------------------------------------------

def held_closed_form(x0, v0, theta, T, t):
    """theta fixed, omega = 0: v' is a constant, so x and v follow a uniformly accelerated motion."""
    a = _held_acc(coefficients(), math.sin(theta), math.cos(theta), T)
    return [x0 + v0 * t + 0.5 * a * t * t, v0 + a * t, theta, 0.0]


@pytest.mark.parametrize("T", [1.0, -0.7, 0.0])
def test_held_rod_stays_at_its_angle(T):
    x0, v0, theta0 = 0.5, -0.2, TILT
    with Slave(PLANT) as plant:
        # A tilt rate given with the hold is dropped: the rider stops the rod.
        plant.initialize(torque=T, hold=True, x=x0, v=v0, theta=theta0, omega=0.9)
        assert plant.get("omega") == 0.0
        for k in range(1, 201):
            plant.step(0.01)
            got = plant.get(*STATE)
            assert got[2] == theta0 and got[3] == 0.0, f"step {k}: the rod moved while held: {got}"
            want = held_closed_form(x0, v0, theta0, T, k * 0.01)
            assert relative_error(got[:2], want[:2], floor=1e-3) <= 1e-10, (k, got, want)


def test_hold_taken_and_released_during_a_run():
    T = 0.4
    with Slave(PLANT) as plant:
        plant.initialize(torque=T)
        for _ in range(50):
            plant.step(0.01)
        free = plant.get(*STATE)
        assert free[3] != 0.0
        plant.set(hold=True)
        # The rider stops the rod at the start of the next step (omega at this point is the state's, which does
        # not depend on the input hold; and 4.2.4 allows no fmi2GetXXX between fmi2SetXXX and fmi2DoStep).
        plant.step(0.01)
        assert plant.get("omega") == 0.0 and plant.get("theta") == free[2], "held where it was, stopped"
        for _ in range(29):
            plant.step(0.01)
        held = plant.get(*STATE)
        want = held_closed_form(free[0], free[1], free[2], T, 0.3)
        assert held[2:] == [free[2], 0.0]
        assert relative_error(held[:2], want[:2], floor=1e-3) <= 1e-10
        plant.set(hold=False)
        for _ in range(40):
            plant.step(0.01)
        released = plant.get(*STATE)
    # After the release the full dynamics go on from the held state (omega = 0).
    want = reference(held, T, 0.4).y[:, -1]
    assert bar_ratio(released, want) <= 40.0


# --------------------------------------------------------------------------------------------------------------
# The linear and small-angle variants
# --------------------------------------------------------------------------------------------------------------

# Ten times the worst measured agreement of the linear variant with the matrix exponential, in units of the step bar.
LINEAR_VARIANT_BAR = 2e-3


@pytest.mark.parametrize("s0, T", [([0.0, 0.0, TILT, 0.0], 1.0), ([1.0, -0.5, -0.2, 0.8], -1.5)])
def test_linear_variant_is_the_matrix_exponential(s0, T):
    worst = 0.0
    for h in STEP_SIZES:
        with Slave(PLANT) as plant:
            plant.initialize(dynamics=LINEAR, torque=T, **dict(zip(STATE, s0)))
            plant.step(h)
            got = plant.get(*STATE)
        want = linear_exact(np.array(s0), T, h)
        worst = max(worst, bar_ratio(got, want))
        assert bar_ratio(got, want) <= 1.0, (h, got, want)
    report(f"linear variant vs expm, s0 = {s0}: worst {worst:.1e} of the step bar")
    assert worst <= LINEAR_VARIANT_BAR, f"{worst} of the step bar; docs/accuracy.md quotes a tenth of {LINEAR_VARIANT_BAR}"


def test_small_angle_variant_keeps_the_theta_omega_squared_terms():
    s0, T = [0.0, 0.3, 0.25, 1.5], 0.8
    for h in STEP_SIZES:
        with Slave(PLANT) as plant:
            plant.initialize(dynamics=SMALL_ANGLE, torque=T, **dict(zip(STATE, s0)))
            plant.step(h)
            got = plant.get(*STATE)
        assert bar_ratio(got, reference(s0, T, h, small_angle=True).y[:, -1]) <= 1.0, h
    # Not the nonlinear plant, nor the linear one: the variant is what it says.
    assert bar_ratio(got, reference(s0, T, 1.0).y[:, -1]) > 1e3
    assert bar_ratio(got, linear_exact(np.array(s0), T, 1.0)) > 1e3


def test_the_rod_turning_over_is_logged_once_with_its_time():
    T, h = 1.0, 1e-3
    with Slave(PLANT) as plant:
        plant.fmu.setDebugLogging(True, ["logEvents"])
        plant.initialize(torque=T)
        for _ in range(3000):
            plant.step(h)
        events = [m.message for m in plant.messages if "horizontal" in m.message]
    assert len(events) == 1, plant.log_text()
    logged = float(re.search(r"t = ([0-9.]+)", events[0]).group(1))

    def past_horizontal(_t, s):
        return abs(s[2]) - math.pi / 2
    past_horizontal.terminal = True
    sol = solve_ivp(paper_pair_rhs(T), (0.0, 3.0), [0.0, 0.0, TILT, 0.0], method="DOP853", rtol=1e-12,
                    atol=1e-12, events=past_horizontal)
    crossing = sol.t_events[0][0]
    assert logged == pytest.approx(crossing, abs=1e-5), f"logged t = {logged}, reference {crossing}"


# --------------------------------------------------------------------------------------------------------------
# Bad calls: an exception through fmpy and a log message naming the problem
# --------------------------------------------------------------------------------------------------------------

@pytest.fixture
def plant():
    with Slave(PLANT) as slave:
        yield slave


@pytest.fixture
def running(plant):
    plant.initialize(torque=1.0)
    return plant


def test_unknown_value_reference(running):
    refused(running, lambda: running.fmu.getReal([999]), "unknown value reference", "999")
    running.fmu.reset()
    running.initialize()
    refused(running, lambda: running.fmu.setReal([1000], [1.0]), "unknown value reference", "1000")


def test_value_reference_of_another_type(running):
    refused(running, lambda: running.fmu.getReal([running.vr["hold"]]), "hold", "Boolean")


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_input_is_refused(running, bad):
    refused(running, lambda: running.fmu.setReal([running.vr["torque"]], [bad]), "torque", "not a finite number")


def test_refused_input_changes_nothing(running):
    running.fmu.setReal([running.vr["torque"]], [2.0])
    reals = [v.valueReference for v in running.variables.values() if v.type == "Real"]
    before = running.fmu.getReal(reals)
    refused(running, lambda: running.fmu.setReal([running.vr["torque"], running.vr["x"]], [3.0, math.nan]), "x")
    # The call was refused whole: the torque before the bad value was not taken either, and nothing moved
    # (fmi2GetReal is allowed in the Error state, for exactly this).
    assert running.get("torque") == 2.0
    assert running.fmu.getReal(reals) == before
    running.fmu.reset()


@pytest.mark.parametrize("h, shown", [(-0.1, "h = -0.1"), (0.0, "h = 0 "), (math.nan, "h = NaN")])
def test_bad_step_size(running, h, shown):
    refused(running, lambda: running.fmu.doStep(0.0, h), "step size", shown, "positive")


def test_do_step_before_initialization(plant):
    refused(plant, lambda: plant.fmu.doStep(0.0, 0.1), "fmi2DoStep", "not allowed")
    assert plant.get("x") == 0.0


def test_do_step_at_the_wrong_time(running):
    refused(running, lambda: running.fmu.doStep(0.5, 0.1), "communication point", "0.5")


def test_step_past_the_stop_time(plant):
    plant.initialize(stop_time=0.25)
    plant.step(0.2)
    refused(plant, lambda: plant.fmu.doStep(plant.time, 0.1), "stop time")


def test_output_cannot_be_set_while_stepping(running):
    refused(running, lambda: running.fmu.setReal([running.vr["x"]], [1.0]), "'x'", "cannot be set")


def test_unknown_log_category(plant):
    refused(plant, lambda: plant.fmu.setDebugLogging(True, ["logEverythingPlease"]), "logEverythingPlease")


def test_wrong_guid_instantiate_returns_null():
    wrong = "{00000000-1111-2222-3333-444444444444}"
    with pytest.raises(InstantiationError) as failure:
        Slave(PLANT, guid=wrong)
    assert any(wrong in m.message for m in failure.value.messages), failure.value.messages


IMPOSSIBLE_PARAMETERS = [
    ("rod_mass", -1.0), ("rod_mass", 0.0), ("wheel_mass", -3.5), ("wheel_radius", 0.0), ("wheel_inertia", -0.1),
    ("rod_inertia", 0.0), ("rod_length", -2.0), ("gravity", -9.81),
]


@pytest.mark.parametrize("name, value", IMPOSSIBLE_PARAMETERS)
def test_impossible_parameter_is_refused_at_exit_initialization(plant, name, value):
    plant.fmu.setupExperiment(startTime=0.0)
    plant.set(**{name: value})
    plant.fmu.enterInitializationMode()
    refused(plant, plant.fmu.exitInitializationMode, name)


def test_after_an_error_reset_brings_the_instance_back(plant):
    plant.fmu.setupExperiment(startTime=0.0)
    plant.set(rod_mass=-1.0)
    plant.fmu.enterInitializationMode()
    refused(plant, plant.fmu.exitInitializationMode, "rod_mass")
    plant.fmu.reset()
    plant.initialize(torque=1.0)
    plant.step(0.5)
    assert plant.get("rod_mass") == DEFAULTS["rod_mass"]


# --------------------------------------------------------------------------------------------------------------
# Many instances in one process
# --------------------------------------------------------------------------------------------------------------

def test_many_instances_in_one_process_are_independent():
    torques = [0.1 * k - 2.0 for k in range(40)]
    slaves = [Slave(PLANT) for _ in torques]
    try:
        for slave, T in zip(slaves, torques):
            slave.initialize(torque=T)
        for _ in range(20):  # interleaved steps
            for slave in slaves:
                slave.step(0.05)
        # One instance's error is its own: logged to it alone, and the others go on (it, in the Error state,
        # may not step any more).
        failing = slaves.pop(7)
        del torques[7]
        refused(failing, lambda: failing.fmu.setReal([failing.vr["torque"]], [math.nan]), "torque")
        assert not any(s.messages for s in slaves)
        refused(failing, lambda: failing.step(0.05), "fmi2DoStep", "not allowed")
        failing.close()
        for slave in slaves:
            slave.step(0.05)
        together = [slave.get(*STATE) for slave in slaves]
    finally:
        for slave in slaves:
            slave.close()
    for T, got in zip(torques, together):
        with Slave(PLANT) as alone:
            alone.initialize(torque=T)
            for _ in range(21):
                alone.step(0.05)
            assert alone.get(*STATE) == got, f"T = {T}: an instance among many differs from one alone"


def test_instantiate_and_free_many_times():
    for _ in range(200):
        with Slave(PLANT) as slave:
            slave.initialize()
            slave.step(0.01)
