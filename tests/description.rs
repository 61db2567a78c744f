//! The generated model descriptions: the committed root `modelDescription.xml` is SegwayPlant's, byte for byte;
//! every model's description is structurally what FMI 2.0 asks for (checked on the parsed XML, against rules
//! written out here from the standard, not from the generator); and the GUID is a stable function of the
//! interface that changes when the interface does.

use std::collections::{BTreeSet, HashMap};

use quick_xml::events::{BytesStart, Event};
use quick_xml::Reader;

use segway_fmu::fmi2::description::{guid, model_description};
use segway_fmu::core::model::{Capabilities, Context, DefaultExperiment, ModelInfo};
use segway_fmu::core::{Causality, FmiResult, Initial, Model, Variable};
use segway_fmu::registry::{self, MODELS};
use segway_fmu::core::xml::{iso8601_utc, with_generation_date};
use segway_fmu::provenance::{generation_date_from, FALLBACK_EPOCH};

// ------------------------------------------------------------------------------------------------------------
// A small element tree of the parsed XML
// ------------------------------------------------------------------------------------------------------------

#[derive(Debug)]
struct Element {
    name: String,
    attributes: Vec<(String, String)>,
    children: Vec<Element>,
}

impl Element {
    fn from_start(start: &BytesStart) -> Element {
        let name = String::from_utf8(start.name().as_ref().to_vec()).expect("UTF-8 element name");
        let attributes = start
            .attributes()
            .map(|a| {
                let a = a.expect("well-formed attribute");
                let key = String::from_utf8(a.key.as_ref().to_vec()).expect("UTF-8 attribute name");
                (key, a.unescape_value().expect("well-formed attribute value").into_owned())
            })
            .collect();
        Element { name, attributes, children: Vec::new() }
    }

    fn attr(&self, key: &str) -> Option<&str> {
        self.attributes.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
    }

    fn required(&self, key: &str) -> &str {
        self.attr(key).unwrap_or_else(|| panic!("<{}> has no attribute {key}: {:?}", self.name, self.attributes))
    }

    fn child(&self, name: &str) -> Option<&Element> {
        self.children.iter().find(|c| c.name == name)
    }

    fn children_named<'a>(&'a self, name: &'a str) -> impl Iterator<Item = &'a Element> + 'a {
        self.children.iter().filter(move |c| c.name == name)
    }
}

/// Parse a whole document; panics on anything that is not well-formed.
fn parse(xml: &str) -> Element {
    let mut reader = Reader::from_str(xml);
    reader.config_mut().trim_text(true);
    let mut stack: Vec<Element> = Vec::new();
    let mut declaration = None;
    loop {
        match reader.read_event().expect("well-formed XML") {
            Event::Decl(decl) => {
                let encoding = decl.encoding().map(|e| String::from_utf8_lossy(&e.expect("encoding")).into_owned());
                declaration = Some(encoding);
            }
            Event::Start(start) => stack.push(Element::from_start(&start)),
            Event::Empty(start) => {
                let element = Element::from_start(&start);
                stack.last_mut().expect("an empty element inside the root").children.push(element);
            }
            Event::End(_) => {
                let element = stack.pop().expect("balanced tags");
                match stack.last_mut() {
                    Some(parent) => parent.children.push(element),
                    None => {
                        assert_eq!(declaration, Some(Some("UTF-8".to_string())), "the XML declaration names UTF-8");
                        return element;
                    }
                }
            }
            Event::Text(text) => panic!("unexpected text {:?} in a model description", text.unescape()),
            Event::Eof => panic!("the document ended inside <{:?}>", stack.last().map(|e| &e.name)),
            _ => {}
        }
    }
}

// ------------------------------------------------------------------------------------------------------------
// The committed root description
// ------------------------------------------------------------------------------------------------------------

#[test]
fn committed_root_description_is_the_generated_one() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/modelDescription.xml");
    let committed = std::fs::read_to_string(path).expect("the root modelDescription.xml is committed");
    // Every byte is compared but the value of generationDateAndTime: that is the time of the commit the file was
    // generated at (the packer's rule, segway_fmu::provenance), which the commit that adds the file cannot know of
    // itself; a file that had to carry its own commit's time would differ after every commit. The value is checked
    // for the form FMI gives it and put back into the generated description, so nothing else can drift.
    let date = attribute(&committed, "generationDateAndTime").expect("the committed description states its date");
    assert!(is_utc_date_time(&date), "generationDateAndTime={date:?} is not YYYY-MM-DDThh:mm:ssZ");
    let undated = (registry::entry("SegwayPlant").expect("SegwayPlant is registered").description)();
    let generated = with_generation_date(&undated, &date).expect("the description names its generation tool");
    if committed != generated {
        let first = committed.lines().zip(generated.lines()).position(|(a, b)| a != b);
        let where_ = match first {
            Some(i) => format!(
                "first difference at line {}:\n  committed: {}\n  generated: {}",
                i + 1,
                committed.lines().nth(i).unwrap_or(""),
                generated.lines().nth(i).unwrap_or("")
            ),
            None => format!(
                "one is a prefix of the other ({} and {} bytes)",
                committed.len(),
                generated.len()
            ),
        };
        panic!(
            "modelDescription.xml differs from SegwayPlant's generated description; {where_}\n\
             regenerate it with `cargo run -q --release -- description SegwayPlant > modelDescription.xml`"
        );
    }
}

/// The value of the first `name="..."` attribute in `xml`.
fn attribute(xml: &str, name: &str) -> Option<String> {
    let start = xml.find(&format!(" {name}=\""))? + name.len() + 3;
    Some(xml[start..start + xml[start..].find('"')?].to_string())
}

/// `YYYY-MM-DDThh:mm:ssZ`, the UTC form of xs:dateTime the archives write.
fn is_utc_date_time(text: &str) -> bool {
    let b = text.as_bytes();
    let digits = [0, 1, 2, 3, 5, 6, 8, 9, 11, 12, 14, 15, 17, 18];
    b.len() == 20
        && digits.iter().all(|&i| b[i].is_ascii_digit())
        && [(4, b'-'), (7, b'-'), (10, b'T'), (13, b':'), (16, b':'), (19, b'Z')].iter().all(|&(i, c)| b[i] == c)
}

#[test]
fn generation_dates_by_the_calendar() {
    // Against GNU date (`date -u -d @N +%Y-%m-%dT%H:%M:%SZ`): the epoch, the zip format's earliest time (the
    // fallback), a leap day of a century year divisible by 400, and an arbitrary time of day.
    for (seconds, expected) in [
        (0, "1970-01-01T00:00:00Z"),
        (315_532_800, "1980-01-01T00:00:00Z"),
        (951_782_400, "2000-02-29T00:00:00Z"),
        (1_700_000_000, "2023-11-14T22:13:20Z"),
        (1_797_827_710, "2026-12-21T04:35:10Z"),
    ] {
        assert_eq!(iso8601_utc(seconds), expected, "{seconds} s");
    }
}

#[test]
fn generation_date_rule_source_date_epoch_then_commit_then_fallback() {
    let commit = || Some(1_700_000_000);
    assert_eq!(generation_date_from(Some("0"), commit).unwrap(), "1970-01-01T00:00:00Z", "SOURCE_DATE_EPOCH wins");
    assert_eq!(generation_date_from(None, commit).unwrap(), "2023-11-14T22:13:20Z", "else the commit's time");
    assert_eq!(generation_date_from(None, || None).unwrap(), iso8601_utc(FALLBACK_EPOCH), "else the fallback");
    let refused = generation_date_from(Some("yesterday"), commit).unwrap_err();
    assert!(refused.contains("SOURCE_DATE_EPOCH") && refused.contains("yesterday"), "{refused}");
    assert!(generation_date_from(Some("-5"), commit).is_err(), "no date before 1970");
}

#[test]
fn descriptions_state_version_copyright_licence_and_date_in_both_standards() {
    // The crate's version and licence as Cargo.toml states them, read from the file rather than from Cargo's
    // variables, and the holder as LICENSE states it.
    let manifest = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/Cargo.toml")).unwrap();
    let field = |key: &str| attribute(&manifest.replace(&format!("\n{key} = "), &format!("\n {key}=")), key).unwrap();
    let license_file = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/LICENSE")).unwrap();
    for entry in registry::MODELS {
        for undated in [(entry.description)(), (entry.description3)()] {
            let dated = segway_fmu::package::dated_description(&undated).unwrap();
            // The root element's attributes (the XML declaration has a `version` of its own).
            let dated = &dated[dated.find("<fmiModelDescription").unwrap()..];
            assert_eq!(attribute(dated, "version"), Some(field("version")), "{}", entry.identifier);
            assert_eq!(attribute(dated, "license"), Some(field("license")), "{}", entry.identifier);
            let copyright = attribute(dated, "copyright").unwrap();
            assert!(license_file.contains(&copyright), "{}: {copyright:?} is not LICENSE's line", entry.identifier);
            assert!(is_utc_date_time(&attribute(dated, "generationDateAndTime").unwrap()));
            assert_eq!(attribute(&undated, "generationDateAndTime"), None, "the GUID's input has no date");
        }
    }
}

// ------------------------------------------------------------------------------------------------------------
// Structure, by the rules of FMI 2.0
// ------------------------------------------------------------------------------------------------------------

/// Exponents (kg, m, s, rad) of a unit written as the crate names them: factors joined by '.', an optional
/// single '/' before the denominator, each factor a base unit (or N) with an optional integer power; "1" is
/// dimensionless. Read from the name alone, independently of the generator's table.
fn exponents_from_name(unit: &str) -> [i32; 4] {
    if unit == "1" {
        return [0; 4];
    }
    let mut total = [0; 4];
    let (numerator, denominator) = match unit.split_once('/') {
        Some((n, d)) => (n, Some(d)),
        None => (unit, None),
    };
    for (part, sign) in [(Some(numerator), 1), (denominator, -1)] {
        // "1" stands for nothing, as in "1/rad".
        for factor in part.into_iter().flat_map(|p| p.split('.')).filter(|f| *f != "1") {
            let digits = factor.find(|c: char| c.is_ascii_digit()).unwrap_or(factor.len());
            let (base, power) = factor.split_at(digits);
            let power: i32 = if power.is_empty() { 1 } else { power.parse().expect("integer power") };
            let unit_exponents = match base {
                "kg" => [1, 0, 0, 0],
                "m" => [0, 1, 0, 0],
                "s" => [0, 0, 1, 0],
                "rad" => [0, 0, 0, 1],
                "N" => [1, 1, -2, 0],
                other => panic!("unit {unit}: unknown factor {other}"),
            };
            for (t, e) in total.iter_mut().zip(unit_exponents) {
                *t += sign * power * e;
            }
        }
    }
    total
}

/// Everything FMI 2.0 asks of the description of a co-simulation FMU that can be checked on its structure.
fn check_structure(identifier: &str, xml: &str) {
    let root = parse(xml);
    let ctx = |what: &str| format!("{identifier}: {what}");
    assert_eq!(root.name, "fmiModelDescription");
    assert_eq!(root.required("fmiVersion"), "2.0");
    assert_eq!(root.required("variableNamingConvention"), "flat");
    assert!(!root.required("modelName").is_empty());
    let guid_text = root.required("guid");
    let parsed = uuid::Uuid::parse_str(guid_text.trim_matches(|c| c == '{' || c == '}'))
        .unwrap_or_else(|e| panic!("{}", ctx(&format!("guid {guid_text} is not a UUID: {e}"))));
    assert_eq!(parsed.get_version_num(), 5, "{}", ctx("the GUID is a name-based (v5) UUID"));

    // The schema's sequence of the root's children.
    const ORDER: [&str; 9] = [
        "ModelExchange", "CoSimulation", "UnitDefinitions", "TypeDefinitions", "LogCategories",
        "DefaultExperiment", "VendorAnnotations", "ModelVariables", "ModelStructure",
    ];
    let positions: Vec<usize> = root
        .children
        .iter()
        .map(|c| ORDER.iter().position(|n| *n == c.name).unwrap_or_else(|| panic!("{}", ctx(&format!("unknown element <{}>", c.name)))))
        .collect();
    assert!(positions.windows(2).all(|w| w[0] < w[1]), "{}", ctx("root children in schema order, each once"));

    let cs = root.child("CoSimulation").unwrap_or_else(|| panic!("{}", ctx("a CoSimulation element")));
    assert_eq!(cs.required("modelIdentifier"), identifier);
    // Both interfaces from one description, under one identifier; the events a Model Exchange master needs.
    let me = root.child("ModelExchange").unwrap_or_else(|| panic!("{}", ctx("a ModelExchange element")));
    assert_eq!(me.required("modelIdentifier"), identifier);
    for flag in ["canGetAndSetFMUstate", "canSerializeFMUstate", "providesDirectionalDerivative"] {
        assert_eq!(me.attr(flag), cs.attr(flag), "{}", ctx(&format!("{flag} is the same in both interfaces")));
    }
    let indicators: usize = root.required("numberOfEventIndicators").parse().unwrap();
    assert!(indicators <= 4, "{}", ctx("a few event indicators"));
    let experiment = root.child("DefaultExperiment").unwrap_or_else(|| panic!("{}", ctx("a DefaultExperiment")));
    let step: f64 = experiment.required("stepSize").parse().unwrap();
    assert!(step > 0.0);

    // Log categories: the standard's status categories, logAll, and one for events.
    let categories: BTreeSet<&str> = root
        .child("LogCategories")
        .map(|l| l.children_named("Category").map(|c| c.required("name")).collect())
        .unwrap_or_default();
    for wanted in ["logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal", "logAll", "logEvents"] {
        assert!(categories.contains(wanted), "{}", ctx(&format!("log category {wanted} declared")));
    }

    // Units: declared once each, with base units that match the unit's name.
    let mut declared_units: HashMap<&str, [i32; 4]> = HashMap::new();
    for unit in root.child("UnitDefinitions").into_iter().flat_map(|u| u.children_named("Unit")) {
        let name = unit.required("name");
        let base = unit.child("BaseUnit").unwrap_or_else(|| panic!("{}", ctx(&format!("unit {name} has a BaseUnit"))));
        let exponent = |key| base.attr(key).map_or(0, |v| v.parse::<i32>().expect("integer exponent"));
        let exponents = [exponent("kg"), exponent("m"), exponent("s"), exponent("rad")];
        assert_eq!(exponents, exponents_from_name(name), "{}", ctx(&format!("base units of {name}")));
        assert!(declared_units.insert(name, exponents).is_none(), "{}", ctx(&format!("unit {name} declared twice")));
    }

    // Enumeration types: items numbered 1..=n.
    let mut enumerations: HashMap<&str, usize> = HashMap::new();
    for ty in root.child("TypeDefinitions").into_iter().flat_map(|t| t.children_named("SimpleType")) {
        let items: Vec<&Element> = ty.child("Enumeration").expect("an enumeration type").children_named("Item").collect();
        for (i, item) in items.iter().enumerate() {
            assert_eq!(item.required("value"), (i + 1).to_string(), "{}", ctx("enumeration items numbered from 1"));
            assert!(!item.required("description").is_empty());
        }
        enumerations.insert(ty.required("name"), items.len());
    }

    // Variables.
    let variables: Vec<&Element> = root
        .child("ModelVariables")
        .unwrap_or_else(|| panic!("{}", ctx("ModelVariables")))
        .children_named("ScalarVariable")
        .collect();
    assert!(!variables.is_empty());
    let mut names = BTreeSet::new();
    let mut used_units = BTreeSet::new();
    for (position, var) in variables.iter().enumerate() {
        let name = var.required("name");
        let here = |what: &str| ctx(&format!("variable {name}: {what}"));
        assert!(names.insert(name), "{}", here("unique name"));
        assert_eq!(var.required("valueReference"), position.to_string(), "{}", here("valueReference = position"));
        assert!(!var.required("description").trim().is_empty(), "{}", here("has a description"));
        assert_eq!(var.children.len(), 1, "{}", here("exactly one type element"));
        let typed = &var.children[0];
        let causality = var.attr("causality").unwrap_or("local");
        let variability = var.attr("variability").unwrap_or("continuous");
        let initial = var.attr("initial");
        let start = typed.attr("start");

        // FMI 2.0, section 2.2.7: the allowed combinations of causality, variability and initial.
        let allowed_initial: &[&str] = match (causality, variability) {
            ("parameter", "fixed" | "tunable") => &["exact"],
            ("calculatedParameter", "fixed" | "tunable") => &["calculated", "approx"],
            ("input", "discrete" | "continuous") => &[],
            ("output", "constant") | ("local", "constant") => &["exact"],
            ("output", "discrete" | "continuous") => &["calculated", "exact", "approx"],
            ("local", "fixed" | "tunable") => &["calculated", "approx"],
            ("local", "discrete" | "continuous") => &["calculated", "exact", "approx"],
            ("independent", "continuous") => &[],
            other => panic!("{}", here(&format!("causality/variability {other:?} is not allowed"))),
        };
        if let Some(i) = initial {
            assert!(allowed_initial.contains(&i), "{}", here(&format!("initial {i} not allowed")));
        }
        let effective_initial = initial.or(allowed_initial.first().copied());
        let needs_start = causality == "input" || matches!(effective_initial, Some("exact" | "approx"));
        let forbids_start = causality == "independent" || effective_initial == Some("calculated");
        assert!(!(needs_start && start.is_none()), "{}", here("a start value is required"));
        assert!(!(forbids_start && start.is_some()), "{}", here("a start value is not allowed"));
        if variability == "continuous" {
            assert_eq!(typed.name, "Real", "{}", here("only Reals are continuous"));
        }

        match typed.name.as_str() {
            "Real" => {
                if let Some(unit) = typed.attr("unit") {
                    assert!(declared_units.contains_key(unit), "{}", here(&format!("unit {unit} is declared")));
                    used_units.insert(unit);
                }
                let number = |key| typed.attr(key).map(|v| v.parse::<f64>().expect("a real number"));
                let (min, max, start) = (number("min"), number("max"), number("start"));
                if let (Some(lo), Some(hi)) = (min, max) {
                    assert!(lo <= hi, "{}", here("min <= max"));
                }
                if let Some(s) = start {
                    assert!(s.is_finite());
                    assert!(min.is_none_or(|lo| lo <= s) && max.is_none_or(|hi| s <= hi), "{}", here("start within [min, max]"));
                }
            }
            "Enumeration" => {
                let ty = typed.required("declaredType");
                let n = *enumerations.get(ty).unwrap_or_else(|| panic!("{}", here(&format!("type {ty} is declared"))));
                if let Some(s) = start {
                    let s: usize = s.parse().expect("integer start");
                    assert!((1..=n).contains(&s), "{}", here("start is an item of the enumeration"));
                }
            }
            "Boolean" => {
                if let Some(s) = start {
                    assert!(s == "true" || s == "false", "{}", here("Boolean start is true or false"));
                }
            }
            "Integer" | "String" => {}
            other => panic!("{}", here(&format!("unknown type element {other}"))),
        }
    }
    let declared: BTreeSet<&str> = declared_units.keys().copied().collect();
    assert_eq!(declared, used_units, "{}", ctx("every declared unit is used"));

    // ModelStructure (section 2.2.8). Indices are 1-based positions in ModelVariables.
    let structure = root.child("ModelStructure").unwrap_or_else(|| panic!("{}", ctx("ModelStructure")));
    let order: Vec<&str> = structure.children.iter().map(|c| c.name.as_str()).collect();
    let schema = ["Outputs", "Derivatives", "InitialUnknowns"];
    let ranks: Vec<usize> = order.iter().map(|n| schema.iter().position(|s| s == n).expect("known element")).collect();
    assert!(ranks.windows(2).all(|w| w[0] < w[1]), "{}", ctx("ModelStructure children in schema order"));
    let by_index = |i: &str| -> &Element {
        let i: usize = i.parse().expect("integer index");
        assert!(i >= 1 && i <= variables.len(), "index {i} out of range");
        variables[i - 1]
    };
    let unknowns = |list: &str| -> Vec<&Element> {
        structure.child(list).map(|l| l.children_named("Unknown").collect()).unwrap_or_default()
    };

    let outputs: Vec<String> = unknowns("Outputs").iter().map(|u| u.required("index").to_string()).collect();
    let expected_outputs: Vec<String> = variables
        .iter()
        .enumerate()
        .filter(|(_, v)| v.attr("causality") == Some("output"))
        .map(|(i, _)| (i + 1).to_string())
        .collect();
    assert_eq!(outputs, expected_outputs, "{}", ctx("Outputs lists exactly the outputs, in order"));

    // Derivatives: a co-simulation FMU may expose its continuous-time states through their derivatives (they
    // count only with providesDirectionalDerivative). Exactly the variables with a `derivative` attribute, in
    // order; each is continuous and refers to a continuous Real, its state.
    let derivative_of = |v: &Element| -> Option<usize> {
        v.child("Real").and_then(|r| r.attr("derivative")).map(|i| i.parse().expect("integer derivative"))
    };
    let with_derivative: Vec<String> = variables
        .iter()
        .enumerate()
        .filter(|(_, v)| derivative_of(v).is_some())
        .map(|(i, _)| (i + 1).to_string())
        .collect();
    let listed: Vec<String> = unknowns("Derivatives").iter().map(|u| u.required("index").to_string()).collect();
    assert_eq!(listed, with_derivative, "{}", ctx("Derivatives lists exactly the variables with a derivative attribute"));
    if !listed.is_empty() {
        assert_eq!(cs.attr("providesDirectionalDerivative"), Some("true"), "{}", ctx("Derivatives serve directional derivatives"));
    }
    let states: BTreeSet<usize> = variables.iter().filter_map(|v| derivative_of(v)).collect();
    for &state in &states {
        let v = by_index(&state.to_string());
        assert!(v.child("Real").is_some() && v.attr("variability") == Some("continuous"), "{}", ctx("states are continuous Reals"));
    }
    let is_state = |i: &str| states.contains(&i.parse::<usize>().expect("integer index"));
    // At a communication point the knowns are the inputs and the continuous-time states.
    for unknown in unknowns("Outputs").into_iter().chain(unknowns("Derivatives")) {
        for dependency in unknown.attr("dependencies").unwrap_or("").split_whitespace() {
            let ok = by_index(dependency).attr("causality") == Some("input") || is_state(dependency);
            assert!(ok, "{}", ctx("outputs and derivatives depend on inputs and states only"));
        }
    }

    // InitialUnknowns: exactly the outputs, states and state derivatives with initial approx or calculated and
    // the calculated parameters, in ascending order; dependencies only on knowns of initialization: inputs, and
    // variables with initial exact.
    let initial_unknowns: Vec<String> = unknowns("InitialUnknowns").iter().map(|u| u.required("index").to_string()).collect();
    let calculated = |v: &Element| matches!(v.attr("initial").unwrap_or("calculated"), "approx" | "calculated");
    let expected_initial: Vec<String> = variables
        .iter()
        .enumerate()
        .filter(|(i, v)| match v.attr("causality") {
            Some("output") => calculated(v),
            Some("calculatedParameter") => true,
            _ => calculated(v) && (derivative_of(v).is_some() || states.contains(&(i + 1))),
        })
        .map(|(i, _)| (i + 1).to_string())
        .collect();
    assert_eq!(initial_unknowns, expected_initial, "{}", ctx("InitialUnknowns as the standard defines them"));
    for unknown in unknowns("InitialUnknowns") {
        for dependency in unknown.attr("dependencies").unwrap_or("").split_whitespace() {
            let known = by_index(dependency);
            let ok = known.attr("causality") == Some("input") || known.attr("initial") == Some("exact");
            assert!(ok, "{}", ctx(&format!("initial unknown {} depends on a known", unknown.required("index"))));
        }
    }
}

#[test]
fn every_model_description_is_structurally_valid_fmi_2() {
    assert!(!MODELS.is_empty());
    for entry in MODELS {
        check_structure(entry.identifier, &(entry.description)());
    }
}

// ------------------------------------------------------------------------------------------------------------
// The GUID
// ------------------------------------------------------------------------------------------------------------

#[test]
fn guid_is_the_described_one_stable_and_distinct_per_model() {
    let mut seen = BTreeSet::new();
    for entry in MODELS {
        let guid = entry.guid();
        assert_eq!(guid, entry.guid(), "{}: the GUID is the same on every call", entry.identifier);
        let described = parse(&(entry.description)()).required("guid").to_string();
        assert_eq!(described, guid, "{}: the description carries the instance's GUID", entry.identifier);
        assert!(seen.insert(guid), "{}: its GUID is another model's", entry.identifier);
    }
}

/// Test models that differ from [`Probe`] in one thing a master can see each; their GUIDs must all differ, and
/// a model identical in everything but its Rust type must have the same GUID.
macro_rules! probe_model {
    ($name:ident, identifier: $id:literal, gain_unit: $unit:literal, gain_start: $start:literal,
     output_description: $out:literal, extra: [$($extra:expr),*]) => {
        #[derive(Clone)]
        struct $name {
            gain: f64,
            y: f64,
        }

        impl Model for $name {
            const INFO: ModelInfo = ModelInfo {
                identifier: $id,
                description: "A probe of the description generator",
                types: &[],
                default_experiment: DefaultExperiment { start_time: 0.0, stop_time: 1.0, step_size: 0.01 },
                capabilities: Capabilities {
                    can_interpolate_inputs: false,
                    max_output_derivative_order: 0,
                    can_get_and_set_fmu_state: false,
                    can_serialize_fmu_state: false,
                    provides_directional_derivative: false,
                },
                documentation: "",
            };
            const VARIABLES: &'static [Variable<Self>] = &[
                Variable::real("gain", "A gain", Causality::Parameter, |m: &Self| m.gain)
                    .unit($unit)
                    .start_real($start, |m: &mut Self, v| m.gain = v),
                Variable::real("doubled", "Twice the gain", Causality::CalculatedParameter, |m: &Self| 2.0 * m.gain)
                    .unit($unit),
                Variable::real("u", "An input", Causality::Input, |m: &Self| m.y).start_real(0.0, |m: &mut Self, v| m.y = v),
                Variable::real("y", $out, Causality::Output, |m: &Self| m.y).depends_on(&["u"]),
                Variable::real("z", "An output with a start value", Causality::Output, |m: &Self| m.y)
                    .initial(Initial::Approx)
                    .start_real(0.0, |m: &mut Self, v| m.y = v),
                $($extra),*
            ];
            fn new() -> Self {
                $name { gain: 0.0, y: 0.0 }
            }
            fn exit_initialization(&mut self, _: &Context) -> FmiResult {
                Ok(())
            }
            fn do_step(&mut self, _: &Context, _: f64, _: f64) -> FmiResult {
                Ok(())
            }
        }
    };
}

probe_model!(Probe, identifier: "Probe", gain_unit: "N.m/rad", gain_start: 1.0, output_description: "An output", extra: []);
probe_model!(ProbeTwin, identifier: "Probe", gain_unit: "N.m/rad", gain_start: 1.0, output_description: "An output", extra: []);
probe_model!(ProbeRenamed, identifier: "ProbeRenamed", gain_unit: "N.m/rad", gain_start: 1.0, output_description: "An output", extra: []);
probe_model!(ProbeOtherUnit, identifier: "Probe", gain_unit: "N.m.s/rad", gain_start: 1.0, output_description: "An output", extra: []);
probe_model!(ProbeOtherStart, identifier: "Probe", gain_unit: "N.m/rad", gain_start: 2.0, output_description: "An output", extra: []);
probe_model!(ProbeOtherText, identifier: "Probe", gain_unit: "N.m/rad", gain_start: 1.0, output_description: "Another output", extra: []);
probe_model!(ProbeMoreVariables, identifier: "Probe", gain_unit: "N.m/rad", gain_start: 1.0, output_description: "An output",
    extra: [Variable::real("w", "One more output", Causality::Output, |m: &Self| m.y)]);

#[test]
fn guid_is_a_function_of_the_interface() {
    assert_eq!(guid::<Probe>(), guid::<ProbeTwin>(), "the same interface under another Rust type has the same GUID");
    let variants = [
        ("identifier", guid::<ProbeRenamed>()),
        ("a unit", guid::<ProbeOtherUnit>()),
        ("a start value", guid::<ProbeOtherStart>()),
        ("a description", guid::<ProbeOtherText>()),
        ("one more variable", guid::<ProbeMoreVariables>()),
    ];
    let base = guid::<Probe>();
    let mut all = BTreeSet::from([base.clone()]);
    for (change, g) in &variants {
        assert_ne!(*g, base, "changing {change} changes the GUID");
        assert!(all.insert(g.clone()), "changing {change} gives a GUID of its own");
    }
}

#[test]
fn probe_descriptions_are_structurally_valid_with_initial_unknowns() {
    // The probes have what SegwayPlant lacks: a calculated parameter, calculated and approx outputs, an output
    // with dependencies, so the InitialUnknowns and dependency rules are exercised.
    for (identifier, xml) in [("Probe", model_description::<Probe>()), ("Probe", model_description::<ProbeMoreVariables>())] {
        check_structure(identifier, &xml);
    }
    let root = parse(&model_description::<ProbeMoreVariables>());
    let structure = root.child("ModelStructure").unwrap();
    let indices = |list: &str| -> Vec<String> {
        structure.child(list).unwrap().children_named("Unknown").map(|u| u.required("index").to_string()).collect()
    };
    // Written out by hand from the table: doubled (2), y (4), z (5), w (6).
    assert_eq!(indices("Outputs"), ["4", "5", "6"]);
    assert_eq!(indices("InitialUnknowns"), ["2", "4", "5", "6"]);
    let y = structure.child("Outputs").unwrap().children_named("Unknown").next().unwrap();
    assert_eq!(y.attr("dependencies"), Some("3"), "y depends on u (index 3)");
}

/// The description of `name` in `identifier`'s model description.
fn variable_description(identifier: &str, name: &str) -> String {
    let entry = registry::entry(identifier).expect("a model of this binary");
    let root = parse(&(entry.description)());
    let variables = root.child("ModelVariables").expect("<ModelVariables>");
    let variable = variables.children_named("ScalarVariable").find(|v| v.required("name") == name);
    variable.unwrap_or_else(|| panic!("{identifier} has no variable {name}")).required("description").to_string()
}

#[test]
fn t_hold_says_when_each_model_switches() {
    // The controller only sees the master's communication points; the closed loop switches inside a step.
    let controller = variable_description("SegwayController", "t_hold");
    assert!(controller.contains("first communication point at or after"), "{controller}");
    let segway = variable_description("Segway", "t_hold");
    assert!(segway.contains("exactly at t_hold") && !segway.contains("communication point"), "{segway}");
}
