//! A fuzzer of the C ABI in process (proptest): random call sequences with random arguments, for every model, as
//! Co-Simulation and as Model Exchange instances (the calls of both interfaces on each):
//! non-finite and negative reals, unknown value references, NULL arrays with and without a length, NULL out
//! pointers, random bytes as serialized states (serialized states with one byte changed, and with one field of the
//! payload altered and the checksum made right again, as a tool that edits states does), strings that are
//! not UTF-8, status kinds outside the enumeration, steps of any size from any time. Every call must return one of
//! the standard's statuses and never fmi2Fatal (which the layer returns only for a panic it caught), no panic may
//! escape (it would abort the test binary), every call that did not succeed must say why in the log, and no
//! accepted altered state may answer fmi2OK with a non-finite output. The calls, their execution and these checks
//! are shared with the libFuzzer target `calls` (tests/harness/calls.rs); the strategies here are proptest's.
//!
//! `SEGWAY_FUZZ_CASES` sets the number of sequences (default 1500); the count that ran is printed.
#![allow(clippy::missing_safety_doc)]

mod harness;

use std::sync::atomic::Ordering;

use harness::calls::*;
use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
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
        4 => (0..4usize, any::<usize>(), any::<u8>(), any::<u64>()).prop_map(|(k, f, w, raw)| Op::AlterRoundTrip(k, f, w, raw)),
        1 => prop::collection::vec(any::<u8>(), 0..300).prop_map(Op::DeSerializeBytes),
        2 => (array(vr()), array((vr(), real()))).prop_map(|(u, k)| Op::DirectionalDerivative(u, k)),
        2 => array((vr(), -1..4i32, real())).prop_map(Op::SetRealInputDerivatives),
        2 => array((vr(), -1..4i32)).prop_map(Op::GetRealOutputDerivatives),
        24 => (prop_oneof![6 => Just(0.0), 1 => real()], prop_oneof![4 => 1e-4..0.5f64, 1 => real()]).prop_map(|(d, h)| Op::DoStep(d, h)),
        1 => Just(Op::CancelStep),
        2 => (0..5u8, -1..5i32, any::<bool>()).prop_map(|(f, k, null)| Op::Status(f, k, null)),
        // Model Exchange: on a Co-Simulation instance each is refused naming it.
        1 => Just(Op::EnterEventMode),
        2 => any::<bool>().prop_map(Op::NewDiscreteStates),
        2 => Just(Op::EnterContinuousTimeMode),
        1 => (any::<bool>(), any::<bool>()).prop_map(|(p, null)| Op::CompletedIntegratorStep(p, null)),
        2 => prop_oneof![4 => 0.0..0.1f64, 1 => real()].prop_map(Op::SetTime),
        2 => array(real()).prop_map(Op::SetContinuousStates),
        3 => (vector(), prop_oneof![1 => Just(None), 4 => (0..6usize).prop_map(Some)]).prop_map(|(v, n)| Op::GetVector(v, n)),
        12 => prop_oneof![6 => 1e-4..0.05f64, 1 => real()].prop_map(Op::Integrate),
    ]
}

fn vector() -> impl Strategy<Value = Vector> {
    prop_oneof![
        Just(Vector::ContinuousStates),
        Just(Vector::Derivatives),
        Just(Vector::EventIndicators),
        Just(Vector::Nominals)
    ]
}

#[test]
fn random_call_sequences_never_crash_and_always_answer_a_standard_status() {
    let cases = std::env::var("SEGWAY_FUZZ_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(1500);
    let mut runner = TestRunner::new(Config { cases, failure_persistence: None, ..Config::default() });
    let strategy = (0..MODELS.len(), any::<bool>(), prop::collection::vec(op(), 1..40));
    runner
        .run(&strategy, |(model, model_exchange, ops)| check_sequence(model, model_exchange, &ops).map_err(TestCaseError::fail))
        .unwrap();
    println!(
        "fuzzed {} call sequences ({} calls, {} steps taken, {} states restored, {} altered states refused and {} \
         accepted) over {} models without a crash, an escaped panic, a non-standard status or an accepted altered \
         state that answered fmi2OK with a non-finite output",
        SEQUENCES.load(Ordering::Relaxed),
        CALLS.load(Ordering::Relaxed),
        STEPS.load(Ordering::Relaxed),
        RESTORES.load(Ordering::Relaxed),
        ALTERED[0].load(Ordering::Relaxed),
        ALTERED[1].load(Ordering::Relaxed),
        MODELS.len()
    );
    assert!(SEQUENCES.load(Ordering::Relaxed) >= cases as usize);
}
