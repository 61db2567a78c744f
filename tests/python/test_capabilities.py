"""The optional capabilities of FMI 2.0 Co-Simulation through fmpy, on the packed FMUs: every one declared (but
asynchronous stepping) and validated by fmpy; FMU state save and restore; serialization across instances and across
processes; directional and output derivatives against finite differences; a torque ramp given as input derivatives
against an independent tight integration (scipy)."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from fmpy.validation import validate_fmu
from scipy.integrate import solve_ivp

from conftest import Slave, fmu_path, model_description, refused, report, unzipped

MODELS = ["SegwayPlant", "SegwayController", "Segway"]
STATE = ["x", "v", "theta", "omega"]
RATES = ["der(x)", "der(v)", "der(theta)", "der(omega)"]


def reals(slave: Slave) -> list[float]:
    """Every Real variable of the instance, in description order."""
    names = [v.name for v in slave.description.modelVariables if v.type == "Real"]
    return slave.fmu.getReal([slave.vr[n] for n in names])


def run(slave: Slave, steps: int, h: float = 0.01) -> list[list[str]]:
    """The Real values after each of `steps` steps, as exact hexadecimal floats."""
    rows = []
    for _ in range(steps):
        slave.step(h)
        rows.append([float(x).hex() for x in reals(slave)])
    return rows


@pytest.mark.parametrize("identifier", MODELS)
def test_every_capability_is_declared_and_fmpy_validates_it(identifier):
    assert validate_fmu(str(fmu_path(identifier))) == []
    cs = model_description(identifier).coSimulation
    assert cs.canGetAndSetFMUstate and cs.canSerializeFMUstate
    assert cs.providesDirectionalDerivative
    # 4.3.1, canInterpolateInputs: "Calling of fmi2SetRealInputDerivatives(..) has an effect for the slave": only
    # where there is a continuous-time Real input (Segway has no input).
    has_inputs = any(v.causality == "input" and v.type == "Real" for v in model_description(identifier).modelVariables)
    assert cs.canInterpolateInputs == has_inputs
    assert cs.maxOutputDerivativeOrder == 2
    assert not cs.canRunAsynchronuously


@pytest.mark.parametrize("identifier", MODELS)
def test_a_restored_state_continues_bit_for_bit(identifier):
    with Slave(identifier) as slave:
        slave.initialize()
        run(slave, 20)
        state = slave.fmu.getFMUstate()
        saved_time = slave.time
        first = run(slave, 30)
        slave.fmu.setFMUstate(state)
        slave.time = saved_time
        assert run(slave, 30) == first
        slave.fmu.freeFMUstate(state)


@pytest.mark.parametrize("identifier", MODELS)
def test_a_serialized_state_restores_in_another_instance(identifier):
    with Slave(identifier) as original, Slave(identifier) as copy:
        original.initialize()
        run(original, 25)
        state = original.fmu.getFMUstate()
        data = original.fmu.serializeFMUstate(state)
        original.fmu.freeFMUstate(state)
        saved_time = original.time
        expected = run(original, 30)
        # The copy is only instantiated: the state brings time, mode and initialization along.
        restored = copy.fmu.deSerializeFMUstate(data)
        copy.fmu.setFMUstate(restored)
        copy.fmu.freeFMUstate(restored)
        copy.time = saved_time
        assert run(copy, 30) == expected


# A separate Python process: instantiates the FMU with fmpy's own callbacks, runs 25 steps, writes the serialized
# state and the 30 steps that follow (exact hexadecimal floats) as JSON to stdout.
CHILD = textwrap.dedent("""
    import json, sys
    from fmpy import read_model_description
    from fmpy.fmi2 import FMU2Slave
    identifier, unzipdir, fmu = sys.argv[1], sys.argv[2], sys.argv[3]
    md = read_model_description(fmu)
    names = [v.name for v in md.modelVariables if v.type == "Real"]
    vrs = [v.valueReference for v in md.modelVariables if v.type == "Real"]
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=identifier, instanceName="child")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    t = 0.0
    for _ in range(25):
        slave.doStep(currentCommunicationPoint=t, communicationStepSize=0.01)
        t += 0.01
    state = slave.getFMUstate()
    data = bytes(slave.serializeFMUstate(state))
    rows = []
    for _ in range(30):
        slave.doStep(currentCommunicationPoint=t, communicationStepSize=0.01)
        t += 0.01
        rows.append([float(x).hex() for x in slave.getReal(vrs)])
    print(json.dumps({"state": data.hex(), "time": t - 30 * 0.01, "rows": rows}))
""")


@pytest.mark.parametrize("identifier", MODELS)
def test_a_serialized_state_restores_in_another_process(identifier):
    out = subprocess.run(
        [sys.executable, "-c", CHILD, identifier, unzipped(identifier), str(fmu_path(identifier))],
        check=True, capture_output=True, text=True, timeout=120,
    )
    child = json.loads(out.stdout)
    with Slave(identifier) as copy:
        state = copy.fmu.deSerializeFMUstate(bytes.fromhex(child["state"]))
        copy.fmu.setFMUstate(state)
        copy.fmu.freeFMUstate(state)
        copy.time = child["time"]
        assert run(copy, 30) == child["rows"]
    report(f"{identifier}: a state serialized in another process ({len(child['state']) // 2} bytes) restored bit for bit")


def test_damaged_or_foreign_bytes_are_refused_with_a_message():
    with Slave("SegwayPlant") as plant, Slave("SegwayController") as controller:
        plant.initialize()
        state = plant.fmu.getFMUstate()
        data = bytearray(plant.fmu.serializeFMUstate(state))
        plant.fmu.freeFMUstate(state)
        refused(controller, lambda: controller.fmu.deSerializeFMUstate(bytes(data)), "belongs to the model", "SegwayPlant")
    with Slave("SegwayPlant") as plant:
        data[len(data) // 2] ^= 1
        refused(plant, lambda: plant.fmu.deSerializeFMUstate(bytes(data)), "damaged")
    with Slave("SegwayPlant") as plant:
        refused(plant, lambda: plant.fmu.deSerializeFMUstate(bytes(data[:-5])), "truncated")


def plant_rates(slave: Slave, s, torque) -> np.ndarray:
    slave.set(**dict(zip(STATE, s)), torque=torque)
    return np.array(slave.get(*RATES))


def test_the_plants_directional_derivatives_match_finite_differences():
    knowns = STATE + ["torque"]
    with Slave("SegwayPlant") as slave:
        slave.fmu.setupExperiment(startTime=0.0)
        slave.fmu.enterInitializationMode()
        worst = 0.0
        for s, torque in [([0.3, -1.2, 0.4, 2.5], 1.7), ([0.0, 0.0, 0.26, 0.0], 0.0), ([1.0, 2.0, -2.5, -4.0], -2.0)]:
            plant_rates(slave, s, torque)
            jacobian = np.array([
                slave.fmu.getDirectionalDerivative([slave.vr[r] for r in RATES], [slave.vr[k]], [1.0]) for k in knowns
            ]).T
            point = list(s) + [torque]
            numerical = np.zeros((4, 5))
            for j in range(5):
                h = 1e-6 * max(1.0, abs(point[j]))
                up, down = list(point), list(point)
                up[j] += h
                down[j] -= h
                numerical[:, j] = (plant_rates(slave, up[:4], up[4]) - plant_rates(slave, down[:4], down[4])) / (2 * h)
            scale = 1.0 + np.abs(numerical).max()
            worst = max(worst, np.abs(jacobian - numerical).max() / scale)
        assert worst < 1e-7
    report(f"SegwayPlant directional derivatives vs central differences: worst {worst:.1e} (scaled)")


# Partial derivatives with respect to parameters in Initialization Mode, where the parameters are knowns (FMI 2.0,
# section 2.2.8): once answered fmi2OK with 0, each is now the central difference of the FMU's own values.
PARAMETER_PARTIALS = [
    ("Segway", "v_ref", "theta_i"),
    ("Segway", "theta", "theta_i"),
    ("Segway", "torque", "rod_length"),
    ("SegwayController", "v_ref", "theta_i"),
    ("SegwayController", "K2_x", "rod_mass"),
    ("SegwayController", "torque", "canon_mode1_2"),
    ("SegwayPlant", "der(v)", "gravity"),
    ("SegwayPlant", "der(omega)", "wheel_inertia"),
]


@pytest.mark.parametrize("identifier, unknown, known", PARAMETER_PARTIALS)
def test_partial_derivatives_by_parameters_in_initialization_mode(identifier, unknown, known):
    with Slave(identifier) as slave:
        slave.fmu.setupExperiment(startTime=0.0)
        slave.fmu.enterInitializationMode()
        [exact] = slave.fmu.getDirectionalDerivative([slave.vr[unknown]], [slave.vr[known]], [1.0])
        value = slave.get(known)
        h = 1e-6 * abs(value)
        slave.set(**{known: value + h})
        up = slave.get(unknown)
        slave.set(**{known: value - h})
        down = slave.get(unknown)
        slave.set(**{known: value})
        difference = (up - down) / (2 * h)
        # 1e-6 of the derivative, plus the differences' rounding noise (some units in the 11th digit, over h).
        noise = 1e-11 * (1.0 + abs(up)) / h
        assert exact != 0.0 and abs(exact - difference) <= 1e-6 * abs(difference) + noise, (exact, difference)
        slave.fmu.exitInitializationMode()


def test_a_derivative_that_does_not_exist_is_refused_with_its_reason():
    # torque_limit = 0 means no limit: any small positive limit saturates the torque, which jumps there.
    with Slave("SegwayController") as slave:
        slave.fmu.setupExperiment(startTime=0.0)
        slave.fmu.enterInitializationMode()
        refused(slave, lambda: slave.fmu.getDirectionalDerivative([slave.vr["torque"]], [slave.vr["torque_limit"]],
                                                                  [1.0]), "torque_limit = 0", "no derivative")


def test_the_plants_output_derivatives_match_finite_differences():
    delta = 1e-4
    with Slave("SegwayPlant") as slave:
        slave.initialize(torque=0.5)
        for _ in range(40):
            slave.step(0.01)
        vr = [slave.vr[n] for n in STATE]
        first, second, values = [], [], []
        for _ in range(3):
            values.append(np.array(slave.get(*STATE)))
            first.append(np.array(slave.fmu.getRealOutputDerivatives(vr, [1] * 4)))
            second.append(np.array(slave.fmu.getRealOutputDerivatives(vr, [2] * 4)))
            if len(values) == 1:
                # Order 1 is the state derivative the plant exposes as der(...).
                assert np.array_equal(first[0], np.array(slave.get(*RATES)))
            slave.step(delta)
        one_sided = lambda rows: (-3 * rows[0] + 4 * rows[1] - rows[2]) / (2 * delta)
        assert np.allclose(first[0], one_sided(values), rtol=1e-6, atol=1e-8)
        assert np.allclose(second[0], one_sided(first), rtol=1e-6, atol=1e-7)


def plant_equations(t, s, torque_at):
    """docs/model.md's equations written out again (the paper's parameters), for scipy."""
    big_m, m, r, i_w, i_r, l, g, k = 3.5, 2.0, 0.05, 0.004375, 0.02667, 2.0, 9.81, 6.0
    k1 = (big_m + m) * r + i_w / r
    k2, k3, k4, k5, k6 = m * l * r, m * l, i_r + m * l * l, m * g * l, big_m * l * r
    x, v, theta, omega = s
    torque = torque_at(t)
    sin, cos = np.sin(theta), np.cos(theta)
    d = k1 * k4 - k2 * k3 * cos * cos
    v_dot = ((k4 + k * k2 * cos) * torque + k4 * k6 * sin * omega ** 2 - k2 * k5 * sin * cos) / d
    w_dot = (k1 * k5 * sin - (k * k1 + k3 * cos) * torque - k3 * k6 * cos * sin * omega ** 2) / d
    return [v, v_dot, omega, w_dot]


def test_a_torque_ramp_given_as_input_derivatives_meets_the_accuracy_bar():
    # T(t) = 1 + 2t + 1.5t², given at each communication point as its value, slope and curvature, as a master
    # that extrapolates a connected output does. (fmpy 0.3.32's simulate_fmu cannot do this for the plant: with
    # set_input_derivatives its buffer of derivatives has room for exactly nine inputs.)
    torque_at = lambda t: 1.0 + 2.0 * t + 1.5 * t * t
    reference = solve_ivp(plant_equations, (0.0, 1.0), [0.0, 0.0, np.pi / 12, 0.0], args=(torque_at,),
                          method="DOP853", rtol=1e-13, atol=1e-15, dense_output=True)
    worst = 0.0
    for h in [0.001, 0.05, 0.25]:
        with Slave("SegwayPlant") as slave:
            slave.initialize()
            vr = [slave.vr["torque"]] * 2
            for n in range(round(1.0 / h)):
                t = n * h
                slave.set(torque=torque_at(t))
                slave.fmu.setRealInputDerivatives(vr, [1, 2], [2.0 + 3.0 * t, 3.0])
                slave.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
                want = reference.sol(t + h)
                got = np.array(slave.get(*STATE))
                worst = max(worst, np.max(np.abs(got - want) / (1e-9 * np.abs(want) + 1e-12)))
    assert worst <= 1.0, worst
    # The ramp matters: held at its value at each point instead, the torque would land far from the reference.
    held = solve_ivp(plant_equations, (0.0, 1.0), [0.0, 0.0, np.pi / 12, 0.0], args=(lambda t: torque_at(0.25 * (t // 0.25)),),
                     method="DOP853", rtol=1e-10, atol=1e-12, max_step=0.01)
    assert np.max(np.abs(held.y[:, -1] - reference.sol(1.0))) > 1e-3
    report(f"SegwayPlant under a torque ramp given as input derivatives: worst error {worst:.1e} of the 1e-9 bar")


def test_one_process_loads_all_three_fmus_and_runs_several_instances_of_each():
    # Three instances of each FMU alive at once, stepped in turn: each gives what a lone instance gives.
    alone = {}
    for identifier in MODELS:
        with Slave(identifier) as slave:
            slave.initialize()
            alone[identifier] = run(slave, 50)
    slaves = [Slave(identifier) for identifier in MODELS for _ in range(3)]
    try:
        for slave in slaves:
            slave.initialize()
        rows = {id(slave): [] for slave in slaves}
        for _ in range(50):
            for slave in slaves:
                rows[id(slave)] += run(slave, 1)
        for slave in slaves:
            assert rows[id(slave)] == alone[slave.identifier], slave.identifier
    finally:
        for slave in slaves:
            slave.close()
