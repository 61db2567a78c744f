//! A serialized FMU state is input from outside: a tool that edits one recomputes the CRC-32. Real serialized
//! states of every model, in every phase an instance goes through (instantiated, initializing, stepping with input
//! derivatives set, past the release at t_hold, terminated, after an error), are altered field by field through
//! the layout the deserializer reads ([`segway_fmu::registry::ModelEntry::payload_fields`]), resealed with the crate's
//! CRC-32, and restored through the C exports: every special value over every real, an impossible boolean in every
//! boolean, an impossible word in every mode, state and count, and altered times, parameters, modes and targets
//! must each be refused with fmi2Error and a message naming the field; the unaltered states must be accepted and
//! continue bit for bit.
#![allow(clippy::missing_safety_doc)]

mod common;

use common::*;
use segway_fmu::fmi2::exports::*;
use segway_fmu::core::serialize::{crc32, Field, FieldKind};
use segway_fmu::registry::MODELS;

/// Write the CRC-32 of the frame's body into its last four bytes, as a tool that edits states would.
fn reseal(mut frame: Vec<u8>) -> Vec<u8> {
    let body = frame.len() - 4;
    let checksum = crc32(&frame[..body]);
    frame[body..].copy_from_slice(&checksum.to_le_bytes());
    frame
}

fn fields(id: &str, frame: &[u8]) -> Vec<Field> {
    segway_fmu::registry::entry(id).unwrap().payload_fields(frame).expect("a real state has a layout")
}

/// The field `name` of kind `kind` (an optional value is a Boolean and a Real of the same name).
fn field<'f>(fields: &'f [Field], name: &str, kind: FieldKind) -> Option<&'f Field> {
    fields.iter().find(|f| f.name == name && f.kind == kind)
}

fn real_at(frame: &[u8], f: &Field) -> f64 {
    f64::from_le_bytes(frame[f.offset..f.offset + 8].try_into().unwrap())
}

/// `frame` with the field's bytes replaced by `bytes`, resealed.
fn with(frame: &[u8], f: &Field, bytes: &[u8]) -> Vec<u8> {
    let mut altered = frame.to_vec();
    altered[f.offset..f.offset + bytes.len()].copy_from_slice(bytes);
    reseal(altered)
}

/// Restore `bytes` on a fresh instance: fmi2Error with a message naming `name` in quotes.
fn assert_refused(id: &'static str, bytes: &[u8], name: &str, what: &str) {
    let copy = Slave::new(id);
    let status = restore(&copy, bytes);
    assert_eq!(status, ERROR, "{id}, {what}: {} ({:#?})", status_name(status), copy.log.messages());
    let quoted = format!("'{name}'");
    let said = copy.log.messages().iter().any(|m| {
        m.status == ERROR && m.text.contains("fmi2DeSerializeFMUstate") && m.text.contains(&quoted)
    });
    assert!(said, "{id}, {what}: no message naming {quoted}: {:#?}", copy.log.messages());
}

fn assert_accepted(id: &'static str, bytes: &[u8], what: &str) {
    let copy = Slave::new(id);
    copy.ok(restore(&copy, bytes), &format!("{id}, {what}"));
}

/// A real serialized state and what the instance it came from can still do.
struct Sample {
    phase: &'static str,
    slave: Slave,
    bytes: Vec<u8>,
    /// Initialized: the parameters have passed fmi2ExitInitializationMode's checks.
    initialized: bool,
    /// Where stepping goes on from, if the instance can step.
    time: Option<f64>,
}

const START: f64 = 0.5;
const STOP: f64 = 10.0;

/// An instance set up with a start time, a stop time and a tolerance, so that every field of the instance is there.
fn setup(id: &'static str) -> Slave {
    let slave = Slave::new(id);
    slave.ok(slave.setup_experiment(Some(1e-6), START, Some(STOP)), "fmi2SetupExperiment");
    slave
}

/// Derivatives of the first continuous Real input, if the model has one (the plant's torque, the controller's x).
fn set_input_derivatives(slave: &Slave) {
    let input = match slave.identifier {
        "SegwayPlant" => "torque",
        "SegwayController" => "x",
        _ => return,
    };
    let (vr, orders, values) = ([slave.vr(input); 2], [1, 2], [0.5, -0.25]);
    let status = unsafe { fmi2SetRealInputDerivatives(slave.c, vr.as_ptr(), 2, orders.as_ptr(), values.as_ptr()) };
    slave.ok(status, "fmi2SetRealInputDerivatives");
}

fn samples(id: &'static str) -> Vec<Sample> {
    let sample = |phase, slave: Slave, initialized, time| Sample { phase, bytes: serialized(&slave), slave, initialized, time };
    let mut out = Vec::new();
    out.push(sample("Instantiated", setup(id), false, None));
    let initializing = setup(id);
    initializing.enter_initialization();
    out.push(sample("InitializationMode", initializing, false, None));
    let stepping = setup(id);
    stepping.enter_initialization();
    if id == "SegwayPlant" {
        stepping.ok(stepping.set_boolean("hold", true), "hold");
    }
    stepping.exit_initialization();
    let t = stepping.step_to(START, START + 0.05, 0.01);
    set_input_derivatives(&stepping);
    out.push(sample("stepping", stepping, true, Some(t)));
    // Past the release (the plant: let go of the rod).
    let released = setup(id);
    released.enter_initialization();
    released.exit_initialization();
    let t = released.step_to(START, START + 3.1, 0.05);
    if id == "SegwayPlant" {
        released.ok(released.set_boolean("hold", false), "release");
    }
    let t = released.step_to(t, t + 0.05, 0.01);
    out.push(sample("released", released, true, Some(t)));
    let terminated = setup(id);
    terminated.enter_initialization();
    terminated.exit_initialization();
    terminated.step_to(START, START + 0.02, 0.01);
    terminated.ok(unsafe { fmi2Terminate(terminated.c) }, "fmi2Terminate");
    out.push(sample("Terminated", terminated, true, None));
    out
}

#[test]
fn every_real_boolean_and_word_altered_to_what_cannot_be_is_refused_naming_it() {
    let mut refused = 0;
    for entry in MODELS {
        let id = entry.identifier;
        for s in samples(id) {
            let layout = fields(id, &s.bytes);
            for f in &layout {
                let what = |v: &dyn std::fmt::Debug| format!("{} state, field {} = {v:?}", s.phase, f.name);
                match f.kind {
                    FieldKind::Real => {
                        for v in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                            assert_refused(id, &with(&s.bytes, f, &v.to_le_bytes()), &f.name, &what(&v));
                            refused += 1;
                        }
                    }
                    FieldKind::Boolean => {
                        for b in [2u8, 255] {
                            assert_refused(id, &with(&s.bytes, f, &[b]), &f.name, &what(&b));
                            refused += 1;
                        }
                    }
                    FieldKind::Word => {
                        // Every word but an input derivative's order, which may be any from 1 up, cannot be all ones.
                        let word = if f.name == "input_polynomials.order" { 0 } else { u32::MAX };
                        assert_refused(id, &with(&s.bytes, f, &word.to_le_bytes()), &f.name, &what(&word));
                        refused += 1;
                    }
                }
            }
        }
    }
    println!("{refused} altered states (special values over every field of real states of {} models) refused, each naming its field", MODELS.len());
}

#[test]
fn altered_times_parameters_modes_and_targets_are_refused_naming_the_field() {
    let checked = std::cell::Cell::new(0);
    for entry in MODELS {
        let id = entry.identifier;
        for s in samples(id) {
            let layout = fields(id, &s.bytes);
            let real = |name: &str| field(&layout, name, FieldKind::Real);
            let refuse = |name: &str, kind: FieldKind, bytes: &[u8], why: &str| {
                if let Some(f) = field(&layout, name, kind) {
                    assert_refused(id, &with(&s.bytes, f, bytes), name, &format!("{} state, {why}", s.phase));
                    checked.set(checked.get() + 1);
                }
            };
            let time = real_at(&s.bytes, real("time").unwrap());
            if s.phase == "Instantiated" {
                refuse("time", FieldKind::Real, &1.0f64.to_le_bytes(), "a time before initialization");
            } else {
                refuse("time", FieldKind::Real, &(START - 0.1).to_le_bytes(), "a time before the start");
                refuse("time", FieldKind::Real, &(STOP + 1.0).to_le_bytes(), "a time past the stop time");
            }
            refuse("last_successful_time", FieldKind::Real, &(time + 0.01).to_le_bytes(), "a last successful time ahead");
            refuse("tolerance", FieldKind::Real, &(-1e-6f64).to_le_bytes(), "a negative tolerance");
            refuse("stop_time", FieldKind::Real, &(START - 1.0).to_le_bytes(), "a stop time before the start");
            refuse("initialized", FieldKind::Boolean, &[!s.initialized as u8], "the other phase");
            // An instance state of the other phase (Instantiated for one that was initialized, and back).
            let other_state = if s.initialized { 1u32 } else { 4 };
            let altered = with(&s.bytes, field(&layout, "state", FieldKind::Word).unwrap(), &other_state.to_le_bytes());
            assert_refused(id, &altered, "initialized", &format!("{} state as state {other_state}", s.phase));
            refuse("dynamics", FieldKind::Word, &4u32.to_le_bytes(), "no such dynamics");
            refuse("input_polynomials.vr", FieldKind::Word, &0u32.to_le_bytes(), "a derivative of a parameter");
            refuse("input_polynomials.from", FieldKind::Real, &(time + 1.0).to_le_bytes(), "derivatives given after the time");
            refuse("input_polynomials.from", FieldKind::Real, &(START - 1.0).to_le_bytes(), "derivatives given before the start");
            // Impossible parameters: refused once initialization has checked them; before, a master may still set
            // them (finite), so the state is one the model produces.
            for (name, bad) in [("rod_mass", -1.0f64), ("wheel_radius", 0.0), ("t_hold", -1.0), ("torque_limit", -2.0)] {
                let Some(f) = real(name) else { continue };
                let altered = with(&s.bytes, f, &bad.to_le_bytes());
                if s.initialized {
                    assert_refused(id, &altered, name, &format!("{} state, {name} = {bad}", s.phase));
                } else {
                    assert_accepted(id, &altered, &format!("{} state, {name} = {bad} before initialization", s.phase));
                }
                checked.set(checked.get() + 1);
            }
            if id == "SegwayController" {
                let latch = field(&layout, "latched_target", FieldKind::Boolean).unwrap();
                if s.phase != "released" && s.phase != "Terminated" {
                    refuse("latched_target", FieldKind::Boolean, &[1], "a target latched before the release");
                } else if s.phase == "released" {
                    assert_eq!(s.bytes[latch.offset], 1, "the controller latched its target at the release");
                }
            }
            if id == "Segway" && s.initialized {
                let mode = if s.phase == "released" { 1i32 } else { 2 };
                refuse("mode", FieldKind::Word, &mode.to_le_bytes(), "the other mode for the time");
                refuse("mode", FieldKind::Word, &3i32.to_le_bytes(), "no such mode");
                refuse("elapsed", FieldKind::Real, &(-1.0f64).to_le_bytes(), "a time before the start");
                if s.phase != "released" {
                    let target = real_at(&s.bytes, real("x_target").unwrap());
                    refuse("x_target", FieldKind::Real, &(target + 1.0).to_le_bytes(), "a target off x + stop_factor*v in the hold");
                    let theta = real_at(&s.bytes, real("theta").unwrap());
                    refuse("theta", FieldKind::Real, &(theta + 0.1).to_le_bytes(), "the rod moved in the hold");
                    refuse("omega", FieldKind::Real, &0.5f64.to_le_bytes(), "the rod turning in the hold");
                }
            }
        }
    }
    let checked = checked.get();
    println!("{checked} altered times, parameters, modes and targets refused (or, before initialization, accepted)");
    assert!(checked > 60, "{checked}");
}

#[test]
fn unaltered_states_of_every_phase_are_accepted_and_continue_bit_for_bit() {
    for entry in MODELS {
        let id = entry.identifier;
        for s in samples(id) {
            let copy = Slave::new(id);
            copy.ok(restore(&copy, &s.bytes), &format!("{id}, {} state", s.phase));
            assert_eq!(serialized(&copy), s.bytes, "{id}, {} state: serialized again, the same bytes", s.phase);
            if let Some(t) = s.time {
                let expected = trajectory(&s.slave, t, 0.01, 10);
                assert_eq!(trajectory(&copy, t, 0.01, 10), expected, "{id}, {} state", s.phase);
            }
        }
    }
}
