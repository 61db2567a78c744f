//! A fuzzer of the FMI 3.0 C ABI in process (proptest): random call sequences with random arguments, for every
//! model, as Co-Simulation (with and without Event Mode) and Model Exchange instances, the functions of every
//! interface on each: non-finite and huge reals, unknown value references (the table's, the independent
//! variable's, the event indicators', beyond), NULL out pointers, wrong vector lengths, enumeration values out of
//! range and beyond Int32, Boolean bytes other than 0 and 1, serialized states with one byte changed, steps of
//! any size from any time. Every call must answer fmi3OK, fmi3Warning, fmi3Discard or fmi3Error, never fmi3Fatal
//! (which the layer returns only for a panic it caught); no panic may escape (it would abort the test binary);
//! every call that did not succeed must say why in the log, under its own name; the time an instance reports is
//! always finite.
//!
//! `SEGWAY_FUZZ_CASES` sets the number of sequences (default 600); the count that ran is printed.

use std::ffi::{c_char, c_void, CStr, CString};
use std::ptr::{null, null_mut};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use segway_fmu::fmi3::exports::*;
use segway_fmu::fmus::MODELS;

type Log = Mutex<Vec<(fmi3Status, String)>>;

unsafe extern "C" fn collect(env: fmi3InstanceEnvironment, status: fmi3Status, _: fmi3String, message: fmi3String) {
    let log = &*(env as *const Log);
    log.lock().unwrap().push((status, CStr::from_ptr(message as *const c_char).to_string_lossy().into_owned()));
}

#[derive(Clone, Debug)]
enum Op {
    SetFloat64(u32, f64),
    GetFloat64(u32, bool),
    SetInt64(u32, i64),
    GetInt64(u32),
    SetInt32(u32, i32),
    SetBoolean(u32, u8),
    GetBoolean(u32),
    EnterInitializationMode(bool, f64, f64, bool, f64),
    ExitInitializationMode,
    EnterEventMode,
    UpdateDiscreteStates(bool),
    EnterContinuousTimeMode,
    EnterStepMode,
    DoStep(f64, f64, bool),
    SetTime(f64),
    SetContinuousStates(Vec<f64>),
    GetDerivatives(usize),
    GetEventIndicators(usize),
    RoundTripState(Option<usize>),
    Directional(u32, u32, f64),
    Adjoint(u32, u32, f64),
    OutputDerivative(u32, i32),
    Dependencies(u32),
    CompletedIntegratorStep,
    Terminate,
    Reset,
    EnterConfigurationMode,
}

fn real() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(0.0),
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(-f64::INFINITY),
        Just(f64::MAX),
        Just(1e-300),
        Just(1e300),
        -10.0..10.0f64,
    ]
}

/// A value reference: mostly the table's and the two after it (time, an event indicator), sometimes anything.
fn reference() -> impl Strategy<Value = u32> {
    prop_oneof![8 => 0..60u32, 1 => any::<u32>()]
}

fn op() -> impl Strategy<Value = Op> {
    prop_oneof![
        (reference(), real()).prop_map(|(r, v)| Op::SetFloat64(r, v)),
        (reference(), any::<bool>()).prop_map(|(r, null)| Op::GetFloat64(r, null)),
        (reference(), prop_oneof![0..5i64, any::<i64>()]).prop_map(|(r, v)| Op::SetInt64(r, v)),
        reference().prop_map(Op::GetInt64),
        (reference(), -3..5i32).prop_map(|(r, v)| Op::SetInt32(r, v)),
        (reference(), any::<u8>()).prop_map(|(r, v)| Op::SetBoolean(r, v)),
        reference().prop_map(Op::GetBoolean),
        (any::<bool>(), real(), real(), any::<bool>(), real())
            .prop_map(|(a, b, c, d, e)| Op::EnterInitializationMode(a, b, c, d, e)),
        Just(Op::ExitInitializationMode),
        Just(Op::EnterEventMode),
        any::<bool>().prop_map(Op::UpdateDiscreteStates),
        Just(Op::EnterContinuousTimeMode),
        Just(Op::EnterStepMode),
        (prop_oneof![Just(0.0), real()], prop_oneof![Just(0.01), Just(0.5), real()], any::<bool>())
            .prop_map(|(dt, h, null)| Op::DoStep(dt, h, null)),
        real().prop_map(Op::SetTime),
        prop::collection::vec(real(), 0..6).prop_map(Op::SetContinuousStates),
        (0..6usize).prop_map(Op::GetDerivatives),
        (0..4usize).prop_map(Op::GetEventIndicators),
        prop::option::of(0..500usize).prop_map(Op::RoundTripState),
        (reference(), reference(), real()).prop_map(|(u, k, s)| Op::Directional(u, k, s)),
        (reference(), reference(), real()).prop_map(|(u, k, s)| Op::Adjoint(u, k, s)),
        (reference(), -1..4i32).prop_map(|(r, o)| Op::OutputDerivative(r, o)),
        reference().prop_map(Op::Dependencies),
        Just(Op::CompletedIntegratorStep),
        Just(Op::Terminate),
        Just(Op::Reset),
        Just(Op::EnterConfigurationMode),
    ]
}

static SEQUENCES: AtomicUsize = AtomicUsize::new(0);
static CALLS: AtomicUsize = AtomicUsize::new(0);
static STEPS: AtomicUsize = AtomicUsize::new(0);
static RESTORES: AtomicUsize = AtomicUsize::new(0);

/// The time of the instance, through the independent variable's value reference, when it can be read.
unsafe fn time_of(instance: fmi3Instance, time_vr: u32) -> Option<f64> {
    let mut t = f64::NAN;
    (fmi3GetFloat64(instance, &time_vr, 1, &mut t, 1) == 0).then_some(t)
}

unsafe fn run(i: fmi3Instance, op: &Op, time_vr: u32) -> (fmi3Status, &'static str) {
    let (mut b, mut f) = ([false; 6], [0.0f64; 8]);
    match op {
        Op::SetFloat64(r, v) => (fmi3SetFloat64(i, r, 1, v, 1), "fmi3SetFloat64"),
        Op::GetFloat64(r, null) => {
            let out = if *null { null_mut() } else { f.as_mut_ptr() };
            (fmi3GetFloat64(i, r, 1, out, 1), "fmi3GetFloat64")
        }
        Op::SetInt64(r, v) => (fmi3SetInt64(i, r, 1, v, 1), "fmi3SetInt64"),
        Op::GetInt64(r) => {
            let mut v = 0;
            (fmi3GetInt64(i, r, 1, &mut v, 1), "fmi3GetInt64")
        }
        Op::SetInt32(r, v) => (fmi3SetInt32(i, r, 1, v, 1), "fmi3SetInt32"),
        Op::SetBoolean(r, v) => (fmi3SetBoolean(i, r, 1, v, 1), "fmi3SetBoolean"),
        Op::GetBoolean(r) => (fmi3GetBoolean(i, r, 1, b.as_mut_ptr(), 1), "fmi3GetBoolean"),
        Op::EnterInitializationMode(td, tol, start, sd, stop) => {
            let start = if start.is_finite() { start.clamp(-5.0, 5.0) } else { *start };
            (fmi3EnterInitializationMode(i, *td as u8, *tol, start, *sd as u8, *stop), "fmi3EnterInitializationMode")
        }
        Op::ExitInitializationMode => (fmi3ExitInitializationMode(i), "fmi3ExitInitializationMode"),
        Op::EnterEventMode => (fmi3EnterEventMode(i), "fmi3EnterEventMode"),
        Op::UpdateDiscreteStates(null) => {
            let [a, c, d, e, g, _] = &mut b;
            let first: *mut bool = if *null { null_mut() } else { a };
            (fmi3UpdateDiscreteStates(i, first, c, d, e, g, &mut f[0]), "fmi3UpdateDiscreteStates")
        }
        Op::EnterContinuousTimeMode => (fmi3EnterContinuousTimeMode(i), "fmi3EnterContinuousTimeMode"),
        Op::EnterStepMode => (fmi3EnterStepMode(i), "fmi3EnterStepMode"),
        Op::DoStep(dt, h, null) => {
            STEPS.fetch_add(1, Ordering::Relaxed);
            let t = time_of(i, time_vr).unwrap_or(0.0) + dt;
            let [a, c, d, ..] = &mut b;
            let last: *mut f64 = if *null { null_mut() } else { &mut f[0] };
            (fmi3DoStep(i, t, *h, 0, a, c, d, last), "fmi3DoStep")
        }
        Op::SetTime(t) => (fmi3SetTime(i, *t), "fmi3SetTime"),
        Op::SetContinuousStates(x) => (fmi3SetContinuousStates(i, x.as_ptr(), x.len()), "fmi3SetContinuousStates"),
        Op::GetDerivatives(n) => (fmi3GetContinuousStateDerivatives(i, f.as_mut_ptr(), *n), "fmi3GetContinuousStateDerivatives"),
        Op::GetEventIndicators(n) => (fmi3GetEventIndicators(i, f.as_mut_ptr(), *n), "fmi3GetEventIndicators"),
        Op::RoundTripState(flip) => {
            let mut state: fmi3FMUState = null_mut();
            let status = fmi3GetFMUState(i, &mut state);
            if status != 0 {
                return (status, "fmi3GetFMUState");
            }
            let mut size = 0;
            let mut result = (fmi3SerializedFMUStateSize(i, state, &mut size), "fmi3SerializedFMUStateSize");
            if result.0 == 0 {
                let mut bytes = vec![0u8; size];
                result = (fmi3SerializeFMUState(i, state, bytes.as_mut_ptr(), size), "fmi3SerializeFMUState");
                if let (0, Some(at)) = (result.0, flip) {
                    bytes[at % size] ^= 0x5a;
                }
                if result.0 == 0 {
                    let mut restored: fmi3FMUState = null_mut();
                    result = (fmi3DeserializeFMUState(i, bytes.as_ptr(), size, &mut restored), "fmi3DeserializeFMUState");
                    if result.0 == 0 {
                        RESTORES.fetch_add(1, Ordering::Relaxed);
                        result = (fmi3SetFMUState(i, restored), "fmi3SetFMUState");
                    }
                    fmi3FreeFMUState(i, &mut restored);
                }
            }
            fmi3FreeFMUState(i, &mut state);
            result
        }
        Op::Directional(u, k, s) => {
            (fmi3GetDirectionalDerivative(i, u, 1, k, 1, s, 1, &mut f[0], 1), "fmi3GetDirectionalDerivative")
        }
        Op::Adjoint(u, k, s) => (fmi3GetAdjointDerivative(i, u, 1, k, 1, s, 1, &mut f[0], 1), "fmi3GetAdjointDerivative"),
        Op::OutputDerivative(r, o) => (fmi3GetOutputDerivatives(i, r, 1, o, &mut f[0], 1), "fmi3GetOutputDerivatives"),
        Op::Dependencies(r) => {
            let mut n = 0;
            let status = fmi3GetNumberOfVariableDependencies(i, *r, &mut n);
            if status != 0 {
                return (status, "fmi3GetNumberOfVariableDependencies");
            }
            let (mut e, mut v, mut e2, mut kinds) = (vec![0; n], vec![0; n], vec![0; n], vec![0; n]);
            let p = |v: &mut Vec<usize>| if v.is_empty() { null_mut() } else { v.as_mut_ptr() };
            let status = fmi3GetVariableDependencies(i, *r, p(&mut e), v.as_mut_ptr(), p(&mut e2), kinds.as_mut_ptr(), n);
            (status, "fmi3GetVariableDependencies")
        }
        Op::CompletedIntegratorStep => {
            let [a, c, ..] = &mut b;
            (fmi3CompletedIntegratorStep(i, 1, a, c), "fmi3CompletedIntegratorStep")
        }
        Op::Terminate => (fmi3Terminate(i), "fmi3Terminate"),
        Op::Reset => (fmi3Reset(i), "fmi3Reset"),
        Op::EnterConfigurationMode => (fmi3EnterConfigurationMode(i), "fmi3EnterConfigurationMode"),
    }
}

fn check_sequence(model: usize, kind: u8, ops: &[Op]) -> Result<(), String> {
    let entry = &MODELS[model];
    let token = CString::new(entry.instantiation_token()).unwrap();
    let log: Box<Log> = Box::default();
    let env = &*log as *const Log as *mut c_void;
    let description = (entry.description3)();
    let mark = "name=\"time\" valueReference=\"";
    let time = &description[description.find(mark).expect("the independent variable") + mark.len()..];
    let time_vr: u32 = time[..time.find('"').unwrap()].parse().unwrap();
    assert_eq!(time_vr as usize, description.matches("<Float64 ").count() + description.matches("<Int32 ").count()
        + description.matches("<Boolean ").count() + description.matches("<Enumeration ").count() - 1 - 2);
    let i = unsafe {
        match kind {
            0 | 1 => fmi3InstantiateCoSimulation(
                c"fuzz".as_ptr(), token.as_ptr(), null(), 0, 1, kind, 0, null(), 0, env, Some(collect), None,
            ),
            _ => fmi3InstantiateModelExchange(c"fuzz".as_ptr(), token.as_ptr(), null(), 0, 1, env, Some(collect)),
        }
    };
    if i.is_null() {
        return Err(format!("instantiation refused: {:?}", log.lock().unwrap()));
    }
    let mut outcome = Ok(());
    for op in ops {
        CALLS.fetch_add(1, Ordering::Relaxed);
        log.lock().unwrap().clear();
        let (status, name) = unsafe { run(i, op, time_vr) };
        if !(0..=3).contains(&status) {
            outcome = Err(format!("{name} ({op:?}) answered {status}: {:?}", log.lock().unwrap()));
            break;
        }
        if status != 0 {
            let said = log.lock().unwrap().iter().any(|(s, m)| *s == status && m.starts_with(&format!("{name}: ")));
            if !said {
                outcome = Err(format!("{name} ({op:?}) answered {status} without saying why: {:?}", log.lock().unwrap()));
                break;
            }
        }
        if let Some(t) = unsafe { time_of(i, time_vr) } {
            if !t.is_finite() {
                outcome = Err(format!("after {op:?} the time is {t}"));
                break;
            }
        }
    }
    unsafe { fmi3FreeInstance(i) };
    SEQUENCES.fetch_add(1, Ordering::Relaxed);
    outcome
}

#[test]
fn random_fmi3_call_sequences_never_crash_and_always_answer_a_standard_status() {
    let cases = std::env::var("SEGWAY_FUZZ_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(600);
    let mut runner = TestRunner::new(Config { cases, failure_persistence: None, ..Config::default() });
    let strategy = (0..MODELS.len(), 0..3u8, prop::collection::vec(op(), 1..40));
    runner.run(&strategy, |(model, kind, ops)| check_sequence(model, kind, &ops).map_err(TestCaseError::fail)).unwrap();
    println!(
        "fuzzed {} FMI 3.0 call sequences ({} calls, {} steps, {} states restored) over {} models and three kinds \
         of instance without a crash, an escaped panic, a non-standard status or an unexplained refusal",
        SEQUENCES.load(Ordering::Relaxed),
        CALLS.load(Ordering::Relaxed),
        STEPS.load(Ordering::Relaxed),
        RESTORES.load(Ordering::Relaxed),
        MODELS.len()
    );
    assert!(SEQUENCES.load(Ordering::Relaxed) >= cases as usize);
}
