//! FMI 2.0 Model Exchange through the C ABI: the call-sequence matrix of every function in every state of every
//! model against the standard's table (section 3.2.3, copied below as it is printed), the functions of the other
//! interface refused, bad arguments refused with a message, the event iteration of each model, and FMU states
//! that carry their interface.
#![allow(clippy::missing_safety_doc)]

mod common;

use std::ptr::{null, null_mut};

use common::*;
use segway_fmu::fmi2::exports::*;
use segway_fmu::core::State;
use segway_fmu::registry::MODELS;

/// The Model Exchange states in the column order of the standard's table.
const STATES: [State; 6] = [
    State::Instantiated,
    State::InitializationMode,
    State::EventMode,
    State::ContinuousTimeMode,
    State::Terminated,
    State::Error,
];

/// The standard's table (FMI 2.0.4, section 3.2.3), columns as in `STATES`. `x`: allowed; a digit: allowed under
/// the condition of that number, which the arguments below meet (1, 3, 4, 5: a variable that may be set there, or
/// none; 2: an output; 7: always, values for debugging only); `.`: not allowed. Condition 8 (fmi2SetTime in Event
/// Mode) holds only for a pure discrete-time FMU, which none of these is.
const TABLE: &str = "
    fmi2SetDebugLogging                x x x x x x
    fmi2SetupExperiment                x . . . . .
    fmi2EnterInitializationMode        x . . . . .
    fmi2ExitInitializationMode         . x . . . .
    fmi2Terminate                      . . x x . .
    fmi2Reset                          x x x x x x
    fmi2GetReal                        . 2 x x x 7
    fmi2GetInteger                     . 2 x x x 7
    fmi2GetBoolean                     . 2 x x x 7
    fmi2GetString                      . 2 x x x 7
    fmi2SetReal                        1 3 4 5 . .
    fmi2SetInteger                     1 3 4 . . .
    fmi2SetBoolean                     1 3 4 . . .
    fmi2SetString                      1 3 4 . . .
    fmi2GetFMUstate                    x x x x x 7
    fmi2SetFMUstate                    x x x x x x
    fmi2FreeFMUstate                   x x x x x x
    fmi2SerializedFMUstateSize         x x x x x x
    fmi2SerializeFMUstate              x x x x x x
    fmi2DeSerializeFMUstate            x x x x x x
    fmi2GetDirectionalDerivative       . x x x x 7
    fmi2EnterEventMode                 . . x x . .
    fmi2NewDiscreteStates              . . x . . .
    fmi2EnterContinuousTimeMode        . . x . . .
    fmi2CompletedIntegratorStep        . . . x . .
    fmi2SetTime                        . . . x . .
    fmi2SetContinuousStates            . . . x . .
    fmi2GetEventIndicators             . x x x x 7
    fmi2GetContinuousStates            . x x x x 7
    fmi2GetDerivatives                 . x x x x 7
    fmi2GetNominalsOfContinuousStates  x x x x x 7
";

/// The Co-Simulation functions, which a Model Exchange instance refuses in every state.
const CO_SIMULATION_ONLY: [&str; 9] = [
    "fmi2SetRealInputDerivatives",
    "fmi2GetRealOutputDerivatives",
    "fmi2DoStep",
    "fmi2CancelStep",
    "fmi2GetStatus",
    "fmi2GetRealStatus",
    "fmi2GetIntegerStatus",
    "fmi2GetBooleanStatus",
    "fmi2GetStringStatus",
];

/// Where these FMUs accept more than the table, on purpose: fmpy's CVode sets every input, discrete ones too, at
/// every evaluation in Continuous-Time Mode, so a discrete input set to the value it has is taken there (one that
/// would change it is refused: `a_discrete_input_changes_only_in_event_mode`).
const LENIENT: [(&str, State); 2] =
    [("fmi2SetInteger", State::ContinuousTimeMode), ("fmi2SetBoolean", State::ContinuousTimeMode)];

fn allowed(function: &str, state: State) -> bool {
    if LENIENT.contains(&(function, state)) {
        return true;
    }
    table_allows(TABLE, &STATES, function, state)
}

fn functions() -> Vec<&'static str> {
    table_functions(TABLE)
}

fn model(identifier: &'static str) -> Slave {
    Slave::model_exchange(identifier)
}

/// The number of continuous states and event indicators of `identifier`, from its description.
fn sizes(identifier: &str) -> (usize, usize) {
    let description = description(identifier);
    let states = description.model_structure.derivatives.unknowns.len();
    (states, description.number_of_event_indicators.unwrap_or(0) as usize)
}

fn in_state(identifier: &'static str, state: State) -> Slave {
    Slave::model_exchange_in_state(identifier, state)
}



/// Call `function` on `me` with valid arguments (FMU states from fresh Model Exchange instances of the same model).
unsafe fn call(me: &Slave, function: &str) -> fmi2Status {
    call_with_valid_arguments(me, function, &|| model(me.identifier))
}

#[test]
fn every_function_in_every_state_answers_as_the_standard_says() {
    let mut checked = 0;
    for model in MODELS {
        for state in STATES {
            for function in functions().into_iter().chain(CO_SIMULATION_ONLY) {
                let me = in_state(model.identifier, state);
                let status = unsafe { call(&me, function) };
                let what = format!("{} (ME) {function} in {state:?}", model.identifier);
                if CO_SIMULATION_ONLY.contains(&function) {
                    me.refused_status(status, ERROR, &[function, "Co-Simulation function", "Model Exchange"]);
                } else if allowed(function, state) {
                    assert_eq!(status_name(status), "fmi2OK", "{what}: {:#?}", me.log.messages());
                } else {
                    let message = me.refused_status(status, ERROR, &[function]);
                    assert!(message.text.contains(state.name()), "{what}: the refusal does not name the state: {}", message.text);
                }
                checked += 1;
            }
        }
    }
    assert_eq!(checked, MODELS.len() * STATES.len() * (functions().len() + CO_SIMULATION_ONLY.len()));
}

#[test]
fn a_co_simulation_instance_refuses_the_model_exchange_functions() {
    for model in MODELS {
        let cs = Slave::initialized(model.identifier);
        for function in ["fmi2EnterEventMode", "fmi2GetDerivatives", "fmi2SetTime", "fmi2GetEventIndicators"] {
            cs.refused(|| unsafe { call(&cs, function) }, ERROR, &[function, "Model Exchange function", "Co-Simulation"]);
            unsafe { fmi2Reset(cs.c) };
            cs.initialize(None);
        }
    }
}

#[test]
fn bad_vectors_and_times_are_refused_with_a_message() {
    for model in MODELS {
        let (nx, nz) = sizes(model.identifier);
        let fresh = || in_state(model.identifier, State::ContinuousTimeMode);
        unsafe {
            let me = fresh();
            me.refused(|| fmi2GetDerivatives(me.c, null_mut(), nx + 1), ERROR, &["derivatives is NULL"]);
            let me = fresh();
            let mut buffer = vec![0.0; nx + 2];
            me.refused(|| fmi2GetDerivatives(me.c, buffer.as_mut_ptr(), nx + 1), ERROR, &["nx = ", "continuous states"]);
            let me = fresh();
            let mut z = vec![0.0; nz + 2];
            me.refused(|| fmi2GetEventIndicators(me.c, z.as_mut_ptr(), nz + 1), ERROR, &["ni = ", "event indicators"]);
            let me = fresh();
            me.refused(|| fmi2SetTime(me.c, f64::NAN), ERROR, &["time = NaN"]);
            let me = fresh();
            me.refused(|| fmi2SetTime(me.c, -1.0), ERROR, &["before the start time"]);
            // In Event Mode, where the call is allowed: the refusal comes from the argument check, not the state's.
            let me = in_state(model.identifier, State::EventMode);
            me.refused(|| fmi2NewDiscreteStates(me.c, null_mut()), ERROR, &["fmi2NewDiscreteStates", "the eventInfo argument is NULL"]);
            if nx > 0 {
                let me = fresh();
                let mut x = vec![0.0; nx];
                x[nx - 1] = f64::INFINITY;
                me.refused(|| fmi2SetContinuousStates(me.c, x.as_ptr(), nx), ERROR, &["is not a finite number"]);
                let me = fresh();
                me.refused(|| fmi2SetContinuousStates(me.c, null(), nx), ERROR, &["x is NULL"]);
            }
            let me = fresh();
            me.refused(|| fmi2CompletedIntegratorStep(me.c, 1, null_mut(), &mut 0), ERROR, &["the enterEventMode argument is NULL"]);
            let me = fresh();
            me.refused(|| fmi2CompletedIntegratorStep(me.c, 1, &mut 0, null_mut()), ERROR, &["the terminateSimulation argument is NULL"]);
        }
    }
}

/// FMI 2.0, 2.1.3: fmi2Discard in Model Exchange when "a function is outside of its domain", for the solver to
/// retry with a smaller step: states the model cannot evaluate (the rod spinning at 1e200 rad/s, whose ω² term
/// overflows) give derivatives that are not finite, which are not handed out as fmi2OK. (The plant: the closed
/// loop starts in the hold, where the rider's hands make ω irrelevant.)
#[test]
fn derivatives_that_are_not_finite_are_discarded_and_the_instance_goes_on() {
    {
        let me = in_state("SegwayPlant", State::ContinuousTimeMode);
        let (mut dx, mut z) = ([0.0; 4], vec![0.0; sizes("SegwayPlant").1]);
        unsafe {
            me.ok(fmi2SetDebugLogging(me.c, 1, 0, null()), "fmi2SetDebugLogging");
            let mut x = [0.0; 4];
            me.ok(fmi2GetContinuousStates(me.c, x.as_mut_ptr(), 4), "fmi2GetContinuousStates");
            let spinning = [x[0], x[1], x[2], 1e200];
            me.ok(fmi2SetContinuousStates(me.c, spinning.as_ptr(), 4), "fmi2SetContinuousStates");
            me.refused(|| fmi2GetDerivatives(me.c, dx.as_mut_ptr(), 4), DISCARD, &["fmi2GetDerivatives", "derivative of state", "outside what the model can evaluate"]);
            // The solver retries from the states it had: the instance answers as before.
            me.ok(fmi2SetContinuousStates(me.c, x.as_ptr(), 4), "fmi2SetContinuousStates");
            me.ok(fmi2GetDerivatives(me.c, dx.as_mut_ptr(), 4), "fmi2GetDerivatives after the discard");
            me.ok(fmi2GetEventIndicators(me.c, z.as_mut_ptr(), z.len()), "fmi2GetEventIndicators after the discard");
        }
        assert!(dx.iter().chain(&z).all(|v| v.is_finite()), "{dx:?} {z:?}");
    }
}

/// And for the states: before initialization the Segway's states come from its parameters, and parameters that make
/// no loop (refused at fmi2ExitInitializationMode) give states that are not a number, answered with fmi2Discard;
/// parameters that do make one give its states, up to date with the last value set.
#[test]
fn states_that_are_not_finite_are_discarded() {
    let me = Slave::model_exchange("Segway");
    unsafe { me.ok(fmi2SetDebugLogging(me.c, 1, 0, null()), "fmi2SetDebugLogging") };
    me.ok(me.set_real("rod_length", f64::MAX), "fmi2SetReal(rod_length)");
    me.ok(me.setup_experiment(None, 0.0, None), "fmi2SetupExperiment");
    me.enter_initialization();
    let mut x = [0.0; 4];
    me.refused(|| unsafe { fmi2GetContinuousStates(me.c, x.as_mut_ptr(), 4) }, DISCARD, &["fmi2GetContinuousStates", "state 0 ('x')", "make no model"]);
    me.ok(me.set_real("rod_length", 2.0), "fmi2SetReal(rod_length)");
    me.ok(me.set_real("theta_i", 0.5), "fmi2SetReal(theta_i)");
    me.ok(unsafe { fmi2GetContinuousStates(me.c, x.as_mut_ptr(), 4) }, "fmi2GetContinuousStates");
    assert!(x.iter().all(|v| v.is_finite()), "{x:?}");
    assert_eq!(x[2], 0.5, "in Initialization Mode the states follow the parameters just set");
}

/// The same for an output, in both interfaces: inputs of f64::MAX with no torque limit overflow the controller's
/// torque, which fmi2GetReal answers with fmi2Discard (and the value it computed), not fmi2OK.
#[test]
fn outputs_that_are_not_finite_are_discarded() {
    for me in [true, false] {
        let slave = if me { Slave::model_exchange("SegwayController") } else { Slave::new("SegwayController") };
        unsafe { slave.ok(fmi2SetDebugLogging(slave.c, 1, 0, null()), "fmi2SetDebugLogging") };
        slave.ok(slave.set_real("torque_limit", 0.0), "fmi2SetReal(torque_limit)");
        slave.initialize(None);
        slave.ok(slave.set_reals(&[("x", f64::MAX), ("v", f64::MAX), ("theta", f64::MAX), ("omega", f64::MAX)]), "fmi2SetReal");
        let vr = slave.vr("torque");
        let mut torque = 0.0;
        let status = unsafe { fmi2GetReal(slave.c, &vr, 1, &mut torque) };
        slave.refused_status(status, DISCARD, &["fmi2GetReal", "'torque'", "outside what the model can evaluate"]);
        assert!(!torque.is_finite(), "the value computed is handed out with the status: {torque}");
        slave.ok(slave.set_reals(&[("x", 0.0), ("v", 0.0), ("theta", 0.0), ("omega", 0.0)]), "fmi2SetReal");
        assert!(slave.get_real("torque").is_finite());
    }
}

/// The event iteration at the start: the time event each model announces.
#[test]
fn the_release_is_announced_as_a_time_event_and_switches_the_mode_there() {
    for identifier in ["SegwayController", "Segway"] {
        let me = model(identifier);
        me.initialize(None);
        unsafe {
            let mut info = no_event_info();
            me.ok(fmi2NewDiscreteStates(me.c, &mut info), "fmi2NewDiscreteStates");
            assert_eq!((info.nextEventTimeDefined, info.nextEventTime), (1, 3.0), "{identifier}");
            assert_eq!(info.newDiscreteStatesNeeded, 0);
            me.ok(fmi2EnterContinuousTimeMode(me.c), "fmi2EnterContinuousTimeMode");
            me.ok(fmi2SetTime(me.c, 2.5), "fmi2SetTime");
            // Before the event is handled the mode stays 1 whatever the time: discrete states change at events.
            me.ok(fmi2SetTime(me.c, 3.0), "fmi2SetTime");
            assert_eq!(me.get_integer("mode"), 1, "{identifier}");
            me.ok(fmi2EnterEventMode(me.c), "fmi2EnterEventMode");
            let mut info = no_event_info();
            me.ok(fmi2NewDiscreteStates(me.c, &mut info), "fmi2NewDiscreteStates");
            assert_eq!(info.nextEventTimeDefined, 0, "{identifier}: no event after the release");
            assert_eq!(me.get_integer("mode"), 2, "{identifier}");
            assert!(!me.get_boolean("hold"));
        }
    }
}

#[test]
fn the_plants_hold_set_in_event_mode_resets_omega() {
    let me = model("SegwayPlant");
    me.initialize(None);
    unsafe {
        let mut info = no_event_info();
        me.ok(fmi2NewDiscreteStates(me.c, &mut info), "fmi2NewDiscreteStates");
        me.ok(fmi2EnterContinuousTimeMode(me.c), "fmi2EnterContinuousTimeMode");
        let x = [0.0, 1.0, 0.2, 0.7];
        me.ok(fmi2SetContinuousStates(me.c, x.as_ptr(), 4), "fmi2SetContinuousStates");
        me.ok(fmi2EnterEventMode(me.c), "fmi2EnterEventMode");
        me.ok(me.set_boolean("hold", true), "fmi2SetBoolean(hold)");
        let mut info = no_event_info();
        me.ok(fmi2NewDiscreteStates(me.c, &mut info), "fmi2NewDiscreteStates");
        assert_eq!(info.valuesOfContinuousStatesChanged, 1, "the held rod stops: a state reset");
        let mut got = [0.0; 4];
        me.ok(fmi2GetContinuousStates(me.c, got.as_mut_ptr(), 4), "fmi2GetContinuousStates");
        assert_eq!(got, [0.0, 1.0, 0.2, 0.0]);
        let mut dx = [0.0; 4];
        me.ok(fmi2GetDerivatives(me.c, dx.as_mut_ptr(), 4), "fmi2GetDerivatives");
        assert_eq!((dx[0], dx[2], dx[3]), (1.0, 0.0, 0.0), "held: theta and omega stand still");
    }
}

#[test]
fn a_discrete_input_changes_only_in_event_mode() {
    let me = in_state("SegwayPlant", State::ContinuousTimeMode);
    me.ok(me.set_boolean("hold", false), "setting hold to the value it has");
    assert_eq!(me.set_boolean("hold", true), WARNING, "a change in Continuous-Time Mode is ignored, with a warning");
    assert!(!me.get_boolean("hold"), "hold is frozen until Event Mode");
    let me = in_state("SegwayPlant", State::ContinuousTimeMode);
    me.refused(|| me.set_integer("dynamics", 1), ERROR, &["dynamics", "cannot be set"]);
}

#[test]
fn fmu_states_carry_their_interface() {
    for entry in MODELS {
        let me_bytes = serialized_state(&model(entry.identifier));
        let cs = Slave::new(entry.identifier);
        unsafe {
            let mut state = null_mut();
            cs.refused(|| fmi2DeSerializeFMUstate(cs.c, me_bytes.as_ptr() as *const fmi2Byte, me_bytes.len(), &mut state), ERROR, &["Model Exchange", "Co-Simulation"]);
            let me = model(entry.identifier);
            let mut cs_state = null_mut();
            let donor = Slave::new(entry.identifier);
            donor.ok(fmi2GetFMUstate(donor.c, &mut cs_state), "fmi2GetFMUstate");
            me.refused(|| fmi2SetFMUstate(me.c, cs_state), ERROR, &["Co-Simulation", "Model Exchange"]);
            fmi2FreeFMUstate(donor.c, &mut cs_state);
        }
    }
}

/// A serialized state of the Segway in Continuous-Time Mode before the release, restored in another instance,
/// goes on through the release exactly as the original.
#[test]
fn a_restored_state_continues_bit_for_bit_across_the_release() {
    unsafe fn run_from(me: &Slave, x: &mut [f64; 4], t: &mut f64, until: f64) {
        // Explicit Euler at 1 ms with the time event at 3 s: the master's loop, enough to compare two runs.
        let h = 1e-3;
        while *t < until - 1e-12 {
            let mut dx = [0.0; 4];
            me.ok(fmi2GetDerivatives(me.c, dx.as_mut_ptr(), 4), "fmi2GetDerivatives");
            for i in 0..4 {
                x[i] += h * dx[i];
            }
            *t += h;
            me.ok(fmi2SetTime(me.c, *t), "fmi2SetTime");
            me.ok(fmi2SetContinuousStates(me.c, x.as_ptr(), 4), "fmi2SetContinuousStates");
            if (*t - 3.0).abs() < 1e-9 {
                me.ok(fmi2EnterEventMode(me.c), "fmi2EnterEventMode");
                me.ok(fmi2NewDiscreteStates(me.c, &mut no_event_info()), "fmi2NewDiscreteStates");
                me.ok(fmi2EnterContinuousTimeMode(me.c), "fmi2EnterContinuousTimeMode");
            }
        }
    }
    unsafe {
        let original = in_state("Segway", State::ContinuousTimeMode);
        let (mut x, mut t) = ([0.0; 4], 0.0);
        original.ok(fmi2GetContinuousStates(original.c, x.as_mut_ptr(), 4), "fmi2GetContinuousStates");
        run_from(&original, &mut x, &mut t, 2.5);
        let mut state = null_mut();
        original.ok(fmi2GetFMUstate(original.c, &mut state), "fmi2GetFMUstate");
        let mut size = 0;
        original.ok(fmi2SerializedFMUstateSize(original.c, state, &mut size), "size");
        let mut bytes = vec![0u8; size];
        original.ok(fmi2SerializeFMUstate(original.c, state, bytes.as_mut_ptr() as *mut fmi2Byte, size), "serialize");
        fmi2FreeFMUstate(original.c, &mut state);
        let copy = model("Segway");
        let mut restored = null_mut();
        copy.ok(fmi2DeSerializeFMUstate(copy.c, bytes.as_ptr() as *const fmi2Byte, size, &mut restored), "deserialize");
        copy.ok(fmi2SetFMUstate(copy.c, restored), "fmi2SetFMUstate");
        fmi2FreeFMUstate(copy.c, &mut restored);
        let (mut y, mut u) = (x, t);
        run_from(&original, &mut x, &mut t, 5.0);
        run_from(&copy, &mut y, &mut u, 5.0);
        assert_eq!(x.map(f64::to_bits), y.map(f64::to_bits));
        assert_eq!(copy.get_integer("mode"), 2);
        assert_eq!(copy.get_real("x_target").to_bits(), original.get_real("x_target").to_bits());
    }
}

/// The Segway's partial derivatives with respect to its states (the knowns in Continuous-Time Mode) against
/// central differences through fmi2SetContinuousStates, before and after the release.
#[test]
fn the_segways_state_partials_are_the_central_differences() {
    let names = ["x", "v", "theta", "omega"];
    let unknowns = ["der(x)", "der(v)", "der(theta)", "der(omega)", "torque", "x_target"];
    for release in [false, true] {
        let me = in_state("Segway", State::ContinuousTimeMode);
        let x = [1.0, 1.5, 0.2, -0.3];
        unsafe {
            if release {
                me.ok(fmi2SetTime(me.c, 3.0), "fmi2SetTime");
                me.ok(fmi2EnterEventMode(me.c), "fmi2EnterEventMode");
                me.ok(fmi2NewDiscreteStates(me.c, &mut no_event_info()), "fmi2NewDiscreteStates");
                me.ok(fmi2EnterContinuousTimeMode(me.c), "fmi2EnterContinuousTimeMode");
            }
            me.ok(fmi2SetContinuousStates(me.c, x.as_ptr(), 4), "fmi2SetContinuousStates");
            let read = |name: &str| me.get_real(name);
            for unknown in unknowns {
                for (j, known) in names.iter().enumerate() {
                    let (u, k, seed) = (me.vr(unknown), me.vr(known), 1.0);
                    let mut got = f64::NAN;
                    me.ok(fmi2GetDirectionalDerivative(me.c, &u, 1, &k, 1, &seed, &mut got), "derivative");
                    let h = 1e-6;
                    let mut moved = x;
                    moved[j] = x[j] + h;
                    me.ok(fmi2SetContinuousStates(me.c, moved.as_ptr(), 4), "plus");
                    let up = read(unknown);
                    moved[j] = x[j] - h;
                    me.ok(fmi2SetContinuousStates(me.c, moved.as_ptr(), 4), "minus");
                    let down = read(unknown);
                    me.ok(fmi2SetContinuousStates(me.c, x.as_ptr(), 4), "back");
                    let fd = (up - down) / (2.0 * h);
                    assert!((got - fd).abs() <= 1e-6 * fd.abs().max(1.0), "{unknown}/{known} (released {release}): {got} vs {fd}");
                }
            }
        }
    }
}
