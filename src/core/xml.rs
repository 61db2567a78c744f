//! What both fronts' description writers share: the XML writer, the units of the variable tables (SI base-unit
//! exponents), the log categories and default experiment (alike in both standards but for the statuses' names),
//! the name-based ids of GUIDs and instantiation tokens, and the generation tool.

use std::io::Write;

use quick_xml::events::{BytesDecl, BytesEnd, BytesStart, Event};
use quick_xml::Writer;

use super::logging::LogCategory;
use super::model::Model;
use super::state::Standard;
use super::variables::Value;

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

/// The name-based UUID of a description rendered without its identifier, in braces: stable across builds, and
/// different as soon as anything of the description changes.
pub(crate) fn name_based_id(description: &[u8]) -> String {
    format!("{{{}}}", uuid::Uuid::new_v5(&GUID_NAMESPACE, description))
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

/// The `generationTool` of every description.
pub(crate) const GENERATION_TOOL: &str = concat!("segway-fmu ", env!("CARGO_PKG_VERSION"));

/// `<LogCategories>` and `<DefaultExperiment>`, which both standards write alike but for the names of the statuses
/// (`Standard::prefix`).
pub(crate) fn write_log_categories_and_experiment<M: Model>(xml: &mut Xml, standard: Standard) {
    xml.open("LogCategories", &[]);
    for category in LogCategory::ALL {
        xml.empty("Category", &[("name", category.name()), ("description", &category.description(standard))]);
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
