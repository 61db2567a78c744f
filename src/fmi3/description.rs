//! The FMI 3.0 `modelDescription.xml` of a model, generated from the same [`ModelInfo`](crate::core::ModelInfo)
//! and variable table as its FMI 2.0 one: Real variables become `Float64`, Integers `Int32`, enumerations and
//! Booleans stay what they are. FMI 3.0 asks for two things the table does not hold as rows, and both are written
//! after the table's variables so that every value reference of the table means the same in both standards:
//! the independent variable `time` (value reference = the number of rows) and one `Float64` per event indicator
//! (the value references after it), which `<EventIndicator>` names.
//!
//! The instantiation token is the name-based UUID of this description itself, as the FMI 2.0 GUID is of that one:
//! stable across builds, different as soon as anything a master sees of the FMI 3.0 interface changes, and never
//! equal to the FMI 2.0 GUID (the two documents differ), so neither standard's instantiate accepts the other's.

use crate::core::xml::{name_based_id, real, write_log_categories_and_experiment, write_units, Xml, COPYRIGHT, GENERATION_TOOL, LICENSE, VERSION};
use crate::core::instance::COMPLETED_INTEGRATOR_STEP_NEEDED;
use crate::core::{Causality, Model, Standard, Value, Variable};

use super::CAPABILITIES;

/// The value reference of the independent variable `time` of model `M`.
pub fn time_reference<M: Model>() -> u32 {
    M::VARIABLES.len() as u32
}

/// The value reference of event indicator `k` (from 0) of model `M`.
pub fn event_indicator_reference<M: Model>(k: usize) -> u32 {
    time_reference::<M>() + 1 + k as u32
}

/// The name of event indicator `k` (from 0) as the description declares it.
pub fn event_indicator_name(k: usize) -> String {
    format!("event_indicator_{}", k + 1)
}

/// The instantiation token of model `M`.
pub fn instantiation_token<M: Model>() -> String {
    name_based_id(&render::<M>(""))
}

/// The complete FMI 3.0 `modelDescription.xml` of model `M`.
pub fn model_description<M: Model>() -> String {
    String::from_utf8(render::<M>(&instantiation_token::<M>())).expect("the description is UTF-8")
}

/// The unit of the independent variable `time`.
const TIME_UNIT: &str = "s";

/// The name of the `Float64Type` that carries `unit`: the unit's own name (type and unit names live in separate
/// name spaces, and the unit is all a type here says).
fn float64_type_name(unit: &str) -> &str {
    unit
}

/// The units of the table's Real variables and of `time`, each once, in the order they first appear.
fn float64_units<M: Model>() -> Vec<&'static str> {
    let mut units: Vec<&'static str> = Vec::new();
    let table_units = M::VARIABLES.iter().filter_map(|v| match v.value {
        Value::Real { unit, .. } => unit,
        _ => None,
    });
    for unit in table_units.chain([TIME_UNIT]) {
        if !units.contains(&unit) {
            units.push(unit);
        }
    }
    units
}

/// `<TypeDefinitions>` as Reference-FMUs write them: one `Float64Type` per unit of the table (and of `time`), which the
/// variables name in `declaredType` instead of carrying a `unit` attribute of their own, then the enumerations.
/// FMI 3.0 allows both forms; this one is also read by the importers whose schema knows no `unit` on a `Float64`
/// variable (fmi-schema, the `fmi` crate's parser).
fn write_type_definitions<M: Model>(xml: &mut Xml) {
    xml.open("TypeDefinitions", &[]);
    for unit in float64_units::<M>() {
        xml.empty("Float64Type", &[("name", float64_type_name(unit)), ("unit", unit)]);
    }
    for ty in M::INFO.types {
        xml.open("EnumerationType", &[("name", ty.name), ("description", ty.description)]);
        for (i, (item, description)) in ty.items.iter().enumerate() {
            let value = (i + 1).to_string();
            xml.empty("Item", &[("name", item), ("value", &value), ("description", description)]);
        }
        xml.close("EnumerationType");
    }
    xml.close("TypeDefinitions");
}

fn flag(b: bool) -> &'static str {
    if b {
        "true"
    } else {
        "false"
    }
}

fn render<M: Model>(token: &str) -> Vec<u8> {
    let info = &M::INFO;
    let caps = &info.capabilities;
    let mut xml = Xml::new();
    xml.open(
        "fmiModelDescription",
        &[
            ("fmiVersion", "3.0"),
            ("modelName", info.identifier),
            ("instantiationToken", token),
            ("description", info.description),
            ("version", VERSION),
            ("copyright", COPYRIGHT),
            ("license", LICENSE),
            ("generationTool", GENERATION_TOOL),
            ("variableNamingConvention", "flat"),
        ],
    );
    let state_get_set = flag(caps.can_get_and_set_fmu_state && CAPABILITIES.fmu_state);
    let serialize = flag(caps.can_serialize_fmu_state && CAPABILITIES.fmu_state);
    let directional = flag(caps.provides_directional_derivative && CAPABILITIES.directional_derivatives);
    let adjoint = flag(caps.provides_directional_derivative && CAPABILITIES.adjoint_derivatives);
    let max_order = if CAPABILITIES.output_derivatives { caps.max_output_derivative_order } else { 0 }.to_string();
    // The attributes both interfaces share; the state and derivative capabilities are the core's, the same for both.
    let common = [
        ("modelIdentifier", info.identifier),
        ("needsExecutionTool", "false"),
        ("canBeInstantiatedOnlyOncePerProcess", "false"),
        ("canGetAndSetFMUState", state_get_set),
        ("canSerializeFMUState", serialize),
        ("providesDirectionalDerivatives", directional),
        ("providesAdjointDerivatives", adjoint),
        ("providesPerElementDependencies", "false"),
    ];
    let mut model_exchange = common.to_vec();
    // fmi3CompletedIntegratorStep has effects (see COMPLETED_INTEGRATOR_STEP_NEEDED); the models have no discrete
    // states to evaluate alone.
    model_exchange.extend([
        ("needsCompletedIntegratorStep", flag(COMPLETED_INTEGRATOR_STEP_NEEDED)),
        ("providesEvaluateDiscreteStates", "false"),
    ]);
    xml.empty("ModelExchange", &model_exchange);
    let mut co_simulation = common.to_vec();
    co_simulation.extend([
        ("canHandleVariableCommunicationStepSize", "true"),
        ("maxOutputDerivativeOrder", max_order.as_str()),
        // A step is computed whole before fmi3DoStep returns: no intermediate update, no early return.
        ("providesIntermediateUpdate", "false"),
        ("mightReturnEarlyFromDoStep", "false"),
        ("canReturnEarlyAfterIntermediateUpdate", "false"),
        ("hasEventMode", flag(CAPABILITIES.co_simulation_event_mode)),
        ("providesEvaluateDiscreteStates", "false"),
    ]);
    xml.empty("CoSimulation", &co_simulation);

    write_units::<M>(&mut xml, &[TIME_UNIT]);
    write_type_definitions::<M>(&mut xml);

    write_log_categories_and_experiment::<M>(&mut xml, Standard::Fmi3);

    xml.open("ModelVariables", &[]);
    for (vr, var) in M::VARIABLES.iter().enumerate() {
        write_variable(&mut xml, vr, var);
    }
    let time = time_reference::<M>().to_string();
    xml.empty(
        "Float64",
        &[
            ("name", "time"),
            ("valueReference", &time),
            ("description", "Simulation time"),
            ("causality", "independent"),
            ("variability", "continuous"),
            ("declaredType", float64_type_name(TIME_UNIT)),
        ],
    );
    for k in 0..M::EVENT_INDICATORS {
        let (name, vr) = (event_indicator_name(k), event_indicator_reference::<M>(k).to_string());
        let description = format!("Event indicator {} of {}: an event where it changes sign", k + 1, info.identifier);
        xml.empty(
            "Float64",
            &[
                ("name", &name),
                ("valueReference", &vr),
                ("description", &description),
                ("causality", "local"),
                ("variability", "continuous"),
                ("initial", "calculated"),
            ],
        );
    }
    xml.close("ModelVariables");

    write_model_structure::<M>(&mut xml);
    xml.close("fmiModelDescription");
    xml.finish()
}

/// The value reference of the variable `name`; a name that is not in the table is a bug of the model's table,
/// reported when its description is first generated (a unit test generates every one).
fn reference_of<M: Model>(name: &str) -> usize {
    let position = M::VARIABLES.iter().position(|v| v.name == name);
    position.unwrap_or_else(|| panic!("{}: the table refers to '{name}', which is not in it", M::INFO.identifier))
}

fn write_variable<M: Model>(xml: &mut Xml, vr: usize, var: &Variable<M>) {
    let mut attributes = vec![
        ("name", var.name.to_string()),
        ("valueReference", vr.to_string()),
        ("description", var.description.to_string()),
        ("causality", var.causality.name().to_string()),
        ("variability", var.variability.name().to_string()),
    ];
    if let Some(initial) = var.initial {
        attributes.push(("initial", initial.name().to_string()));
    }
    let element = match &var.value {
        Value::Real { unit, start, min, max, .. } => {
            if let Some(unit) = unit {
                attributes.push(("declaredType", float64_type_name(unit).to_string()));
            }
            if let Some(state) = var.derivative_of {
                attributes.push(("derivative", reference_of::<M>(state).to_string()));
            }
            for (name, value) in [("min", min), ("max", max), ("start", start)] {
                if let Some(value) = value {
                    attributes.push((name, real(*value)));
                }
            }
            if var.reinit {
                attributes.push(("reinit", "true".to_string()));
            }
            "Float64"
        }
        Value::Integer { start, min, max, .. } => {
            for (name, value) in [("min", min), ("max", max), ("start", start)] {
                if let Some(value) = value {
                    attributes.push((name, value.to_string()));
                }
            }
            "Int32"
        }
        Value::Enumeration { type_name, start, .. } => {
            attributes.push(("declaredType", type_name.to_string()));
            if let Some(start) = start {
                attributes.push(("start", start.to_string()));
            }
            "Enumeration"
        }
        Value::Boolean { start, .. } => {
            if let Some(start) = start {
                attributes.push(("start", start.to_string()));
            }
            "Boolean"
        }
    };
    let attributes: Vec<(&str, &str)> = attributes.iter().map(|(k, v)| (*k, v.as_str())).collect();
    xml.empty(element, &attributes);
}

/// An unknown of the model structure (`element` is its kind), with its dependencies as value references (sorted)
/// when declared.
fn write_unknown<M: Model>(xml: &mut Xml, element: &str, vr: usize, dependencies: Option<&[&str]>) {
    let reference = vr.to_string();
    match dependencies {
        None => xml.empty(element, &[("valueReference", &reference)]),
        Some(names) => {
            let mut references: Vec<usize> = names.iter().map(|name| reference_of::<M>(name)).collect();
            references.sort_unstable();
            references.dedup();
            let list: Vec<String> = references.iter().map(|r| r.to_string()).collect();
            xml.empty(element, &[("valueReference", &reference), ("dependencies", &list.join(" "))]);
        }
    }
}

fn write_model_structure<M: Model>(xml: &mut Xml) {
    let table = M::VARIABLES;
    let rows = |filter: &dyn Fn(&Variable<M>) -> bool| -> Vec<(usize, &Variable<M>)> {
        table.iter().enumerate().filter(|(_, v)| filter(v)).collect()
    };
    xml.open("ModelStructure", &[]);
    for (vr, var) in rows(&|v| v.causality == Causality::Output) {
        write_unknown::<M>(xml, "Output", vr, var.depends_on);
    }
    for (vr, var) in rows(&|v| v.derivative_of.is_some()) {
        write_unknown::<M>(xml, "ContinuousStateDerivative", vr, var.depends_on);
    }
    // The same definition as FMI 2.0's <InitialUnknowns> (FMI 3.0, section 2.4.8): outputs, calculated
    // parameters, states and state derivatives whose initial value the FMU computes.
    for (vr, var) in rows(&|v| v.is_initial_unknown(table)) {
        write_unknown::<M>(xml, "InitialUnknown", vr, var.initial_depends_on);
    }
    // No dependencies declared: an indicator may depend on every known.
    for k in 0..M::EVENT_INDICATORS {
        write_unknown::<M>(xml, "EventIndicator", event_indicator_reference::<M>(k) as usize, None);
    }
    xml.close("ModelStructure");
}
