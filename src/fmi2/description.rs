//! The `modelDescription.xml` of a model, generated from its [`ModelInfo`] and variable table, so that the
//! description and the binary cannot disagree. The GUID is a name-based UUID of the description itself: stable
//! across builds, and different as soon as anything a master can see changes.

use std::io::Write;

use quick_xml::events::{BytesDecl, BytesEnd, BytesStart, Event};
use quick_xml::Writer;

use super::logging::LogCategory;
use super::model::Model;
use super::variables::{Causality, Value, Variable};

/// The namespace of the name-based GUIDs (and FMI 3.0 instantiation tokens) of this crate's FMUs.
const GUID_NAMESPACE: uuid::Uuid = uuid::Uuid::from_u128(0x6b1d_52a0_3c4e_4f0e_9a53_5e67_7761_7901);

/// SI base-unit exponents (kg, m, s, rad) of each unit a variable table may use.
const UNITS: &[(&str, [i32; 4])] = &[
    ("1", [0, 0, 0, 0]),
    ("kg", [1, 0, 0, 0]),
    ("m", [0, 1, 0, 0]),
    ("s", [0, 0, 1, 0]),
    ("rad", [0, 0, 0, 1]),
    ("1/rad", [0, 0, 0, -1]),
    ("m/s", [0, 1, -1, 0]),
    ("m/s2", [0, 1, -2, 0]),
    ("rad/s", [0, 0, -1, 1]),
    ("rad/s2", [0, 0, -2, 1]),
    ("kg.m2", [1, 2, 0, 0]),
    ("N", [1, 1, -2, 0]),
    ("N.s", [1, 1, -1, 0]),
    ("N.m", [1, 2, -2, 0]),
    ("N.m/s", [1, 2, -3, 0]),
    ("N.m/rad", [1, 2, -2, -1]),
    ("N.m.s/rad", [1, 2, -1, -1]),
];

/// The base-unit exponents of `unit`, if the crate knows it.
pub fn base_unit(unit: &str) -> Option<[i32; 4]> {
    UNITS.iter().find(|(name, _)| *name == unit).map(|(_, e)| *e)
}

/// The GUID of model `M`.
pub fn guid<M: Model>() -> String {
    name_based_id(&render::<M>(""))
}

/// The name-based UUID of a description rendered without its identifier, in braces: stable across builds, and
/// different as soon as anything of the description changes.
pub(crate) fn name_based_id(description: &[u8]) -> String {
    format!("{{{}}}", uuid::Uuid::new_v5(&GUID_NAMESPACE, description))
}

/// The complete `modelDescription.xml` of model `M`.
pub fn model_description<M: Model>() -> String {
    String::from_utf8(render::<M>(&guid::<M>())).expect("the description is UTF-8")
}

/// Shortest text that reads back as the same f64 (Rust's `Display` for floats round-trips).
pub(crate) fn real(x: f64) -> String {
    format!("{x}")
}

pub(crate) struct Xml(Writer<Vec<u8>>);

impl Xml {
    /// A document that starts with the XML declaration.
    pub(crate) fn new() -> Xml {
        let mut xml = Xml(Writer::new_with_indent(Vec::new(), b' ', 2));
        xml.0.write_event(Event::Decl(BytesDecl::new("1.0", Some("UTF-8"), None))).expect("writing to memory");
        xml
    }

    /// The document's bytes, ending in a newline.
    pub(crate) fn finish(self) -> Vec<u8> {
        let mut bytes = self.0.into_inner();
        bytes.write_all(b"\n").expect("writing to memory");
        bytes
    }

    pub(crate) fn open(&mut self, name: &str, attributes: &[(&str, &str)]) {
        let element = BytesStart::new(name).with_attributes(attributes.iter().copied());
        self.0.write_event(Event::Start(element)).expect("writing to memory");
    }

    pub(crate) fn close(&mut self, name: &str) {
        self.0.write_event(Event::End(BytesEnd::new(name))).expect("writing to memory");
    }

    pub(crate) fn empty(&mut self, name: &str, attributes: &[(&str, &str)]) {
        let element = BytesStart::new(name).with_attributes(attributes.iter().copied());
        self.0.write_event(Event::Empty(element)).expect("writing to memory");
    }
}

fn render<M: Model>(guid: &str) -> Vec<u8> {
    let info = &M::INFO;
    let caps = &info.capabilities;
    let mut xml = Xml::new();
    xml.open(
        "fmiModelDescription",
        &[
            ("fmiVersion", "2.0"),
            ("modelName", info.identifier),
            ("guid", guid),
            ("description", info.description),
            ("generationTool", GENERATION_TOOL),
            ("variableNamingConvention", "flat"),
            ("numberOfEventIndicators", &M::EVENT_INDICATORS.to_string()),
        ],
    );
    let flag = |b: bool| if b { "true" } else { "false" };
    let max_order = caps.max_output_derivative_order.to_string();
    // The same binary serves both interfaces under the same identifier; the state capabilities are the same.
    xml.empty(
        "ModelExchange",
        &[
            ("modelIdentifier", info.identifier),
            ("needsExecutionTool", "false"),
            // fmi2CompletedIntegratorStep is where the FMU asks for the event that takes in a discrete input a
            // master set in Continuous-Time Mode (the FMU Compliance Checker does): the call is needed.
            ("completedIntegratorStepNotNeeded", "false"),
            ("canBeInstantiatedOnlyOncePerProcess", "false"),
            ("canNotUseMemoryManagementFunctions", "true"),
            ("canGetAndSetFMUstate", flag(caps.can_get_and_set_fmu_state)),
            ("canSerializeFMUstate", flag(caps.can_serialize_fmu_state)),
            ("providesDirectionalDerivative", flag(caps.provides_directional_derivative)),
        ],
    );
    xml.empty(
        "CoSimulation",
        &[
            ("modelIdentifier", info.identifier),
            ("needsExecutionTool", "false"),
            ("canHandleVariableCommunicationStepSize", "true"),
            ("canInterpolateInputs", flag(caps.can_interpolate_inputs)),
            ("maxOutputDerivativeOrder", &max_order),
            ("canRunAsynchronuously", "false"),
            ("canBeInstantiatedOnlyOncePerProcess", "false"),
            ("canNotUseMemoryManagementFunctions", "true"),
            ("canGetAndSetFMUstate", flag(caps.can_get_and_set_fmu_state)),
            ("canSerializeFMUstate", flag(caps.can_serialize_fmu_state)),
            ("providesDirectionalDerivative", flag(caps.provides_directional_derivative)),
        ],
    );

    write_units::<M>(&mut xml, &[]);

    if !info.types.is_empty() {
        xml.open("TypeDefinitions", &[]);
        for ty in info.types {
            xml.open("SimpleType", &[("name", ty.name), ("description", ty.description)]);
            xml.open("Enumeration", &[]);
            for (i, (item, description)) in ty.items.iter().enumerate() {
                let value = (i + 1).to_string();
                xml.empty("Item", &[("name", item), ("value", &value), ("description", description)]);
            }
            xml.close("Enumeration");
            xml.close("SimpleType");
        }
        xml.close("TypeDefinitions");
    }

    write_log_categories_and_experiment::<M>(&mut xml, "fmi2");

    xml.open("ModelVariables", &[]);
    for (vr, var) in M::VARIABLES.iter().enumerate() {
        write_variable(&mut xml, vr, var);
    }
    xml.close("ModelVariables");

    write_model_structure::<M>(&mut xml);
    xml.close("fmiModelDescription");
    xml.finish()
}

/// The `generationTool` of every description.
pub(crate) const GENERATION_TOOL: &str = concat!("segway-fmu ", env!("CARGO_PKG_VERSION"));

/// `<LogCategories>` and `<DefaultExperiment>`, which both standards write alike but for the names of the statuses
/// (`status_prefix`: `fmi2`, `fmi3`).
pub(crate) fn write_log_categories_and_experiment<M: Model>(xml: &mut Xml, status_prefix: &str) {
    xml.open("LogCategories", &[]);
    for category in LogCategory::ALL {
        xml.empty("Category", &[("name", category.name()), ("description", &category.description(status_prefix))]);
    }
    xml.empty("Category", &[("name", LogCategory::LOG_ALL), ("description", "All of the categories above")]);
    xml.close("LogCategories");

    let experiment = &M::INFO.default_experiment;
    xml.empty(
        "DefaultExperiment",
        &[
            ("startTime", &real(experiment.start_time)),
            ("stopTime", &real(experiment.stop_time)),
            ("stepSize", &real(experiment.step_size)),
        ],
    );
}

/// `<UnitDefinitions>`: every unit of the table's Real variables, then the `extra` ones not among them.
pub(crate) fn write_units<M: Model>(xml: &mut Xml, extra: &[&'static str]) {
    let mut units: Vec<&str> = Vec::new();
    for var in M::VARIABLES {
        if let Value::Real { unit: Some(unit), .. } = var.value {
            if !units.contains(&unit) {
                units.push(unit);
            }
        }
    }
    for unit in extra {
        if !units.contains(unit) {
            units.push(unit);
        }
    }
    if units.is_empty() {
        return;
    }
    xml.open("UnitDefinitions", &[]);
    for unit in units {
        xml.open("Unit", &[("name", unit)]);
        let exponents = base_unit(unit).unwrap_or([0; 4]);
        let texts: Vec<String> = exponents.iter().map(|e| e.to_string()).collect();
        let attributes: Vec<(&str, &str)> = ["kg", "m", "s", "rad"]
            .iter()
            .zip(&texts)
            .zip(exponents)
            .filter(|(_, e)| *e != 0)
            .map(|((name, text), _)| (*name, text.as_str()))
            .collect();
        xml.empty("BaseUnit", &attributes);
        xml.close("Unit");
    }
    xml.close("UnitDefinitions");
}

/// The 1-based `ScalarVariable` index of the variable `name`; a name that is not in the table is a bug of the
/// model's table, reported when its description is first generated (a unit test generates every one).
fn index_of<M: Model>(name: &str) -> usize {
    let position = M::VARIABLES.iter().position(|v| v.name == name);
    position.unwrap_or_else(|| panic!("{}: the table refers to '{name}', which is not in it", M::INFO.identifier)) + 1
}

fn write_variable<M: Model>(xml: &mut Xml, vr: usize, var: &Variable<M>) {
    let vr = vr.to_string();
    let mut attributes = vec![
        ("name", var.name),
        ("valueReference", vr.as_str()),
        ("description", var.description),
        ("causality", var.causality.name()),
        ("variability", var.variability.name()),
    ];
    if let Some(initial) = var.initial {
        attributes.push(("initial", initial.name()));
    }
    xml.open("ScalarVariable", &attributes);
    let (element, typed) = match &var.value {
        Value::Real { unit, start, min, max, .. } => {
            let mut typed = Vec::new();
            if let Some(unit) = unit {
                typed.push(("unit", unit.to_string()));
            }
            if let Some(state) = var.derivative_of {
                typed.push(("derivative", index_of::<M>(state).to_string()));
            }
            if var.reinit {
                typed.push(("reinit", "true".to_string()));
            }
            for (name, value) in [("min", min), ("max", max), ("start", start)] {
                if let Some(value) = value {
                    typed.push((name, real(*value)));
                }
            }
            ("Real", typed)
        }
        Value::Integer { start, min, max, .. } => {
            let typed = [("min", min), ("max", max), ("start", start)]
                .into_iter()
                .filter_map(|(name, value)| value.map(|v| (name, v.to_string())))
                .collect();
            ("Integer", typed)
        }
        Value::Enumeration { type_name, start, .. } => {
            let mut typed = vec![("declaredType", type_name.to_string())];
            if let Some(start) = start {
                typed.push(("start", start.to_string()));
            }
            ("Enumeration", typed)
        }
        Value::Boolean { start, .. } => {
            let typed = start.map(|s| ("start", s.to_string())).into_iter().collect();
            ("Boolean", typed)
        }
    };
    let typed: Vec<(&str, &str)> = typed.iter().map(|(k, v)| (*k, v.as_str())).collect();
    xml.empty(element, &typed);
    xml.close("ScalarVariable");
}

/// An `<Unknown>` of the model structure, with its dependencies (sorted, as the standard asks) when declared.
fn write_unknown<M: Model>(xml: &mut Xml, index: usize, dependencies: Option<&[&str]>) {
    let position = index.to_string();
    match dependencies {
        None => xml.empty("Unknown", &[("index", &position)]),
        Some(names) => {
            let mut indices: Vec<usize> = names.iter().map(|name| index_of::<M>(name)).collect();
            indices.sort_unstable();
            indices.dedup();
            let list: Vec<String> = indices.iter().map(|i| i.to_string()).collect();
            xml.empty("Unknown", &[("index", &position), ("dependencies", &list.join(" "))]);
        }
    }
}

fn write_model_structure<M: Model>(xml: &mut Xml) {
    let table = M::VARIABLES;
    // (1-based index, variable) of the variables that pass `filter`.
    let rows = |filter: &dyn Fn(&Variable<M>) -> bool| -> Vec<(usize, &Variable<M>)> {
        table.iter().enumerate().filter(|(_, v)| filter(v)).map(|(i, v)| (i + 1, v)).collect()
    };
    xml.open("ModelStructure", &[]);
    let outputs = rows(&|v| v.causality == Causality::Output);
    if !outputs.is_empty() {
        xml.open("Outputs", &[]);
        for (i, var) in outputs {
            write_unknown::<M>(xml, i, var.depends_on);
        }
        xml.close("Outputs");
    }
    let derivatives = rows(&|v| v.derivative_of.is_some());
    if !derivatives.is_empty() {
        xml.open("Derivatives", &[]);
        for (i, var) in derivatives {
            write_unknown::<M>(xml, i, var.depends_on);
        }
        xml.close("Derivatives");
    }
    // The standard's definition (section 2.2.8); see `Variable::is_initial_unknown`. Dependencies left out mean
    // "depends on all knowns", which is always true.
    let initial_unknowns = rows(&|v| v.is_initial_unknown(table));
    if !initial_unknowns.is_empty() {
        xml.open("InitialUnknowns", &[]);
        for (i, var) in initial_unknowns {
            write_unknown::<M>(xml, i, var.initial_depends_on);
        }
        xml.close("InitialUnknowns");
    }
    xml.close("ModelStructure");
}
