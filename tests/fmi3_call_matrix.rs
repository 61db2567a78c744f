//! The FMI 3.0 call-sequence matrix: every exported FMI 3.0 function that takes an instance, in every state an
//! instance of either interface can reach, for every model, against the standard's rules of which function may
//! be called in which state (FMI 3.0, sections 2.3, 3.2 and 4.2: written out below as tables from the text, one
//! per interface and Co-Simulation with and without Event Mode, not derived from the crate's masks). An allowed call with valid arguments succeeds; one the
//! rules forbid is an fmi3Error naming the function and the state; a function of the other interface, of a mode
//! these FMUs never enter (Configuration Mode, clocks, Scheduled Execution) or of a capability not offered is an
//! fmi3Error that says why. The exports are called in-process, through a logger written here.

mod fmi3_common;

use std::ptr::{null, null_mut};

use fmi3_common::*;
use segway_fmu::core::State;
use segway_fmu::fmi3::exports::*;
use segway_fmu::registry::MODELS;

/// Co-Simulation instantiated without eventModeUsed. Columns: Instantiated,
/// Initialization Mode, Step Mode, Step Mode after fmi3Discard (the same: a discarded step leaves the FMU "in the
/// same state as before the call", FMI 3.0, 2.2.3), Terminated, the error state (values readable for debugging,
/// reset). `x`: allowed; `.`: not.
const CO_SIMULATION: &str = "
    fmi3SetDebugLogging            x x x x x x
    fmi3EnterInitializationMode    x . . . . .
    fmi3ExitInitializationMode     . x . . . .
    fmi3EnterEventMode             . . . . . .
    fmi3Terminate                  . . x x . .
    fmi3Reset                      x x x x x x
    fmi3GetFloat64                 . x x x x x
    fmi3GetInt32                   . x x x x x
    fmi3GetInt64                   . x x x x x
    fmi3GetBoolean                 . x x x x x
    fmi3GetFloat32                 . x x x x x
    fmi3GetString                  . x x x x x
    fmi3GetBinary                  . x x x x x
    fmi3SetFloat64                 x x x x . .
    fmi3SetInt32                   x x x x . .
    fmi3SetInt64                   x x x x . .
    fmi3SetBoolean                 x x x x . .
    fmi3SetFloat32                 x x x x . .
    fmi3SetString                  x x x x . .
    fmi3SetBinary                  x x x x . .
    fmi3UpdateDiscreteStates       . . . . . .
    fmi3EnterStepMode              . . . . . .
    fmi3DoStep                     . . x x . .
";
const CS_STATES: [State; 6] =
    [State::Instantiated, State::InitializationMode, State::StepComplete, State::StepFailed, State::Terminated, State::Error];

/// Co-Simulation with Event Mode. Columns: Instantiated, Initialization Mode, Event Mode, Step Mode, Terminated,
/// the error state.
const CO_SIMULATION_WITH_EVENTS: &str = "
    fmi3SetDebugLogging            x x x x x x
    fmi3EnterInitializationMode    x . . . . .
    fmi3ExitInitializationMode     . x . . . .
    fmi3EnterEventMode             . . . x . .
    fmi3Terminate                  . . x x . .
    fmi3Reset                      x x x x x x
    fmi3GetFloat64                 . x x x x x
    fmi3GetInt32                   . x x x x x
    fmi3GetInt64                   . x x x x x
    fmi3GetBoolean                 . x x x x x
    fmi3GetFloat32                 . x x x x x
    fmi3GetString                  . x x x x x
    fmi3GetBinary                  . x x x x x
    fmi3SetFloat64                 x x x x . .
    fmi3SetInt32                   x x x x . .
    fmi3SetInt64                   x x x x . .
    fmi3SetBoolean                 x x x x . .
    fmi3SetFloat32                 x x x x . .
    fmi3SetString                  x x x x . .
    fmi3SetBinary                  x x x x . .
    fmi3UpdateDiscreteStates       . . x . . .
    fmi3EnterStepMode              . . x . . .
    fmi3DoStep                     . . . x . .
";
const CS_EVENT_STATES: [State; 6] =
    [State::Instantiated, State::InitializationMode, State::EventMode, State::StepComplete, State::Terminated, State::Error];

/// Model Exchange. Columns: Instantiated, Initialization Mode, Event Mode, Continuous-Time Mode, Terminated, the
/// error state.
const MODEL_EXCHANGE: &str = "
    fmi3SetDebugLogging                 x x x x x x
    fmi3EnterInitializationMode         x . . . . .
    fmi3ExitInitializationMode          . x . . . .
    fmi3EnterEventMode                  . . . x . .
    fmi3Terminate                       . . x x . .
    fmi3Reset                           x x x x x x
    fmi3GetFloat64                      . x x x x x
    fmi3GetInt32                        . x x x x x
    fmi3GetInt64                        . x x x x x
    fmi3GetBoolean                      . x x x x x
    fmi3GetFloat32                      . x x x x x
    fmi3GetString                       . x x x x x
    fmi3GetBinary                       . x x x x x
    fmi3SetFloat64                      x x x x . .
    fmi3SetInt32                        x x x x . .
    fmi3SetInt64                        x x x x . .
    fmi3SetBoolean                      x x x x . .
    fmi3SetFloat32                      x x x x . .
    fmi3SetString                       x x x x . .
    fmi3SetBinary                       x x x x . .
    fmi3UpdateDiscreteStates            . . x . . .
    fmi3EnterContinuousTimeMode         . . x . . .
    fmi3CompletedIntegratorStep         . . . x . .
    fmi3SetTime                         . . . x . .
    fmi3SetContinuousStates             . . . x . .
    fmi3GetContinuousStateDerivatives   . x x x x x
    fmi3GetEventIndicators              . x x x x x
    fmi3GetContinuousStates             . x x x x x
    fmi3GetNominalsOfContinuousStates   . x x x x x
    fmi3GetNumberOfEventIndicators      x x x x x x
    fmi3GetNumberOfContinuousStates     x x x x x x
";
const ME_STATES: [State; 6] =
    [State::Instantiated, State::InitializationMode, State::EventMode, State::ContinuousTimeMode, State::Terminated, State::Error];

/// Functions allowed in no state of these FMUs, and the words of the reason each gives.
const NEVER: &[(&str, &str)] = &[
    ("fmi3EnterConfigurationMode", "structural parameters"),
    ("fmi3ExitConfigurationMode", "structural parameters"),
    ("fmi3EvaluateDiscreteStates", "providesEvaluateDiscreteStates = false"),
    ("fmi3GetClock", "no clocks"),
    ("fmi3SetClock", "no clocks"),
    ("fmi3GetIntervalDecimal", "no clocks"),
    ("fmi3SetShiftFraction", "no clocks"),
    ("fmi3ActivateModelPartition", "Scheduled Execution"),
];

fn row(table: &str, function: &str) -> Option<Vec<bool>> {
    table.lines().map(str::split_whitespace).find_map(|mut cells| {
        (cells.next() == Some(function)).then(|| cells.map(|c| c != ".").collect())
    })
}

fn functions() -> Vec<&'static str> {
    let mut all: Vec<&str> = [CO_SIMULATION, CO_SIMULATION_WITH_EVENTS, MODEL_EXCHANGE]
        .iter()
        .flat_map(|t| t.lines().filter_map(|l| l.split_whitespace().next()))
        .chain(NEVER.iter().map(|(f, _)| *f))
        .collect();
    all.sort_unstable();
    all.dedup();
    all
}

/// Call `function` on `fmu` with valid arguments for the state the rules allow it in.
unsafe fn call(fmu: &Fmu3, function: &str) -> fmi3Status {
    let i = fmu.instance;
    let description = (segway_fmu::registry::entry(fmu.identifier).unwrap().description3)();
    let nx = description.matches("<ContinuousStateDerivative ").count();
    let nz = description.matches("<EventIndicator ").count();
    let (mut b, mut f, mut n) = ([false; 6], [0.0f64; 8], 0usize);
    let mut x = vec![0.0; nx];
    let vr0 = 0u32;
    match function {
        "fmi3SetDebugLogging" => fmi3SetDebugLogging(i, 1, 0, null()),
        "fmi3EnterInitializationMode" => fmi3EnterInitializationMode(i, 0, 0.0, 0.0, 0, 0.0),
        "fmi3ExitInitializationMode" => fmi3ExitInitializationMode(i),
        "fmi3EnterEventMode" => fmi3EnterEventMode(i),
        "fmi3Terminate" => fmi3Terminate(i),
        "fmi3Reset" => fmi3Reset(i),
        // A Real of every model (its first parameter) to read; the typed accesses of no variable to set.
        "fmi3GetFloat64" => fmi3GetFloat64(i, &vr0, 1, f.as_mut_ptr(), 1),
        "fmi3GetInt32" => fmi3GetInt32(i, null(), 0, null_mut(), 0),
        "fmi3GetInt64" => fmi3GetInt64(i, null(), 0, null_mut(), 0),
        "fmi3GetBoolean" => fmi3GetBoolean(i, null(), 0, null_mut(), 0),
        "fmi3GetFloat32" => fmi3GetFloat32(i, null(), 0, null_mut(), 0),
        "fmi3GetString" => fmi3GetString(i, null(), 0, null_mut(), 0),
        "fmi3GetBinary" => fmi3GetBinary(i, null(), 0, null_mut(), null_mut(), 0),
        "fmi3SetFloat64" => fmi3SetFloat64(i, null(), 0, null(), 0),
        "fmi3SetInt32" => fmi3SetInt32(i, null(), 0, null(), 0),
        "fmi3SetInt64" => fmi3SetInt64(i, null(), 0, null(), 0),
        "fmi3SetBoolean" => fmi3SetBoolean(i, null(), 0, null(), 0),
        "fmi3SetFloat32" => fmi3SetFloat32(i, null(), 0, null(), 0),
        "fmi3SetString" => fmi3SetString(i, null(), 0, null(), 0),
        "fmi3SetBinary" => fmi3SetBinary(i, null(), 0, null(), null(), 0),
        "fmi3UpdateDiscreteStates" => {
            let [a, c, d, e, g, _] = &mut b;
            fmi3UpdateDiscreteStates(i, a, c, d, e, g, &mut f[0])
        }
        "fmi3EnterStepMode" => fmi3EnterStepMode(i),
        "fmi3DoStep" => fmu.step(fmu.time(), 0.01),
        "fmi3EnterContinuousTimeMode" => fmi3EnterContinuousTimeMode(i),
        "fmi3CompletedIntegratorStep" => {
            let [a, c, ..] = &mut b;
            fmi3CompletedIntegratorStep(i, 1, a, c)
        }
        "fmi3SetTime" => fmi3SetTime(i, fmu.time()),
        "fmi3SetContinuousStates" => fmi3SetContinuousStates(i, x.as_ptr(), nx),
        "fmi3GetContinuousStateDerivatives" => fmi3GetContinuousStateDerivatives(i, x.as_mut_ptr(), nx),
        "fmi3GetEventIndicators" => fmi3GetEventIndicators(i, f.as_mut_ptr(), nz),
        "fmi3GetContinuousStates" => fmi3GetContinuousStates(i, x.as_mut_ptr(), nx),
        "fmi3GetNominalsOfContinuousStates" => fmi3GetNominalsOfContinuousStates(i, x.as_mut_ptr(), nx),
        "fmi3GetNumberOfEventIndicators" => {
            let status = fmi3GetNumberOfEventIndicators(i, &mut n);
            assert!(status != OK || n == nz);
            status
        }
        "fmi3GetNumberOfContinuousStates" => {
            let status = fmi3GetNumberOfContinuousStates(i, &mut n);
            assert!(status != OK || n == nx);
            status
        }
        "fmi3EnterConfigurationMode" => fmi3EnterConfigurationMode(i),
        "fmi3ExitConfigurationMode" => fmi3ExitConfigurationMode(i),
        "fmi3EvaluateDiscreteStates" => fmi3EvaluateDiscreteStates(i),
        "fmi3GetClock" => fmi3GetClock(i, null(), 0, null_mut()),
        "fmi3SetClock" => fmi3SetClock(i, null(), 0, null()),
        "fmi3GetIntervalDecimal" => fmi3GetIntervalDecimal(i, null(), 0, null_mut(), null_mut()),
        "fmi3SetShiftFraction" => fmi3SetShiftFraction(i, null(), 0, null(), null()),
        "fmi3ActivateModelPartition" => fmi3ActivateModelPartition(i, 0, 0.0),
        other => panic!("no valid arguments for {other}"),
    }
}

fn reachable(identifier: &str, kind: Kind) -> Vec<State> {
    match kind {
        // The controller integrates nothing: no step of it is ever computed only in part.
        Kind::CoSimulation => CS_STATES.into_iter().filter(|&s| s != State::StepFailed || identifier != "SegwayController").collect(),
        Kind::CoSimulationWithEvents => CS_EVENT_STATES.to_vec(),
        Kind::ModelExchange => ME_STATES.to_vec(),
    }
}

#[test]
fn every_fmi3_function_in_every_state_of_both_interfaces_answers_as_the_standard_says() {
    let mut checked = 0;
    for model in MODELS {
        for kind in [Kind::CoSimulation, Kind::CoSimulationWithEvents, Kind::ModelExchange] {
            let (table, states) = match kind {
                Kind::CoSimulation => (CO_SIMULATION, &CS_STATES),
                Kind::CoSimulationWithEvents => (CO_SIMULATION_WITH_EVENTS, &CS_EVENT_STATES),
                Kind::ModelExchange => (MODEL_EXCHANGE, &ME_STATES),
            };
            for state in reachable(model.identifier, kind) {
                for function in functions() {
                    let fmu = Fmu3::in_state(model.identifier, kind, state);
                    let status = unsafe { call(&fmu, function) };
                    let log = fmu.log.lock().unwrap().clone();
                    let what = format!("{} {kind:?} {function} in {state:?}: {log:#?}", model.identifier);
                    let column = states.iter().position(|&s| s == state).unwrap();
                    match row(table, function) {
                        Some(cells) if cells[column] => assert_eq!(status, OK, "{what}"),
                        cells => {
                            assert_eq!(status, ERROR, "{what}");
                            let (_, category, text) = log.last().unwrap_or_else(|| panic!("no message: {what}"));
                            assert_eq!(category, "logStatusError", "{what}");
                            assert!(text.starts_with(&format!("{function}: ")), "{what}");
                            let no_event_mode = kind == Kind::CoSimulation && matches!(state, State::StepComplete | State::StepFailed);
                            let why = match (cells, NEVER.iter().find(|(f, _)| *f == function)) {
                                (_, Some((_, why))) => why.to_string(),
                                // Allowed in Step Mode only to an instance made with eventModeUsed.
                                (Some(_), None) if no_event_mode && function == "fmi3EnterEventMode" => {
                                    "eventModeUsed = false".to_string()
                                }
                                (Some(_), None) => "not allowed in".to_string(),
                                (None, None) => "function, and this instance was made for".to_string(),
                            };
                            assert!(text.contains(&why), "{what}: wanted '{why}'");
                        }
                    }
                    checked += 1;
                }
            }
        }
    }
    assert!(checked > 1000, "{checked}");
}

#[test]
fn an_fmi3_instance_can_be_freed_in_every_state_and_null_is_refused_everywhere() {
    for model in MODELS {
        for kind in [Kind::CoSimulation, Kind::CoSimulationWithEvents, Kind::ModelExchange] {
            for state in reachable(model.identifier, kind) {
                drop(Fmu3::in_state(model.identifier, kind, state));
            }
        }
    }
    unsafe {
        fmi3FreeInstance(null_mut());
        assert_eq!(fmi3DoStep(null_mut(), 0.0, 0.1, 0, null_mut(), null_mut(), null_mut(), null_mut()), ERROR);
        assert_eq!(fmi3GetFloat64(null_mut(), null(), 0, null_mut(), 0), ERROR);
        assert_eq!(fmi3EnterInitializationMode(null_mut(), 0, 0.0, 0.0, 0, 0.0), ERROR);
    }
}

#[test]
fn an_fmi2_instance_is_refused_by_fmi3_functions_and_an_fmi3_one_by_fmi2_functions() {
    use segway_fmu::fmi2::exports as two;
    let fmu = Fmu3::in_state("SegwayPlant", Kind::CoSimulation, State::StepComplete);
    // The same pointer type behind both: a master that mixes them up gets an error, not the other standard.
    assert_eq!(unsafe { two::fmi2DoStep(fmu.instance, 0.0, 0.1, 0) }, ERROR);
    let text = fmu.log.lock().unwrap().last().unwrap().2.clone();
    assert!(text.contains("FMI 2.0 function") && text.contains("FMI 3.0"), "{text}");
}

#[test]
fn a_step_reports_where_it_ended_and_a_discarded_one_that_it_did_not_move() {
    let fmu = Fmu3::in_state("SegwayPlant", Kind::CoSimulation, State::StepComplete);
    let (mut event, mut terminate, mut early, mut last) = (true, true, true, f64::NAN);
    let status = unsafe { fmi3DoStep(fmu.instance, 0.0, 0.25, 0, &mut event, &mut terminate, &mut early, &mut last) };
    assert_eq!((status, event, terminate, early, last), (OK, false, false, false, 0.25));
    let fmu = Fmu3::new("SegwayPlant", Kind::CoSimulation);
    fmu.set("v", 1e308);
    fmu.set("theta", 0.0);
    fmu.initialize();
    let status = unsafe { fmi3DoStep(fmu.instance, 0.0, 2.0, 0, &mut event, &mut terminate, &mut early, &mut last) };
    assert_eq!((status, event, terminate, early, last), (DISCARD, false, false, false, 0.0));
    assert_eq!(fmu.time(), 0.0);
    // The null output pointers of fmi3DoStep are refused before any step is taken.
    let fmu = Fmu3::in_state("SegwayPlant", Kind::CoSimulation, State::StepComplete);
    let status = unsafe { fmi3DoStep(fmu.instance, 0.0, 0.1, 0, &mut event, null_mut(), &mut early, &mut last) };
    assert_eq!(status, ERROR);
    assert!(fmu.log.lock().unwrap().last().unwrap().2.contains("terminateSimulation argument is NULL"));
    assert_eq!(fmu.time(), 0.0);
}

#[test]
fn fmu_states_derivatives_and_model_exchange_through_the_fmi3_exports() {
    // In-process, so that scripts/valgrind.sh sees every allocation these functions make and free.
    let fmu = Fmu3::in_state("SegwayPlant", Kind::CoSimulation, State::StepComplete);
    let i = fmu.instance;
    assert_eq!(fmu.step(0.0, 0.1), OK);
    let mut state: fmi3FMUState = null_mut();
    unsafe {
        fmu.ok(fmi3GetFMUState(i, &mut state), "get state");
        fmu.ok(fmi3GetFMUState(i, &mut state), "get state again, over the first");
        let mut size = 0;
        fmu.ok(fmi3SerializedFMUStateSize(i, state, &mut size), "size");
        let mut bytes = vec![0u8; size];
        fmu.ok(fmi3SerializeFMUState(i, state, bytes.as_mut_ptr(), size), "serialize");
        assert_eq!(fmu.step(0.1, 0.1), OK);
        let mut restored: fmi3FMUState = null_mut();
        fmu.ok(fmi3DeserializeFMUState(i, bytes.as_ptr(), size, &mut restored), "deserialize");
        fmu.ok(fmi3SetFMUState(i, restored), "set state");
        assert_eq!(fmu.time(), 0.1);
        bytes[size / 2] ^= 1;
        let mut damaged: fmi3FMUState = null_mut();
        assert_eq!(fmi3DeserializeFMUState(i, bytes.as_ptr(), size, &mut damaged), ERROR);
        assert!(damaged.is_null());
        fmi3Reset(i);
        fmu.initialize();
        for slot in [&mut state, &mut restored] {
            fmu.ok(fmi3FreeFMUState(i, slot), "free state");
            assert!(slot.is_null());
        }
        // The plant's Jacobian both ways: der(v) by the torque, and its transpose.
        let (unknown, known) = (reference("SegwayPlant", "der(v)"), reference("SegwayPlant", "torque"));
        let (mut forward, mut backward) = (f64::NAN, f64::NAN);
        fmu.ok(fmi3GetDirectionalDerivative(i, &unknown, 1, &known, 1, &1.0, 1, &mut forward, 1), "directional");
        fmu.ok(fmi3GetAdjointDerivative(i, &unknown, 1, &known, 1, &1.0, 1, &mut backward, 1), "adjoint");
        assert!(forward != 0.0 && forward == backward, "{forward} {backward}");
        let x = reference("SegwayPlant", "x");
        let mut n = 0;
        fmu.ok(fmi3GetNumberOfVariableDependencies(i, x, &mut n), "dependencies");
        let (mut elements, mut independents, mut independent_elements, mut kinds) = (vec![9; n], vec![9; n], vec![9; n], vec![9; n]);
        fmu.ok(
            fmi3GetVariableDependencies(i, x, elements.as_mut_ptr(), independents.as_mut_ptr(), independent_elements.as_mut_ptr(), kinds.as_mut_ptr(), n),
            "dependencies",
        );
        assert_eq!(independents, vec![x], "x depends on its state only");
        let mut derivative = f64::NAN;
        fmu.ok(fmi3GetOutputDerivatives(i, &x, 1, &1, &mut derivative, 1), "output derivative");
        let v = reference("SegwayPlant", "v");
        let mut velocity = f64::NAN;
        fmu.ok(fmi3GetFloat64(i, &v, 1, &mut velocity, 1), "v");
        assert_eq!(derivative, velocity);
    }
    // Model Exchange: a few explicit Euler steps of the plant through the exports.
    let fmu = Fmu3::in_state("SegwayPlant", Kind::ModelExchange, State::ContinuousTimeMode);
    let (mut x, mut dx, mut z) = ([0.0; 4], [0.0; 4], [0.0; 2]);
    unsafe {
        fmu.ok(fmi3GetContinuousStates(fmu.instance, x.as_mut_ptr(), 4), "states");
        for k in 1..=10 {
            fmu.ok(fmi3GetContinuousStateDerivatives(fmu.instance, dx.as_mut_ptr(), 4), "derivatives");
            for (x, dx) in x.iter_mut().zip(dx) {
                *x += 1e-3 * dx;
            }
            fmu.ok(fmi3SetTime(fmu.instance, k as f64 * 1e-3), "time");
            fmu.ok(fmi3SetContinuousStates(fmu.instance, x.as_ptr(), 4), "set states");
            fmu.ok(fmi3GetEventIndicators(fmu.instance, z.as_mut_ptr(), 2), "indicators");
            let (mut event, mut terminate) = (true, true);
            fmu.ok(fmi3CompletedIntegratorStep(fmu.instance, 1, &mut event, &mut terminate), "completed");
            assert!(!event && !terminate);
        }
        assert_eq!(fmu.time(), 1e-2);
        fmu.refused(|| fmi3GetContinuousStates(fmu.instance, x.as_mut_ptr(), 3), ERROR, &["fmi3GetContinuousStates"]);
    }
}

/// fmi3SetFloat64, fmi3GetFloat64 and fmi3DoStep take their tight pass (the model's inputs written, its outputs
/// read, the usual step made, each in one virtual call) with call logging off, and the full path with it on: in
/// every state of both interfaces, for every model, both answer alike for every input in order, every input in
/// reverse order, a NaN input, every output, usual steps, a step from the wrong time and a discarded step, and
/// leave the same values.
#[test]
fn fmi3_hot_calls_answer_alike_on_the_tight_pass_and_the_full_path() {
    let mut compared = 0;
    for model in MODELS {
        let id = model.identifier;
        let (inputs, outputs) = (float64s(id, "input"), float64s(id, "output"));
        let everything: Vec<u32> = (0..=reference(id, "time")).collect();
        for kind in [Kind::CoSimulation, Kind::CoSimulationWithEvents, Kind::ModelExchange] {
            for state in reachable(id, kind) {
                let (quiet, logged) =
                    (Fmu3::in_state_logging(id, kind, state, false), Fmu3::in_state_logging(id, kind, state, true));
                let what = |call: &str| format!("{id} {kind:?} in {state:?}: {call}");
                let set = |fmu: &Fmu3, vr: &[u32], values: &[f64]| unsafe {
                    fmi3SetFloat64(fmu.instance, vr.as_ptr(), vr.len(), values.as_ptr(), values.len())
                };
                let get = |fmu: &Fmu3, vr: &[u32]| {
                    let mut values = vec![0.0; vr.len()];
                    let status = unsafe { fmi3GetFloat64(fmu.instance, vr.as_ptr(), vr.len(), values.as_mut_ptr(), values.len()) };
                    (status, values.iter().map(|v| v.to_bits()).collect::<Vec<_>>())
                };
                // Whatever is readable: every Float64 one at a time (the table's Reals and the time).
                let readable = |fmu: &Fmu3| everything.iter().map(|&r| get(fmu, &[r])).collect::<Vec<_>>();
                let in_order: Vec<f64> = (0..inputs.len()).map(|k| 0.1 * (k + 1) as f64).collect();
                let reversed: Vec<u32> = inputs.iter().rev().copied().collect();
                let mut with_nan = in_order.clone();
                if let Some(last) = with_nan.last_mut() {
                    *last = f64::NAN;
                }
                for (call, vr, values) in [
                    ("every input, the last NaN", &inputs, &with_nan),
                    ("every input in order", &inputs, &in_order),
                    ("every input in reverse order", &reversed, &in_order),
                ] {
                    assert_eq!(set(&quiet, vr, values), set(&logged, vr, values), "{}", what(call));
                    assert_eq!(readable(&quiet), readable(&logged), "{}", what(call));
                    compared += 1;
                }
                assert_eq!(get(&quiet, &outputs), get(&logged, &outputs), "{}", what("every output"));
                // Steps: two usual ones, one from the wrong time, one after it; the answers and the values alike.
                let step = |fmu: &Fmu3, t: f64, h: f64| {
                    let (mut event, mut terminate, mut early, mut last) = (true, true, true, f64::NAN);
                    let status = unsafe {
                        fmi3DoStep(fmu.instance, t, h, 0, &mut event, &mut terminate, &mut early, &mut last)
                    };
                    (status, event, terminate, early, last.to_bits())
                };
                if state == State::StepComplete && kind == Kind::CoSimulation && id != "SegwayController" {
                    // A step that can only be computed in part (as `in_state` makes for Step Mode after
                    // fmi3Discard), on a fresh pair: both discard it alike, and say where it ended.
                    let (quiet, logged) = (Fmu3::with_logging(id, kind, false), Fmu3::with_logging(id, kind, true));
                    let h = discarding(&quiet);
                    assert_eq!(discarding(&logged), h);
                    for fmu in [&quiet, &logged] {
                        fmu.initialize();
                    }
                    let (a, b) = (step(&quiet, 0.0, h), step(&logged, 0.0, h));
                    assert_eq!((a.0, a.2), (DISCARD, false), "{}", what("a discarded step"));
                    assert_eq!(a, b, "{}", what("a discarded step"));
                    assert_eq!(readable(&quiet), readable(&logged), "{}", what("a discarded step"));
                }
                let t = f64::from_bits(get(&quiet, &[reference(id, "time")]).1[0]);
                for (call, from, h) in [("a step", t, 1e-3), ("the next step", t + 1e-3, 1e-3), ("a step from the wrong time", t + 0.5, 1e-3), ("a step after it", t + 2e-3, 1e-3)] {
                    assert_eq!(step(&quiet, from, h), step(&logged, from, h), "{}", what(call));
                    assert_eq!(readable(&quiet), readable(&logged), "{}", what(call));
                    compared += 1;
                }
            }
        }
    }
    assert!(compared > 50, "{compared}");
}

/// The cells of the matrix whose answer depends on the arguments, for every model: in Model Exchange a discrete
/// input set in Continuous-Time Mode (its value in force: fmi3OK; a new value: fmi3Warning, kept fixed until the
/// event fmi3CompletedIntegratorStep asks for; both fmpy's leniencies, docs/fmi3.md), a
/// continuous-time state set in Event Mode (reinit = false: fmi3OK; reinit = true: fmi3Error), an integrator step
/// completed at and past the stop time; in Co-Simulation a step that cannot be computed (fmi3Discard, still in Step Mode).
#[test]
fn the_argument_dependent_cells_answer_as_the_standard_says() {
    let mut checked = 0;
    for model in MODELS {
        let id = model.identifier;
        let description = (model.description3)();
        let lines: Vec<&str> = description.lines().collect();
        let named = |attribute: &str, tag: &str| -> Vec<(String, bool)> {
            lines
                .iter()
                .filter(|l| l.trim_start().starts_with(tag) && l.contains(attribute))
                .map(|l| (l[l.find("name=\"").unwrap() + 6..].split('"').next().unwrap().to_string(), l.contains("reinit=\"true\"")))
                .collect()
        };
        for (input, _) in named("causality=\"input\"", "<Boolean ") {
            let fmu = Fmu3::in_state(id, Kind::ModelExchange, State::ContinuousTimeMode);
            let vr = reference(id, &input);
            let mut now = false;
            fmu.ok(unsafe { fmi3GetBoolean(fmu.instance, &vr, 1, &mut now, 1) }, &input);
            let (same, other) = (now as u8, !now as u8);
            assert_eq!(unsafe { fmi3SetBoolean(fmu.instance, &vr, 1, &same, 1) }, OK, "{id} {input}");
            assert_eq!(unsafe { fmi3SetBoolean(fmu.instance, &vr, 1, &other, 1) }, WARNING, "{id} {input}");
            let mut read = !now;
            fmu.ok(unsafe { fmi3GetBoolean(fmu.instance, &vr, 1, &mut read, 1) }, &input);
            assert_eq!(read, now, "{id} {input}: fixed until the event");
            let (mut event, mut terminate) = (false, true);
            fmu.ok(unsafe { fmi3CompletedIntegratorStep(fmu.instance, 1, &mut event, &mut terminate) }, "completed");
            assert!(event && !terminate, "{id} {input}: the event is asked for");
            checked += 1;
        }
        let states: Vec<(String, bool)> = description
            .lines()
            .filter(|l| l.trim_start().starts_with("<Float64 ") && l.contains("derivative=\""))
            .map(|l| {
                let of: u32 = l[l.find("derivative=\"").unwrap() + 12..].split('"').next().unwrap().parse().unwrap();
                let state = lines.iter().find(|s| s.contains(&format!("valueReference=\"{of}\""))).unwrap();
                (state[state.find("name=\"").unwrap() + 6..].split('"').next().unwrap().to_string(), state.contains("reinit=\"true\""))
            })
            .collect();
        for (state, reinit) in states {
            let fmu = Fmu3::in_state(id, Kind::ModelExchange, State::EventMode);
            let want = if reinit { ERROR } else { OK };
            assert_eq!(fmu.set_float64(&state, 0.1), want, "{id}: {state} in Event Mode, reinit = {reinit}");
            checked += 1;
        }
        let fmu = Fmu3::new(id, Kind::ModelExchange);
        fmu.ok(unsafe { fmi3EnterInitializationMode(fmu.instance, 0, 0.0, 0.0, 1, 2.0) }, "enter");
        fmu.ok(unsafe { fmi3ExitInitializationMode(fmu.instance) }, "exit");
        let mut b = [false; 5];
        let mut next = 0.0;
        let [a, c, d, e, g] = &mut b;
        fmu.ok(unsafe { fmi3UpdateDiscreteStates(fmu.instance, a, c, d, e, g, &mut next) }, "update");
        fmu.ok(unsafe { fmi3EnterContinuousTimeMode(fmu.instance) }, "continuous-time mode");
        assert_eq!(unsafe { fmi3SetTime(fmu.instance, 2.0) }, OK, "{id}");
        let (mut enter, mut terminate) = (true, true);
        assert_eq!(unsafe { fmi3CompletedIntegratorStep(fmu.instance, 1, &mut enter, &mut terminate) }, OK, "{id}");
        assert_eq!(unsafe { fmi3SetTime(fmu.instance, 2.5) }, OK, "{id}: a solver's look-ahead");
        fmu.refused(|| unsafe { fmi3CompletedIntegratorStep(fmu.instance, 1, &mut enter, &mut terminate) }, ERROR, &["fmi3CompletedIntegratorStep"]);
        checked += 1;
        if id != "SegwayController" {
            let fmu = Fmu3::new(id, Kind::CoSimulation);
            let h = discarding(&fmu);
            fmu.initialize();
            fmu.refused(|| fmu.step(0.0, h), DISCARD, &["fmi3DoStep"]);
            assert_eq!((fmu.time(), fmu.step(0.0, h / 1e3)), (0.0, OK), "{id}: still in Step Mode, at t = 0");
            checked += 1;
        }
    }
    assert!(checked >= 10, "{checked}");
}

impl Fmu3 {
    /// fmi3SetFloat64 of the variable `name`: its status.
    fn set_float64(&self, name: &str, value: f64) -> fmi3Status {
        let vr = reference(self.identifier, name);
        unsafe { fmi3SetFloat64(self.instance, &vr, 1, &value, 1) }
    }
}
