"""target/fmu/Segway.ssp: an SSP 1.0 system of SegwayPlant and SegwayController that fmpy reads (validating the
SystemStructure.ssd against the SSP 1.0 schema) and simulates with fmpy.ssp.simulate_ssp; and target/fmu/SegwayME.ssp,
the same system for tools that couple it as Model Exchange (one variable-step solver for both FMUs)."""

from __future__ import annotations

import math
import zipfile

import pytest
from fmpy.ssp.simulation import simulate_ssp
from fmpy.ssp.ssd import read_ssd

from conftest import FMU_DIR, PACK_HINT, fmu_path, report

SSP = FMU_DIR / "Segway.ssp"
SSP_ME = FMU_DIR / "SegwayME.ssp"
T_HOLD = 3.0
OMS_NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
          "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
          "oms": "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"}


def existing(path):
    if not path.is_file():
        pytest.fail(f"{path} is missing: {PACK_HINT}", pytrace=False)
    return path


@pytest.fixture(scope="module", params=[SSP, SSP_ME], ids=["Segway.ssp", "SegwayME.ssp"])
def either_path(request):
    return existing(request.param)


@pytest.fixture(scope="module")
def ssp_path():
    return existing(SSP)


@pytest.fixture(scope="module")
def ssd(ssp_path):
    return read_ssd(str(ssp_path))  # validates against the SSP 1.0 schema


@pytest.fixture(scope="module")
def either_ssd(either_path):
    return read_ssd(str(either_path))  # validates against the SSP 1.0 schema


def oms_simulation_information(path):
    import xml.etree.ElementTree as ET
    root = ET.fromstring(zipfile.ZipFile(path).read("SystemStructure.ssd"))
    (annotation,) = root.findall("ssd:System/ssd:Annotations/ssc:Annotation", OMS_NS)
    assert annotation.get("type") == "org.openmodelica"
    (information,) = annotation.findall("oms:Annotations/oms:SimulationInformation", OMS_NS)
    return information


def test_the_archive_holds_the_packed_fmus(either_path):
    with zipfile.ZipFile(either_path) as z:
        assert z.namelist()[0] == "SystemStructure.ssd"
        for identifier in ("SegwayPlant", "SegwayController"):
            assert z.read(f"resources/{identifier}.fmu") == fmu_path(identifier).read_bytes()


def test_the_loop_is_wired_both_ways(either_ssd):
    ssd = either_ssd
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


def test_parameters_are_the_papers_scenario(either_ssd):
    values = {p.name: float(p.value) for p in paper_parameters(either_ssd).parameters}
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
           f"x_target = {target:.5f} m (docs/model.md, continuous: 14.27733, 14.27834)")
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
    (master,) = oms_simulation_information(ssp_path)
    assert master.tag.endswith("}FixedStepMaster")
    assert master.get("description") == "oms-ma" and float(master.get("stepSize")) == 1e-3
    assert ssd.system.name == "Segway"


def test_the_model_exchange_system_is_strongly_coupled_under_cvode():
    """SegwayME.ssp: the same system, FMUs, wiring and parameters, with OMSimulator's annotation of a strongly
    coupled system (its importer then takes the FMUs as Model Exchange and integrates both with one solver),
    CVODE at a relative tolerance of 1e-8 and steps of at most 1e-5 s (see test_the_solver_settings_...). It
    validates as SSP 1.0 as well."""
    read_ssd(str(existing(SSP_ME)))
    (solver,) = oms_simulation_information(SSP_ME)
    assert solver.tag.endswith("}VariableStepSolver")
    assert solver.get("description") == "cvode"
    assert float(solver.get("relativeTolerance")) == 1e-8 and float(solver.get("maximumStepSize")) == 1e-5
    differing = ("oms:FixedStepMaster", "oms:VariableStepSolver", "oms:SimulationInformation", "ssd:Component ")
    with zipfile.ZipFile(SSP) as cs, zipfile.ZipFile(SSP_ME) as me:
        strip = lambda text: [l for l in text.decode().splitlines() if not any(d in l for d in differing)]
        assert strip(cs.read("SystemStructure.ssd")) == strip(me.read("SystemStructure.ssd"))


def ssd_root(path):
    import xml.etree.ElementTree as ET
    return ET.fromstring(zipfile.ZipFile(path).read("SystemStructure.ssd"))


def oms_annotations(node):
    """The oms:Annotations of node's ssd:Annotations/ssc:Annotation of type org.openmodelica, as both of
    OMSimulator's readers look them up (its library's Model.cpp and System.cpp; its Python API's utils.py)."""
    found = [a.find("oms:Annotations", OMS_NS) for a in node.findall("ssd:Annotations/ssc:Annotation", OMS_NS)
             if a.get("type") == "org.openmodelica"]
    return [f for f in found if f is not None]


def test_the_default_experiment_carries_omsimulators_result_settings(either_path):
    """OMSimulator's importer reads the result file, logging interval and buffer size from its annotation inside
    ssd:DefaultExperiment and, without one, warns "Wrong/deprecated content detected but successfully loaded"
    (Model::importFromSnapshot); an empty result file would write no results. The SSP 1.0 schema allows
    ssd:Annotations there (TDefaultExperiment), and the file still validates (read_ssd)."""
    read_ssd(str(either_path))
    (experiment,) = ssd_root(either_path).findall("ssd:DefaultExperiment", OMS_NS)
    assert (float(experiment.get("startTime")), float(experiment.get("stopTime"))) == (0.0, 20.0)
    (annotations,) = oms_annotations(experiment)
    (information,) = annotations.findall("oms:SimulationInformation", OMS_NS)
    assert information.get("resultFile") == either_path.stem + "_res.mat"
    assert float(information.get("loggingInterval")) == 0.01 and int(information.get("bufferSize")) > 0


@pytest.mark.parametrize("path, kind, solver_name, method", [
    (SSP, "CoSimulation", "oms_ma_default", "oms_ma"), (SSP_ME, "ModelExchange", "oms_me_solver", "cvode")],
    ids=["Segway.ssp", "SegwayME.ssp"])
def test_the_solver_settings_are_where_both_of_omsimulators_readers_look(path, kind, solver_name, method):
    """OMSimulator's library (its command line) takes the system's kind and settings from the child element of the
    system's oms:SimulationInformation, and refuses any child of a component but its connectors, geometry and
    parameter bindings; its Python API takes a component's interface from `implementation` and its solver from
    the attributes of oms:SimulationInformation, the one named `oms_ma_default` for a co-simulation component and
    `oms_me_solver` for a Model Exchange one (System.processElements) when no annotation of the component names
    another."""
    root = ssd_root(existing(path))
    components = root.findall("ssd:System/ssd:Elements/ssd:Component", OMS_NS)
    assert [c.get("implementation") for c in components] == [kind, kind]
    allowed = {f"{{{OMS_NS['ssd']}}}{tag}" for tag in ("Connectors", "ElementGeometry", "ParameterBindings")}
    assert all(child.tag in allowed for c in components for child in c)
    (annotations,) = oms_annotations(root.find("ssd:System", OMS_NS))
    (information,) = annotations.findall("oms:SimulationInformation", OMS_NS)
    assert (information.get("name"), information.get("method")) == (solver_name, method)
    (element,) = information
    if kind == "CoSimulation":
        assert element.tag.endswith("}FixedStepMaster") and element.get("description") == "oms-ma"
        assert float(information.get("fixedStepSize")) == float(element.get("stepSize")) == 1e-3
    else:
        assert element.tag.endswith("}VariableStepSolver") and element.get("description") == "cvode"
        for setting in ("relativeTolerance", "initialStepSize", "minimumStepSize", "maximumStepSize"):
            assert float(information.get(setting)) == float(element.get(setting)), setting
        # OMSimulator before its commit 1ffcd849 holds the connections over each step of at most this size: run
        # with acb56d9d, x(20) ends 2.6e-6 m from the continuous loop at 1e-5 s and 1.8e-3 m at 1 ms, where
        # Segway.ssp's co-simulation at 1 ms ends 1.2e-3 m from it (figures of a run of OMSimulator, which the
        # tests here cannot install).
        assert float(information.get("maximumStepSize")) <= 1e-5


def test_simulate_ssps_drift_from_the_continuous_loop_is_what_the_readme_quotes(ssd, ssp_path):
    """The README's figures beside its Segway.ssp snippet: x(20) from fmpy's SSP master at steps of 10 ms and 1 ms
    against the continuous closed loop's (docs/model.md, "Reference figures": 14.27733 m; the Co-Simulation
    Segway's 14.2773299408 to more digits)."""
    errors = []
    for step in (0.01, 0.001):
        result = simulate_ssp(str(ssp_path), stop_time=20.0, step_size=step, parameter_set=paper_parameters(ssd))
        errors.append(abs(result["Plant.x"][-1] - 14.2773299408))
    report(f"Segway.ssp in fmpy.ssp.simulate_ssp: |x(20) - continuous| = {errors[0]:.2e} m at 10 ms, "
           f"{errors[1]:.2e} m at 1 ms")
    # Measured 5.7e-2 and 7.7e-3 m (the README's figures): each within a factor of 2 of its figure, so that a
    # figure no longer true fails here; first order in the step.
    assert 5.7e-2 / 2 <= errors[0] <= 5.7e-2 * 2 and 7.7e-3 / 2 <= errors[1] <= 7.7e-3 * 2, errors
    assert 5 < errors[0] / errors[1] < 10, errors
