//! FMI 3.0.2 read against the FMUs, through the C ABI in process: each test quotes the sentence of the standard it
//! checks (section numbers of the 3.0.2 text), as tests/conformance.rs does for FMI 2.0. A discarded fmi3DoStep
//! (2.2.4, 4.2.1), computing past the stop time (2.3.2), `reinit` (2.4.7) and the states a master may set in
//! Event Mode (2.3.5), variable dependencies before fmi3ExitInitializationMode (2.2.10), the calls the state
//! machine forbids (2.2.4, 3.2, 4.2), logging off (2.3.1), a restart never on an indicator's zero, and the log
//! categories of the description.
#![allow(clippy::missing_safety_doc)]

mod fmi3_common;

use std::ffi::{c_void, CString};
use std::ptr::{null, null_mut};

use fmi3_common::*;
use segway_fmu::core::State;
use segway_fmu::fmi3::exports::*;
use segway_fmu::registry::MODELS;

const PLANT: &str = "SegwayPlant";

/// What these tests ask of an instance beyond the shared helpers.
trait Fmu3Ext {
    fn me(&self) -> &Fmu3;

    fn get(&self, name: &str) -> f64 {
        let fmu = self.me();
        let vr = reference(fmu.identifier, name);
        let mut value = f64::NAN;
        fmu.ok(unsafe { fmi3GetFloat64(fmu.instance, &vr, 1, &mut value, 1) }, name);
        value
    }

    fn set_float64(&self, name: &str, value: f64) -> fmi3Status {
        let fmu = self.me();
        let vr = reference(fmu.identifier, name);
        unsafe { fmi3SetFloat64(fmu.instance, &vr, 1, &value, 1) }
    }

    fn set_bool(&self, name: &str, value: bool) -> fmi3Status {
        let fmu = self.me();
        let vr = reference(fmu.identifier, name);
        let byte = value as u8;
        unsafe { fmi3SetBoolean(fmu.instance, &vr, 1, &byte, 1) }
    }

    fn get_bool(&self, name: &str) -> bool {
        let fmu = self.me();
        let vr = reference(fmu.identifier, name);
        let mut value = false;
        fmu.ok(unsafe { fmi3GetBoolean(fmu.instance, &vr, 1, &mut value, 1) }, name);
        value
    }

    /// Every Float64 the FMU hands out (the table's Reals, the time, the event indicators), one by one, as bits;
    /// a value that cannot be read is its status.
    fn readable(&self) -> Vec<Result<u64, fmi3Status>> {
        let fmu = self.me();
        let description = (segway_fmu::registry::entry(fmu.identifier).unwrap().description3)();
        let float64s = description.lines().filter(|l| l.trim_start().starts_with("<Float64 ")).map(|l| {
            l[l.find("valueReference=\"").unwrap() + 16..].split('"').next().unwrap().parse::<u32>().unwrap()
        });
        float64s
            .map(|vr| {
                let mut value = f64::NAN;
                match unsafe { fmi3GetFloat64(fmu.instance, &vr, 1, &mut value, 1) } {
                    OK => Ok(value.to_bits()),
                    status => Err(status),
                }
            })
            .collect()
    }

    /// fmi3DoStep(t, h): (status, eventHandlingNeeded, terminateSimulation, earlyReturn, lastSuccessfulTime).
    fn do_step(&self, t: f64, h: f64) -> (fmi3Status, bool, bool, bool, f64) {
        let (mut event, mut terminate, mut early, mut last) = (true, true, true, f64::NAN);
        let status = unsafe { fmi3DoStep(self.me().instance, t, h, 0, &mut event, &mut terminate, &mut early, &mut last) };
        (status, event, terminate, early, last)
    }

    /// fmi3UpdateDiscreteStates: (status, valuesOfContinuousStatesChanged).
    fn update(&self) -> (fmi3Status, bool) {
        let mut b = [true; 5];
        let mut next = 0.0;
        let [a, c, d, e, g] = &mut b;
        let status = unsafe { fmi3UpdateDiscreteStates(self.me().instance, a, c, d, e, g, &mut next) };
        (status, b[3])
    }

    fn indicators(&self) -> [f64; 2] {
        let mut z = [f64::NAN; 2];
        self.me().ok(unsafe { fmi3GetEventIndicators(self.me().instance, z.as_mut_ptr(), 2) }, "fmi3GetEventIndicators");
        z
    }
}

impl Fmu3Ext for Fmu3 {
    fn me(&self) -> &Fmu3 {
        self
    }
}

// ------------------------------------------------------------------------------------------------------------
// 1: a discarded step
// ------------------------------------------------------------------------------------------------------------

#[test]
fn a_discarded_step_leaves_the_fmu_as_before_the_call_and_the_same_instance_steps_again_with_a_smaller_step() {
    // 2.2.4: fmi3Discard: "The call was not successful and the FMU is in the same state as before the call."
    // 4.2.1: "earlyReturn = fmi3True must not be used to signal that the requested step was not completed due to
    // an error [...] Alternatively, the function can return with fmi3Discard, if the FMU is in the same state as
    // before the call, i.e. the output argument values are undefined, but the computation may continue."
    // (model, interface, how to make a step from t0 impossible, t0)
    let cases: [(&str, Kind, fn(&Fmu3), f64); 3] = [
        // A torque of 1e3 N.m turns the rod over and over: a step of 16 s cannot be computed.
        (PLANT, Kind::CoSimulation, |fmu| fmu.set("torque", 1e3), 0.125),
        (PLANT, Kind::CoSimulationWithEvents, |fmu| fmu.set("torque", 1e3), 0.125),
        // A stop target of 1e300 m: the torque overflows soon after the release at 0.01 s.
        ("Segway", Kind::CoSimulation, |fmu| {
            discarding(fmu);
        }, 0.005),
    ];
    for (identifier, kind, prepare, t0) in cases {
        let what = format!("{identifier} {kind:?}");
        let fresh = || {
            let fmu = Fmu3::with_logging(identifier, kind, false);
            prepare(&fmu);
            fmu.initialize();
            if kind == Kind::CoSimulationWithEvents {
                assert_eq!(fmu.update().0, OK);
                fmu.ok(unsafe { fmi3EnterStepMode(fmu.instance) }, "fmi3EnterStepMode");
            }
            fmu
        };
        let fmu = fresh();
        // One ordinary step first, so that the discarded one starts from a communication point after the start.
        assert_eq!(fmu.do_step(0.0, t0).0, OK, "{what}");
        let before = fmu.readable();
        let mut h = 16.0;
        let (status, event, terminate, early, last) = fmu.do_step(t0, h);
        assert_eq!((status, event, terminate, early, last), (DISCARD, false, false, false, t0), "{what}");
        assert_eq!(fmu.readable(), before, "{what}: every variable reads as before the discarded call");
        // Still in Step Mode: the same instance tries again from the same time with ever smaller steps.
        let mut discarded = 1;
        loop {
            h /= 2.0;
            match fmu.do_step(t0, h) {
                (OK, _, false, false, end) => {
                    assert_eq!(end, t0 + h);
                    break;
                }
                (DISCARD, false, false, false, last) if last == t0 => {
                    assert_eq!(fmu.readable(), before, "{what}");
                    discarded += 1;
                }
                other => panic!("{what}: {other:?}"),
            }
            assert!(h > 1e-3, "{what}: no step was taken");
        }
        // ... and ends where a fresh instance stepping that way ends, to the bit, and goes on alike.
        let other = fresh();
        assert_eq!(other.do_step(0.0, t0).0, OK);
        assert_eq!(other.do_step(t0, h).0, OK);
        assert_eq!(fmu.readable(), other.readable(), "{what}: after the retry with h = {h}");
        let t = t0 + h;
        assert_eq!(fmu.do_step(t, 0.01).0, other.do_step(t, 0.01).0);
        assert_eq!(fmu.readable(), other.readable(), "{what}: one step further");
        println!("{what}: {discarded} steps discarded from t = {t0}, then h = {h} taken, equal to a fresh instance's");
    }
    // A step that begins by stopping a rod the rider now holds, and is then discarded: the rod's rate reads as
    // before the call too.
    let fmu = Fmu3::in_state(PLANT, Kind::CoSimulation, State::StepComplete);
    assert_eq!(fmu.do_step(0.0, 0.1).0, OK);
    let omega = fmu.get("omega");
    assert!(omega != 0.0);
    assert_eq!(fmu.set_bool("hold", true), OK);
    fmu.set("torque", 1e308);
    let before = fmu.readable();
    fmu.refused(|| fmu.do_step(0.1, 1.0).0, DISCARD, &["fmi3DoStep"]);
    assert_eq!((fmu.readable(), fmu.get("omega")), (before, omega));
}

// ------------------------------------------------------------------------------------------------------------
// 2: the stop time
// ------------------------------------------------------------------------------------------------------------

#[test]
fn computing_past_the_stop_time_is_an_error_and_every_state_handed_out_restores() {
    // 2.3.2: "If the environment tries to compute past stopTime, the FMU has to return fmi3Status = fmi3Error."
    // As in FMI 2.0: where the environment completes an integrator step or enters Event Mode past it; fmi3SetTime
    // alone may be a solver's look-ahead.
    let fmu = Fmu3::new(PLANT, Kind::ModelExchange);
    fmu.ok(unsafe { fmi3EnterInitializationMode(fmu.instance, 0, 0.0, 0.0, 1, 1.0) }, "enter");
    fmu.ok(unsafe { fmi3ExitInitializationMode(fmu.instance) }, "exit");
    assert_eq!(fmu.update().0, OK);
    fmu.ok(unsafe { fmi3EnterContinuousTimeMode(fmu.instance) }, "fmi3EnterContinuousTimeMode");
    fmu.ok(unsafe { fmi3SetTime(fmu.instance, 1.0 + 1e-13) }, "fmi3SetTime(stop time + 1e-13)");
    fmu.ok(unsafe { fmi3SetTime(fmu.instance, 1.5) }, "fmi3SetTime(1.5): a look-ahead");
    let mut state: fmi3FMUState = null_mut();
    unsafe {
        fmu.ok(fmi3GetFMUState(fmu.instance, &mut state), "fmi3GetFMUState at the look-ahead");
        fmu.ok(fmi3SetFMUState(fmu.instance, state), "fmi3SetFMUState of the state just taken");
        fmu.refused(|| fmi3EnterEventMode(fmu.instance), ERROR, &["fmi3EnterEventMode", "past the stop time 1"]);
        fmu.ok(fmi3SetFMUState(fmu.instance, state), "fmi3SetFMUState in the error state");
        let (mut enter, mut terminate) = (false, false);
        fmu.refused(|| fmi3CompletedIntegratorStep(fmu.instance, 1, &mut enter, &mut terminate), ERROR, &["fmi3CompletedIntegratorStep"]);
        fmu.ok(fmi3FreeFMUState(fmu.instance, &mut state), "fmi3FreeFMUState");
    }
}

// ------------------------------------------------------------------------------------------------------------
// 3, 4: reinit, and the states a master sets in Event Mode
// ------------------------------------------------------------------------------------------------------------

#[test]
fn the_state_the_plant_resets_at_an_event_is_declared_reinit_and_the_others_can_be_set_in_event_mode() {
    // 2.4.7, reinit: "If true, the state may be reinitialized by the FMU in Event Mode. If false, the state will
    // not be reinitialized."
    let description = (segway_fmu::registry::entry(PLANT).unwrap().description3)();
    let line = |name: &str| description.lines().find(|l| l.contains(&format!("name=\"{name}\""))).unwrap().to_string();
    assert!(line("omega").contains("reinit=\"true\""), "{}", line("omega"));
    for name in ["x", "v", "theta"] {
        assert!(!line(name).contains("reinit"), "{}", line(name));
    }
    for model in MODELS.iter().filter(|m| m.identifier != PLANT) {
        let other = (model.description3)();
        assert!(!other.contains("reinit"), "{} resets no state at an event", model.identifier);
    }
    // The reset it declares: the rider takes hold of a turning rod in Event Mode.
    let fmu = Fmu3::in_state(PLANT, Kind::ModelExchange, State::ContinuousTimeMode);
    let x = [0.0, 0.0, 0.2, 0.7];
    fmu.ok(unsafe { fmi3SetContinuousStates(fmu.instance, x.as_ptr(), 4) }, "states");
    fmu.ok(unsafe { fmi3EnterEventMode(fmu.instance) }, "fmi3EnterEventMode");
    assert_eq!(fmu.set_bool("hold", true), OK);
    assert_eq!(fmu.update(), (OK, true), "valuesOfContinuousStatesChanged");
    assert_eq!(fmu.get("omega"), 0.0);

    // 2.3.5, Event Mode: fmi3Set{VariableType} "can be called for variables with causality = input, causality =
    // parameter and variability = tunable, and continuous-time states with reinit = false."
    assert_eq!(fmu.set_float64("theta", 0.3), OK, "{:#?}", fmu.log.lock().unwrap());
    assert_eq!(fmu.set_float64("x", 2.0), OK);
    let mut states = [f64::NAN; 4];
    fmu.ok(unsafe { fmi3GetContinuousStates(fmu.instance, states.as_mut_ptr(), 4) }, "states");
    assert_eq!(states, [2.0, 0.0, 0.3, 0.0]);
    fmu.refused(|| fmu.set_float64("omega", 1.0), ERROR, &["'omega'", "reinit = true"]);
    // Not in Co-Simulation's Event Mode, where the plant's outputs are no continuous-time states of the importer.
    let cs = Fmu3::in_state(PLANT, Kind::CoSimulationWithEvents, State::EventMode);
    cs.refused(|| cs.set_float64("theta", 0.3), ERROR, &["fmi3SetFloat64", "'theta'"]);
}

// ------------------------------------------------------------------------------------------------------------
// 5: initial dependencies
// ------------------------------------------------------------------------------------------------------------

#[test]
fn before_exit_initialization_mode_the_dependencies_are_the_initial_ones() {
    // 2.2.10: "If this function is called before the fmi3ExitInitializationMode call, it returns the initial
    // dependencies."
    let count = |fmu: &Fmu3, name: &str| {
        let mut n = usize::MAX;
        let status = unsafe { fmi3GetNumberOfVariableDependencies(fmu.instance, reference(fmu.identifier, name), &mut n) };
        (status, n)
    };
    for state in [State::Instantiated, State::InitializationMode] {
        let plant = Fmu3::in_state(PLANT, Kind::ModelExchange, state);
        assert_eq!(count(&plant, "der(v)"), (OK, 13), "{state:?}: theta, omega, torque, hold and the nine parameters");
        let controller = Fmu3::in_state("SegwayController", Kind::CoSimulation, state);
        let (status, n) = count(&controller, "K1_v");
        assert!(status == OK && n > 0, "{state:?}: a calculated parameter is an initial unknown: {status} {n}");
    }
    let plant = Fmu3::in_state(PLANT, Kind::ModelExchange, State::EventMode);
    assert_eq!(count(&plant, "der(v)"), (OK, 4), "theta, omega, torque, hold");
    let controller = Fmu3::in_state("SegwayController", Kind::CoSimulation, State::StepComplete);
    assert_eq!(count(&controller, "K1_v"), (OK, 0), "no unknown after initialization: fixed, it depends on no known");
}

// ------------------------------------------------------------------------------------------------------------
// 6: calls the state machine forbids
// ------------------------------------------------------------------------------------------------------------

#[test]
fn a_discrete_input_changed_in_continuous_time_mode_is_a_documented_leniency_taken_at_the_event_it_asks_for() {
    // 3.2, Continuous-Time Mode: "All discrete-time variables are fixed during this phase"; 2.2.4: "When
    // detecting illegal arguments or a function call not allowed in the current state according to the
    // respective state machine, the FMU must return fmi3Error." fmpy's CVode sets a changed Boolean input there
    // (past the input's step while it closes in on it), and its FMI 3.0 Model Exchange run would fail: the FMU
    // keeps the variable fixed, takes the change at the next event, asks for that event at once, and warns
    // (docs/fmi3.md lists the leniency, as FMI 2.0's front has it).
    let fmu = Fmu3::in_state(PLANT, Kind::ModelExchange, State::ContinuousTimeMode);
    let derivatives = |fmu: &Fmu3| {
        let mut dx = [f64::NAN; 4];
        fmu.ok(unsafe { fmi3GetContinuousStateDerivatives(fmu.instance, dx.as_mut_ptr(), 4) }, "derivatives");
        dx
    };
    let completed = |fmu: &Fmu3| {
        let (mut event, mut terminate) = (true, true);
        fmu.ok(unsafe { fmi3CompletedIntegratorStep(fmu.instance, 1, &mut event, &mut terminate) }, "completed");
        assert!(!terminate);
        event
    };
    let free = derivatives(&fmu);
    // fmpy sets every input at every evaluation, the value in force included: taken quietly, no event.
    assert_eq!(fmu.set_bool("hold", false), OK);
    assert!(!completed(&fmu));
    let count = fmu.log.lock().unwrap().len();
    assert_eq!(fmu.set_bool("hold", true), WARNING);
    let logged: Vec<String> = fmu.log.lock().unwrap()[count..].iter().map(|m| m.2.clone()).collect();
    assert!(
        logged.iter().any(|m| ["'hold'", "next event", "fmi3CompletedIntegratorStep", "fmi3True"].iter().all(|n| m.contains(n))),
        "the warning says what happens: {logged:#?}"
    );
    assert!(!fmu.get_bool("hold") && derivatives(&fmu) == free, "fixed until the event");
    // Set back before the event, the change is undone: no event is asked for.
    assert_eq!(fmu.set_bool("hold", false), OK);
    assert!(!completed(&fmu));
    assert_eq!(fmu.set_bool("hold", true), WARNING);
    assert!(completed(&fmu), "the FMU asks for the event");
    fmu.ok(unsafe { fmi3EnterEventMode(fmu.instance) }, "fmi3EnterEventMode");
    assert!(fmu.get_bool("hold"), "taken as the event begins");
    assert_eq!(fmu.update().0, OK);
    fmu.ok(unsafe { fmi3EnterContinuousTimeMode(fmu.instance) }, "fmi3EnterContinuousTimeMode");
    let held = derivatives(&fmu);
    assert_eq!((held[2], held[3]), (0.0, 0.0), "the rod is held");
    assert!(!completed(&fmu), "once taken, no further event");
}

#[test]
fn nominals_are_refused_before_initialization_mode_and_a_get_after_a_set_in_step_mode_is_a_documented_leniency() {
    // 2.3.3 and 2.3.4 list fmi3GetNominalsOfContinuousStates in Initialization Mode and the Initialized super
    // state, not in Instantiated.
    let fmu = Fmu3::in_state(PLANT, Kind::ModelExchange, State::Instantiated);
    let mut nominals = [f64::NAN; 4];
    fmu.refused(|| unsafe { fmi3GetNominalsOfContinuousStates(fmu.instance, nominals.as_mut_ptr(), 4) }, ERROR, &["not allowed in Instantiated"]);
    let fmu = Fmu3::in_state(PLANT, Kind::ModelExchange, State::InitializationMode);
    fmu.ok(unsafe { fmi3GetNominalsOfContinuousStates(fmu.instance, nominals.as_mut_ptr(), 4) }, "nominals");
    assert_eq!(nominals, [1.0; 4]);

    // 4.2, Step Mode: "Calling fmi3Get{VariableType} is not allowed after fmi3Set{VariableType} without calling
    // fmi3DoStep in between." A master that wires the controller (direct feed-through) into a loop does exactly
    // that, as FMI 2.0 allows: docs/fmi3.md lists it as a leniency, and the get answers for the inputs just set.
    let controller = Fmu3::in_state("SegwayController", Kind::CoSimulation, State::StepComplete);
    let torque = controller.get("torque");
    assert_eq!(controller.set_float64("v", 1.0), OK);
    let changed = controller.get("torque");
    assert!((changed - torque - 0.806448 * -1.0).abs() < 1e-6, "mode 1: T = 0.806448 (v_ref - v): {torque} -> {changed}");
}

// ------------------------------------------------------------------------------------------------------------
// 7: logging off
// ------------------------------------------------------------------------------------------------------------

#[test]
fn with_logging_off_the_callback_is_never_called_not_even_for_an_error() {
    // 2.3.1: "If loggingOn = fmi3False, then any logging is disabled and the logMessage callback function must not
    // be called by the FMU." 2.2.4 asks for a message before a non-OK status "respecting the current logging
    // settings": the settings win.
    for kind in [Kind::CoSimulation, Kind::ModelExchange] {
        let fmu = Fmu3::in_state_logging(PLANT, kind, State::InitializationMode, false);
        fmu.ok(unsafe { fmi3ExitInitializationMode(fmu.instance) }, "exit");
        let status = fmu.do_step(5.0, 0.1).0;
        assert_eq!(status, ERROR, "{kind:?}: a step from the wrong time, or a Model Exchange instance's step");
        assert_eq!(unsafe { fmi3SetTime(fmu.instance, f64::NAN) }, ERROR);
        assert!(fmu.log.lock().unwrap().is_empty(), "{kind:?}: {:#?}", fmu.log.lock().unwrap());
        // The error category switched on: the next refusal is logged.
        let category = CString::new("logStatusError").unwrap();
        fmu.ok(unsafe { fmi3SetDebugLogging(fmu.instance, 1, 1, &category.as_ptr()) }, "fmi3SetDebugLogging");
        assert_eq!(fmu.do_step(5.0, 0.1).0, ERROR);
        let log = fmu.log.lock().unwrap();
        assert_eq!(log.len(), 1, "{log:#?}");
        assert_eq!((log[0].0, log[0].1.as_str()), (ERROR, "logStatusError"));
    }
    // Even the refusal of an instantiation.
    let log: Box<Log> = Box::default();
    let env = &*log as *const Log as *mut c_void;
    for logging in [0u8, 1] {
        let instance = unsafe {
            fmi3InstantiateCoSimulation(c"x".as_ptr(), c"{not a token}".as_ptr(), null(), 0, logging, 0, 0, null(), 0, env, Some(collect), None)
        };
        assert!(instance.is_null());
        assert_eq!(log.lock().unwrap().len(), logging as usize, "loggingOn = {logging}");
    }
}

// ------------------------------------------------------------------------------------------------------------
// 8: a restart on an indicator's zero
// ------------------------------------------------------------------------------------------------------------

#[test]
fn a_restart_never_sits_on_an_event_indicators_zero_and_the_crossing_after_it_is_seen() {
    // 3.1 (as FMI 2.0, 3.2.2, "The FMU must guarantee that at an event restart z_j ≠ 0"): a state event is "the
    // domain of an event indicator changing", which a restart on z = 0 leaves undefined.
    let half_turn = std::f64::consts::FRAC_PI_2;
    let fmu = Fmu3::in_state(PLANT, Kind::ModelExchange, State::ContinuousTimeMode);
    let x = [0.0, 0.0, half_turn, 0.0];
    fmu.ok(unsafe { fmi3SetContinuousStates(fmu.instance, x.as_ptr(), 4) }, "states");
    fmu.ok(unsafe { fmi3EnterEventMode(fmu.instance) }, "fmi3EnterEventMode");
    assert_eq!(fmu.update(), (OK, false));
    let in_event_mode = fmu.indicators();
    fmu.ok(unsafe { fmi3EnterContinuousTimeMode(fmu.instance) }, "fmi3EnterContinuousTimeMode");
    let z = fmu.indicators();
    println!("theta = pi/2 at the restart: indicators {z:?} (theta - pi/2, theta + pi/2 shifted away from 0)");
    assert_eq!(z, in_event_mode, "the same values in Event Mode after the iteration and at the restart");
    assert!(z[0] > 0.0 && z[0] <= 1e-8, "{z:?}");
    assert!((z[1] - std::f64::consts::PI).abs() <= 1e-8, "{z:?}");
    // The rod going back below the horizontal is still a sign change of the first indicator.
    let x = [0.0, 0.0, half_turn - 1e-6, 0.0];
    fmu.ok(unsafe { fmi3SetContinuousStates(fmu.instance, x.as_ptr(), 4) }, "states");
    assert!(fmu.indicators()[0] < 0.0);
}

// ------------------------------------------------------------------------------------------------------------
// 9: the log categories
// ------------------------------------------------------------------------------------------------------------

#[test]
fn the_fmi3_descriptions_name_fmi3_statuses() {
    for model in MODELS {
        let description = (model.description3)();
        assert!(!description.contains("fmi2"), "{}: {description}", model.identifier);
        for status in ["Warning", "Discard", "Error", "Fatal"] {
            assert!(description.contains(&format!("Calls that returned fmi3{status}")), "{}", model.identifier);
        }
        assert!((model.description)().contains("Calls that returned fmi2Warning"));
    }
}
