//! The call-sequence matrix: every exported function of FMI 2.0 Co-Simulation, in every state an instance can
//! reach, for every model, against the standard's table of allowed calls (section 4.2.4, copied below as it is
//! printed, not derived from the crate's own masks). An allowed call with valid arguments succeeds (or answers
//! what the standard says it answers); a call the table forbids is an fmi2Error naming the function and the state.
//! Then numerical trouble inside a step: fmi2Discard, the last good state kept, fmi2LastSuccessfulTime telling
//! where, and the instance usable again after a rollback.
#![allow(clippy::missing_safety_doc)]

mod common;

use std::ptr::{null, null_mut};

use common::*;
use segway_fmu::fmi2::exports::*;
use segway_fmu::fmi2::state::State;
use segway_fmu::fmus::MODELS;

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
    let row = TABLE
        .lines()
        .map(str::split_whitespace)
        .find_map(|mut cells| (cells.next() == Some(function)).then(|| cells.collect::<Vec<_>>()))
        .unwrap_or_else(|| panic!("{function} is not in the table"));
    let column = STATES.iter().position(|&s| s == state).expect("a state of the table");
    row[column] != "."
}

/// An instance of `identifier` in `state`. StepFailed comes from a step that turns the state non-finite: each
/// model gets inputs or parameters that are valid but absurd (see `discarding`).
fn in_state(identifier: &'static str, state: State) -> Slave {
    if state != State::StepFailed {
        return Slave::in_state(identifier, state);
    }
    let (slave, t) = discarding(identifier);
    let status = slave.step(t, 0.01);
    assert_eq!(status, DISCARD, "{identifier}: the absurd step was not discarded: {:#?}", slave.log.messages());
    slave.log.take();
    slave
}

/// An initialized instance at time `t` whose next step (by 10 ms) overflows, with valid arguments throughout.
fn discarding(identifier: &'static str) -> (Slave, f64) {
    let slave = Slave::new(identifier);
    let t = match identifier {
        "SegwayPlant" => {
            slave.initialize(None);
            slave.ok(slave.set_real("torque", 1e300), "fmi2SetReal(torque)");
            0.0
        }
        "SegwayController" => {
            slave.initialize(None);
            // The largest finite plant state: the commanded torque overflows.
            let inputs: Vec<(&str, f64)> = ["x", "v", "theta", "omega"].iter().map(|&n| (n, f64::MAX)).collect();
            slave.ok(slave.set_reals(&inputs), "fmi2SetReal(plant state)");
            0.0
        }
        _ => {
            // Released after 10 ms with a stop target 1e300 times the velocity ahead: the torque that chases it
            // spins the rod until ω² overflows.
            slave.ok(slave.set_reals(&[("t_hold", 0.01), ("stop_factor", 1e300)]), "fmi2SetReal(t_hold, stop_factor)");
            slave.initialize(None);
            slave.ok(slave.step(0.0, 0.01), "the first, good step");
            0.01
        }
    };
    slave.log.take();
    (slave, t)
}

/// What an allowed call answers with the arguments below: fmi2OK, except the status queries the standard
/// answers with fmi2Discard (nothing asynchronous to report; no Integer or String status defined).
fn answer_when_allowed(function: &str) -> fmi2Status {
    match function {
        "fmi2GetStatus" | "fmi2GetIntegerStatus" | "fmi2GetStringStatus" => DISCARD,
        _ => OK,
    }
}

/// Call `function` on `slave` with valid arguments: the first Real output, no variables of the other types,
/// FMU states and serialized bytes taken from instances of the same model.
unsafe fn call(slave: &Slave, function: &str) -> fmi2Status {
    let c = slave.c;
    let output = first_output(slave);
    match function {
        "fmi2SetDebugLogging" => fmi2SetDebugLogging(c, 1, 0, null()),
        "fmi2SetupExperiment" => fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0),
        "fmi2EnterInitializationMode" => fmi2EnterInitializationMode(c),
        "fmi2ExitInitializationMode" => fmi2ExitInitializationMode(c),
        "fmi2Terminate" => fmi2Terminate(c),
        "fmi2Reset" => fmi2Reset(c),
        "fmi2GetReal" => fmi2GetReal(c, &output, 1, &mut 0.0),
        "fmi2GetInteger" => fmi2GetInteger(c, null(), 0, null_mut()),
        "fmi2GetBoolean" => fmi2GetBoolean(c, null(), 0, null_mut()),
        "fmi2GetString" => fmi2GetString(c, null(), 0, null_mut()),
        "fmi2SetReal" => fmi2SetReal(c, null(), 0, null()),
        "fmi2SetInteger" => fmi2SetInteger(c, null(), 0, null()),
        "fmi2SetBoolean" => fmi2SetBoolean(c, null(), 0, null()),
        "fmi2SetString" => fmi2SetString(c, null(), 0, null()),
        "fmi2GetFMUstate" => {
            let mut state = null_mut();
            let status = fmi2GetFMUstate(c, &mut state);
            fmi2FreeFMUstate(c, &mut state);
            status
        }
        "fmi2SetFMUstate" => {
            let donor = Slave::new(slave.identifier);
            let mut state = null_mut();
            donor.ok(fmi2GetFMUstate(donor.c, &mut state), "fmi2GetFMUstate of a donor");
            let status = fmi2SetFMUstate(c, state);
            fmi2FreeFMUstate(donor.c, &mut state);
            status
        }
        "fmi2FreeFMUstate" => {
            let donor = Slave::new(slave.identifier);
            let mut state = null_mut();
            donor.ok(fmi2GetFMUstate(donor.c, &mut state), "fmi2GetFMUstate of a donor");
            fmi2FreeFMUstate(c, &mut state)
        }
        "fmi2SerializedFMUstateSize" | "fmi2SerializeFMUstate" => {
            let donor = Slave::new(slave.identifier);
            let mut state = null_mut();
            donor.ok(fmi2GetFMUstate(donor.c, &mut state), "fmi2GetFMUstate of a donor");
            let mut size = 0;
            let status = if function == "fmi2SerializedFMUstateSize" {
                fmi2SerializedFMUstateSize(c, state, &mut size)
            } else {
                donor.ok(fmi2SerializedFMUstateSize(donor.c, state, &mut size), "size");
                let mut bytes = vec![0u8; size];
                fmi2SerializeFMUstate(c, state, bytes.as_mut_ptr() as *mut fmi2Byte, size)
            };
            fmi2FreeFMUstate(donor.c, &mut state);
            status
        }
        "fmi2DeSerializeFMUstate" => {
            let donor = Slave::new(slave.identifier);
            let mut state = null_mut();
            donor.ok(fmi2GetFMUstate(donor.c, &mut state), "fmi2GetFMUstate of a donor");
            let mut size = 0;
            donor.ok(fmi2SerializedFMUstateSize(donor.c, state, &mut size), "size");
            let mut bytes = vec![0u8; size];
            donor.ok(fmi2SerializeFMUstate(donor.c, state, bytes.as_mut_ptr() as *mut fmi2Byte, size), "serialize");
            fmi2FreeFMUstate(donor.c, &mut state);
            let mut copy = null_mut();
            let status = fmi2DeSerializeFMUstate(c, bytes.as_ptr() as *const fmi2Byte, size, &mut copy);
            fmi2FreeFMUstate(c, &mut copy);
            status
        }
        "fmi2GetDirectionalDerivative" => fmi2GetDirectionalDerivative(c, null(), 0, null(), 0, null(), null_mut()),
        "fmi2SetRealInputDerivatives" => fmi2SetRealInputDerivatives(c, null(), 0, null(), null()),
        "fmi2GetRealOutputDerivatives" => fmi2GetRealOutputDerivatives(c, &output, 1, &1, &mut 0.0),
        // Every instance here is at t = 0 (the failed step of StepFailed left it there).
        "fmi2DoStep" => fmi2DoStep(c, 0.0, 1e-3, 0),
        "fmi2CancelStep" => fmi2CancelStep(c),
        "fmi2GetStatus" => fmi2GetStatus(c, DO_STEP_STATUS, &mut 0),
        "fmi2GetRealStatus" => fmi2GetRealStatus(c, LAST_SUCCESSFUL_TIME, &mut 0.0),
        "fmi2GetIntegerStatus" => fmi2GetIntegerStatus(c, DO_STEP_STATUS, &mut 0),
        "fmi2GetBooleanStatus" => fmi2GetBooleanStatus(c, TERMINATED, &mut 0),
        "fmi2GetStringStatus" => fmi2GetStringStatus(c, PENDING_STATUS, &mut null()),
        other => panic!("no call for {other}"),
    }
}

fn first_output(slave: &Slave) -> fmi2ValueReference {
    let description = description(slave.identifier);
    let output = description
        .model_variables
        .variables
        .iter()
        .find(|v| matches!(v.causality, fmi::fmi2::schema::Causality::Output) && slave.is_real(&v.name))
        .expect("a Real output");
    output.value_reference
}

fn functions() -> Vec<&'static str> {
    TABLE.lines().filter_map(|l| l.split_whitespace().next()).collect()
}

#[test]
fn every_function_in_every_state_answers_as_the_standard_says() {
    let mut checked = 0;
    for model in MODELS {
        for state in STATES {
            for function in functions() {
                let slave = in_state(model.identifier, state);
                let status = unsafe { call(&slave, function) };
                let what = format!("{} {function} in {state:?}", model.identifier);
                if allowed(function, state) {
                    assert_eq!(
                        status_name(status),
                        status_name(answer_when_allowed(function)),
                        "{what}: {:#?}",
                        slave.log.messages()
                    );
                } else {
                    let message = slave.refused(status, ERROR, &[function]);
                    let named = message.text.contains(state.name()) || function == "fmi2CancelStep";
                    assert!(named, "{what}: the refusal does not name the state: {}", message.text);
                }
                checked += 1;
            }
        }
    }
    assert_eq!(checked, MODELS.len() * STATES.len() * functions().len());
}

#[test]
fn an_instance_can_be_freed_in_every_state() {
    for model in MODELS {
        for state in STATES {
            // Dropping the slave calls fmi2FreeInstance; valgrind (scripts/valgrind.sh) checks nothing leaks.
            drop(in_state(model.identifier, state));
        }
    }
    unsafe { fmi2FreeInstance(null_mut()) };
}

#[test]
fn a_step_that_turns_the_state_non_finite_is_discarded_and_the_last_good_state_kept() {
    for model in MODELS {
        let id = model.identifier;
        let (slave, t) = discarding(id);
        // A rollback point before the step, as a master that retries keeps one.
        let mut good: fmi2FMUstate = null_mut();
        slave.ok(unsafe { fmi2GetFMUstate(slave.c, &mut good) }, "fmi2GetFMUstate");
        let before = slave.real_values();
        slave.refused(slave.step(t, 0.01), DISCARD, &["fmi2DoStep", "finite"]);
        assert_eq!(slave.real_values(), before, "{id}: the discarded step changed the values");
        assert_eq!(slave.last_successful_time(), t, "{id}: fmi2LastSuccessfulTime");
        let mut terminated = 1;
        slave.ok(unsafe { fmi2GetBooleanStatus(slave.c, TERMINATED, &mut terminated) }, "fmi2GetBooleanStatus");
        assert_eq!(terminated, 0, "{id}: the FMU does not ask to end the simulation");
        // StepFailed: no further step, but a rollback makes the instance usable again.
        slave.refused(slave.step(t, 0.01), ERROR, &["fmi2DoStep", "StepFailed"]);
        slave.ok(unsafe { fmi2SetFMUstate(slave.c, good) }, "fmi2SetFMUstate after the error");
        assert_eq!(slave.real_values(), before);
        slave.refused(slave.step(t, 0.01), DISCARD, &["finite"]);
        slave.ok(unsafe { fmi2Terminate(slave.c) }, "fmi2Terminate after a discarded step");
        slave.ok(unsafe { fmi2FreeFMUstate(slave.c, &mut good) }, "fmi2FreeFMUstate");
    }
}

#[test]
fn a_discard_after_good_steps_reports_where_the_last_one_ended() {
    let slave = Slave::initialized("SegwayPlant");
    let t = slave.step_to(0.0, 0.3, 0.1);
    let state = ["x", "v", "theta", "omega"];
    let (_, before) = slave.get_reals(&state);
    slave.ok(slave.set_real("torque", 1e300), "fmi2SetReal(torque)");
    slave.refused(slave.step(t, 0.1), DISCARD, &["non-finite", &format!("t = {t}")]);
    assert_eq!(slave.last_successful_time(), t);
    let (_, after) = slave.get_reals(&state);
    let bits = |v: Vec<f64>| v.into_iter().map(f64::to_bits).collect::<Vec<_>>();
    assert_eq!(bits(after), bits(before), "the state at t is kept");
}
