//! The documentation page of each FMU (`documentation/index.html` in its archives): the model's own text, then
//! the table of its variables made from the same variable table as its descriptions, with the value references
//! both standards give them.

use crate::core::instance::COMPLETED_INTEGRATOR_STEP_NEEDED;
use crate::core::model::state_rows;
use crate::core::variables::BaseType;
use crate::core::{Causality, Model, Value};
use crate::fmi3;

/// The body of a model's documentation page: its own text, then the table of its variables, made from the same
/// variable table as the description.
pub fn documentation<M: Model>() -> String {
    let mut html = String::from(M::INFO.documentation);
    html.push_str("\n<h2>Variables</h2>\n<table>\n<tr><th>vr</th><th>name</th><th>causality</th><th>variability</th>\
                   <th>type</th><th>unit</th><th>start</th><th>description</th></tr>\n");
    for (vr, var) in M::VARIABLES.iter().enumerate() {
        let (unit, start) = match &var.value {
            Value::Real { unit, start, .. } => (unit.unwrap_or(""), start.map(|s| s.to_string())),
            Value::Integer { start, .. } => ("", start.map(|s| s.to_string())),
            Value::Enumeration { type_name, start, .. } => (*type_name, start.map(|s| s.to_string())),
            Value::Boolean { start, .. } => ("", start.map(|s| s.to_string())),
        };
        html.push_str(&format!(
            "<tr><td>{vr}</td><td><code>{}</code></td><td>{}</td><td>{}</td><td>{}</td><td>{unit}</td><td>{}</td><td>{}</td></tr>\n",
            var.name,
            var.causality.name(),
            var.variability.name(),
            var.base_type().name(),
            start.unwrap_or_default(),
            escape(var.description),
        ));
    }
    html.push_str("</table>\n");
    let caps = &M::INFO.capabilities;
    let yes_no = |b: bool| if b { "yes" } else { "no" };
    html.push_str(&format!(
        "\n<h2>FMI 2.0 Co-Simulation capabilities</h2>\n<ul>\n\
         <li>variable communication step sizes: yes</li>\n\
         <li>FMU state get and set (<code>fmi2GetFMUstate</code>, <code>fmi2SetFMUstate</code>): {}</li>\n\
         <li>FMU state serialization: {}</li>\n\
         <li>directional derivatives (<code>fmi2GetDirectionalDerivative</code>): {}</li>\n\
         <li>input interpolation (<code>fmi2SetRealInputDerivatives</code>): {}</li>\n\
         <li>output derivatives (<code>fmi2GetRealOutputDerivatives</code>) up to order {}</li>\n\
         <li>asynchronous stepping: no (<code>fmi2DoStep</code> always completes before it returns; \
         <code>fmi2CancelStep</code> is never allowed)</li>\n\
         <li>several instances in one process and across threads: yes (instances share no mutable state)</li>\n</ul>\n",
        yes_no(caps.can_get_and_set_fmu_state),
        yes_no(caps.can_serialize_fmu_state),
        yes_no(caps.provides_directional_derivative),
        yes_no(caps.can_interpolate_inputs),
        caps.max_output_derivative_order,
    ));
    // What each description says of the call after a completed integrator step, with why it is needed.
    let discrete_input = M::VARIABLES.iter().any(|v| v.causality == Causality::Input && v.base_type() != BaseType::Real);
    let completed_step = match (COMPLETED_INTEGRATOR_STEP_NEEDED, discrete_input) {
        (false, _) => "not needed",
        (true, false) => "needed: it refuses an integration past the stop time",
        (true, true) => {
            "needed: it refuses an integration past the stop time, and asks for the event that takes a discrete \
             input set in Continuous-Time Mode"
        }
    };
    let states: Vec<String> = state_rows::<M>().map(|v| format!("<code>{}</code>", v.name)).collect();
    html.push_str(&format!(
        "\n<h2>FMI 2.0 Model Exchange</h2>\n<ul>\n\
         <li>the same binary and description, <code>fmuType = fmi2ModelExchange</code> at <code>fmi2Instantiate</code></li>\n\
         <li>continuous states: {}</li>\n\
         <li>event indicators: {}</li>\n\
         <li>FMU state get, set and serialization, directional derivatives: as in Co-Simulation ({}, {}, {}); an FMU \
         state records its interface and restores only into an instance of the same one</li>\n\
         <li><code>fmi2CompletedIntegratorStep</code> {needed} (<code>completedIntegratorStepNotNeeded = {not_needed}</code>)</li>\n</ul>\n",
        if states.is_empty() { "none".to_string() } else { states.join(", ") },
        M::EVENT_INDICATORS,
        yes_no(caps.can_get_and_set_fmu_state),
        yes_no(caps.can_serialize_fmu_state),
        yes_no(caps.provides_directional_derivative),
        needed = completed_step,
        not_needed = !COMPLETED_INTEGRATOR_STEP_NEEDED,
    ));
    let fmi3 = &fmi3::CAPABILITIES;
    let indicators: Vec<String> = (0..M::EVENT_INDICATORS)
        .map(|k| {
            let vr = fmi3::description::event_indicator_reference::<M>(k);
            format!("<code>{}</code> (vr {vr})", fmi3::description::event_indicator_name(k))
        })
        .collect();
    html.push_str(&format!(
        "\n<h2>FMI 3.0</h2>\n<ul>\n\
         <li>the archive <code>fmi3/{id}.fmu</code>: the same binary, with a description of <code>fmiVersion=\"3.0\"</code> \
         made from the same variable table; the value references above mean the same</li>\n\
         <li>Real variables are <code>Float64</code>, Integers <code>Int32</code>, enumerations are read and written as \
         <code>Int64</code>, Booleans as C <code>bool</code></li>\n\
         <li>the independent variable <code>time</code> is value reference {time}; the event indicators are {indicators}</li>\n\
         <li>Co-Simulation (<code>fmi3InstantiateCoSimulation</code>; with <code>eventModeUsed</code> a step in which a \
         discrete variable changed (the release, the switch) sets <code>eventHandlingNeeded</code>; no intermediate \
         update, no early return) and Model Exchange (<code>fmi3InstantiateModelExchange</code>); Scheduled Execution is not declared</li>\n\
         <li><code>fmi3CompletedIntegratorStep</code> {completed_step} (<code>needsCompletedIntegratorStep = {needs}</code>)</li>\n\
         <li>FMU state get, set and serialization: {}; directional derivatives: {}; adjoint derivatives: {}; output \
         derivatives: {}</li>\n</ul>\n",
        yes_no(caps.can_get_and_set_fmu_state && fmi3.fmu_state),
        yes_no(caps.provides_directional_derivative && fmi3.directional_derivatives),
        yes_no(caps.provides_directional_derivative && fmi3.adjoint_derivatives),
        yes_no(caps.max_output_derivative_order > 0 && fmi3.output_derivatives),
        needs = COMPLETED_INTEGRATOR_STEP_NEEDED,
        id = M::INFO.identifier,
        time = fmi3::description::time_reference::<M>(),
        indicators = if indicators.is_empty() { "none".to_string() } else { indicators.join(", ") },
    ));
    html
}

fn escape(text: &str) -> String {
    text.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

