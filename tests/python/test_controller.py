"""SegwayController and SegwayPlant as two FMUs in a loop that these tests drive themselves through fmpy's FMU2Slave,
as a fixed-step co-simulation master does: at each communication point read the plant state, set it as the
controller's inputs, read the torque and hold (direct feed-through), set them on the plant, step both.

References, all independent of the crate's code:
- the sampled loop: the same sample-and-hold scheme, with the plant integrated by scipy's DOP853 at rtol 1e-12 and
  the gains designed here with numpy by the paper's recipe; the FMUs must agree to 8.2e-13 (ten times the 8.2e-14
  measured);
- the continuous loop: docs/model.md's reference table (tight integration, exact switch); the FMU loop differs from it
  by O(h), and must stay within 5e-3 m at h = 1 ms.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy.validation import validate_fmu
from scipy.integrate import solve_ivp

from conftest import Slave, fmu_path, report

THETA_I = math.pi / 12
T_HOLD = 3.0

# docs/model.md's physical parameters and derived coefficients.
K1C, K2C, K3C, K4C, K5C, K6C, K_RATIO = 0.3625, 0.2, 4.0, 8.02667, 39.24, 0.35, 6.0

# docs/model.md's reference: t -> (x, v, theta, omega, torque) of the continuous closed loop.
REFERENCE_ROWS = {
    0.0: (0.0, 0.0, 0.2617993878, 0.0, 2.162639402),
    1.0: (1.734048839, 2.338117454, 0.2617993878, 0.0, 0.2770693405),
    3.1: (6.839444977, 3.310935914, 0.2323499306, -0.4818299568, 1.294796391),
    5.0: (12.16770279, 1.55896555, -0.1674409318, 0.0507843499, -0.4190516173),
    10.0: (14.12609553, 0.07188075899, -0.004823444599, 0.001741277369, -0.01071871554),
}
X_AT_HOLD, V_AT_HOLD, X_TARGET, X_END = 6.544749, 2.416747, 14.27834, 14.27733


def test_controller_fmu_validates():
    problems = validate_fmu(str(fmu_path("SegwayController")))
    assert problems == [], problems


# --- an independent sampled reference ---------------------------------------------------------------------------

def linear_model():
    delta = K1C * K4C - K2C * K3C
    a = np.array([[0, 1, 0, 0], [0, 0, -K2C * K5C / delta, 0], [0, 0, 0, 1], [0, 0, K1C * K5C / delta, 0]], float)
    b = np.array([0, (K_RATIO * K2C + K4C) / delta, 0, -(K_RATIO * K1C + K3C) / delta])
    return a, b


def canonical_gain(canon):
    """The paper's K = K_canon Cx Cz^-1, with numpy."""
    a, b = linear_model()
    ctrb = lambda m, v: np.column_stack([np.linalg.matrix_power(m, i) @ v for i in range(4)])
    coefficients = np.poly(a)  # [1, a3, a2, a1, a0]
    companion = np.zeros((4, 4))
    companion[:3, 1:] = np.eye(3)
    companion[3] = -coefficients[:0:-1]
    return np.asarray(canon) @ ctrb(companion, np.eye(4)[3]) @ np.linalg.inv(ctrb(a, b))


K1 = canonical_gain([9, 15, 61, 110])
K1[0] = 0.0
K2 = canonical_gain([9, 30, 38, 15])
V_REF = 10 * math.tanh(1.05 * THETA_I)


def plant_rhs(s, torque, held):
    x, v, th, w = s
    S, C = math.sin(th), math.cos(th)
    if held:
        w = 0.0
    d = K1C * K4C - K2C * K3C * C * C
    vdot = ((K4C + K_RATIO * K2C * C) * torque + K4C * K6C * S * w * w - K2C * K5C * S * C) / d
    wdot = (K1C * K5C * S - (K_RATIO * K1C + K3C * C) * torque - K3C * K6C * C * S * w * w) / d
    return [v, vdot, 0.0, 0.0] if held else [v, vdot, w, wdot]


def sampled_reference(h: float, t_end: float):
    """The loop the two FMUs make, integrated here: rows (t, x, v, theta, omega, torque)."""
    s = np.array([0.0, 0.0, THETA_I, 0.0])
    rows, target = [], None
    n = round(t_end / h)
    for k in range(n + 1):
        t = k * h
        if t >= T_HOLD - 1e-9 and target is None:
            target = s[0] + 3.2 * s[1]
        if target is None:
            torque = K1 @ (s - [0, V_REF, THETA_I, 0])
        else:
            torque = -K2 @ (s - [target, 0, 0, 0])
        rows.append((t, *s, torque))
        if k == n:
            break
        held = target is None
        sol = solve_ivp(lambda _, y: plant_rhs(y, torque, held), (0, h), s, method="DOP853", rtol=1e-12, atol=1e-14)
        s = sol.y[:, -1]
    return np.array(rows)


# --- the two-FMU loop --------------------------------------------------------------------------------------------

def two_fmu_loop(h: float, t_end: float):
    """Rows (t, x, v, theta, omega, torque, x_target, mode) at every communication point."""
    with Slave("SegwayPlant") as plant, Slave("SegwayController") as controller:
        plant.initialize(theta=THETA_I)
        controller.initialize(theta_i=THETA_I, t_hold=T_HOLD)
        state_vr = [plant.vr[n] for n in ("x", "v", "theta", "omega")]
        input_vr = [controller.vr[n] for n in ("x", "v", "theta", "omega")]
        out_vr = [controller.vr["torque"], controller.vr["x_target"]]
        rows = []
        n = round(t_end / h)
        for k in range(n + 1):
            s = plant.fmu.getReal(state_vr)
            controller.fmu.setReal(input_vr, s)
            torque, x_target = controller.fmu.getReal(out_vr)
            hold = controller.fmu.getBoolean([controller.vr["hold"]])[0]
            mode = controller.fmu.getInteger([controller.vr["mode"]])[0]
            rows.append((plant.time, *s, torque, x_target, mode))
            if k == n:
                break
            plant.fmu.setReal([plant.vr["torque"]], [torque])
            plant.fmu.setBoolean([plant.vr["hold"]], [hold])
            plant.step(h)
            controller.step(h)
        return np.array(rows)


def test_two_fmu_loop_is_the_sampled_loop():
    """Exactness: the FMUs implement the sample-and-hold loop, switch and latch included, to 8.2e-13."""
    h, t_end = 0.01, 6.0
    fmus = two_fmu_loop(h, t_end)
    ref = sampled_reference(h, t_end)
    worst = np.max(np.abs(fmus[:, 1:6] - ref[:, 1:6]))
    report(f"two-FMU loop vs independent sampled reference, h = {h}, 0..{t_end} s: max |diff| = {worst:.2e}")
    # Measured 8.2e-14 (docs/accuracy.md's figure): ten times that.
    assert worst < 8.2e-13
    switch = np.flatnonzero(fmus[:, 7] == 2)[0]
    assert abs(fmus[switch, 0] - T_HOLD) < 1e-9, "mode 2 from the first point at or after t_hold"
    assert np.all(fmus[:switch, 7] == 1)
    x, v = ref[switch, 1], ref[switch, 2]
    assert abs(fmus[-1, 6] - (x + 3.2 * v)) < 1e-6, "x_target latched from the state at the release"


@pytest.fixture(scope="module")
def loop_1ms():
    return two_fmu_loop(0.001, 20.0)


def rows_at(rows, t, h):
    return rows[round(t / h)]


def test_two_fmu_loop_at_1ms_stays_near_the_continuous_reference(loop_1ms):
    h = 0.001
    worst_x = 0.0
    for t, want in REFERENCE_ROWS.items():
        got = rows_at(loop_1ms, t, h)
        assert abs(got[0] - t) < 1e-9
        worst_x = max(worst_x, abs(got[1] - want[0]))
    at_hold = rows_at(loop_1ms, T_HOLD, h)
    end = loop_1ms[-1]
    worst_x = max(worst_x, abs(at_hold[1] - X_AT_HOLD), abs(end[1] - X_END), abs(end[6] - X_TARGET))
    report(f"two-FMU loop at h = 1 ms vs docs/model.md's continuous reference: max |x - x_ref| = {worst_x:.2e} m "
           f"(x(20) = {end[1]:.6f}, x_target = {end[6]:.6f})")
    assert worst_x < 5e-3
    # At rest at the end, near its target.
    assert abs(end[2]) < 1e-3 and abs(end[3]) < 1e-3
    assert abs(end[1] - end[6]) < 5e-3


def test_sampling_error_is_first_order_in_h(loop_1ms):
    """The drift from the continuous loop is O(h): ten times the step, about ten times the error."""
    coarse = two_fmu_loop(0.01, 20.0)
    e_fine = abs(loop_1ms[-1][1] - X_END)
    e_coarse = abs(coarse[-1][1] - X_END)
    report(f"two-FMU loop x(20) error: {e_fine:.2e} m at h = 1 ms, {e_coarse:.2e} m at h = 10 ms")
    assert 5 < e_coarse / e_fine < 20
    # README's and docs/tools-and-interfaces.md's "about 1.2 mm at 1 ms, 1.2 cm at 10 ms" (measured 1.21e-3 and 1.21e-2 m).
    assert 1.0e-3 < e_fine < 1.5e-3 and 1.0e-2 < e_coarse < 1.5e-2, (e_fine, e_coarse)
