//! A fuzzer of the C ABI in process (proptest): random call sequences, for every model, as Co-Simulation and as
//! Model Exchange instances. The sequences come from the generator of tests/harness/calls.rs, which the
//! libFuzzer target `calls` runs on its own bytes: it keeps a model of the FMI 2.0 state machine and mostly makes
//! the calls legal where the instance is (steps, Euler steps with their events, sets near the start values,
//! reads, states kept, restored and serialized, terminations, resets), and one call in eight is any call with any
//! arguments: non-finite and negative reals, unknown value references, NULL arrays with and without a length,
//! NULL out pointers, random bytes as serialized states (with one byte changed, and with one field of the payload
//! altered and the checksum made right again, as a tool that edits states does), strings that are not UTF-8,
//! status kinds outside the enumeration, steps of any size from any time. Every call must return one of the
//! standard's statuses and never fmi2Fatal (which the layer returns only for a panic it caught), no panic may
//! escape (it would abort the test binary), every call that did not succeed must say why in the log, and every
//! value a getter answers with fmi2OK (fmi2GetReal, the derivatives, the vectors of Model Exchange) is finite.
//!
//! The test counts what was answered fmi2OK (steps, events, restores, serialized states read back, releases of
//! the rod, calls per phase of the state machine) and asserts a floor on each, given at the default case count
//! and scaled to the run's (`harness::scaled_floor`). `SEGWAY_FUZZ_CASES` sets the number of sequences (default
//! 1500); the counts are printed.
#![allow(clippy::missing_safety_doc)]

mod harness;

use std::sync::atomic::{AtomicUsize, Ordering};

use harness::calls::*;
use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use segway_fmu::registry::MODELS;

const DEFAULT_CASES: u32 = 1500;

fn count(counter: &AtomicUsize) -> usize {
    counter.load(Ordering::Relaxed)
}

#[test]
fn random_call_sequences_never_crash_and_always_answer_a_standard_status() {
    let cases = std::env::var("SEGWAY_FUZZ_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(DEFAULT_CASES);
    let mut runner = TestRunner::new(Config { cases, failure_persistence: None, ..Config::default() });
    // The bytes a call sequence is decoded from: enough for MAX_CALLS calls of a few bytes each.
    let strategy = prop::collection::vec(any::<u8>(), 1..8 * MAX_CALLS);
    runner.run(&strategy, |data| check_sequence(&data).map_err(TestCaseError::fail)).unwrap();
    assert!(count(&SEQUENCES) >= cases as usize);
    // The floors: about half the least of a dozen runs at the default case count (docs/dev/conformance.md quotes one run). A
    // discarded step needs parameters or inputs far from the ordinary ones: it comes from the one call in eight
    // that is any call, a few dozen times at most, and has no floor.
    let per_phase = [
        (Phase::Instantiated, 3500),
        (Phase::InitializationMode, 600),
        (Phase::StepComplete, 11_000),
        (Phase::StepFailed, 0),
        (Phase::EventMode, 1500),
        (Phase::ContinuousTimeMode, 9000),
        (Phase::Terminated, 1000),
        (Phase::Error, 2500),
        (Phase::Unknown, 400),
    ];
    harness::report_and_assert_floors(
        &format!("fuzzed {} call sequences ({} calls) over {} models", count(&SEQUENCES), count(&CALLS), MODELS.len()),
        (cases, DEFAULT_CASES),
        &[
            ("steps completed", &STEPS, 25_000),
            ("event iterations completed", &EVENTS, 250),
            ("states restored", &RESTORES, 1700),
            ("serialized states read back", &SERIALIZED, 400),
            ("releases of the rod", &RELEASES, 50),
            ("altered states refused", &ALTERED[0], 250),
            ("altered states accepted", &ALTERED[1], 200),
        ],
        per_phase.map(|(p, floor)| (format!("calls answered OK in {p:?}"), count(&OK_IN[p.index()]), floor)),
        (count(&LEGAL[0]), count(&LEGAL[1])),
    );
}
