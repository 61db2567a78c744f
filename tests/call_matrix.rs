//! The call-sequence matrix: every exported function of FMI 2.0 Co-Simulation, in every state an instance can
//! reach, for every model, against the standard's table of allowed calls (section 4.2.4, copied below as it is
//! printed, not derived from the crate's own masks). An allowed call with valid arguments succeeds (or answers
//! what the standard says it answers); a call the table forbids is an fmi2Error naming the function and the state.
//! Then numerical trouble inside a step: fmi2Discard, the last good state kept, fmi2LastSuccessfulTime telling
//! where, and the instance usable again after a rollback.
#![allow(clippy::missing_safety_doc)]

mod common;

use std::ptr::null_mut;

use common::*;
use fmi::fmi2::schema::{Causality, Initial, ScalarVariable, ScalarVariableElement, Variability};
use segway_fmu::fmi2::exports::*;
use segway_fmu::core::State;
use segway_fmu::registry::MODELS;

/// The states of the standard's table that these FMUs can be in, in its column order (stepInProgress and
/// stepCanceled are never entered: no step runs asynchronously).
const STATES: [State; 6] =
    [State::Instantiated, State::InitializationMode, State::StepComplete, State::StepFailed, State::Terminated, State::Error];

/// The standard's table, columns as in `STATES`. `x`: allowed; a digit: allowed under the condition of that
/// number, which the arguments below meet (1, 3, 6: a variable that may be set there, or none; 2: an output;
/// 7, 8: always, values for debugging only); `.`: not allowed.
const TABLE: &str = "
    fmi2SetDebugLogging           x x x x x x
    fmi2SetupExperiment           x . . . . .
    fmi2EnterInitializationMode   x . . . . .
    fmi2ExitInitializationMode    . x . . . .
    fmi2Terminate                 . . x x . .
    fmi2Reset                     x x x x x x
    fmi2GetReal                   . 2 x 8 x 7
    fmi2GetInteger                . 2 x 8 x 7
    fmi2GetBoolean                . 2 x 8 x 7
    fmi2GetString                 . 2 x 8 x 7
    fmi2SetReal                   1 3 6 . . .
    fmi2SetInteger                1 3 6 . . .
    fmi2SetBoolean                1 3 6 . . .
    fmi2SetString                 1 3 6 . . .
    fmi2GetFMUstate               x x x 8 x 7
    fmi2SetFMUstate               x x x x x x
    fmi2FreeFMUstate              x x x x x x
    fmi2SerializedFMUstateSize    x x x x x x
    fmi2SerializeFMUstate         x x x x x x
    fmi2DeSerializeFMUstate       x x x x x x
    fmi2GetDirectionalDerivative  . x x 8 x 7
    fmi2SetRealInputDerivatives   x x x . . .
    fmi2GetRealOutputDerivatives  . . x 8 x 7
    fmi2DoStep                    . . x . . .
    fmi2CancelStep                . . . . . .
    fmi2GetStatus                 . . x x x .
    fmi2GetRealStatus             . . x x x .
    fmi2GetIntegerStatus          . . x x x .
    fmi2GetBooleanStatus          . . x x x .
    fmi2GetStringStatus           . . x x x .
";

fn allowed(function: &str, state: State) -> bool {
    table_allows(TABLE, &STATES, function, state)
}

/// The states of `STATES` an instance of `identifier` can reach: the controller integrates nothing, so no step
/// of it is ever computed only in part, and it never enters StepFailed (see `common::discarding`).
fn reachable(identifier: &'static str) -> Vec<State> {
    STATES.into_iter().filter(|&s| s != State::StepFailed || discarding(identifier).is_some()).collect()
}

/// An instance of `identifier` in `state`, with its log emptied.
fn in_state(identifier: &'static str, state: State) -> Slave {
    Slave::in_state(identifier, state)
}

/// What an allowed call answers with the arguments below: fmi2OK, except the status queries the standard
/// answers with fmi2Discard (nothing asynchronous to report; no Integer or String status defined), and input
/// derivatives of a model without inputs, which declares canInterpolateInputs = false.
fn answer_when_allowed(identifier: &str, function: &str) -> fmi2Status {
    match function {
        "fmi2GetStatus" | "fmi2GetIntegerStatus" | "fmi2GetStringStatus" => DISCARD,
        "fmi2SetRealInputDerivatives" if identifier == "Segway" => ERROR,
        _ => OK,
    }
}

/// Call `function` on `slave` with valid arguments (FMU states from fresh instances of the same model).
unsafe fn call(slave: &Slave, function: &str) -> fmi2Status {
    call_with_valid_arguments(slave, function, &|| Slave::new(slave.identifier))
}

fn functions() -> Vec<&'static str> {
    table_functions(TABLE)
}

#[test]
fn every_function_in_every_state_answers_as_the_standard_says() {
    let mut checked = 0;
    let mut expected = 0;
    for model in MODELS {
        expected += reachable(model.identifier).len() * functions().len();
        for state in reachable(model.identifier) {
            for function in functions() {
                let slave = in_state(model.identifier, state);
                let status = unsafe { call(&slave, function) };
                let what = format!("{} {function} in {state:?}", model.identifier);
                if allowed(function, state) {
                    assert_eq!(
                        status_name(status),
                        status_name(answer_when_allowed(model.identifier, function)),
                        "{what}: {:#?}",
                        slave.log.messages()
                    );
                } else {
                    let message = slave.refused_status(status, ERROR, &[function]);
                    let named = message.text.contains(state.name()) || function == "fmi2CancelStep";
                    assert!(named, "{what}: the refusal does not name the state: {}", message.text);
                }
                checked += 1;
            }
        }
    }
    assert_eq!(checked, expected);
}

#[test]
fn an_instance_can_be_freed_in_every_state() {
    for model in MODELS {
        for state in reachable(model.identifier) {
            // Dropping the slave calls fmi2FreeInstance; valgrind (scripts/valgrind.sh) checks nothing leaks.
            drop(in_state(model.identifier, state));
        }
    }
    unsafe { fmi2FreeInstance(null_mut()) };
}


// ------------------------------------------------------------------------------------------------------------
// The cells that depend on the arguments: one variable at a time, by causality, variability and initial
// ------------------------------------------------------------------------------------------------------------


/// `initial` as the description gives it, or the standard's default where it is left out (section 2.2.7).
fn initial_of(v: &ScalarVariable) -> Option<Initial> {
    v.initial.clone().or(match v.causality {
        Causality::Parameter => Some(Initial::Exact),
        Causality::Input | Causality::Independent => None,
        _ => Some(Initial::Calculated),
    })
}

/// Whether the standard's table lets a master set `v` in `state`, by the conditions under it:
/// "1 for a variable with variability ≠ "constant" that has initial = "exact" or "approx"";
/// "3 for a variable with variability ≠ "constant" that has initial = "exact", or causality = "input"";
/// "6 for a variable with causality = "input" or (causality = "parameter" and variability = "tunable")".
/// Inputs in Instantiated are one leniency on purpose (docs/dev/conformance.md says why): fmpy applies their start values
/// before initialization.
fn settable(v: &ScalarVariable, state: State) -> bool {
    let variability = v.variability.unwrap_or(Variability::Continuous);
    let initial = initial_of(v);
    let input = v.causality == Causality::Input;
    match state {
        State::Instantiated => {
            (variability != Variability::Constant && matches!(initial, Some(Initial::Exact) | Some(Initial::Approx)))
                || input
        }
        State::InitializationMode => {
            (variability != Variability::Constant && matches!(initial, Some(Initial::Exact))) || input
        }
        State::StepComplete => input || (v.causality == Causality::Parameter && variability == Variability::Tunable),
        _ => false,
    }
}

/// Every variable's value as an instance of `identifier` in Initialization Mode reads it (the start values, and
/// what the calculated ones are there): values that are valid to set back.
fn current_values(identifier: &'static str) -> Vec<(ScalarVariable, f64)> {
    let donor = Slave::in_state(identifier, State::InitializationMode);
    description(identifier)
        .model_variables
        .variables
        .into_iter()
        .map(|v| {
            let value = match v.elem {
                ScalarVariableElement::Real(_) => donor.get_real(&v.name),
                ScalarVariableElement::Boolean(_) => donor.get_boolean(&v.name) as i32 as f64,
                _ => donor.get_integer(&v.name) as f64,
            };
            (v, value)
        })
        .collect()
}

/// fmi2Set<Type> of the one variable `v` to `value`.
unsafe fn set_one(slave: &Slave, v: &ScalarVariable, value: f64) -> fmi2Status {
    let vr = v.value_reference;
    match v.elem {
        ScalarVariableElement::Real(_) => fmi2SetReal(slave.c, &vr, 1, &value),
        ScalarVariableElement::Boolean(_) => fmi2SetBoolean(slave.c, &vr, 1, &(value as fmi2Boolean)),
        _ => fmi2SetInteger(slave.c, &vr, 1, &(value as fmi2Integer)),
    }
}

/// fmi2Get<Type> of the one variable `v`.
unsafe fn get_one(slave: &Slave, v: &ScalarVariable) -> fmi2Status {
    let vr = v.value_reference;
    match v.elem {
        ScalarVariableElement::Real(_) => fmi2GetReal(slave.c, &vr, 1, &mut 0.0),
        ScalarVariableElement::Boolean(_) => fmi2GetBoolean(slave.c, &vr, 1, &mut 0),
        _ => fmi2GetInteger(slave.c, &vr, 1, &mut 0),
    }
}

fn setter_name(v: &ScalarVariable) -> &'static str {
    match v.elem {
        ScalarVariableElement::Real(_) => "fmi2SetReal",
        ScalarVariableElement::Boolean(_) => "fmi2SetBoolean",
        _ => "fmi2SetInteger",
    }
}

#[test]
fn setting_each_variable_in_each_state_follows_the_conditions_of_the_table() {
    let mut cells = 0;
    for model in MODELS {
        let id = model.identifier;
        let values = current_values(id);
        for state in reachable(id) {
            for (v, value) in &values {
                let slave = in_state(id, state);
                let status = unsafe { set_one(&slave, v, *value) };
                let what = format!("{id}: {} of '{}' ({:?}, {:?}) in {state:?}", setter_name(v), v.name, v.causality, v.variability);
                if settable(v, state) {
                    slave.ok(status, &what);
                } else if allowed(setter_name(v), state) {
                    slave.refused_status(status, ERROR, &[&format!("'{}'", v.name), "cannot be set", state.name()]);
                } else {
                    slave.refused_status(status, ERROR, &[setter_name(v), "not allowed", state.name()]);
                }
                cells += 1;
            }
        }
    }
    println!("{cells} cells: one variable set in one state");
}

#[test]
fn reading_each_variable_in_each_state_follows_the_table() {
    // "2 for a variable with causality = "output" or variables listed under <ModelStructure><InitalUnkowns>": the
    // FMUs let a master read any variable in Initialization Mode (a leniency on purpose, see docs/dev/conformance.md); "7
    // always, but retrieved values are usable for debugging only"; "8 always, ...".
    for model in MODELS {
        let id = model.identifier;
        for state in reachable(id) {
            let mut slave = in_state(id, state);
            for v in &description(id).model_variables.variables {
                let status = unsafe { get_one(&slave, v) };
                if state == State::Instantiated {
                    slave.refused_status(status, ERROR, &["not allowed", "Instantiated"]);
                    // The refusal put that instance in the Error state: the next cell needs a fresh one.
                    slave = in_state(id, state);
                } else {
                    slave.ok(status, &format!("{id}: reading '{}' in {state:?}", v.name));
                }
            }
        }
    }
}

#[test]
fn input_derivatives_of_each_input_in_each_state_follow_the_table() {
    // fmi2SetRealInputDerivatives: "Restrictions on using the function are the same as for the fmi2SetReal
    // function", for a continuous-time Real input: allowed in Instantiated, Initialization Mode and StepComplete.
    for model in MODELS {
        let id = model.identifier;
        let inputs: Vec<ScalarVariable> =
            description(id).model_variables.variables.into_iter().filter(|v| v.is_continuous_input()).collect();
        for state in reachable(id) {
            for v in &inputs {
                let slave = in_state(id, state);
                let status = unsafe { fmi2SetRealInputDerivatives(slave.c, &v.value_reference, 1, &1, &0.5) };
                if allowed("fmi2SetRealInputDerivatives", state) {
                    slave.ok(status, &format!("{id}: derivative of '{}' in {state:?}", v.name));
                } else {
                    slave.refused_status(status, ERROR, &["fmi2SetRealInputDerivatives", state.name()]);
                }
            }
            // No input at all: refused in every state, saying why.
            if inputs.is_empty() {
                let slave = in_state(id, state);
                let status = unsafe { fmi2SetRealInputDerivatives(slave.c, &0, 1, &1, &0.5) };
                let why = if allowed("fmi2SetRealInputDerivatives", state) { "no continuous-time Real input" } else { "not allowed" };
                slave.refused_status(status, ERROR, &["fmi2SetRealInputDerivatives", why]);
            }
        }
    }
}

#[test]
fn output_derivatives_of_each_output_in_each_state_follow_the_table() {
    // fmi2GetRealOutputDerivatives: "Restrictions on using the function are the same as for the fmi2GetReal
    // function"; the table allows it from StepComplete on; orders 1 to maxOutputDerivativeOrder = 2.
    for model in MODELS {
        let id = model.identifier;
        let outputs: Vec<ScalarVariable> = description(id)
            .model_variables
            .variables
            .into_iter()
            .filter(|v| v.causality == Causality::Output && matches!(v.elem, ScalarVariableElement::Real(_)))
            .collect();
        for state in reachable(id) {
            let mut slave = in_state(id, state);
            for v in &outputs {
                for order in [1, 2] {
                    let mut value = f64::NAN;
                    let status =
                        unsafe { fmi2GetRealOutputDerivatives(slave.c, &v.value_reference, 1, &order, &mut value) };
                    if allowed("fmi2GetRealOutputDerivatives", state) {
                        slave.ok(status, &format!("{id}: derivative {order} of '{}' in {state:?}", v.name));
                        assert!(value.is_finite() || state == State::StepFailed, "{id} '{}': {value}", v.name);
                    } else {
                        slave.refused_status(status, ERROR, &["fmi2GetRealOutputDerivatives", state.name()]);
                        slave = in_state(id, state);
                    }
                }
            }
        }
    }
}
