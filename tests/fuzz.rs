//! A fuzzer of the C ABI in process (proptest): random call sequences with random arguments, for every model:
//! non-finite and negative reals, unknown value references, NULL arrays with and without a length, NULL out
//! pointers, random bytes as serialized states (and serialized states with one byte changed), strings that are
//! not UTF-8, status kinds outside the enumeration, steps of any size from any time. Every call must return one of
//! the standard's statuses and never fmi2Fatal (which the layer returns only for a panic it caught), no panic may
//! escape (it would abort the test binary), and every call that did not succeed must say why in the log.
//!
//! `SEGWAY_FUZZ_CASES` sets the number of sequences (default 1500); the count that ran is printed.
#![allow(clippy::missing_safety_doc)]

mod common;

use std::ffi::CString;
use std::ptr::{null, null_mut};
use std::sync::atomic::{AtomicUsize, Ordering};

use common::*;
use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use segway_fmu::fmi2::exports::*;
use segway_fmu::fmus::MODELS;

/// A real from the interesting corners as often as from the ordinary range.
fn real() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(0.0),
        Just(-0.0),
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(f64::MAX),
        Just(-f64::MAX),
        Just(f64::MIN_POSITIVE),
        Just(1e-300),
        Just(1e300),
        -10.0..10.0f64,
        -1e6..1e6f64,
    ]
}

/// A value reference: mostly valid ones (the tables have up to ~40 rows), some far outside.
fn vr() -> impl Strategy<Value = u32> {
    prop_oneof![4 => 0..48u32, 1 => Just(u32::MAX), 1 => any::<u32>()]
}

/// An array argument: `Some(values)` passed as a pointer and its length, or `None` with a length (NULL, n).
fn array<T: std::fmt::Debug + Clone>(element: impl Strategy<Value = T>) -> impl Strategy<Value = Option<Vec<T>>> {
    prop_oneof![6 => prop::collection::vec(element, 0..5).prop_map(Some), 1 => Just(None)]
}

#[derive(Clone, Debug)]
enum Op {
    /// fmi2Reset, then a sane fmi2SetupExperiment, fmi2EnterInitializationMode, fmi2ExitInitializationMode, so that
    /// sequences get back into stepping as often as random calls throw them out of it.
    Initialize,
    SetDebugLogging(bool, Option<Vec<Vec<u8>>>),
    SetupExperiment(bool, f64, f64, bool, f64),
    EnterInitializationMode,
    ExitInitializationMode,
    Terminate,
    Reset,
    GetReal(Option<Vec<u32>>),
    GetInteger(Option<Vec<u32>>),
    GetBoolean(Option<Vec<u32>>),
    GetString(Option<Vec<u32>>),
    SetReal(Option<Vec<(u32, f64)>>),
    SetInteger(Option<Vec<(u32, i32)>>),
    SetBoolean(Option<Vec<(u32, i32)>>),
    SetString(Option<Vec<(u32, Vec<u8>)>>),
    GetFmuState,
    /// Restore the k-th state kept so far (NULL when there is none).
    SetFmuState(usize),
    FreeFmuState(usize),
    /// Serialize the k-th kept state, then deserialize it with byte `at` xor `flip` (nothing changed for 0).
    RoundTrip(usize, usize, u8),
    DeSerializeBytes(Vec<u8>),
    DirectionalDerivative(Option<Vec<u32>>, Option<Vec<(u32, f64)>>),
    SetRealInputDerivatives(Option<Vec<(u32, i32, f64)>>),
    GetRealOutputDerivatives(Option<Vec<(u32, i32)>>),
    /// A step from the instance's time plus `drift` (0 most often), of size `h`.
    DoStep(f64, f64),
    CancelStep,
    Status(u8, i32, bool),
}

fn op() -> impl Strategy<Value = Op> {
    let bytes = prop::collection::vec(any::<u8>(), 0..12);
    let categories = prop_oneof![
        Just(b"logEvents".to_vec()),
        Just(b"logAll".to_vec()),
        Just(b"logStatusError".to_vec()),
        bytes.clone(),
    ];
    prop_oneof![
        6 => Just(Op::Initialize),
        1 => (any::<bool>(), array(categories)).prop_map(|(on, c)| Op::SetDebugLogging(on, c)),
        3 => (any::<bool>(), real(), real(), any::<bool>(), real()).prop_map(|(a, b, c, d, e)| Op::SetupExperiment(a, b, c, d, e)),
        4 => Just(Op::EnterInitializationMode),
        4 => Just(Op::ExitInitializationMode),
        1 => Just(Op::Terminate),
        1 => Just(Op::Reset),
        3 => array(vr()).prop_map(Op::GetReal),
        1 => array(vr()).prop_map(Op::GetInteger),
        1 => array(vr()).prop_map(Op::GetBoolean),
        1 => array(vr()).prop_map(Op::GetString),
        5 => array((vr(), real())).prop_map(Op::SetReal),
        2 => array((vr(), any::<i32>())).prop_map(Op::SetInteger),
        2 => array((vr(), any::<i32>())).prop_map(Op::SetBoolean),
        1 => array((vr(), bytes.clone())).prop_map(Op::SetString),
        2 => Just(Op::GetFmuState),
        2 => (0..4usize).prop_map(Op::SetFmuState),
        1 => (0..4usize).prop_map(Op::FreeFmuState),
        2 => (0..4usize, any::<usize>(), any::<u8>()).prop_map(|(k, at, flip)| Op::RoundTrip(k, at, flip)),
        1 => prop::collection::vec(any::<u8>(), 0..300).prop_map(Op::DeSerializeBytes),
        2 => (array(vr()), array((vr(), real()))).prop_map(|(u, k)| Op::DirectionalDerivative(u, k)),
        2 => array((vr(), -1..4i32, real())).prop_map(Op::SetRealInputDerivatives),
        2 => array((vr(), -1..4i32)).prop_map(Op::GetRealOutputDerivatives),
        24 => (prop_oneof![6 => Just(0.0), 1 => real()], prop_oneof![4 => 1e-4..0.5f64, 1 => real()]).prop_map(|(d, h)| Op::DoStep(d, h)),
        1 => Just(Op::CancelStep),
        2 => (0..5u8, -1..5i32, any::<bool>()).prop_map(|(f, k, null)| Op::Status(f, k, null)),
    ]
}

/// The pointer and length of an optional array: NULL with a length of 3 for `None`.
fn raw<T>(values: &Option<Vec<T>>) -> (*const T, usize) {
    match values {
        Some(v) => (if v.is_empty() { null() } else { v.as_ptr() }, v.len()),
        None => (null(), 3),
    }
}

fn split<A: Clone, B: Clone>(pairs: &Option<Vec<(A, B)>>) -> (Option<Vec<A>>, Option<Vec<B>>) {
    match pairs {
        Some(p) => (Some(p.iter().map(|x| x.0.clone()).collect()), Some(p.iter().map(|x| x.1.clone()).collect())),
        None => (None, None),
    }
}

/// One instance of a model under a random sequence, with the FMU states it handed out (and the time the instance
/// had when each was taken, which a restore brings back).
struct Run {
    slave: Slave,
    states: Vec<(fmi2FMUstate, f64)>,
    /// The instance's time as a master would track it.
    time: f64,
    /// Whether logging was switched by the sequence (then a failed call need not be reported).
    logging_changed: bool,
}

impl Run {
    unsafe fn apply(&mut self, op: &Op) -> fmi2Status {
        let c = self.slave.c;
        match op {
            Op::Initialize => {
                let mut status = fmi2Reset(c);
                if status == OK {
                    status = fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0);
                }
                for next in [fmi2EnterInitializationMode, fmi2ExitInitializationMode] {
                    if status == OK {
                        status = next(c);
                    }
                }
                if status == OK {
                    self.time = 0.0;
                }
                status
            }
            Op::SetDebugLogging(on, categories) => {
                self.logging_changed = true;
                let owned: Option<Vec<CString>> = categories
                    .as_ref()
                    .map(|c| c.iter().map(|b| CString::new(b.iter().map(|&x| x.max(1)).collect::<Vec<_>>()).unwrap()).collect());
                let pointers: Option<Vec<fmi2String>> = owned.as_ref().map(|o| o.iter().map(|s| s.as_ptr()).collect());
                let (p, n) = raw(&pointers);
                fmi2SetDebugLogging(c, *on as fmi2Boolean, n, p)
            }
            Op::SetupExperiment(td, tol, start, sd, stop) => {
                let status = fmi2SetupExperiment(c, *td as fmi2Boolean, *tol, *start, *sd as fmi2Boolean, *stop);
                if status == OK {
                    self.time = *start;
                }
                status
            }
            Op::EnterInitializationMode => fmi2EnterInitializationMode(c),
            Op::ExitInitializationMode => fmi2ExitInitializationMode(c),
            Op::Terminate => fmi2Terminate(c),
            Op::Reset => {
                let status = fmi2Reset(c);
                self.time = 0.0;
                status
            }
            Op::GetReal(vr) => {
                let (p, n) = raw(vr);
                let mut out = vec![0.0; n];
                fmi2GetReal(c, p, n, if vr.is_some() { out.as_mut_ptr() } else { null_mut() })
            }
            Op::GetInteger(vr) => {
                let (p, n) = raw(vr);
                let mut out = vec![0; n];
                fmi2GetInteger(c, p, n, out.as_mut_ptr())
            }
            Op::GetBoolean(vr) => {
                let (p, n) = raw(vr);
                let mut out = vec![0; n];
                fmi2GetBoolean(c, p, n, out.as_mut_ptr())
            }
            Op::GetString(vr) => {
                let (p, n) = raw(vr);
                let mut out = vec![null(); n];
                fmi2GetString(c, p, n, out.as_mut_ptr())
            }
            Op::SetReal(pairs) => {
                let (vr, values) = split(pairs);
                let ((p, n), (v, _)) = (raw(&vr), raw(&values));
                fmi2SetReal(c, p, n, v)
            }
            Op::SetInteger(pairs) => {
                let (vr, values) = split(pairs);
                let ((p, n), (v, _)) = (raw(&vr), raw(&values));
                fmi2SetInteger(c, p, n, v)
            }
            Op::SetBoolean(pairs) => {
                let (vr, values) = split(pairs);
                let ((p, n), (v, _)) = (raw(&vr), raw(&values));
                fmi2SetBoolean(c, p, n, v)
            }
            Op::SetString(pairs) => {
                let (vr, texts) = split(pairs);
                let owned: Option<Vec<CString>> =
                    texts.map(|t| t.into_iter().map(|b| CString::new(b.iter().map(|&x| x.max(1)).collect::<Vec<_>>()).unwrap()).collect());
                let pointers: Option<Vec<fmi2String>> = owned.as_ref().map(|o| o.iter().map(|s| s.as_ptr()).collect());
                let ((p, n), (v, _)) = (raw(&vr), raw(&pointers));
                fmi2SetString(c, p, n, v)
            }
            Op::GetFmuState => {
                let mut state = null_mut();
                let status = fmi2GetFMUstate(c, &mut state);
                if !state.is_null() {
                    self.states.push((state, self.time));
                }
                status
            }
            Op::SetFmuState(k) => {
                let (state, time) = self.states.get(*k).copied().unwrap_or((null_mut(), self.time));
                let status = fmi2SetFMUstate(c, state);
                if status == OK {
                    self.time = time;
                }
                status
            }
            Op::FreeFmuState(k) => {
                if *k < self.states.len() {
                    let (mut state, _) = self.states.remove(*k);
                    fmi2FreeFMUstate(c, &mut state)
                } else {
                    fmi2FreeFMUstate(c, &mut null_mut())
                }
            }
            Op::RoundTrip(k, at, flip) => {
                let (state, time) = self.states.get(*k).copied().unwrap_or((null_mut(), self.time));
                let mut size = 0;
                let status = fmi2SerializedFMUstateSize(c, state, &mut size);
                if status != OK {
                    return status;
                }
                let mut bytes = vec![0u8; size];
                let status = fmi2SerializeFMUstate(c, state, bytes.as_mut_ptr() as *mut fmi2Byte, size);
                if status != OK {
                    return status;
                }
                if !bytes.is_empty() {
                    let i = at % bytes.len();
                    bytes[i] ^= flip;
                }
                self.deserialize(&bytes, time)
            }
            Op::DeSerializeBytes(bytes) => self.deserialize(bytes, self.time),
            Op::DirectionalDerivative(unknowns, knowns) => {
                let (k, seed) = split(knowns);
                let ((u, nu), (kp, nk), (sp, _)) = (raw(unknowns), raw(&k), raw(&seed));
                let mut out = vec![0.0; nu];
                fmi2GetDirectionalDerivative(c, u, nu, kp, nk, sp, if unknowns.is_some() { out.as_mut_ptr() } else { null_mut() })
            }
            Op::SetRealInputDerivatives(triples) => {
                let (vr, rest) = split(&triples.as_ref().map(|t| t.iter().map(|&(a, b, c)| (a, (b, c))).collect::<Vec<_>>()));
                let (orders, values) = split(&rest);
                let ((p, n), (o, _), (v, _)) = (raw(&vr), raw(&orders), raw(&values));
                fmi2SetRealInputDerivatives(c, p, n, o, v)
            }
            Op::GetRealOutputDerivatives(pairs) => {
                let (vr, orders) = split(pairs);
                let ((p, n), (o, _)) = (raw(&vr), raw(&orders));
                let mut out = vec![0.0; n];
                fmi2GetRealOutputDerivatives(c, p, n, o, out.as_mut_ptr())
            }
            Op::DoStep(drift, h) => {
                let t = self.time + drift;
                let status = fmi2DoStep(c, t, *h, 0);
                if status == OK {
                    self.time = t + h;
                }
                status
            }
            Op::CancelStep => fmi2CancelStep(c),
            Op::Status(function, kind, null_value) => match (function, null_value) {
                (0, false) => fmi2GetStatus(c, *kind, &mut 0),
                (1, false) => fmi2GetRealStatus(c, *kind, &mut 0.0),
                (2, false) => fmi2GetIntegerStatus(c, *kind, &mut 0),
                (3, false) => fmi2GetBooleanStatus(c, *kind, &mut 0),
                (_, false) => fmi2GetStringStatus(c, *kind, &mut null()),
                (0, true) => fmi2GetStatus(c, *kind, null_mut()),
                (1, true) => fmi2GetRealStatus(c, *kind, null_mut()),
                (2, true) => fmi2GetIntegerStatus(c, *kind, null_mut()),
                (3, true) => fmi2GetBooleanStatus(c, *kind, null_mut()),
                (_, true) => fmi2GetStringStatus(c, *kind, null_mut()),
            },
        }
    }

    unsafe fn deserialize(&mut self, bytes: &[u8], time: f64) -> fmi2Status {
        let mut state = null_mut();
        let p = if bytes.is_empty() { null() } else { bytes.as_ptr() as *const fmi2Byte };
        let status = fmi2DeSerializeFMUstate(self.slave.c, p, bytes.len(), &mut state);
        if !state.is_null() {
            self.states.push((state, time));
        }
        status
    }
}

impl Drop for Run {
    fn drop(&mut self) {
        for (mut state, _) in self.states.drain(..) {
            unsafe { fmi2FreeFMUstate(self.slave.c, &mut state) };
        }
    }
}

static SEQUENCES: AtomicUsize = AtomicUsize::new(0);
static CALLS: AtomicUsize = AtomicUsize::new(0);
/// Steps taken and states restored, to show the sequences get past initialization.
static STEPS: AtomicUsize = AtomicUsize::new(0);
static RESTORES: AtomicUsize = AtomicUsize::new(0);

fn check_sequence(model: usize, ops: &[Op]) -> Result<(), TestCaseError> {
    let identifier = MODELS[model].identifier;
    let mut run = Run { slave: Slave::new(identifier), states: Vec::new(), time: 0.0, logging_changed: false };
    for (i, op) in ops.iter().enumerate() {
        run.slave.log.take();
        let status = unsafe { run.apply(op) };
        CALLS.fetch_add(1, Ordering::Relaxed);
        match (op, status) {
            (Op::DoStep(..), OK | DISCARD) => STEPS.fetch_add(1, Ordering::Relaxed),
            (Op::SetFmuState(_), OK) => RESTORES.fetch_add(1, Ordering::Relaxed),
            _ => 0,
        };
        prop_assert!(
            [OK, WARNING, DISCARD, ERROR].contains(&status),
            "{identifier}, call {i} {op:?}: status {} ({status}); log {:#?}",
            status_name(status),
            run.slave.log.messages()
        );
        // Logging is off: an error is always reported; a warning or a discard only where the master enabled
        // its category (FMI 2.0, 2.1.5: the logger "should only be called for log categories that were enabled").
        let said = run.slave.log.messages().iter().any(|m| m.status == status && !m.text.is_empty());
        if status == ERROR {
            prop_assert!(said, "{identifier}, call {i} {op:?}: fmi2Error without a message");
        } else if status != OK && !run.logging_changed {
            prop_assert!(!said, "{identifier}, call {i} {op:?}: {} logged with logging off", status_name(status));
        }
    }
    SEQUENCES.fetch_add(1, Ordering::Relaxed);
    Ok(())
}

#[test]
fn random_call_sequences_never_crash_and_always_answer_a_standard_status() {
    let cases = std::env::var("SEGWAY_FUZZ_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(1500);
    let mut runner = TestRunner::new(Config { cases, failure_persistence: None, ..Config::default() });
    let strategy = (0..MODELS.len(), prop::collection::vec(op(), 1..40));
    runner.run(&strategy, |(model, ops)| check_sequence(model, &ops)).unwrap();
    println!(
        "fuzzed {} call sequences ({} calls, {} steps taken, {} states restored) over {} models without a crash, an \
         escaped panic or a non-standard status",
        SEQUENCES.load(Ordering::Relaxed),
        CALLS.load(Ordering::Relaxed),
        STEPS.load(Ordering::Relaxed),
        RESTORES.load(Ordering::Relaxed),
        MODELS.len()
    );
    assert!(SEQUENCES.load(Ordering::Relaxed) >= cases as usize);
}
