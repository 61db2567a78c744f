"""FMI 2.0.4 read against the packed FMUs, through fmpy's FMU2Slave: each test quotes the sentence of the standard
it checks (the same points as tests/conformance.rs checks through the C ABI in process)."""

from __future__ import annotations

import sys

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from scipy.integrate import solve_ivp

from conftest import DISCARD, ERROR, OK, WARNING, Slave, model_description, refused, report
from test_capabilities import plant_equations

PLANT = "SegwayPlant"
STATE = ["x", "v", "theta", "omega"]
START = [0.0, 0.0, np.pi / 12, 0.0]
LAST_SUCCESSFUL_TIME = 2  # fmi2StatusKind


def reference(torque_at, t_end, start=START):
    """docs/model.md's equations under the torque `torque_at(t)`, integrated by scipy's DOP853 at rtol 1e-13."""
    return solve_ivp(plant_equations, (0.0, t_end), start, args=(torque_at,), method="DOP853", rtol=1e-13,
                     atol=1e-15).y[:, -1]


def bar(got, want) -> float:
    """The error in units of the plant's bar: 1e-9 relative plus 1e-12 absolute per component."""
    return float(np.max(np.abs(np.array(got) - want) / (1e-9 * np.abs(want) + 1e-12)))


def test_value_and_derivatives_give_the_same_step_in_either_order():
    # 4.2.1: "Inputs and their derivatives are set with respect to the beginning of a communication time step."
    results = []
    for value_first in (True, False):
        with Slave(PLANT) as plant:
            plant.initialize()
            vr = [plant.vr["torque"]]
            if value_first:
                plant.set(torque=1.0)
            plant.fmu.setRealInputDerivatives(vr, [1], [10.0])
            if not value_first:
                plant.set(torque=1.0)
            plant.step(0.1)
            results.append([float(x).hex() for x in plant.get(*STATE)])
    assert results[0] == results[1]
    got = [float.fromhex(x) for x in results[1]]
    want = reference(lambda t: 1.0 + 10.0 * t, 0.1)
    assert bar(got, want) <= 1.0
    report(f"T = 1 + 10t, slope set before the value: v(0.1 s) = {got[1]:.6f} (DOP853 {want[1]:.6f})")


def test_derivatives_of_order_three_and_four_are_followed():
    # 4.2.1: "Also, higher derivatives can be set to allow higher order interpolation."
    torque_at = lambda t: 1.0 + 2.0 * t + 1.5 * t ** 2 + 4.0 * t ** 3 / 6 + 5.0 * t ** 4 / 24
    with Slave(PLANT) as plant:
        plant.initialize(torque=1.0)
        plant.fmu.setRealInputDerivatives([plant.vr["torque"]] * 4, [1, 2, 3, 4], [2.0, 3.0, 4.0, 5.0])
        plant.step(0.5)
        assert bar(plant.get(*STATE), reference(torque_at, 0.5)) <= 1.0


def test_an_input_reads_back_as_set_and_its_polynomial_serves_the_following_steps():
    # 4.2.1: "The returned outputs correspond to the current slave time." An input is the master's: it reads back
    # as set, and the polynomial it was given stays in force until the master sets that input again.
    with Slave(PLANT) as plant:
        plant.initialize(torque=1.0)
        plant.fmu.setRealInputDerivatives([plant.vr["torque"]] * 2, [1, 2], [10.0, -4.0])
        plant.step(0.1)
        plant.step(0.1)
        assert plant.get("torque") == 1.0
        assert bar(plant.get(*STATE), reference(lambda t: 1.0 + 10.0 * t - 2.0 * t * t, 0.2)) <= 1.0


def test_the_controllers_output_derivative_after_a_step_follows_its_inputs():
    with Slave("SegwayController") as controller:
        controller.initialize()
        rate, acceleration, h = [0.5, -1.0, 0.3, 2.0], [0.1, 0.2, -0.4, 1.0], 0.05
        vr = [controller.vr[n] for n in STATE]
        controller.fmu.setRealInputDerivatives(vr + vr, [1] * 4 + [2] * 4, rate + acceleration)
        controller.step(h)
        torque = controller.vr["torque"]
        gradient = [controller.fmu.getDirectionalDerivative([torque], [k], [1.0])[0] for k in vr]
        want = sum(g * (r + h * a) for g, r, a in zip(gradient, rate, acceleration))
        got = controller.fmu.getRealOutputDerivatives([torque], [1])[0]
        assert abs(want) > 0.1 and got == pytest.approx(want, rel=1e-12)


def test_step_finished_is_called_after_every_step():
    # 2.1.5: "If a pointer to a function is provided, it must be called by the FMU after a completed
    # communication step."
    with Slave(PLANT) as plant:
        plant.initialize()
        for _ in range(3):
            plant.step(0.1)
        assert plant.steps_finished == [OK, OK, OK]


def discarding_plant(logging_on: bool) -> Slave:
    """The plant upright at rest with v = 1e308: x = 1e308·t overflows within a step of 2 s."""
    plant = Slave(PLANT, logging_on=logging_on)
    plant.initialize(v=1e308, theta=0.0)
    plant.messages.clear()
    return plant


def test_with_logging_off_only_errors_are_logged_until_a_category_is_enabled():
    # 2.1.5: "logger should only be called for log categories that were enabled by a call to
    # fmi2SetDebugLogging (see below) or via loggingOn = fmi2True in fmi2Instantiate."
    # 2.1.3 on fmi2Discard: "Otherwise, logger should not show a message."
    with discarding_plant(logging_on=False) as plant:
        state = plant.fmu.getFMUstate()
        with pytest.raises(FMICallException) as failure:
            plant.step(2.0)
        assert failure.value.status == DISCARD and plant.messages == []
        plant.fmu.setFMUstate(state)
        plant.fmu.setDebugLogging(True, ["logStatusDiscard"])
        plant.time = 0.0
        with pytest.raises(FMICallException):
            plant.step(2.0)
        assert [m.category for m in plant.messages] == ["logStatusDiscard"]
        plant.fmu.freeFMUstate(state)
    with Slave(PLANT) as plant:
        refused(plant, lambda: plant.fmu.doStep(0.0, 0.1), "fmi2DoStep", "not allowed")


def test_a_tolerance_that_cannot_be_used_is_ignored_with_a_warning():
    # 2.1.6: "An FMU for Co-Simulation might ignore this argument."
    with Slave(PLANT) as quiet, Slave(PLANT, logging_on=True) as loud:
        assert quiet.fmu.setupExperiment(tolerance=-1.0, startTime=0.0) == WARNING
        assert quiet.messages == []
        assert loud.fmu.setupExperiment(tolerance=0.0, startTime=0.0) == WARNING
        assert any(m.status == WARNING and "tolerance = 0" in m.message for m in loud.messages), loud.log_text()
        for slave in (quiet, loud):
            slave.fmu.enterInitializationMode()
            slave.fmu.exitInitializationMode()
            slave.step(0.5)
        assert quiet.get(*STATE) == loud.get(*STATE)


def test_freeing_a_null_fmu_state_pointer_is_ignored():
    # 2.1.8, fmi2FreeFMUstate: "If a null pointer is provided, the call is ignored."
    with Slave(PLANT) as plant:
        plant.initialize()
        assert plant.fmu.fmi2FreeFMUstate(plant.fmu.component, None) == OK
        plant.step(0.1)


def test_a_step_computed_in_part_is_discarded_and_one_computed_not_at_all_is_an_error():
    # 4.2.2: "fmi2Discard - if the slave computed successfully only a subinterval of the communication step."
    # "fmi2Error - the communication step could not be carried out at all."
    with discarding_plant(logging_on=True) as plant:
        with pytest.raises(FMICallException) as failure:
            plant.step(2.0)
        assert failure.value.status == DISCARD
        reached = plant.fmu.getRealStatus(LAST_SUCCESSFUL_TIME)
        overflow = sys.float_info.max / 1e308
        assert overflow - 2.0 * 2.0 ** -19 < reached <= overflow
        assert plant.get("x") == pytest.approx(1e308 * reached, rel=1e-12)
        report(f"SegwayPlant, v = 1e308, a step of 2 s: fmi2Discard, fmi2LastSuccessfulTime = {reached!r} "
               f"(x overflows at {overflow!r})")
    with Slave(PLANT) as plant:
        plant.initialize()
        plant.step(0.1)
        plant.set(torque=1e300)
        refused(plant, lambda: plant.step(0.1), "no part of the step", "t = 0.1")


def test_a_held_rods_omega_is_set_to_zero_and_the_log_says_so():
    # 2.1.5, Function logger: "called by the FMU [usually if an fmi2XXX function does not behave as desired]".
    with Slave(PLANT) as plant:
        plant.fmu.setDebugLogging(True, ["logEvents"])
        plant.initialize(omega=0.7, hold=True)
        assert plant.get("omega") == 0.0
        assert any("omega = 0.7" in m.message and "set to 0" in m.message for m in plant.messages), plant.log_text()


@pytest.mark.parametrize("identifier", ["SegwayPlant", "SegwayController", "Segway"])
def test_only_real_variables_are_continuous(identifier):
    # 2.2.7: ""continuous": Only a variable of type = "Real" can be "continuous"."
    for v in model_description(identifier).modelVariables:
        if v.type != "Real":
            assert v.variability != "continuous", v.name


def test_the_segway_declares_no_input_interpolation_and_says_why_it_refuses_it():
    # 4.3.1, canInterpolateInputs: "Calling of fmi2SetRealInputDerivatives(..) has an effect for the slave."
    assert not model_description("Segway").coSimulation.canInterpolateInputs
    with Slave("Segway") as segway:
        segway.initialize()
        refused(segway, lambda: segway.fmu.setRealInputDerivatives([segway.vr["x"]], [1], [1.0]),
                "no continuous-time Real input", "canInterpolateInputs = false")


def test_string_calls_check_every_value_reference():
    with Slave(PLANT) as plant:
        plant.initialize()
        refused(plant, lambda: plant.fmu.getString([0, 999]), "value reference 0", "value reference 999")
