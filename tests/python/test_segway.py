"""The closed-loop Segway FMU through fmpy's FMU2Slave: docs/model.md's reference figures of the paper's scenario to 1e-6
at communication steps of 1 ms, 10 ms and 0.1 s (the switch happens exactly at t_hold inside the FMU, so the step
does not matter), and the same trajectory whatever the step."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.validation import validate_fmu

from conftest import Slave, fmu_path, report
from test_controller import REFERENCE_ROWS, V_REF, X_AT_HOLD, V_AT_HOLD, X_TARGET, X_END

OUTPUTS = ("x", "v", "theta", "omega", "torque")
# docs/model.md: the torque just after the switch.
TORQUE_AFTER_SWITCH = 3.74403
STEPS = (0.001, 0.01, 0.1)


def test_segway_fmu_validates():
    problems = validate_fmu(str(fmu_path("Segway")))
    assert problems == [], problems


def run(h: float, t_end: float = 20.0):
    """Rows (t, x, v, theta, omega, torque, x_target, mode) at every communication point, the clock accumulated by
    float addition as masters do."""
    with Slave("Segway") as segway:
        segway.initialize(theta_i=math.pi / 12, t_hold=3.0, dynamics=1)
        vr = [segway.vr[n] for n in OUTPUTS + ("x_target",)]
        rows = []
        for k in range(round(t_end / h) + 1):
            rows.append((segway.time, *segway.fmu.getReal(vr), segway.get("mode")))
            if k < round(t_end / h):
                segway.step(h)
        return np.array(rows)


@pytest.fixture(scope="module")
def runs():
    return {h: run(h) for h in STEPS}


def at(rows, t, h):
    row = rows[round(t / h)]
    assert abs(row[0] - t) < 1e-9
    return row


@pytest.mark.parametrize("h", STEPS)
def test_reference_figures_at_every_step(runs, h):
    rows = runs[h]
    worst = {1e-6: 0.0, 1e-5: 0.0}

    def check(got, want, tol, what):
        # tol: 1e-6 for the figures docs/model.md gives to 7 decimals or more, 1e-5 for those it gives to 5 (twice
        # the rounding of its last digit); docs/accuracy.md quotes the worst of each.
        worst[tol] = max(worst[tol], abs(got - want))
        assert abs(got - want) < tol, f"{what}: {got} vs docs/model.md {want} (h = {h})"

    for t, want in REFERENCE_ROWS.items():
        got = at(rows, t, h)
        for name, g, w in zip(OUTPUTS, got[1:6], want):
            check(g, w, 1e-6, f"{name}({t})")
    hold = at(rows, 3.0, h)
    check(hold[1], X_AT_HOLD, 1e-6, "x(3)")
    check(hold[2], V_AT_HOLD, 1e-6, "v(3)")
    assert hold[7] == 2, "at t_hold the mode is already 2"
    check(hold[5], TORQUE_AFTER_SWITCH, 1e-5, "torque just after the switch")
    check(rows[-1][6], X_TARGET, 1e-5, "x_target")
    check(rows[-1][1], X_END, 1e-5, "x(20)")
    before = rows[rows[:, 0] < 3.0 - 1e-9]
    assert np.all(before[:, 7] == 1) and np.all(before[:, 6] != X_TARGET)
    report(f"Segway FMU at h = {h}: max |diff| to docs/model.md's sample rows, x(3), v(3) = {worst[1e-6]:.1e}; "
           f"to its torque after the switch, x_target and x(20) = {worst[1e-5]:.1e} "
           f"(x(20) = {rows[-1][1]:.7f}, x_target = {rows[-1][6]:.7f})")


def test_trajectory_does_not_depend_on_the_step(runs):
    coarse = runs[0.1]
    for h in (0.001, 0.01):
        fine = runs[h][:: round(0.1 / h)]
        assert fine.shape == coarse.shape
        worst = np.max(np.abs(fine[:, 1:7] - coarse[:, 1:7]))
        report(f"Segway FMU: h = {h} vs h = 0.1 on the 0.1 s grid: max |diff| = {worst:.1e}")
        # Measured 4.9e-11 at worst (docs/accuracy.md's figure): ten times that.
        assert worst < 4.9e-10


def test_v_ref_and_gains_are_readable_in_initialization_mode():
    with Slave("Segway") as segway:
        segway.fmu.setupExperiment(startTime=0.0)
        segway.fmu.enterInitializationMode()
        assert abs(segway.get("v_ref") - V_REF) < 1e-6
        k2 = segway.get("K2_x", "K2_v", "K2_theta", "K2_omega")
        assert np.allclose(k2, [-0.483869, -1.612896, -13.705567, -7.534684], atol=5e-7)
        segway.fmu.exitInitializationMode()


def test_simulate_fmu_runs_the_papers_scenario():
    result = simulate_fmu(str(fmu_path("Segway")), stop_time=20.0, output_interval=0.05)
    assert abs(result["x"][-1] - X_END) < 1e-5
    assert result["mode"][0] == 1 and result["mode"][-1] == 2
