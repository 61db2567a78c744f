"""target/fmu/Segway.ssp: an SSP 1.0 system of SegwayPlant and SegwayController that fmpy reads (validating the
SystemStructure.ssd against the SSP 1.0 schema) and simulates with fmpy.ssp.simulate_ssp."""

from __future__ import annotations

import math
import zipfile

import pytest
from fmpy.ssp.simulation import simulate_ssp
from fmpy.ssp.ssd import read_ssd

from conftest import FMU_DIR, PACK_HINT, fmu_path, report

SSP = FMU_DIR / "Segway.ssp"
T_HOLD = 3.0


@pytest.fixture(scope="module")
def ssp_path():
    if not SSP.is_file():
        pytest.fail(f"{SSP} is missing: {PACK_HINT}", pytrace=False)
    return SSP


@pytest.fixture(scope="module")
def ssd(ssp_path):
    return read_ssd(str(ssp_path))  # validates against the SSP 1.0 schema


def test_the_archive_holds_the_packed_fmus(ssp_path):
    with zipfile.ZipFile(ssp_path) as z:
        assert z.namelist()[0] == "SystemStructure.ssd"
        for identifier in ("SegwayPlant", "SegwayController"):
            assert z.read(f"resources/{identifier}.fmu") == fmu_path(identifier).read_bytes()


def test_the_loop_is_wired_both_ways(ssd):
    components = {c.name: c for c in ssd.system.elements}
    assert {c.source for c in components.values()} == {"resources/SegwayPlant.fmu", "resources/SegwayController.fmu"}
    wires = {(c.startElement, c.startConnector, c.endElement, c.endConnector) for c in ssd.system.connections}
    expected = {("Plant", n, "Controller", n) for n in ("x", "v", "theta", "omega")}
    expected |= {("Controller", "torque", "Plant", "torque"), ("Controller", "hold", "Plant", "hold")}
    assert wires == expected


def paper_parameters(ssd):
    (binding,) = ssd.system.parameterBindings
    (parameters,) = binding.parameterValues
    return parameters


def test_parameters_are_the_papers_scenario(ssd):
    values = {p.name: float(p.value) for p in paper_parameters(ssd).parameters}
    assert values["Controller.theta_i"] == values["Plant.theta"] == math.pi / 12
    assert values["Controller.t_hold"] == 3.0
    # Both components see the same Segway.
    for name in ("wheel_mass", "rod_mass", "wheel_radius", "wheel_inertia", "rod_inertia", "rod_length", "gravity",
                 "torque_ratio"):
        assert values[f"Plant.{name}"] == values[f"Controller.{name}"]


def test_simulate_ssp_brings_the_segway_to_rest_at_its_target(ssd, ssp_path):
    # simulate_ssp applies only the parameter set it is given: pass the one the system file binds.
    result = simulate_ssp(str(ssp_path), stop_time=20.0, step_size=0.01, parameter_set=paper_parameters(ssd))
    end = result[-1]
    target = end["Controller.x_target"]
    report(f"Segway.ssp in fmpy.ssp.simulate_ssp, h = 0.01: x(20) = {end['Plant.x']:.5f} m, "
           f"x_target = {target:.5f} m (model.md, continuous: 14.27733, 14.27834)")
    assert end["Controller.mode"] == 2 and not end["Controller.hold"]
    assert abs(end["Plant.x"] - target) < 0.01
    assert abs(end["Plant.v"]) < 0.01 and abs(end["Plant.theta"]) < 0.01
    # fmpy's loop passes values with a one-step delay (Jacobi), so the target is only near the continuous one.
    assert abs(target - 14.27834) < 0.1
    # The rider held the rod until t_hold (a row holds the values at the end of its step; the first row's inputs
    # are fmpy's initial connector values).
    held = result[(result["time"] > 0) & (result["time"] < T_HOLD - 0.015)]
    released = result[result["time"] > T_HOLD + 0.005]
    assert held["Plant.hold"].all() and not released["Plant.hold"].any()


def test_the_system_carries_the_annotation_omsimulator_takes_its_kind_from(ssd, ssp_path):
    """OMSimulator reads a system's kind only from its vendor annotation (org.openmodelica) on the system: here a
    weakly coupled co-simulation with its fixed-step master at 1 ms. The file still validates against the SSP 1.0
    schemas (the `ssd` fixture reads it with validation), whose ssc:Annotation takes any content."""
    import xml.etree.ElementTree as ET
    root = ET.fromstring(zipfile.ZipFile(ssp_path).read("SystemStructure.ssd"))
    ns = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
          "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
          "oms": "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"}
    (annotation,) = root.findall("ssd:System/ssd:Annotations/ssc:Annotation", ns)
    assert annotation.get("type") == "org.openmodelica"
    (master,) = annotation.findall("oms:Annotations/oms:SimulationInformation/oms:FixedStepMaster", ns)
    assert master.get("description") == "oms-ma" and float(master.get("stepSize")) == 1e-3
    assert ssd.system.name == "Segway"
