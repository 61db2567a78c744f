"""The optional capabilities of the FMI 3.0 FMUs through fmpy's FMU3Slave and FMU3Model: FMU states (get/set,
serialized in one instance and restored in another and in another process, continuing bit for bit across the
release; damaged bytes and FMI 2.0 states refused with a message), directional and adjoint derivatives (each
other's transpose; against central differences of the state derivatives), output derivatives, and the variable
dependencies against the description's model structure."""

from __future__ import annotations

import math
import subprocess
import sys
from ctypes import byref, c_double, c_int, c_size_t, c_uint32

import numpy as np
import pytest
from fmpy.fmi3 import FMU3Model

from conftest import Slave, refused, report
from test_fmi3 import Instance, description3

H = 0.01


def run(segway: Instance, t0: float, t1: float):
    """Step from t0 to t1 by H (the clock counted in steps) and return the outputs at every point as bytes."""
    outputs = [u.variable.valueReference for u in segway.description.outputs if u.variable.type == "Float64"]
    rows = []
    for k in range(round((t1 - t0) / H)):
        t = t0 + k * H
        segway.fmu.doStep(t, H)
        rows.append(segway.fmu.getFloat64(outputs))
    return np.array(rows)


def started(identifier="Segway"):
    segway = Instance(identifier, logging=False)
    segway.initialize()
    return segway


def test_a_serialized_state_continues_bit_for_bit_in_another_instance_across_the_release():
    whole = started()
    try:
        ahead = run(whole, 0.0, 2.5)
        after = run(whole, 2.5, 6.0)
    finally:
        whole.close()
    first = started()
    try:
        run(first, 0.0, 2.5)
        state = first.fmu.getFMUState()
        frame = first.fmu.serializeFMUState(state)
        first.fmu.freeFMUState(state)
        again = run(first, 2.5, 6.0)
    finally:
        first.close()
    second = Instance("Segway", logging=False)
    try:
        state = second.fmu.deserializeFMUState(frame)
        second.fmu.setFMUState(state)
        second.fmu.freeFMUState(state)
        restored = run(second, 2.5, 6.0)
    finally:
        second.close()
    assert ahead.shape[0] == 250
    assert again.tobytes() == after.tobytes(), "the instance that was read goes on unchanged"
    assert restored.tobytes() == after.tobytes(), "restored in another instance: the same bits, across t_hold = 3"
    report(f"FMI 3.0 Segway state: {len(frame)} bytes; restored at t = 2.5 s, the next 350 steps (release at 3 s) "
           "the same bits")


CHILD = """
import sys
import numpy as np
sys.path.insert(0, {tests!r})
from test_fmi3 import Instance
from test_fmi3_capabilities import run
segway = Instance("Segway", logging=False)
state = segway.fmu.deserializeFMUState(open(sys.argv[1], "rb").read())
segway.fmu.setFMUState(state)
segway.fmu.freeFMUState(state)
sys.stdout.write(run(segway, 2.5, 6.0).tobytes().hex())
segway.close()
"""


def test_a_serialized_state_continues_bit_for_bit_in_another_process(tmp_path):
    segway = started()
    try:
        run(segway, 0.0, 2.5)
        state = segway.fmu.getFMUState()
        (tmp_path / "state.bin").write_bytes(segway.fmu.serializeFMUState(state))
        segway.fmu.freeFMUState(state)
        here = run(segway, 2.5, 6.0)
    finally:
        segway.close()
    from pathlib import Path
    child = CHILD.format(tests=str(Path(__file__).parent))
    out = subprocess.run([sys.executable, "-c", child, str(tmp_path / "state.bin")], capture_output=True, text=True,
                         check=True, cwd=Path(__file__).parent)
    assert bytes.fromhex(out.stdout) == here.tobytes()


def test_damaged_frames_and_fmi2_states_are_refused_with_a_message():
    segway = started()
    try:
        state = segway.fmu.getFMUState()
        frame = bytearray(segway.fmu.serializeFMUState(state))
        segway.fmu.freeFMUState(state)
    finally:
        segway.close()
    damaged = bytearray(frame)
    damaged[len(damaged) // 2] ^= 0x10
    # An FMI 2.0 state of the same model, made through fmpy's FMI 2.0 master.
    two = Slave("Segway", logging_on=True)
    two.initialize()
    fmi2_state = two.fmu.getFMUstate()
    fmi2_frame = two.fmu.serializeFMUstate(fmi2_state)
    two.fmu.freeFMUstate(fmi2_state)
    for bytes_, words in ((bytes(damaged), ("CRC-32",)), (bytes(frame[:-3]), ("truncated",)),
                          (fmi2_frame, ("taken through FMI 2.0", "made through FMI 3.0"))):
        receiver = Instance("Segway")
        try:
            receiver.refused(lambda: receiver.fmu.deserializeFMUState(bytes_), *words)
        finally:
            receiver.close()
    # And the other way: an FMI 3.0 frame offered to the FMI 2.0 instance is refused, naming both standards.
    with two:
        refused(two, lambda: two.fmu.deSerializeFMUstate(bytes(frame)), "taken through FMI 3.0", "made through FMI 2.0")


def plant_me():
    plant = Instance("SegwayPlant", interface=FMU3Model, logging=False)
    plant.fmu.setFloat64([plant.vr["theta"], plant.vr["torque"]], [math.pi / 7, 0.8])
    plant.fmu.setFloat64([plant.vr["omega"], plant.vr["v"]], [-0.9, 0.4])
    plant.fmu.enterInitializationMode()
    plant.fmu.exitInitializationMode()
    plant.fmu.updateDiscreteStates()
    plant.fmu.enterContinuousTimeMode()
    return plant


def test_directional_and_adjoint_derivatives_are_each_others_transpose_and_match_central_differences():
    plant = plant_me()
    try:
        vr = plant.vr
        states = ["x", "v", "theta", "omega"]
        knowns = [vr[n] for n in states + ["torque"]]
        unknowns = [vr[f"der({n})"] for n in states] + [vr[n] for n in states]
        eye = lambda n, i: [1.0 if j == i else 0.0 for j in range(n)]
        # Column by column through the directional derivative, row by row through the adjoint.
        J = np.array([plant.fmu.getDirectionalDerivative(unknowns, knowns, eye(len(knowns), k))
                      for k in range(len(knowns))]).T
        JT = np.array([plant.fmu.getAdjointDerivative(unknowns, knowns, eye(len(unknowns), u), len(knowns))
                       for u in range(len(unknowns))])
        transpose_gap = float(np.max(np.abs(J - JT)))
        # A random seed each way: <J s, w> = <s, J^T w>.
        rng = np.random.default_rng(7)
        s, w = rng.normal(size=len(knowns)), rng.normal(size=len(unknowns))
        Js = np.array(plant.fmu.getDirectionalDerivative(unknowns, knowns, list(s)))
        JTw = np.array(plant.fmu.getAdjointDerivative(unknowns, knowns, list(w), len(knowns)))
        duality_gap = abs(float(Js @ w - s @ JTw))
        # Central differences of fmi3GetContinuousStateDerivatives in the states and the torque.
        x0 = (c_double * 4)()
        plant.fmu.getContinuousStates(x0, 4)
        torque0 = plant.fmu.getFloat64([vr["torque"]])[0]

        def rates(x, torque):
            plant.fmu.setContinuousStates((c_double * 4)(*x), 4)
            plant.fmu.setFloat64([vr["torque"]], [torque])
            out = (c_double * 4)()
            plant.fmu.getContinuousStateDerivatives(out, 4)
            return np.array(out)

        eps = 1e-6
        fd = np.zeros((4, 5))
        for k in range(5):
            dx = np.array(eye(5, k)) * eps
            up = rates(np.array(x0) + dx[:4], torque0 + dx[4])
            down = rates(np.array(x0) - dx[:4], torque0 - dx[4])
            fd[:, k] = (up - down) / (2 * eps)
        rates(np.array(x0), torque0)
        fd_gap = float(np.max(np.abs(J[:4] - fd)))
        report(f"FMI 3.0 plant Jacobian (8 unknowns x 5 knowns): directional vs adjoint {transpose_gap:.1e}, "
               f"<Js,w> - <s,J^T w> = {duality_gap:.1e}; vs central differences (eps 1e-6) {fd_gap:.1e}")
        assert transpose_gap <= 1e-12 and duality_gap <= 1e-12
        # Ten times the measured 6.5e-10.
        assert fd_gap <= 6.5e-9
        assert J[4:, :4].tolist() == np.eye(4).tolist(), "each output is its state"
    finally:
        plant.close()


def variable_dependencies(fmu, dependent: int):
    """(independents, kinds) through the C functions (fmpy 0.3.32's getNumberOfVariableDependencies passes
    a type where it means an instance)."""
    n = c_size_t()
    fmu.fmi3GetNumberOfVariableDependencies(fmu.component, dependent, byref(n))
    k = n.value
    independents, kinds = (c_uint32 * k)(), (c_int * k)()
    fmu.fmi3GetVariableDependencies(fmu.component, dependent, (c_size_t * k)(), independents, (c_size_t * k)(),
                                    kinds, k)
    return list(independents), list(kinds)


def test_output_derivatives_and_variable_dependencies():
    plant = Instance("SegwayPlant")
    try:
        plant.initialize(theta=math.pi / 12, torque=1.0)
        plant.fmu.doStep(0.0, 0.1)
        vr = plant.vr
        x, v, theta = vr["x"], vr["v"], vr["theta"]
        d = plant.fmu.getOutputDerivatives([x, x, theta], [1, 2, 1])
        got = plant.fmu.getFloat64([v, vr["der(v)"], vr["omega"]])
        assert d == got, "x' = v, x'' = der(v), theta' = omega"
        plant.refused(lambda: plant.fmu.getOutputDerivatives([x], [3]), "maxOutputDerivativeOrder = 2")
    finally:
        plant.close()
    for identifier in ("SegwayPlant", "SegwayController", "Segway"):
        fmu = Instance(identifier, logging=False)
        try:
            # FMI 3.0 logs nothing with loggingOn = false, errors included: switch on the errors' category alone.
            fmu.fmu.setDebugLogging(True, ["logStatusError"])
            fmu.initialize()
            description = description3(identifier)
            # The knowns at a communication point: the inputs and the continuous-time states.
            knowns = {v.valueReference for v in description.modelVariables if v.causality == "input"}
            knowns |= {u.variable.derivative.valueReference for u in description.derivatives}
            # The event indicators declare no dependencies: they may depend on every known.
            for unknown in description.outputs + description.derivatives + description.eventIndicators:
                dependent = unknown.variable.valueReference
                independents, kinds = variable_dependencies(fmu.fmu, dependent)
                declared = (sorted(d.valueReference for d in unknown.dependencies)
                            if unknown.dependencies is not None else sorted(knowns))
                assert sorted(independents) == declared, f"{identifier} {unknown.variable.name}"
                assert set(kinds) <= {5}
            # A parameter depends on no known (FMI 3.0, 2.2.10); a value reference of no variable is refused.
            assert variable_dependencies(fmu.fmu, 0) == ([], [])
            last = max(v.valueReference for v in description.modelVariables)
            fmu.refused(lambda: variable_dependencies(fmu.fmu, last + 1), f"value references 0 to {last}")
        finally:
            fmu.close()
