//! The system file `Segway.ssp` (SSP 1.0): SegwayPlant and SegwayController as two components, the plant state
//! wired to the controller's inputs and the torque and hold back to the plant, with the parameter values of a
//! scenario. The connectors, connections and parameter values are read off the two models' variable tables, so
//! the system file cannot name a variable the FMUs do not have. The archive is written by the same deterministic
//! zip writer as the `.fmu` files.

use std::io;

use quick_xml::events::{BytesDecl, Event};
use quick_xml::Writer;

use segway_fmu::core::variables::BaseType;
use segway_fmu::core::{Causality, Model, Value};
use segway_fmu::fmus::controller::Controller;
use segway_fmu::fmus::Plant;
use segway_fmu::package::archive_bytes;

const SSD: &str = "http://ssp-standard.org/SSP1/SystemStructureDescription";
const SSC: &str = "http://ssp-standard.org/SSP1/SystemStructureCommon";
const SSV: &str = "http://ssp-standard.org/SSP1/SystemStructureParameterValues";
/// The namespace of OMSimulator's vendor annotations, as OMSimulator writes it.
const OMS: &str = "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd";

/// How the tools that read the system's kind from the file should couple the two FMUs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Coupling {
    /// Co-Simulation at the fixed communication step [`STEP_SIZE`] (`Segway.ssp`): what every SSP tool runs.
    CoSimulation,
    /// Model Exchange, both FMUs integrated by one variable-step solver (`SegwayME.ssp`): the controller's torque
    /// is evaluated at every derivative evaluation, so the loop has none of the sampling drift of a fixed step.
    ModelExchange,
}

impl Coupling {
    /// The archive's file name.
    pub fn file_name(self) -> &'static str {
        match self {
            Coupling::CoSimulation => "Segway.ssp",
            Coupling::ModelExchange => "SegwayME.ssp",
        }
    }

    /// The interface each component is run through (SSP 1.0's `implementation` of a component), the same as the
    /// system's kind: OMSimulator's Python API reads it and runs a component marked "CoSimulation" as
    /// co-simulation whatever the system says.
    fn implementation(self) -> &'static str {
        match self {
            Coupling::CoSimulation => "CoSimulation",
            Coupling::ModelExchange => "ModelExchange",
        }
    }

    /// The result file OMSimulator writes unless told another (`--resultFile`): named after the system file.
    fn result_file(self) -> &'static str {
        match self {
            Coupling::CoSimulation => "Segway_res.mat",
            Coupling::ModelExchange => "SegwayME_res.mat",
        }
    }
}

/// The scenario the system file is parametrized for.
#[derive(Clone, Copy, Debug)]
pub struct Scenario {
    pub theta_i: f64,
    pub t_hold: f64,
    pub stop_time: f64,
}

/// One component of the system: an FMU in `resources/` and its variables as connectors.
struct Component {
    name: &'static str,
    identifier: &'static str,
    /// (name, causality, C type) of every input and output.
    connectors: Vec<(&'static str, Causality, BaseType)>,
    /// (name, value) of every Real parameter: the model's start value or the scenario's.
    parameters: Vec<(&'static str, f64)>,
}

/// The component `name` for model `M`: its inputs and outputs, and its Real parameters at their start values,
/// or at `values` where those name them (which may also set start values of other variables, such as the
/// plant's initial tilt).
fn component<M: Model>(name: &'static str, values: &[(&'static str, f64)]) -> Component {
    let table = M::VARIABLES;
    let connectors = table
        .iter()
        .filter(|v| matches!(v.causality, Causality::Input | Causality::Output))
        .map(|v| (v.name, v.causality, v.base_type()))
        .collect();
    let mut parameters: Vec<(&'static str, f64)> = table
        .iter()
        .filter(|v| v.causality == Causality::Parameter)
        .filter_map(|v| match v.value {
            // Enumerations (the plant's `dynamics`) keep their default: SSP gives them by item name, which not
            // every importer maps onto the FMU's integer.
            Value::Real { start: Some(start), .. } => Some((v.name, start)),
            _ => None,
        })
        .collect();
    for &(name, value) in values {
        assert!(table.iter().any(|v| v.name == name), "{} has no variable '{name}'", M::INFO.identifier);
        match parameters.iter_mut().find(|(n, _)| *n == name) {
            Some(entry) => entry.1 = value,
            None => parameters.push((name, value)),
        }
    }
    Component { name, identifier: M::INFO.identifier, connectors, parameters }
}

/// The two components, parametrized for `scenario`.
fn components(scenario: &Scenario) -> [Component; 2] {
    [
        component::<Plant>("Plant", &[("theta", scenario.theta_i)]),
        component::<Controller>("Controller", &[("theta_i", scenario.theta_i), ("t_hold", scenario.t_hold), ("theta", scenario.theta_i)]),
    ]
}

/// Every input of one component fed by the output of the same name of another: (from, output, to, input).
fn connections(components: &[Component]) -> Vec<(&'static str, &'static str, &'static str, &'static str)> {
    let mut wires = Vec::new();
    for to in components {
        for &(input, _, _) in to.connectors.iter().filter(|c| c.1 == Causality::Input) {
            for from in components.iter().filter(|c| c.name != to.name) {
                if from.connectors.iter().any(|&(n, k, _)| n == input && k == Causality::Output) {
                    wires.push((from.name, input, to.name, input));
                }
            }
        }
    }
    wires
}

/// The system-level parameter binding, with names qualified by the component (SSP 1.0, ParameterBinding: "the
/// hierarchical names of the variables of those elements are formed by prepending the element name and a dot").
fn write_parameter_bindings(w: &mut Writer<Vec<u8>>, components: &[Component]) -> io::Result<()> {
    w.create_element("ssd:ParameterBindings").write_inner_content(|w| {
        w.create_element("ssd:ParameterBinding").write_inner_content(|w| {
            w.create_element("ssd:ParameterValues").write_inner_content(|w| {
                let set = w.create_element("ssv:ParameterSet").with_attributes([("version", "1.0"), ("name", "paper")]);
                set.write_inner_content(|w| {
                    w.create_element("ssv:Parameters").write_inner_content(|w| {
                        for c in components {
                            for &(name, value) in &c.parameters {
                                let qualified = format!("{}.{name}", c.name);
                                w.create_element("ssv:Parameter").with_attribute(("name", qualified.as_str())).write_inner_content(
                                    |w| w.create_element("ssv:Real").with_attribute(("value", value.to_string().as_str())).write_empty().map(drop),
                                )?;
                            }
                        }
                        Ok(())
                    })?;
                    Ok(())
                })?;
                Ok(())
            })?;
            Ok(())
        })?;
        Ok(())
    })?;
    Ok(())
}

fn write_component(w: &mut Writer<Vec<u8>>, c: &Component, coupling: Coupling) -> io::Result<()> {
    let source = format!("resources/{}.fmu", c.identifier);
    let attributes = [
        ("name", c.name),
        ("type", "application/x-fmu-sharedlibrary"),
        ("source", &source),
        ("implementation", coupling.implementation()),
    ];
    w.create_element("ssd:Component").with_attributes(attributes).write_inner_content(|w| {
        w.create_element("ssd:Connectors").write_inner_content(|w| {
            for &(name, causality, ty) in &c.connectors {
                let connector = w.create_element("ssd:Connector").with_attributes([("name", name), ("kind", causality.name())]);
                connector.write_inner_content(|w| w.create_element(format!("ssc:{}", ty.name())).write_empty().map(drop))?;
            }
            Ok(())
        })?;
        Ok(())
    })?;
    Ok(())
}

fn write_system(w: &mut Writer<Vec<u8>>, scenario: &Scenario, coupling: Coupling) -> io::Result<()> {
    let components = components(scenario);
    let generation_tool = concat!("segway-fmu ", env!("CARGO_PKG_VERSION"));
    let root = [
        ("xmlns:ssd", SSD),
        ("xmlns:ssc", SSC),
        ("xmlns:ssv", SSV),
        ("version", "1.0"),
        ("name", "Segway"),
        ("generationTool", generation_tool),
    ];
    w.create_element("ssd:SystemStructureDescription").with_attributes(root).write_inner_content(|w| {
        let system = [("name", "Segway"), ("description", "The Segway plant and its two-mode controller in a closed loop")];
        w.create_element("ssd:System").with_attributes(system).write_inner_content(|w| {
            // The schema puts the bindings of an element before its elements.
            write_parameter_bindings(w, &components)?;
            w.create_element("ssd:Elements").write_inner_content(|w| components.iter().try_for_each(|c| write_component(w, c, coupling)))?;
            w.create_element("ssd:Connections").write_inner_content(|w| {
                for (from, output, to, input) in connections(&components) {
                    let ends = [("startElement", from), ("startConnector", output), ("endElement", to), ("endConnector", input)];
                    w.create_element("ssd:Connection").with_attributes(ends).write_empty()?;
                }
                Ok(())
            })?;
            write_tool_annotations(w, coupling)?;
            Ok(())
        })?;
        let stop = scenario.stop_time.to_string();
        let experiment = w.create_element("ssd:DefaultExperiment").with_attributes([("startTime", "0"), ("stopTime", &stop)]);
        experiment.write_inner_content(|w| {
            // OMSimulator's importer reads its result settings from its annotation here, and warns of
            // "deprecated content" when the annotation is missing.
            let results = [("resultFile", coupling.result_file()), ("loggingInterval", LOGGING_INTERVAL), ("bufferSize", "10")];
            write_oms_annotation(w, |w| w.create_element("oms:SimulationInformation").with_attributes(results).write_empty().map(drop))
        })?;
        Ok(())
    })?;
    Ok(())
}

/// The communication step of `Segway.ssp` (1 ms: the two-FMU loop's drift from the continuous one is then about a
/// millimetre), for the tools that take it from the file.
pub const STEP_SIZE: f64 = 1e-3;

/// The largest step of the solver of `SegwayME.ssp`. OMSimulator's strongly coupled system before its commit
/// 1ffcd849 (July 2026; acb56d9d is such a version) passes the connections between the FMUs once per step of at
/// most this size and holds them over it, so that the torque is sampled as in a co-simulation: at 1 ms that loop
/// ended 1.8e-3 m from the continuous one, further than `Segway.ssp` at 1 ms (1.2e-3 m), and at 1e-5 s within
/// 2.6e-6 m. Later versions pass them at every evaluation of the right-hand side, where the bound only costs steps.
pub const MAXIMUM_STEP_SIZE: f64 = 1e-5;

/// How often OMSimulator writes the results (s): every 10 ms, rather than at every solver step.
const LOGGING_INTERVAL: &str = "0.01";

/// The relative tolerance of `SegwayME.ssp`'s solver. OMSimulator's command line replaces it with its own
/// `--tolerance` (1e-4 unless given).
const RELATIVE_TOLERANCE: &str = "1e-08";

/// An element's attributes, (name, value) in order.
type Attributes<'a> = Vec<(&'a str, &'a str)>;

/// `ssd:Annotations` holding one `ssc:Annotation` of OMSimulator's (SSP 1.0 allows `ssc:Annotation` with any
/// content for exactly this), whose `oms:Annotations` element `content` writes.
fn write_oms_annotation(w: &mut Writer<Vec<u8>>, content: impl FnOnce(&mut Writer<Vec<u8>>) -> io::Result<()>) -> io::Result<()> {
    w.create_element("ssd:Annotations").write_inner_content(|w| {
        w.create_element("ssc:Annotation").with_attribute(("type", "org.openmodelica")).write_inner_content(|w| {
            w.create_element("oms:Annotations").with_attribute(("xmlns:oms", OMS)).write_inner_content(content)?;
            Ok(())
        })?;
        Ok(())
    })?;
    Ok(())
}

/// The system's vendor annotation (SSP 1.0 itself has no field for the kind of a system). OMSimulator, the
/// reference SSP tool, takes a system's kind from it and without one refuses the file. It has two readers, and
/// the solver is written where each looks:
///
/// - the library's importer (the command line, `oms_importFile`) reads the kind and the settings from a child
///   element of `oms:SimulationInformation`: `oms:FixedStepMaster` (a weakly coupled co-simulation system, its
///   master algorithm "oms-ma") or `oms:VariableStepSolver` (a strongly coupled system, whose FMUs it imports as
///   Model Exchange);
/// - its Python API reads only the attributes of `oms:SimulationInformation` (`name`, `method` and the step and
///   tolerance settings), and gives each component whose own annotation names no solver the solver it names
///   `oms_ma_default` (a co-simulation component) or `oms_me_solver` (a Model Exchange one) when the system
///   declares one of that name. The library's importer refuses annotations on a component, so the system's
///   solver carries that name.
fn write_tool_annotations(w: &mut Writer<Vec<u8>>, coupling: Coupling) -> io::Result<()> {
    write_oms_annotation(w, |w| {
        let step = STEP_SIZE.to_string();
        let maximum_step = MAXIMUM_STEP_SIZE.to_string();
        let (information, solver_element, solver): (Attributes, &str, Attributes) = match coupling {
            Coupling::CoSimulation => (
                vec![("name", "oms_ma_default"), ("method", "oms_ma"), ("fixedStepSize", &step)],
                "oms:FixedStepMaster",
                vec![("description", "oms-ma"), ("stepSize", &step), ("relativeTolerance", "1e-06")],
            ),
            Coupling::ModelExchange => {
                let steps = [("initialStepSize", "1e-06"), ("minimumStepSize", "1e-12"), ("maximumStepSize", maximum_step.as_str())];
                let mut information = vec![("name", "oms_me_solver"), ("method", "cvode"), ("relativeTolerance", RELATIVE_TOLERANCE)];
                information.extend(steps);
                let mut solver = vec![("description", "cvode"), ("relativeTolerance", RELATIVE_TOLERANCE)];
                solver.extend(steps);
                (information, "oms:VariableStepSolver", solver)
            }
        };
        w.create_element("oms:SimulationInformation").with_attributes(information).write_inner_content(|w| {
            w.create_element(solver_element).with_attributes(solver).write_empty().map(drop)
        })?;
        Ok(())
    })
}

/// `SystemStructure.ssd` for `scenario`. Reals are written in Rust's shortest round-trip form.
pub fn system_structure(scenario: &Scenario, coupling: Coupling) -> String {
    let mut w = Writer::new_with_indent(Vec::new(), b' ', 2);
    w.write_event(Event::Decl(BytesDecl::new("1.0", Some("UTF-8"), None))).expect("writing to memory");
    write_system(&mut w, scenario, coupling).expect("writing to memory");
    let mut text = String::from_utf8(w.into_inner()).expect("the system structure is UTF-8");
    text.push('\n');
    text
}

/// The `.ssp` archive: the system structure, then the two FMUs under `resources/`.
pub fn ssp_bytes(scenario: &Scenario, coupling: Coupling, plant_fmu: &[u8], controller_fmu: &[u8]) -> io::Result<Vec<u8>> {
    let ssd = system_structure(scenario, coupling);
    archive_bytes(&[
        ("SystemStructure.ssd".to_string(), ssd.as_bytes(), 0o644),
        (format!("resources/{}.fmu", Plant::INFO.identifier), plant_fmu, 0o644),
        (format!("resources/{}.fmu", Controller::INFO.identifier), controller_fmu, 0o644),
    ])
}

#[cfg(test)]
mod tests {
    use super::*;

    const PAPER: Scenario = Scenario { theta_i: std::f64::consts::PI / 12.0, t_hold: 3.0, stop_time: 20.0 };

    #[test]
    fn the_loop_is_closed_both_ways() {
        let wires = connections(&components(&PAPER));
        for state in ["x", "v", "theta", "omega"] {
            assert!(wires.contains(&("Plant", state, "Controller", state)), "{state}");
        }
        assert!(wires.contains(&("Controller", "torque", "Plant", "torque")));
        assert!(wires.contains(&("Controller", "hold", "Plant", "hold")));
        assert_eq!(wires.len(), 6);
    }

    #[test]
    fn scenario_values_are_bound() {
        let ssd = system_structure(&Scenario { theta_i: 0.5, t_hold: 2.0, stop_time: 20.0 }, Coupling::CoSimulation);
        for text in [
            r#"<ssv:Parameter name="Plant.theta">"#,
            r#"<ssv:Parameter name="Controller.theta_i">"#,
            r#"<ssv:Real value="0.5"/>"#,
            r#"<ssv:Parameter name="Controller.t_hold">"#,
            r#"<ssv:Real value="2"/>"#,
            r#"<ssv:Parameter name="Plant.wheel_mass">"#,
        ] {
            assert!(ssd.contains(text), "{text} missing");
        }
        // Each name is bound once.
        assert_eq!(ssd.matches(r#"name="Controller.theta_i""#).count(), 1);
    }

    #[test]
    fn archive_is_deterministic() {
        let a = ssp_bytes(&PAPER, Coupling::CoSimulation, b"plant", b"controller").unwrap();
        assert_eq!(a, ssp_bytes(&PAPER, Coupling::CoSimulation, b"plant", b"controller").unwrap());
    }

    #[test]
    fn the_two_couplings_differ_only_in_the_kind_the_solver_and_the_result_file() {
        let (cs, me) = (system_structure(&PAPER, Coupling::CoSimulation), system_structure(&PAPER, Coupling::ModelExchange));
        assert!(cs.contains(r#"<oms:FixedStepMaster description="oms-ma" stepSize="0.001""#) && !cs.contains("VariableStepSolver"));
        assert!(me.contains(r#"<oms:VariableStepSolver description="cvode" relativeTolerance="1e-08""#) && !me.contains("FixedStepMaster"));
        assert_eq!(cs.matches(r#"implementation="CoSimulation""#).count(), 2);
        assert_eq!(me.matches(r#"implementation="ModelExchange""#).count(), 2);
        let differing = ["oms:FixedStepMaster", "oms:VariableStepSolver", "oms:SimulationInformation", "ssd:Component "];
        let without_them = |text: &str| -> Vec<String> {
            text.lines().filter(|l| !differing.iter().any(|d| l.contains(d))).map(str::to_string).collect()
        };
        assert_eq!(without_them(&cs), without_them(&me));
    }
}
