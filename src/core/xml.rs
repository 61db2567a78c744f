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

/// The `version` of every description: the crate's, so an archive names the release it belongs to.
pub(crate) const VERSION: &str = env!("CARGO_PKG_VERSION");

/// The `copyright` of every description, as `LICENSE` states it.
pub(crate) const COPYRIGHT: &str = "Copyright (c) 2026 The segway-fmu developers";

/// The `license` of every description: the SPDX identifier of `LICENSE` (and of `Cargo.toml`'s `license`), whose
/// text every archive carries in `documentation/licenses/`.
pub(crate) const LICENSE: &str = "MIT";

/// `description` with `generationDateAndTime="date"` after its `generationTool`. The date is the packing's, not
/// the model's: it stays out of what the GUID and the instantiation token are made of (the binary works those out
/// from its compiled-in description, which knows no date), so archives of the same model packed from two commits
/// share their GUID and binary and differ only in this attribute. `None` when `description` has no
/// `generationTool` of this crate.
pub fn with_generation_date(description: &str, date: &str) -> Option<String> {
    let tool = format!("generationTool=\"{GENERATION_TOOL}\"");
    let at = description.find(&tool)? + tool.len();
    Some(format!("{} generationDateAndTime=\"{date}\"{}", &description[..at], &description[at..]))
}

/// `seconds` since 1970-01-01T00:00:00Z as FMI's `generationDateAndTime` (xs:dateTime in UTC, `YYYY-MM-DDThh:mm:ssZ`).
/// The civil date of a day count by the proleptic Gregorian calendar (eras of 400 years, years from March).
pub fn iso8601_utc(seconds: u64) -> String {
    let (days, time) = (seconds / 86_400, seconds % 86_400);
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let day_of_era = z - era * 146_097;
    let year_of_era = (day_of_era - day_of_era / 1460 + day_of_era / 36_524 - day_of_era / 146_096) / 365;
    let day_of_year = day_of_era - (365 * year_of_era + year_of_era / 4 - year_of_era / 100);
    let month_index = (5 * day_of_year + 2) / 153;
    let day = day_of_year - (153 * month_index + 2) / 5 + 1;
    let month = if month_index < 10 { month_index + 3 } else { month_index - 9 };
    let year = year_of_era + era * 400 + i64::from(month <= 2);
    format!("{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}Z", time / 3600, time / 60 % 60, time % 60)
}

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
