//! FMI 2.0.4 read against the FMUs, through the C ABI in process: each test quotes the sentence of the standard
//! it checks (section numbers of the 2.0.4 text). Input derivatives (4.2.1), the stepFinished callback (2.1.5),
//! logging with loggingOn = false (2.1.3, 2.1.5), the tolerance of fmi2SetupExperiment (2.1.6),
//! fmi2FreeFMUstate(c, NULL) (2.1.8), what fmi2DoStep returns (4.2.2), the rider's hold of a rod the master set
//! turning, and the capabilities and attributes each model declares (2.2.7, 4.3.1); in Model Exchange, computing
//! past the stop time (2.1.6), `reinit` (2.2.7), an event restart on an indicator's zero (3.2.2), and a discrete
//! input set between events (3.2.3), with the FMU Compliance Checker's loop against the cross-check reference.
#![allow(clippy::missing_safety_doc)]

mod common;

use std::ptr::null_mut;

use common::*;
use fmi::fmi2::schema::{Causality, ScalarVariableElement, Variability};
use segway_fmu::fmi2::exports::*;
use segway_fmu::core::State;
use segway_fmu::fmus::plant::PAPER_TILT;
use segway_fmu::registry::MODELS;

const PLANT: &str = "SegwayPlant";
const STATE: [&str; 4] = ["x", "v", "theta", "omega"];
const START: [f64; 4] = [0.0, 0.0, PAPER_TILT, 0.0];

/// `fmi2SetRealInputDerivatives` of `(name, order, value)` triples; the status.
fn set_derivatives(slave: &Slave, derivatives: &[(&str, i32, f64)]) -> fmi2Status {
    let vr: Vec<_> = derivatives.iter().map(|&(n, _, _)| slave.vr(n)).collect();
    let order: Vec<_> = derivatives.iter().map(|&(_, o, _)| o).collect();
    let value: Vec<_> = derivatives.iter().map(|&(_, _, v)| v).collect();
    unsafe { fmi2SetRealInputDerivatives(slave.c, vr.as_ptr(), vr.len(), order.as_ptr(), value.as_ptr()) }
}

fn state_of(slave: &Slave) -> Vec<f64> {
    STATE.iter().map(|n| slave.get_real(n)).collect()
}

/// The plant's accuracy bar per step (docs/accuracy.md): 1e-9 relative plus 1e-12 absolute per component.
fn within_bar(got: &[f64], want: &[f64; 4]) -> bool {
    close(got, want, 1e-9, 1e-12)
}

// ------------------------------------------------------------------------------------------------------------
// 1, 2, 7: input derivatives
// ------------------------------------------------------------------------------------------------------------

#[test]
fn an_inputs_value_and_derivatives_give_the_same_step_in_either_order() {
    // 4.2.1: "Inputs and their derivatives are set with respect to the beginning of a communication time step."
    // No order of fmi2SetReal and fmi2SetRealInputDerivatives is prescribed: T(t) = 1 + 10 t either way.
    let run = |value_first: bool| {
        let slave = Slave::initialized(PLANT);
        if value_first {
            slave.ok(slave.set_real("torque", 1.0), "fmi2SetReal(torque)");
        }
        slave.ok(set_derivatives(&slave, &[("torque", 1, 10.0)]), "fmi2SetRealInputDerivatives");
        if !value_first {
            slave.ok(slave.set_real("torque", 1.0), "fmi2SetReal(torque)");
        }
        slave.ok(slave.step(0.0, 0.1), "fmi2DoStep");
        state_of(&slave)
    };
    let (value_first, slope_first) = (run(true), run(false));
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&value_first), bits(&slope_first), "the order of the two calls changed the step");
    let want = open_loop_reference_from(START, |t| 1.0 + 10.0 * t, 0.1, 40_000);
    assert!(within_bar(&slope_first, &want), "{slope_first:?} vs {want:?}");
    let held = open_loop_reference_from(START, |_| 1.0, 0.1, 40_000);
    println!("v(0.1 s) with T = 1 + 10 t, slope set first: {:.6} (reference {:.6}; held T = 1 would give {:.6})", slope_first[1], want[1], held[1]);
    assert!((slope_first[1] - held[1]).abs() > 0.1);
}

#[test]
fn derivatives_of_any_order_are_taken_and_followed() {
    // 4.2.1: "Also, higher derivatives can be set to allow higher order interpolation." FMI 2.0 declares no
    // highest order, so none is refused: T(t) = 1 + 2t + 3t²/2 + 4t³/6 + 5t⁴/24 within one step.
    let torque_at = |t: f64| 1.0 + 2.0 * t + 1.5 * t * t + 4.0 * t.powi(3) / 6.0 + 5.0 * t.powi(4) / 24.0;
    for h in [0.01, 0.25, 1.0] {
        let slave = Slave::initialized(PLANT);
        slave.ok(slave.set_real("torque", 1.0), "fmi2SetReal(torque)");
        let orders = [("torque", 4, 5.0), ("torque", 2, 3.0), ("torque", 3, 4.0), ("torque", 1, 2.0)];
        slave.ok(set_derivatives(&slave, &orders), "fmi2SetRealInputDerivatives(orders 1 to 4)");
        slave.ok(slave.step(0.0, h), &format!("fmi2DoStep(0, {h})"));
        let want = open_loop_reference_from(START, torque_at, h, 40_000);
        let got = state_of(&slave);
        assert!(within_bar(&got, &want), "h = {h}: {got:?} vs {want:?}");
    }
    // An order far beyond anything that matters over the step is accepted and changes nothing measurable.
    let with_high_order = |order: Option<i32>| {
        let slave = Slave::initialized(PLANT);
        slave.ok(slave.set_real("torque", 1.0), "fmi2SetReal(torque)");
        slave.ok(set_derivatives(&slave, &[("torque", 1, 2.0)]), "order 1");
        if let Some(order) = order {
            slave.ok(set_derivatives(&slave, &[("torque", order, 1.0)]), &format!("order {order}"));
        }
        slave.ok(slave.step(0.0, 0.1), "fmi2DoStep");
        state_of(&slave)
    };
    assert_eq!(with_high_order(Some(i32::MAX)), with_high_order(None));
    assert_eq!(with_high_order(Some(400)), with_high_order(None));
    // "1 means the first derivative, 0 is not allowed."
    let slave = Slave::initialized(PLANT);
    slave.refused(|| set_derivatives(&slave, &[("torque", 0, 1.0)]), ERROR, &["order 0", "torque"]);
}

#[test]
fn an_input_reads_back_as_set_and_its_polynomial_stays_in_force_until_set_again() {
    // 4.2.1: "The returned outputs correspond to the current slave time. E.g. after a successful fmi2DoStep(..)
    // the returned values are related to the end of the communication time step." An input is not returned by
    // the slave but set by the master: it reads back as the master set it. The polynomial it was given stays in
    // force until the master sets that input again, so the outputs' derivatives at the end of the step follow it.
    let slave = Slave::initialized(PLANT);
    slave.ok(slave.set_real("torque", 1.0), "fmi2SetReal(torque)");
    slave.ok(set_derivatives(&slave, &[("torque", 1, 10.0), ("torque", 2, -4.0)]), "fmi2SetRealInputDerivatives");
    let torque_at = |t: f64| 1.0 + 10.0 * t - 2.0 * t * t;
    slave.ok(slave.step(0.0, 0.1), "fmi2DoStep");
    assert_eq!(slave.get_real("torque"), 1.0, "the input reads back as the master set it");
    // Nothing set at t = 0.1: the next step follows the same polynomial.
    slave.ok(slave.step(0.1, 0.1), "fmi2DoStep");
    assert_eq!(slave.get_real("torque"), 1.0);
    let want = open_loop_reference_from(START, torque_at, 0.2, 40_000);
    assert!(within_bar(&state_of(&slave), &want), "{:?} vs {want:?}", state_of(&slave));
    // The second output derivative at t = 0.2 has the torque's slope there, 10 − 4·0.2: against differences of
    // the first derivative over the next two short steps (the polynomial still in force).
    let delta = 1e-4;
    let mut t = 0.2;
    let (mut first, mut second) = (Vec::new(), Vec::new());
    for _ in 0..3 {
        first.push(slave.output_derivatives(&STATE, 1));
        second.push(slave.output_derivatives(&STATE, 2));
        slave.ok(slave.step(t, delta), "fmi2DoStep(δ)");
        t += delta;
    }
    for i in 0..4 {
        let difference = (-3.0 * first[0][i] + 4.0 * first[1][i] - first[2][i]) / (2.0 * delta);
        assert!((second[0][i] - difference).abs() < 1e-6 * (1.0 + difference.abs()), "{}: {} vs {difference}", STATE[i], second[0][i]);
    }
    // A value set at a later point ends the polynomial: the input holds it from there.
    slave.ok(slave.set_real("torque", 1.0), "fmi2SetReal(torque) at a later point");
    let before = state_of(&slave);
    slave.ok(slave.step(t, 0.1), "fmi2DoStep");
    let held_from = |s: Vec<f64>| -> [f64; 4] { s.try_into().unwrap() };
    let want = common::open_loop_reference_from(held_from(before), |_| 1.0, 0.1, 40_000);
    assert!(within_bar(&state_of(&slave), &want), "held from the later point: {:?} vs {want:?}", state_of(&slave));
}

#[test]
fn the_controllers_output_derivatives_after_a_step_follow_its_inputs_polynomials() {
    // As above, for the controller: T = −K·(s − s_ref) is linear in its inputs, so after a step of h its output
    // derivative is ∂T/∂s · ṡ(t + h), with ṡ(t + h) = ṡ + h·s̈ from the derivatives the master gave at t.
    let slave = Slave::initialized("SegwayController");
    let (rate, acceleration) = ([0.5, -1.0, 0.3, 2.0], [0.1, 0.2, -0.4, 1.0]);
    let given: Vec<_> = STATE.iter().zip(rate).map(|(&n, d)| (n, 1, d)).chain(STATE.iter().zip(acceleration).map(|(&n, d)| (n, 2, d))).collect();
    slave.ok(set_derivatives(&slave, &given), "fmi2SetRealInputDerivatives");
    let set: Vec<f64> = state_of(&slave);
    let h = 0.05;
    slave.ok(slave.step(0.0, h), "fmi2DoStep");
    assert_eq!(state_of(&slave), set, "the inputs read back as set");
    let gradient: Vec<f64> = STATE
        .iter()
        .map(|k| {
            let (u, k) = (slave.vr("torque"), slave.vr(k));
            let mut out = f64::NAN;
            slave.ok(unsafe { fmi2GetDirectionalDerivative(slave.c, &u, 1, &k, 1, &1.0, &mut out) }, "∂torque/∂input");
            out
        })
        .collect();
    let want: f64 = (0..4).map(|j| gradient[j] * (rate[j] + h * acceleration[j])).sum();
    let got = slave.output_derivatives(&["torque"], 1)[0];
    assert!(want.abs() > 0.1 && (got - want).abs() < 1e-12 * want.abs(), "torque' = {got}, expected {want}");
    let want: f64 = (0..4).map(|j| gradient[j] * acceleration[j]).sum();
    let got = slave.output_derivatives(&["torque"], 2)[0];
    assert!((got - want).abs() < 1e-12 * want.abs().max(1.0), "torque'' = {got}, expected {want}");
}

// ------------------------------------------------------------------------------------------------------------
// 3: stepFinished
// ------------------------------------------------------------------------------------------------------------

#[test]
fn step_finished_is_called_after_every_step_with_its_status() {
    // 2.1.5: "If a pointer to a function is provided, it must be called by the FMU after a completed
    // communication step."
    let slave = Slave::initialized(PLANT);
    slave.log.take_steps_finished();
    slave.step_to(0.0, 0.3, 0.1);
    assert_eq!(slave.log.take_steps_finished(), [OK, OK, OK]);
    let (slave, t, h) = discarding(PLANT).unwrap();
    assert_eq!(slave.step(t, h), DISCARD);
    assert_eq!(slave.log.take_steps_finished(), [DISCARD]);
    let slave = Slave::initialized(PLANT);
    slave.log.take_steps_finished();
    assert_eq!(slave.step(0.0, -1.0), ERROR);
    assert_eq!(slave.log.take_steps_finished(), [ERROR], "a refused step ends in the callback too");
    // "A null pointer can be provided." Then nothing is called and the steps still work.
    let log = Log::new();
    let mut callbacks = log.callbacks();
    callbacks.stepFinished = None;
    let guid = guid(PLANT);
    let c = unsafe { fmi2Instantiate(c"plant".as_ptr(), fmi2CoSimulation, guid.as_ptr(), RESOURCES.as_ptr(), &callbacks, 0, 0) };
    let slave = Slave::adopt(PLANT, c, log);
    slave.initialize(None);
    slave.step_to(0.0, 0.2, 0.1);
    assert!(slave.log.take_steps_finished().is_empty());
}

// ------------------------------------------------------------------------------------------------------------
// 4, 5: logging with loggingOn = false, and the tolerance
// ------------------------------------------------------------------------------------------------------------

#[test]
fn with_logging_off_only_errors_reach_the_logger_until_categories_are_enabled() {
    // 2.1.5: "logger should only be called for log categories that were enabled by a call to
    // fmi2SetDebugLogging (see below) or via loggingOn = fmi2True in fmi2Instantiate."
    // 2.1.3 on fmi2Discard: "... if the FMU was called in debug mode (loggingOn = fmi2True). Otherwise, logger
    // should not show a message." On fmi2Error: "Function logger was called in the FMU".
    let slave = Slave::with_logging(PLANT, false);
    assert_eq!(slave.setup_experiment(Some(-1.0), 0.0, None), WARNING);
    slave.enter_initialization();
    slave.ok(slave.set_reals(&[("v", 1e308), ("theta", 0.0)]), "fmi2SetReal(v, theta)");
    slave.exit_initialization();
    let mut state: fmi2FMUstate = null_mut();
    slave.ok(unsafe { fmi2GetFMUstate(slave.c, &mut state) }, "fmi2GetFMUstate");
    assert_eq!(slave.step(0.0, 2.0), DISCARD);
    assert_eq!(slave.log.take(), [], "neither the warning nor the discard was enabled");
    // An error always arrives.
    slave.refused(|| unsafe { fmi2GetStatus(slave.c, 42, &mut 0) }, ERROR, &["42", "fmi2StatusKind"]);
    // Enabled, the discard arrives (and nothing else).
    slave.ok(unsafe { fmi2SetFMUstate(slave.c, state) }, "fmi2SetFMUstate");
    let category = c"logStatusDiscard";
    slave.ok(unsafe { fmi2SetDebugLogging(slave.c, 1, 1, &category.as_ptr()) }, "fmi2SetDebugLogging(logStatusDiscard)");
    assert_eq!(slave.step(0.0, 2.0), DISCARD);
    let messages = slave.log.take();
    assert!(messages.len() == 1 && messages[0].category == "logStatusDiscard" && messages[0].status == DISCARD, "{messages:#?}");
    unsafe { fmi2FreeFMUstate(slave.c, &mut state) };
    // Everything switched off on an instance made with logging on: errors still arrive.
    let slave = Slave::with_logging(PLANT, true);
    slave.ok(unsafe { fmi2SetDebugLogging(slave.c, 0, 0, std::ptr::null()) }, "fmi2SetDebugLogging(off)");
    slave.log.take();
    slave.refused(|| slave.step(0.0, 0.1), ERROR, &["fmi2DoStep", "Instantiated"]);
}

#[test]
fn a_tolerance_that_cannot_be_used_is_ignored_with_a_warning() {
    // 2.1.6: "An FMU for Co-Simulation might ignore this argument."
    let reference = {
        let slave = Slave::initialized(PLANT);
        slave.step_to(0.0, 1.0, 0.25);
        slave.real_values()
    };
    for tolerance in [f64::NAN, -1e-4, 0.0, f64::INFINITY] {
        let slave = Slave::with_logging(PLANT, true);
        let status = slave.setup_experiment(Some(tolerance), 0.0, None);
        let message = slave.refused_status(status, WARNING, &["fmi2SetupExperiment", &format!("tolerance = {tolerance}"), "ignored"]);
        assert_eq!(message.category, "logStatusWarning");
        slave.enter_initialization();
        slave.exit_initialization();
        slave.step_to(0.0, 1.0, 0.25);
        assert_eq!(slave.real_values(), reference, "tolerance {tolerance} was not ignored");
    }
}

// ------------------------------------------------------------------------------------------------------------
// 6: fmi2FreeFMUstate(c, NULL)
// ------------------------------------------------------------------------------------------------------------

#[test]
fn freeing_a_null_fmu_state_pointer_is_ignored() {
    // 2.1.8, fmi2FreeFMUstate: "If a null pointer is provided, the call is ignored."
    for model in MODELS {
        let slave = Slave::with_logging(model.identifier, true);
        slave.initialize(None);
        slave.log.take();
        slave.ok(unsafe { fmi2FreeFMUstate(slave.c, null_mut()) }, "fmi2FreeFMUstate(c, NULL)");
        slave.ok(unsafe { fmi2FreeFMUstate(slave.c, &mut null_mut()) }, "fmi2FreeFMUstate(c, &NULL)");
        slave.ok(slave.step(0.0, 0.1), "a step after it: the instance is not in the error state");
        assert!(slave.log.take().iter().all(|m| m.status == OK), "nothing was reported");
    }
}

// ------------------------------------------------------------------------------------------------------------
// 8: fmi2Discard only for a step computed in part
// ------------------------------------------------------------------------------------------------------------

#[test]
fn a_step_computed_in_part_is_discarded_and_one_computed_not_at_all_is_an_error() {
    // 4.2.2: "fmi2Discard - if the slave computed successfully only a subinterval of the communication step." and
    // "fmi2Error - the communication step could not be carried out at all." 4.2.3, fmi2LastSuccessfulTime:
    // "Returns the end time of the last successfully completed communication step."
    // The plant upright at rest with v = 1e308: x = 1e308·t, which overflows at t* = f64::MAX/1e308.
    let (slave, t, h) = discarding(PLANT).unwrap();
    let message = slave.refused(|| slave.step(t, h), DISCARD, &["fmi2DoStep", "singular", "computed until"]);
    let reached = slave.last_successful_time();
    let overflow = f64::MAX / 1e308;
    println!("SegwayPlant, v = 1e308: discarded at t = {reached} (x overflows at {overflow}): {}", message.text);
    assert!(reached <= overflow && reached > overflow - h * 2f64.powi(-19), "reached {reached}");
    let x = slave.get_real("x");
    assert!((x - 1e308 * reached).abs() <= 1e-12 * x, "x = {x} at t = {reached}: the state there is kept");
    let mut terminated = 1;
    slave.ok(unsafe { fmi2GetBooleanStatus(slave.c, TERMINATED, &mut terminated) }, "fmi2Terminated");
    assert_eq!(terminated, 0);
    slave.refused(|| slave.step(reached, 0.1), ERROR, &["fmi2DoStep", "StepFailed"]);

    // The closed loop: the first 10 ms up to t_hold are computed, the rest overflows.
    let (slave, t, h) = discarding("Segway").unwrap();
    slave.refused(|| slave.step(t, h), DISCARD, &["fmi2DoStep", "computed until"]);
    assert_eq!(slave.last_successful_time(), 0.01);
    assert_eq!(slave.get_integer("mode"), 2, "the loop is at the release");

    // Nothing computable: a torque of 1e300 overflows the state in any piece of the step.
    let slave = Slave::with_logging(PLANT, true);
    slave.initialize(None);
    let t = slave.step_to(0.0, 0.2, 0.1);
    slave.ok(slave.set_real("torque", 1e300), "fmi2SetReal(torque)");
    let mut good: fmi2FMUstate = null_mut();
    slave.ok(unsafe { fmi2GetFMUstate(slave.c, &mut good) }, "fmi2GetFMUstate");
    let before = slave.real_values();
    slave.log.take();
    slave.refused(|| slave.step(t, 0.1), ERROR, &["fmi2DoStep", "no part of the step", &format!("t = {t}")]);
    assert_eq!(slave.real_values(), before, "the state at t is kept");
    slave.ok(unsafe { fmi2SetFMUstate(slave.c, good) }, "fmi2SetFMUstate after the error");
    assert_eq!(slave.last_successful_time(), t);
    slave.ok(unsafe { fmi2FreeFMUstate(slave.c, &mut good) }, "fmi2FreeFMUstate");

    // The controller integrates nothing: a torque that is not finite for the inputs computes nothing.
    let slave = Slave::initialized("SegwayController");
    let inputs: Vec<(&str, f64)> = STATE.iter().map(|&n| (n, f64::MAX)).collect();
    slave.ok(slave.set_reals(&inputs), "fmi2SetReal(inputs)");
    slave.refused(|| slave.step(0.0, 0.01), ERROR, &["fmi2DoStep", "not finite", "no part of the step"]);
}

// ------------------------------------------------------------------------------------------------------------
// 9: the rider's hold of a rod the master set turning
// ------------------------------------------------------------------------------------------------------------

#[test]
fn a_held_rods_omega_is_set_to_zero_and_the_log_says_so() {
    // 2.1.5, Function logger: "Pointer to a function that is called by the FMU [usually if an fmi2XXX function
    // does not behave as desired]." The master set omega (initial = "exact") and hold: a held rod does not turn,
    // so omega becomes 0, and the log says why its value changed.
    let slave = Slave::with_logging(PLANT, true);
    slave.ok(slave.setup_experiment(None, 0.0, None), "fmi2SetupExperiment");
    slave.enter_initialization();
    slave.ok(slave.set_real("omega", 0.7), "fmi2SetReal(omega)");
    slave.ok(slave.set_boolean("hold", true), "fmi2SetBoolean(hold)");
    slave.log.take();
    slave.exit_initialization();
    let message = slave.log.expect(OK, &["omega = 0.7", "set to 0", "end of initialization"]);
    assert_eq!(message.category, "logEvents");
    assert_eq!(slave.get_real("omega"), 0.0);
    // Taken while it turns: at the start of the next step.
    let slave = Slave::with_logging(PLANT, true);
    slave.initialize(None);
    let t = slave.step_to(0.0, 0.5, 0.1);
    let (theta, omega) = (slave.get_real("theta"), slave.get_real("omega"));
    assert!(omega.abs() > 0.1);
    slave.ok(slave.set_boolean("hold", true), "fmi2SetBoolean(hold)");
    slave.log.take();
    slave.ok(slave.step(t, 0.1), "fmi2DoStep");
    slave.log.expect(OK, &[&format!("omega = {omega}"), "set to 0", &format!("t = {t}")]);
    assert_eq!((slave.get_real("theta"), slave.get_real("omega")), (theta, 0.0), "the held rod does not turn");
}

// ------------------------------------------------------------------------------------------------------------
// 10: declare only what an FMU can act on
// ------------------------------------------------------------------------------------------------------------

#[test]
fn each_model_declares_input_interpolation_only_where_it_has_inputs() {
    // 4.3.1, canInterpolateInputs: "The slave is able to interpolate continuous inputs. Calling of
    // fmi2SetRealInputDerivatives(..) has an effect for the slave."
    for model in MODELS {
        let id = model.identifier;
        let description = description(id);
        let has_inputs = description.model_variables.variables.iter().any(|v| v.is_continuous_input());
        let declared = description.co_simulation.as_ref().expect("a CoSimulation element").can_interpolate_inputs;
        assert_eq!(declared, Some(has_inputs), "{id}: canInterpolateInputs");
    }
    let slave = Slave::initialized("Segway");
    let x = slave.vr("x");
    slave.refused(|| unsafe { fmi2SetRealInputDerivatives(slave.c, &x, 1, &1, &1.0) }, ERROR, &["Segway has no continuous-time Real input", "canInterpolateInputs = false"]);
}

#[test]
fn only_real_variables_are_continuous() {
    // 2.2.7, variability: ""continuous": Only a variable of type = "Real" can be "continuous"."
    let mut checked = 0;
    for model in MODELS {
        for v in description(model.identifier).model_variables.variables {
            if !matches!(v.elem, ScalarVariableElement::Real(_)) {
                let variability = v.variability.unwrap_or(Variability::Continuous);
                assert_ne!(variability, Variability::Continuous, "{}: '{}'", model.identifier, v.name);
                if v.causality == Causality::Parameter {
                    assert_eq!(variability, Variability::Fixed, "{}: '{}'", model.identifier, v.name);
                }
                checked += 1;
            }
        }
    }
    assert!(checked >= 5, "{checked}");
}

#[test]
fn string_calls_check_every_value_reference() {
    // 2.1.7: fmi2GetString/fmi2SetString take "vr[]": each of them is checked, not only the first. No model has a
    // String variable, so each reference is named in the refusal.
    for state in [State::InitializationMode, State::StepComplete] {
        let slave = Slave::in_state(PLANT, state);
        let vr = [0, 999, slave.vr("hold")];
        let mut out = [std::ptr::null(); 3];
        slave.refused(|| unsafe { fmi2GetString(slave.c, vr.as_ptr(), 3, out.as_mut_ptr()) }, ERROR, &["value reference 0", "value reference 999", "'hold'"]);
        let slave = Slave::in_state(PLANT, state);
        let text = [c"a".as_ptr(); 3];
        slave.refused(|| unsafe { fmi2SetString(slave.c, vr.as_ptr(), 3, text.as_ptr()) }, ERROR, &["value reference 0", "value reference 999", "'hold'"]);
    }
}

/// The names of `identifier`'s Real variables, or only of its Real inputs.
fn real_names(identifier: &str, inputs_only: bool) -> Vec<String> {
    let description = common::description(identifier);
    let real = |v: &&fmi::fmi2::schema::ScalarVariable| matches!(v.elem, ScalarVariableElement::Real { .. });
    let wanted = |v: &&fmi::fmi2::schema::ScalarVariable| !inputs_only || v.causality == Causality::Input;
    description.model_variables.variables.iter().filter(real).filter(wanted).map(|v| v.name.clone()).collect()
}

/// fmi2SetReal, fmi2GetReal and fmi2DoStep take their hot path with call logging off and the full path with it on
/// (`Component::set_inputs_or`, `get_outputs_or`, `hot_do_step`): both answer alike, the same statuses and the same bits, through a
/// run of every model with its inputs changing at every step, and into the refusals at its end (a step from the
/// wrong time, then calls in the Error state), and for a value that is not a number set first thing.
/// The answers of `call` on the hot-path and full-path slaves of model `id`, asserted alike: the status.
fn alike(hot: &Slave, full: &Slave, id: &str, call: &dyn Fn(&Slave) -> (fmi2Status, Vec<u64>), what: &str) -> fmi2Status {
    let (a, b) = (call(hot), call(full));
    assert_eq!(a, b, "{id}: {what} differs between the hot path (left) and the full path (right)");
    a.0
}

#[test]
fn hot_and_full_paths_answer_alike() {
    let pair = |id: &'static str| {
        let (hot, full) = (Slave::with_logging(id, false), Slave::with_logging(id, true));
        for slave in [&hot, &full] {
            slave.initialize(None);
        }
        (hot, full)
    };
    for entry in MODELS {
        let id = entry.identifier;
        let (reals, inputs) = (real_names(id, false), real_names(id, true));
        let reals: Vec<&str> = reals.iter().map(String::as_str).collect();
        let (hot, full) = pair(id);
        let both = |call: &dyn Fn(&Slave) -> (fmi2Status, Vec<u64>), what: &str| alike(&hot, &full, id, call, what);
        let all_reals = |s: &Slave| {
            let (status, values) = s.get_reals(&reals);
            (status, values.iter().map(|v| v.to_bits()).collect())
        };
        let h = 1e-3;
        for k in 0..400 {
            let t = k as f64 * h;
            // Inputs that wander, so that each step's outputs depend on the values just set.
            let values: Vec<(&str, f64)> =
                inputs.iter().enumerate().map(|(i, name)| (name.as_str(), 0.2 * (0.01 * k as f64 + i as f64).sin())).collect();
            assert_eq!(both(&|s| (s.set_reals(&values), vec![]), "fmi2SetReal(inputs)"), OK, "{id}");
            assert_eq!(both(&all_reals, "fmi2GetReal(every Real) after the set"), OK, "{id}");
            assert_eq!(both(&|s| (s.step(t, h), vec![]), "fmi2DoStep"), OK, "{id} at t = {t}");
            assert_eq!(both(&all_reals, "fmi2GetReal(every Real)"), OK, "{id}");
        }
        let t = 400.0 * h;
        assert_eq!(both(&|s| (s.step(t + 0.5, h), vec![]), "fmi2DoStep from the wrong time"), ERROR, "{id}");
        // In the Error state both refuse the next step and still answer reads.
        assert_eq!(both(&|s| (s.step(t, h), vec![]), "fmi2DoStep in Error"), ERROR, "{id}");
        assert_eq!(both(&all_reals, "fmi2GetReal in Error"), OK, "{id}");
        let unknown = |s: &Slave| {
            let mut value = [0.0];
            (unsafe { fmi2GetReal(s.c, [99_999].as_ptr(), 1, value.as_mut_ptr()) }, vec![])
        };
        assert_eq!(both(&unknown, "fmi2GetReal(no such variable)"), ERROR, "{id}");
        // A NaN input first thing, on a fresh pair.
        if let Some(input) = inputs.first() {
            let (hot, full) = pair(id);
            assert_eq!(hot.set_real(input, f64::NAN), ERROR, "{id}: a NaN input");
            assert_eq!(full.set_real(input, f64::NAN), ERROR, "{id}: a NaN input");
            assert_eq!(hot.real_values(), full.real_values(), "{id}: the refused NaN changed nothing in either");
        }
        // Every input in order (which the hot path copies as a whole) with the last not a number, on a fresh pair;
        // then every input in reverse order (which it writes one by one).
        if let Some(last) = inputs.last() {
            let (hot, full) = pair(id);
            let before = hot.real_values();
            let both = |call: &dyn Fn(&Slave) -> (fmi2Status, Vec<u64>), what: &str| alike(&hot, &full, id, call, what);
            let in_order: Vec<(&str, f64)> =
                inputs.iter().map(|name| (name.as_str(), if name == last { f64::NAN } else { 0.25 })).collect();
            assert_eq!(both(&|s| (s.set_reals(&in_order), vec![]), "fmi2SetReal(every input, the last NaN)"), ERROR, "{id}");
            assert_eq!(hot.real_values(), before, "{id}: the refused inputs changed nothing");
            assert_eq!(full.real_values(), before, "{id}: the refused inputs changed nothing");
            let (hot, full) = pair(id);
            let both = |call: &dyn Fn(&Slave) -> (fmi2Status, Vec<u64>), what: &str| alike(&hot, &full, id, call, what);
            let reversed: Vec<(&str, f64)> =
                inputs.iter().rev().enumerate().map(|(i, name)| (name.as_str(), 0.1 * (i + 1) as f64)).collect();
            assert_eq!(both(&|s| (s.set_reals(&reversed), vec![]), "fmi2SetReal(every input, reversed)"), OK, "{id}");
            assert_eq!(hot.real_values(), full.real_values(), "{id}: the inputs set in reverse order");
        }
    }
}

// ------------------------------------------------------------------------------------------------------------
// Model Exchange: the stop time, reinit, event restarts, a discrete input set between events
// ------------------------------------------------------------------------------------------------------------

/// A Model Exchange instance of the plant initialized with `stop`, after its first event iteration, in
/// Continuous-Time Mode.
fn plant_in_continuous_time(stop: Option<f64>) -> Slave {
    let me = Slave::model_exchange(PLANT);
    log_warnings(&me);
    me.initialize(stop);
    let mut info = no_event_info();
    unsafe {
        me.ok(fmi2NewDiscreteStates(me.c, &mut info), "fmi2NewDiscreteStates");
        me.ok(fmi2EnterContinuousTimeMode(me.c), "fmi2EnterContinuousTimeMode");
    }
    me
}

/// Switch on the category of the calls that answer fmi2Warning, as a master that shows warnings does.
fn log_warnings(me: &Slave) {
    let category = c"logStatusWarning";
    me.ok(unsafe { fmi2SetDebugLogging(me.c, 1, 1, &category.as_ptr()) }, "fmi2SetDebugLogging(logStatusWarning)");
}

fn indicators(me: &Slave) -> [f64; 2] {
    let mut z = [f64::NAN; 2];
    me.ok(unsafe { fmi2GetEventIndicators(me.c, z.as_mut_ptr(), 2) }, "fmi2GetEventIndicators");
    z
}

/// fmi2CompletedIntegratorStep's enterEventMode.
fn completed_step(me: &Slave) -> bool {
    let (mut enter, mut terminate) = (9, 9);
    me.ok(unsafe { fmi2CompletedIntegratorStep(me.c, 1, &mut enter, &mut terminate) }, "fmi2CompletedIntegratorStep");
    assert_eq!(terminate, 0);
    enter != 0
}

#[test]
fn computing_past_the_stop_time_is_an_error_and_every_state_handed_out_restores() {
    // 2.1.6: "if the environment tries to compute past stopTime the FMU has to return fmi2Status = fmi2Error."
    // The environment computes where it completes an integrator step or handles an event; fmi2SetTime alone may
    // be a solver's look-ahead (fmpy's CVode, given no stop time, evaluates past it and interpolates back).
    let me = plant_in_continuous_time(Some(1.0));
    me.ok(unsafe { fmi2SetTime(me.c, 1.0 + 1e-13) }, "fmi2SetTime(the stop time and a master's rounding)");
    assert!(!completed_step(&me));
    me.ok(unsafe { fmi2SetTime(me.c, 1.25) }, "fmi2SetTime(1.25): a look-ahead");
    let mut dx = [f64::NAN; 4];
    me.ok(unsafe { fmi2GetDerivatives(me.c, dx.as_mut_ptr(), 4) }, "fmi2GetDerivatives at the look-ahead");
    // A state taken there restores (before, the FMU handed out a state at t = 1.25 that it then refused).
    let bytes = serialized_state(&me);
    me.ok(restore(&me, &bytes), "restore the state at t = 1.25");
    let (mut enter, mut terminate) = (0, 0);
    me.refused(|| unsafe { fmi2CompletedIntegratorStep(me.c, 1, &mut enter, &mut terminate) },
        ERROR,
        &["fmi2CompletedIntegratorStep", "t = 1.25, past the stop time 1"],
    );
    let bytes = serialized_state(&me);
    me.ok(restore(&me, &bytes), "restore the state of the refused call");
    let events = plant_in_continuous_time(Some(1.0));
    events.ok(unsafe { fmi2SetTime(events.c, 1.25) }, "fmi2SetTime(1.25)");
    events.refused(|| unsafe { fmi2EnterEventMode(events.c) }, ERROR, &["fmi2EnterEventMode", "an event at t = 1.25"]);
    // Without a stop time any time after the start goes.
    let free = plant_in_continuous_time(None);
    free.ok(unsafe { fmi2SetTime(free.c, 1e6) }, "fmi2SetTime(1e6), no stop time");
    assert!(!completed_step(&free));
}

#[test]
fn the_state_reset_at_an_event_is_declared_reinit_and_no_other() {
    // 2.2.7, reinit: "If true, state can be reinitialized at an event by the FMU. If false, state will not be
    // reinitialized at an event by the FMU."
    let reinit: Vec<(String, String)> = MODELS
        .iter()
        .flat_map(|m| {
            let xml = (m.description)();
            let rows: Vec<(String, String)> = xml
                .split("<ScalarVariable")
                .filter(|v| v.contains("reinit=\"true\""))
                .map(|v| (m.identifier.to_string(), v[v.find("name=\"").unwrap() + 6..].split('"').next().unwrap().to_string()))
                .collect();
            rows
        })
        .collect();
    assert_eq!(reinit, vec![(PLANT.to_string(), "omega".to_string())]);
    // The reset: the rider takes hold of a turning rod at an event.
    let me = plant_in_continuous_time(None);
    let x = [0.0, 0.0, 0.2, 0.7];
    unsafe {
        me.ok(fmi2SetContinuousStates(me.c, x.as_ptr(), 4), "fmi2SetContinuousStates");
        me.ok(fmi2EnterEventMode(me.c), "fmi2EnterEventMode");
    }
    me.ok(me.set_boolean("hold", true), "fmi2SetBoolean(hold) in Event Mode");
    let mut info = no_event_info();
    me.ok(unsafe { fmi2NewDiscreteStates(me.c, &mut info) }, "fmi2NewDiscreteStates");
    assert_eq!(info.valuesOfContinuousStatesChanged, 1);
    assert_eq!(me.get_real("omega"), 0.0);
    assert_eq!(me.get_real("theta"), 0.2, "the tilt, declared reinit = false, is not reset");
}

#[test]
fn an_event_restart_never_sits_on_an_event_indicators_zero() {
    // 3.2.2: "A state event is triggered when the domain of an event indicator changes from z_j > 0 to z_j ≤ 0 or
    // vice versa. The FMU must guarantee that at an event restart z_j ≠ 0, for example, by shifting z_j with a
    // small value."
    let half_turn = std::f64::consts::FRAC_PI_2;
    let me = plant_in_continuous_time(None);
    let x = [0.0, 0.0, half_turn, 0.0];
    let mut info = no_event_info();
    unsafe {
        me.ok(fmi2SetContinuousStates(me.c, x.as_ptr(), 4), "fmi2SetContinuousStates");
        me.ok(fmi2EnterEventMode(me.c), "fmi2EnterEventMode");
        me.ok(fmi2NewDiscreteStates(me.c, &mut info), "fmi2NewDiscreteStates");
        me.ok(fmi2EnterContinuousTimeMode(me.c), "fmi2EnterContinuousTimeMode");
    }
    let z = indicators(&me);
    assert!(z.iter().all(|&zj| zj != 0.0), "{z:?}");
    assert!(z[0] > 0.0 && z[0] <= 1e-8 && (z[1] - std::f64::consts::PI).abs() <= 1e-8, "{z:?}");
    // The shift keeps each indicator on its side until the rod really crosses back.
    let x = [0.0, 0.0, half_turn - 1e-6, 0.0];
    me.ok(unsafe { fmi2SetContinuousStates(me.c, x.as_ptr(), 4) }, "fmi2SetContinuousStates");
    assert!(indicators(&me)[0] < 0.0);

    // The same for the torque limit of the controller: a limit equal to the law's torque at the restart puts the
    // unsaturated law exactly on the limit, and the indicator is still not 0.
    let unlimited = Slave::model_exchange("SegwayController");
    unlimited.initialize(None);
    let torque = unlimited.get_real("torque");
    assert!(torque > 0.0, "{torque}");
    let me = Slave::model_exchange("SegwayController");
    me.ok(me.setup_experiment(None, 0.0, None), "fmi2SetupExperiment");
    me.ok(me.set_real("torque_limit", torque), "torque_limit");
    me.enter_initialization();
    me.exit_initialization();
    unsafe {
        me.ok(fmi2NewDiscreteStates(me.c, &mut info), "fmi2NewDiscreteStates");
        me.ok(fmi2EnterContinuousTimeMode(me.c), "fmi2EnterContinuousTimeMode");
    }
    let z = indicators(&me);
    assert!(z[0] != 0.0 && z[0].abs() <= 1e-8, "the law on the limit: {z:?}");
}

#[test]
fn a_discrete_input_changed_in_continuous_time_mode_takes_effect_at_the_event_the_fmu_asks_for_at_once() {
    // 3.2.3: "Calling sequences not accepted by the state chart are not supported by the FMI. The behavior of an
    // FMU is undefined for such a calling sequence." fmi2SetBoolean of a discrete input in Continuous-Time Mode is
    // one: this FMU takes the change as set at the next event and asks for that event at once, with fmi2Warning;
    // the value in force set again is taken quietly (fmpy sets every input at every evaluation).
    let me = plant_in_continuous_time(None);
    let derivatives = |me: &Slave| {
        let mut dx = [f64::NAN; 4];
        me.ok(unsafe { fmi2GetDerivatives(me.c, dx.as_mut_ptr(), 4) }, "fmi2GetDerivatives");
        dx
    };
    let free = derivatives(&me);
    me.ok(me.set_boolean("hold", false), "the value in force");
    assert!(!completed_step(&me));
    me.refused(|| me.set_boolean("hold", true), WARNING, &["'hold'", "next event", "enterEventMode"]);
    assert!(!me.get_boolean("hold") && derivatives(&me) == free, "frozen until the event");
    // Set back before the event, the change is undone: no event is asked for.
    me.ok(me.set_boolean("hold", false), "set back");
    assert!(!completed_step(&me));
    me.refused(|| me.set_boolean("hold", true), WARNING, &["'hold'"]);
    // An FMU state taken now carries the change to another instance.
    let bytes = serialized_state(&me);
    assert!(completed_step(&me), "the FMU asks for the event");
    let mut info = no_event_info();
    unsafe {
        me.ok(fmi2EnterEventMode(me.c), "fmi2EnterEventMode");
        me.ok(fmi2NewDiscreteStates(me.c, &mut info), "fmi2NewDiscreteStates");
        me.ok(fmi2EnterContinuousTimeMode(me.c), "fmi2EnterContinuousTimeMode");
    }
    assert!(me.get_boolean("hold"));
    let held = derivatives(&me);
    assert_eq!((held[2], held[3]), (0.0, 0.0), "the rod is held");
    assert!(!completed_step(&me), "once taken, no further event");
    let other = plant_in_continuous_time(None);
    other.ok(restore(&other, &bytes), "restore the state taken with the change pending");
    assert!(completed_step(&other), "the restored state asks for the same event");
}

/// The plant's cross-check case run as the FMU Compliance Checker runs a Model Exchange FMU: explicit Euler at
/// the step `h`, the inputs of `SegwayPlant_in.csv` set in Continuous-Time Mode at every step (the Boolean `hold`
/// too, between events), an event wherever fmi2CompletedIntegratorStep asks for one. Returns the state at the
/// stop time and the warnings logged.
fn checker_loop(h: f64) -> ([f64; 4], Vec<Message>) {
    use segway_fmu::cross_check::cases;
    let case = cases().into_iter().find(|c| c.identifier == PLANT).unwrap();
    let signals = case.inputs.as_ref().unwrap();
    let booleans = [false, true];
    let (start, stop) = (case.options.start_time, case.options.stop_time);
    let me = Slave::model_exchange(PLANT);
    log_warnings(&me);
    let set_inputs = |t: f64| {
        let values = signals.at(t, &booleans);
        let torque = me.set_real("torque", values[0]);
        let hold = me.set_boolean("hold", values[1] != 0.0);
        assert!(torque == OK && (hold == OK || hold == WARNING), "{torque} {hold}");
    };
    me.ok(me.setup_experiment(None, start, Some(stop)), "fmi2SetupExperiment");
    me.enter_initialization();
    set_inputs(start);
    me.exit_initialization();
    let mut info = no_event_info();
    let iterate = |info: &mut fmi2EventInfo| loop {
        me.ok(unsafe { fmi2NewDiscreteStates(me.c, info) }, "fmi2NewDiscreteStates");
        if info.newDiscreteStatesNeeded == 0 {
            break;
        }
    };
    iterate(&mut info);
    me.ok(unsafe { fmi2EnterContinuousTimeMode(me.c) }, "fmi2EnterContinuousTimeMode");
    let (mut x, mut dx) = ([0.0; 4], [0.0; 4]);
    me.ok(unsafe { fmi2GetContinuousStates(me.c, x.as_mut_ptr(), 4) }, "fmi2GetContinuousStates");
    let mut t = start;
    while t < stop {
        me.ok(unsafe { fmi2GetDerivatives(me.c, dx.as_mut_ptr(), 4) }, "fmi2GetDerivatives");
        let next = if t + h > stop - h / 1e16 { stop } else { t + h };
        let step = next - t;
        t = next;
        me.ok(unsafe { fmi2SetTime(me.c, t) }, "fmi2SetTime");
        set_inputs(t);
        for (x, dx) in x.iter_mut().zip(dx) {
            *x += step * dx;
        }
        me.ok(unsafe { fmi2SetContinuousStates(me.c, x.as_ptr(), 4) }, "fmi2SetContinuousStates");
        indicators(&me);
        if completed_step(&me) {
            me.ok(unsafe { fmi2EnterEventMode(me.c) }, "fmi2EnterEventMode");
            iterate(&mut info);
            if info.valuesOfContinuousStatesChanged != 0 {
                me.ok(unsafe { fmi2GetContinuousStates(me.c, x.as_mut_ptr(), 4) }, "fmi2GetContinuousStates");
            }
            me.ok(unsafe { fmi2EnterContinuousTimeMode(me.c) }, "fmi2EnterContinuousTimeMode");
        }
    }
    let warnings = me.log.messages().into_iter().filter(|m| m.status == WARNING).collect();
    (x, warnings)
}

#[test]
fn a_checkers_model_exchange_loop_that_sets_hold_between_events_follows_the_cross_check_reference_to_order_h() {
    // The FMU Compliance Checker's Model Exchange loop sets the Boolean input from the input file at every step,
    // in Continuous-Time Mode. The release at 1.5 s then takes effect at the step event the FMU asks for right
    // after the set, within one step h of the input's time: with explicit Euler the end state is within O(h) of
    // the cross-check reference, the error falling in proportion to h.
    use segway_fmu::cross_check::{cases, reference_of};
    use segway_fmu::core::Interface;
    let case = cases().into_iter().find(|c| c.identifier == PLANT).unwrap();
    let reference = reference_of(&case, Interface::CoSimulation).unwrap();
    let last = reference.rows.last().unwrap();
    assert_eq!(last[0], case.options.stop_time);
    let want = [last[1], last[2], last[3], last[4]];
    let mut errors = Vec::new();
    for h in [1e-2, 1e-3, 1e-4] {
        let (got, warnings) = checker_loop(h);
        let error = got.iter().zip(&want).map(|(g, w)| (g - w).abs()).fold(0.0, f64::max);
        println!("checker's Euler loop at h = {h}: x(2.5) = {:.6} (reference {:.6}), largest state error {error:.3e}", got[0], want[0]);
        // One warning, for the one change of hold between events, naming the leniency.
        assert_eq!(warnings.len(), 1, "{warnings:#?}");
        assert!(warnings[0].text.contains("'hold'") && warnings[0].text.contains("next event"), "{:?}", warnings[0]);
        errors.push(error);
    }
    // x(2.5) was 3.7747 against 3.97815 while the set was ignored: an error of 0.2 that does not shrink with h.
    // Here it is Euler's own, first order: about 11 h (measured 4.1 h, 8.1 h, 10.8 h at the three steps).
    for (h, error) in [1e-2, 1e-3, 1e-4].into_iter().zip(&errors) {
        assert!(*error <= 15.0 * h, "h = {h}: {errors:?}");
    }
    assert!(errors[2] < errors[1] / 5.0, "first order in h: {errors:?}");
}
