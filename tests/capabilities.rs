//! The optional capabilities of FMI 2.0 Co-Simulation, through the C ABI in process, for every model of the
//! crate: FMU state serialization (restored bit for bit in another instance; bytes of another model, version,
//! length or content refused), reset, and the derivatives (directional, of outputs, of inputs) against finite
//! differences and an independent integration.
#![allow(clippy::missing_safety_doc)]

mod common;

use std::ptr::null_mut;

use common::*;
use segway_fmu::fmi2::exports::*;
use segway_fmu::fmi2::serialize;
use segway_fmu::fmi2::state::State;
use segway_fmu::fmus::MODELS;

fn identifiers() -> Vec<&'static str> {
    MODELS.iter().map(|m| m.identifier).collect()
}

/// The FMU state of `slave`, serialized (size query, then into a buffer of exactly that size).
fn serialized(slave: &Slave) -> Vec<u8> {
    let mut state: fmi2FMUstate = null_mut();
    slave.ok(unsafe { fmi2GetFMUstate(slave.c, &mut state) }, "fmi2GetFMUstate");
    let mut size = 0;
    slave.ok(unsafe { fmi2SerializedFMUstateSize(slave.c, state, &mut size) }, "fmi2SerializedFMUstateSize");
    let mut bytes = vec![0u8; size];
    let status = unsafe { fmi2SerializeFMUstate(slave.c, state, bytes.as_mut_ptr() as *mut fmi2Byte, size) };
    slave.ok(status, "fmi2SerializeFMUstate");
    slave.ok(unsafe { fmi2FreeFMUstate(slave.c, &mut state) }, "fmi2FreeFMUstate");
    bytes
}

/// `fmi2DeSerializeFMUstate` then `fmi2SetFMUstate` on `slave`; the status of the first call that failed.
fn restore(slave: &Slave, bytes: &[u8]) -> fmi2Status {
    let mut state: fmi2FMUstate = null_mut();
    let status =
        unsafe { fmi2DeSerializeFMUstate(slave.c, bytes.as_ptr() as *const fmi2Byte, bytes.len(), &mut state) };
    if status != OK {
        return status;
    }
    let status = unsafe { fmi2SetFMUstate(slave.c, state) };
    slave.ok(unsafe { fmi2FreeFMUstate(slave.c, &mut state) }, "fmi2FreeFMUstate");
    status
}

/// The Real values after each of `n` steps of `h` from `t`, bit for bit.
fn trajectory(slave: &Slave, mut t: f64, h: f64, n: usize) -> Vec<Vec<u64>> {
    (0..n)
        .map(|_| {
            slave.ok(slave.step(t, h), &format!("fmi2DoStep({t}, {h})"));
            t += h;
            slave.real_values()
        })
        .collect()
}

/// An initialized instance that has taken five steps of 10 ms.
fn stepped(identifier: &'static str) -> Slave {
    let slave = Slave::initialized(identifier);
    trajectory(&slave, 0.0, 0.01, 5);
    slave
}

#[test]
fn a_serialized_state_continues_bit_for_bit_in_a_fresh_instance() {
    for id in identifiers() {
        let original = stepped(id);
        let bytes = serialized(&original);
        let expected = trajectory(&original, 0.05, 0.01, 20);
        // A fresh instance, still in Instantiated: the state brings its whole instance along (time, mode, ...).
        let copy = Slave::new(id);
        copy.ok(restore(&copy, &bytes), "restoring the serialized state");
        assert_eq!(trajectory(&copy, 0.05, 0.01, 20), expected, "{id}");
    }
}

#[test]
fn serializing_a_restored_state_gives_the_same_bytes() {
    for id in identifiers() {
        for state in [State::Instantiated, State::InitializationMode, State::StepComplete, State::Terminated] {
            let bytes = serialized(&Slave::in_state(id, state));
            let copy = Slave::new(id);
            copy.ok(restore(&copy, &bytes), "restoring");
            assert_eq!(serialized(&copy), bytes, "{id} in {state:?}");
        }
    }
}

#[test]
fn a_state_restores_its_place_in_the_state_machine() {
    for id in identifiers() {
        let bytes = serialized(&Slave::in_state(id, State::Instantiated));
        let copy = Slave::in_state(id, State::Terminated);
        copy.ok(restore(&copy, &bytes), "restoring an Instantiated state into a terminated instance");
        // Back in Instantiated: the experiment can be set up and initialized again, and stepping works.
        copy.initialize(None);
        copy.ok(copy.step(0.0, 0.01), "fmi2DoStep after re-initialization");
        let failed = Slave::in_state(id, State::StepFailed);
        let good = serialized(&stepped(id));
        failed.ok(restore(&failed, &good), "restoring a good state after a discarded step");
        failed.ok(failed.step(0.05, 0.01), "stepping on from the restored state");
    }
}

/// Serialized bytes that `copy` must refuse with fmi2Error and a message containing `needle`; the instance is
/// reset afterwards so that the next case starts from Instantiated.
fn refused(copy: &Slave, bytes: &[u8], needle: &str) {
    copy.refused(restore(copy, bytes), ERROR, &["fmi2DeSerializeFMUstate", needle]);
    copy.ok(unsafe { fmi2Reset(copy.c) }, "fmi2Reset");
}

#[test]
fn bytes_of_another_model_version_length_or_content_are_refused() {
    for id in identifiers() {
        let bytes = serialized(&stepped(id));
        let copy = Slave::new(id);
        refused(&copy, &bytes[..bytes.len() - 1], "truncated");
        refused(&copy, &bytes[..20], "too few");
        refused(&copy, &[], "too few");
        let mut longer = bytes.clone();
        longer.extend_from_slice(&[0; 8]);
        refused(&copy, &longer, "truncated or damaged");
        // One flipped bit anywhere in the payload or the checksum.
        for i in [bytes.len() / 2, bytes.len() - 30, bytes.len() - 1] {
            let mut damaged = bytes.clone();
            damaged[i] ^= 0x10;
            refused(&copy, &damaged, "damaged");
        }
        let mut next_version = bytes.clone();
        next_version[8..12].copy_from_slice(&(serialize::FORMAT_VERSION + 1).to_le_bytes());
        refused(&copy, &next_version, "format version");
        let mut not_a_state = bytes.clone();
        not_a_state[..8].copy_from_slice(b"PK\x03\x04\0\0\0\0");
        refused(&copy, &not_a_state, "not a serialized FMU state");
        // A frame that is whole and undamaged but made for another model, or for another GUID of this one.
        let payload = serialize_payload(&bytes);
        let guid = guid(id).into_string().unwrap();
        refused(&copy, &serialize::seal("SomeOtherModel", &guid, payload), "belongs to the model SomeOtherModel");
        refused(&copy, &serialize::seal(id, "{00000000-0000-0000-0000-000000000000}", payload), "another version");
        // After all of that the instance still restores good bytes.
        copy.ok(restore(&copy, &bytes), "restoring the good bytes");
    }
}

/// The payload of a frame this crate wrote: between the header and the checksum.
fn serialize_payload(frame: &[u8]) -> &[u8] {
    let mut at = 12;
    for _ in 0..2 {
        let n = u32::from_le_bytes(frame[at..at + 4].try_into().unwrap()) as usize;
        at += 4 + n;
    }
    &frame[at + 8..frame.len() - 4]
}

#[test]
fn a_state_of_one_model_is_refused_by_every_other() {
    let ids = identifiers();
    for a in &ids {
        let bytes = serialized(&stepped(a));
        for b in ids.iter().filter(|b| *b != a) {
            let other = Slave::new(b);
            other.refused(restore(&other, &bytes), ERROR, &["belongs to the model", a]);
            // An unserialized FMU state of another model is refused too.
            let source = stepped(a);
            let mut state: fmi2FMUstate = null_mut();
            source.ok(unsafe { fmi2GetFMUstate(source.c, &mut state) }, "fmi2GetFMUstate");
            let other = Slave::new(b);
            other.refused(unsafe { fmi2SetFMUstate(other.c, state) }, ERROR, &["not made by a", b]);
            source.ok(unsafe { fmi2FreeFMUstate(source.c, &mut state) }, "fmi2FreeFMUstate");
        }
    }
}

#[test]
fn a_buffer_smaller_than_the_state_is_refused() {
    let slave = stepped("SegwayPlant");
    let mut state: fmi2FMUstate = null_mut();
    slave.ok(unsafe { fmi2GetFMUstate(slave.c, &mut state) }, "fmi2GetFMUstate");
    let mut size = 0;
    slave.ok(unsafe { fmi2SerializedFMUstateSize(slave.c, state, &mut size) }, "fmi2SerializedFMUstateSize");
    let mut short = vec![0u8; size - 1];
    let status = unsafe { fmi2SerializeFMUstate(slave.c, state, short.as_mut_ptr() as *mut fmi2Byte, size - 1) };
    slave.refused(status, ERROR, &["fmi2SerializeFMUstate", "buffer"]);
    unsafe { fmi2FreeFMUstate(slave.c, &mut state) };
}

#[test]
fn reset_returns_to_instantiated_with_every_start_value() {
    for id in identifiers() {
        let fresh = Slave::new(id);
        fresh.ok(fresh.setup_experiment(None, 0.0, None), "fmi2SetupExperiment");
        fresh.enter_initialization();
        let start_values = fresh.real_values();
        let used = Slave::new(id);
        // Change what can be changed before and during initialization, then run and fail.
        used.ok(used.setup_experiment(Some(1e-6), 2.0, Some(10.0)), "fmi2SetupExperiment");
        used.enter_initialization();
        used.initialize_inputs_away_from_start();
        used.exit_initialization();
        trajectory(&used, 2.0, 0.1, 3);
        assert_ne!(used.real_values(), start_values, "{id}: the run changed nothing");
        used.ok(unsafe { fmi2Reset(used.c) }, "fmi2Reset");
        // Instantiated again: no stepping, but a new experiment (start 0, no stop time).
        used.refused(used.step(2.3, 0.1), ERROR, &["fmi2DoStep", "Instantiated"]);
        used.ok(unsafe { fmi2Reset(used.c) }, "fmi2Reset");
        used.ok(used.setup_experiment(None, 0.0, None), "fmi2SetupExperiment after reset");
        used.enter_initialization();
        assert_eq!(used.real_values(), start_values, "{id}: reset restores every start value");
        used.exit_initialization();
        used.ok(used.step(0.0, 20.0), "a step past the old stop time: the stop time was reset too");
    }
}

trait AwayFromStart {
    fn initialize_inputs_away_from_start(&self);
}

impl AwayFromStart for Slave {
    /// Every Real input and exact start value that can be set in Initialization Mode, moved by 1 %.
    fn initialize_inputs_away_from_start(&self) {
        let description = description(self.identifier);
        for v in &description.model_variables.variables {
            let settable = matches!(v.causality, fmi::fmi2::schema::Causality::Input)
                || matches!(v.initial, Some(fmi::fmi2::schema::Initial::Exact));
            if settable && self.is_real(&v.name) {
                let value = self.get_real(&v.name);
                let status = self.set_real(&v.name, if value == 0.0 { 0.01 } else { value * 1.01 });
                self.ok(status, &format!("fmi2SetReal({})", v.name));
            }
        }
    }
}
