//! The corpus replay of the coverage-guided fuzz targets: every input committed under fuzz/corpus/<target>/ goes
//! through the same harness function the libFuzzer target calls (tests/harness), here on stable Rust and without
//! libFuzzer, so that what the fuzzing campaigns found interesting is re-checked by every test run. The seeds of
//! the state deserializer (`seed-*`: real serialized states of every model in every phase) are written afresh by
//! scripts/fuzz.sh before each campaign; as this build makes them, they must be accepted.
//!
//! `cargo test --release --test fuzz_corpus -- --ignored` writes the seeds again (scripts/fuzz.sh --seeds).
#![allow(clippy::missing_safety_doc)]

mod common;
mod harness;

use std::fs;
use std::path::{Path, PathBuf};

use common::*;
use segway_fmu::core::State;
use segway_fmu::registry::MODELS;

fn corpus(target: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/corpus").join(target)
}

/// Every input of the target's corpus, with its file name.
fn inputs(target: &str) -> Vec<(String, Vec<u8>)> {
    let mut files: Vec<_> = fs::read_dir(corpus(target))
        .unwrap_or_else(|e| panic!("fuzz/corpus/{target}: {e}"))
        .map(|entry| entry.unwrap().path())
        .collect();
    files.sort();
    files.iter().map(|p| (p.file_name().unwrap().to_string_lossy().into_owned(), fs::read(p).unwrap())).collect()
}

/// Every input of the target's corpus through `harness`; (inputs, inputs accepted).
fn replay_counting(target: &str, harness: impl Fn(&[u8]) -> bool) -> (usize, usize) {
    let inputs = inputs(target);
    let mut accepted = 0;
    for (name, data) in &inputs {
        // The harness panics on a finding; name the input that found it.
        match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| harness(data))) {
            Ok(yes) => accepted += yes as usize,
            Err(panic) => panic!("fuzz/corpus/{target}/{name}: {:?}", panic.downcast_ref::<String>()),
        }
    }
    (inputs.len(), accepted)
}

fn replay(target: &str, harness: fn(&[u8])) -> usize {
    let (replayed, _) = replay_counting(target, |data| {
        harness(data);
        false
    });
    println!("replayed {replayed} inputs of fuzz/corpus/{target}");
    replayed
}

/// The inputs of fuzz/corpus/deserialize the deserializer accepted when the corpus was last grown on this state
/// format (version 4): a corpus whose states all went stale (another GUID, another format) falls below it.
const ACCEPTED_FLOOR: usize = 196;

#[test]
fn the_deserializer_corpus_replays_and_enough_of_it_is_accepted() {
    let (replayed, accepted) = replay_counting("deserialize", harness::deserialize_accepted);
    println!("replayed {replayed} inputs of fuzz/corpus/deserialize, {accepted} of them accepted");
    assert!(replayed >= seed_states().len());
    assert!(accepted >= ACCEPTED_FLOOR, "{accepted} of {replayed} inputs accepted, fewer than {ACCEPTED_FLOOR}");
}

/// The seeds scripts/fuzz.sh writes before each campaign must be the committed ones: a change of a model's
/// description changes its GUID, and every committed state would then be refused at its header (write them again
/// with `bash scripts/fuzz.sh --seeds`).
#[test]
fn the_seeds_of_the_deserializer_are_accepted_and_committed_as_this_build_makes_them() {
    let seeds = seed_states();
    for (name, head, frame) in &seeds {
        let guest = harness::guest_for(*head);
        let accepted = unsafe { harness::restore_and_step(&guest, frame) };
        assert_eq!(accepted, Ok(true), "{name}: {:#?}", guest.log.messages());
    }
    let committed: Vec<(String, Vec<u8>)> = inputs("deserialize").into_iter().filter(|(name, _)| name.starts_with("seed-")).collect();
    let made: Vec<(String, Vec<u8>)> = seeds.into_iter().map(|(name, head, frame)| (name, [vec![head], frame].concat())).collect();
    let names = |files: &[(String, Vec<u8>)]| files.iter().map(|f| f.0.clone()).collect::<Vec<_>>();
    assert_eq!(names(&committed), { let mut n = names(&made); n.sort(); n }, "the committed seeds are not those this build makes");
    for (name, bytes) in &made {
        let file = &committed.iter().find(|f| &f.0 == name).unwrap().1;
        assert!(file == bytes, "fuzz/corpus/deserialize/{name} is not the state this build makes: run scripts/fuzz.sh --seeds");
    }
}

#[test]
fn the_uri_corpus_replays() {
    assert!(replay("uri", harness::uri) >= SEED_URIS.len());
}

#[test]
fn the_call_sequence_corpus_replays() {
    assert!(replay("calls", harness::calls) >= MODELS.len());
}

/// What real masters send as the resource location, and what they should not.
const SEED_URIS: [&str; 9] = [
    "file:///models/plant/resources",
    "file:////models/plant/resources",
    "file:///models/plant/resources/",
    "file://localhost/models/plant/resources",
    "file:/models/plant/resources",
    "file:///C:/My%20Models/plant%E2%82%AC/resources",
    "http://example.org/resources",
    "file://server/share/resources",
    "file:///a%2",
];

/// Real serialized states: every model in every phase a state can be taken in.
fn seed_states() -> Vec<(String, u8, Vec<u8>)> {
    let mut out = Vec::new();
    for (m, entry) in MODELS.iter().enumerate() {
        let id = entry.identifier;
        for state in [State::Instantiated, State::InitializationMode, State::StepComplete, State::StepFailed, State::Terminated, State::Error] {
            if state == State::StepFailed && discarding(id).is_none() {
                continue; // the controller never computes a step only in part
            }
            let slave = Slave::in_state(id, state);
            if state == State::StepComplete {
                slave.step_to(0.0, 3.2, 0.1);
            }
            out.push((format!("seed-{id}-{}", state.name()), harness::RESEAL | m as u8, serialized(&slave)));
        }
        let sizes = ((entry.continuous_states)(), entry.event_indicators);
        for state in [State::Instantiated, State::InitializationMode, State::EventMode, State::ContinuousTimeMode, State::Terminated, State::Error] {
            let me = Slave::model_exchange_in_state(id, state);
            if state == State::ContinuousTimeMode {
                // Past the release at t_hold = 3 s, by Euler steps of 10 ms, events handled.
                for k in 0..320 {
                    let status = unsafe { harness::calls::integrate(me.c, sizes, k as f64 * 0.01, 0.01) };
                    assert_eq!(status, Ok(OK), "{id} (ME) at step {k}: {:#?}", me.log.messages());
                }
            }
            let head = harness::RESEAL | harness::MODEL_EXCHANGE | m as u8;
            out.push((format!("seed-{id}-me-{}", state.name()), head, serialized(&me)));
        }
    }
    out
}

/// What the campaigns found, regrown on this build's state format: a Segway whose mode-2 canonical coefficient
/// is 5.8e249 with no torque limit (once answered fmi2GetReal(torque) = -inf with fmi2OK), its state at the
/// last communication point before the step that overflows, which is now fmi2Discard.
fn found_states() -> Vec<(String, u8, Vec<u8>)> {
    let slave = Slave::new("Segway");
    assert_eq!(slave.set_reals(&[("canon_mode2_1", 5.8e249), ("torque_limit", 0.0)]), OK);
    slave.initialize(None);
    let mut t = 0.0;
    let mut state = serialized(&slave);
    while slave.step(t, 0.1) == OK {
        t += 0.1;
        state = serialized(&slave);
        assert!(t < 20.0, "the torque never overflowed");
    }
    let segway = MODELS.iter().position(|m| m.identifier == "Segway").unwrap() as u8;
    vec![("found-nonfinite-torque-output".into(), segway, state)]
}

#[test]
fn the_regrown_findings_are_committed_as_this_build_makes_them_and_step_without_a_non_finite_ok() {
    for (name, head, frame) in found_states() {
        let file = fs::read(corpus("deserialize").join(&name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(file == [vec![head], frame.clone()].concat(), "fuzz/corpus/deserialize/{name} is not the state this build makes");
        let guest = harness::guest_for(head);
        let accepted = unsafe { harness::restore_and_step(&guest, &frame) };
        assert_eq!(accepted, Ok(true), "{name}: {:#?}", guest.log.messages());
    }
}

#[test]
#[ignore = "writes the seed corpus: run by scripts/fuzz.sh --seeds"]
fn write_seeds() {
    for (name, head, frame) in seed_states().into_iter().chain(found_states()) {
        let mut data = vec![head];
        data.extend_from_slice(&frame);
        fs::write(corpus("deserialize").join(name), data).unwrap();
    }
    for (i, uri) in SEED_URIS.iter().enumerate() {
        fs::write(corpus("uri").join(format!("seed-{i}")), uri).unwrap();
    }
    // For the call sequences (harness::calls::check_sequence, which decodes as it runs): per model and interface
    // (byte 0), bytes that pick mostly legal calls (every first byte below 224) through initialization, steps
    // and restores; the fuzzer grows the rest from them.
    for pick in 0..2 * MODELS.len() {
        let identifier = MODELS[pick % MODELS.len()].identifier;
        let interface = if pick < MODELS.len() { "" } else { "-me" };
        let mut sequence = vec![pick as u8];
        sequence.extend((0..8 * harness::calls::MAX_CALLS).map(|k| ((k * 37 + pick * 11) % 224) as u8));
        fs::write(corpus("calls").join(format!("seed-{identifier}{interface}")), sequence).unwrap();
    }
}
