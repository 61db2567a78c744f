//! The `modelDescription.xml` of a model, generated from its [`ModelInfo`] and variable table, so that the
//! description and the binary cannot disagree. The GUID is a name-based UUID of the description itself: stable
//! across builds, and different as soon as anything a master can see changes.

use crate::core::xml::{name_based_id, real, write_log_categories_and_experiment, write_units, Xml, COPYRIGHT, GENERATION_TOOL, LICENSE, VERSION};
use crate::core::instance::COMPLETED_INTEGRATOR_STEP_NEEDED;
use crate::core::{Causality, Model, Standard, Value, Variable};

/// The GUID of model `M`.
pub fn guid<M: Model>() -> String {
    name_based_id(&render::<M>(""))
}

/// The complete `modelDescription.xml` of model `M`.
pub fn model_description<M: Model>() -> String {
    String::from_utf8(render::<M>(&guid::<M>())).expect("the description is UTF-8")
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
            ("version", VERSION),
            ("copyright", COPYRIGHT),
            ("license", LICENSE),
            ("generationTool", GENERATION_TOOL),
            ("variableNamingConvention", "flat"),
            ("numberOfEventIndicators", &M::EVENT_INDICATORS.to_string()),
        ],
    );
    let flag = |b: bool| if b { "true" } else { "false" };
    let max_order = caps.max_output_derivative_order.to_string();
    // The same binary serves both interfaces under the same identifier; the state capabilities are the same, and
    // both declare them after their own.
    let shared = [
        ("canBeInstantiatedOnlyOncePerProcess", "false"),
        ("canNotUseMemoryManagementFunctions", "true"),
        ("canGetAndSetFMUstate", flag(caps.can_get_and_set_fmu_state)),
        ("canSerializeFMUstate", flag(caps.can_serialize_fmu_state)),
        ("providesDirectionalDerivative", flag(caps.provides_directional_derivative)),
    ];
    xml.empty(
        "ModelExchange",
        &[
            &[
                ("modelIdentifier", info.identifier),
                ("needsExecutionTool", "false"),
                // fmi2CompletedIntegratorStep has effects (see COMPLETED_INTEGRATOR_STEP_NEEDED).
                ("completedIntegratorStepNotNeeded", flag(!COMPLETED_INTEGRATOR_STEP_NEEDED)),
            ][..],
            &shared[..],
        ]
        .concat(),
    );
    xml.empty(
        "CoSimulation",
        &[
            &[
                ("modelIdentifier", info.identifier),
                ("needsExecutionTool", "false"),
                ("canHandleVariableCommunicationStepSize", "true"),
                ("canInterpolateInputs", flag(caps.can_interpolate_inputs)),
                ("maxOutputDerivativeOrder", &max_order),
                ("canRunAsynchronuously", "false"),
            ][..],
            &shared[..],
        ]
        .concat(),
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

    write_log_categories_and_experiment::<M>(&mut xml, Standard::Fmi2);

    xml.open("ModelVariables", &[]);
    for (vr, var) in M::VARIABLES.iter().enumerate() {
        write_variable(&mut xml, vr, var);
    }
    xml.close("ModelVariables");

    write_model_structure::<M>(&mut xml);
    xml.close("fmiModelDescription");
    xml.finish()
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
