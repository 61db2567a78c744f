//! The optional capabilities of FMI 2.0 Co-Simulation, through the C ABI in process, for every model of the
//! crate: FMU state serialization (restored bit for bit in another instance; bytes of another model, version,
//! length or content refused), reset, and the derivatives (directional, of outputs, of inputs) against finite
//! differences and an independent integration.
#![allow(clippy::missing_safety_doc)]

mod common;

use std::ptr::{null, null_mut};

use common::*;
use segway_fmu::fmi2::exports::*;
use segway_fmu::core::serialize;
use segway_fmu::core::State;
use segway_fmu::registry::MODELS;

fn identifiers() -> Vec<&'static str> {
    MODELS.iter().map(|m| m.identifier).collect()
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

/// What a state holds beyond the model is used after a restore, not only carried: the stop time is enforced and
/// the pending input derivatives apply to the next step. The state is restored into an instance set up otherwise
/// (no stop time, no derivatives), so a field that is never saved would show.
#[test]
fn a_restored_state_enforces_its_stop_time_and_applies_its_input_derivatives() {
    let original = Slave::new("SegwayPlant");
    original.initialize(Some(0.25));
    original.ok(original.set_real("torque", 1.0), "fmi2SetReal(torque)");
    set_torque_derivatives(&original, 5.0, 7.0);
    let bytes = serialized(&original);
    let mut state: fmi2FMUstate = null_mut();
    original.ok(unsafe { fmi2GetFMUstate(original.c, &mut state) }, "fmi2GetFMUstate");
    let ramped = trajectory(&original, 0.0, 0.1, 2);
    // The same instance without its derivatives steps differently: they matter.
    let held = Slave::initialized("SegwayPlant");
    held.ok(held.set_real("torque", 1.0), "fmi2SetReal(torque)");
    assert_ne!(trajectory(&held, 0.0, 0.1, 1)[0], ramped[0]);
    let past_stop = |slave: &Slave| {
        slave.refused(|| slave.step(0.2, 0.1), ERROR, &["stop time"]);
    };

    // Serialized and restored in another instance, and restored in place after stepping on.
    let copy = Slave::initialized("SegwayPlant");
    copy.ok(copy.step(0.0, 0.5), "a step past 0.25, allowed without a stop time");
    copy.ok(restore(&copy, &bytes), "restoring the serialized state");
    assert_eq!(trajectory(&copy, 0.0, 0.1, 2), ramped, "the derivatives apply after deserializing");
    past_stop(&copy);
    let again = Slave::new("SegwayPlant");
    again.initialize(None);
    again.ok(unsafe { fmi2SetFMUstate(again.c, state) }, "fmi2SetFMUstate");
    assert_eq!(trajectory(&again, 0.0, 0.1, 2), ramped, "the derivatives apply after fmi2SetFMUstate");
    past_stop(&again);
    original.ok(unsafe { fmi2FreeFMUstate(original.c, &mut state) }, "fmi2FreeFMUstate");
    past_stop(&original);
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
        // The controller integrates nothing, so it never discards a step and never enters StepFailed.
        if discarding(id).is_some() {
            let failed = Slave::in_state(id, State::StepFailed);
            let good = serialized(&stepped(id));
            failed.ok(restore(&failed, &good), "restoring a good state after a discarded step");
            failed.ok(failed.step(0.05, 0.01), "stepping on from the restored state");
        }
    }
}

/// Serialized bytes that `copy` must refuse with fmi2Error and a message containing `needle`; the instance is
/// reset afterwards so that the next case starts from Instantiated.
fn refused(copy: &Slave, bytes: &[u8], needle: &str) {
    copy.refused(|| restore(copy, bytes), ERROR, &["fmi2DeSerializeFMUstate", needle]);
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
            other.refused(|| restore(&other, &bytes), ERROR, &["belongs to the model", a]);
            // An unserialized FMU state of another model is refused too.
            let source = stepped(a);
            let mut state: fmi2FMUstate = null_mut();
            source.ok(unsafe { fmi2GetFMUstate(source.c, &mut state) }, "fmi2GetFMUstate");
            let other = Slave::new(b);
            other.refused(|| unsafe { fmi2SetFMUstate(other.c, state) }, ERROR, &["not made by a", b]);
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
    slave.refused(|| unsafe { fmi2SerializeFMUstate(slave.c, state, short.as_mut_ptr() as *mut fmi2Byte, size - 1) }, ERROR, &["fmi2SerializeFMUstate", "buffer"]);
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
        used.refused(|| used.step(2.3, 0.1), ERROR, &["fmi2DoStep", "Instantiated"]);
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

// ------------------------------------------------------------------------------------------------------------
// Directional derivatives
// ------------------------------------------------------------------------------------------------------------

const STATE: [&str; 4] = ["x", "v", "theta", "omega"];
const RATES: [&str; 4] = ["der(x)", "der(v)", "der(theta)", "der(omega)"];

fn directional(slave: &Slave, unknowns: &[&str], knowns: &[&str], seed: &[f64]) -> (fmi2Status, Vec<f64>) {
    let u: Vec<_> = unknowns.iter().map(|n| slave.vr(n)).collect();
    let k: Vec<_> = knowns.iter().map(|n| slave.vr(n)).collect();
    let mut out = vec![f64::NAN; u.len()];
    let status = unsafe {
        fmi2GetDirectionalDerivative(slave.c, u.as_ptr(), u.len(), k.as_ptr(), k.len(), seed.as_ptr(), out.as_mut_ptr())
    };
    (status, out)
}

/// ∂unknowns/∂knowns, one column per call with a unit seed, as the standard's example builds a Jacobian.
fn jacobian(slave: &Slave, unknowns: &[&str], knowns: &[&str]) -> Vec<Vec<f64>> {
    let mut rows = vec![vec![0.0; knowns.len()]; unknowns.len()];
    for (j, known) in knowns.iter().enumerate() {
        let (status, column) = directional(slave, unknowns, &[known], &[1.0]);
        slave.ok(status, &format!("fmi2GetDirectionalDerivative(.., {known})"));
        for (row, value) in rows.iter_mut().zip(column) {
            row[j] = value;
        }
    }
    rows
}

/// The state derivatives the plant reports in Initialization Mode at state `s`, torque and hold: the right-hand
/// side as a function, for finite differences.
fn rates_at(slave: &Slave, s: [f64; 4], torque: f64) -> Vec<f64> {
    let values: Vec<(&str, f64)> = STATE.iter().copied().zip(s).chain([("torque", torque)]).collect();
    slave.ok(slave.set_reals(&values), "fmi2SetReal(state, torque)");
    let (status, rates) = slave.get_reals(&RATES);
    slave.ok(status, "fmi2GetReal(der(...))");
    rates
}

/// ∂(der(x), der(v), der(theta), der(omega))/∂(x, v, theta, omega, torque) by central differences.
fn numerical_jacobian(slave: &Slave, s: [f64; 4], torque: f64) -> Vec<Vec<f64>> {
    let mut rows = vec![vec![0.0; 5]; 4];
    for j in 0..5 {
        let at = |sign: f64| {
            let (mut s, mut torque) = (s, torque);
            let x = if j < 4 { &mut s[j] } else { &mut torque };
            let h = 1e-6 * x.abs().max(1.0);
            *x += sign * h;
            (rates_at(slave, s, torque), h)
        };
        let ((up, h), (down, _)) = (at(1.0), at(-1.0));
        for i in 0..4 {
            rows[i][j] = (up[i] - down[i]) / (2.0 * h);
        }
    }
    rows
}

fn assert_close_matrices(got: &[Vec<f64>], want: &[Vec<f64>], rtol: f64, what: &str) {
    let scale = 1.0 + want.iter().flatten().fold(0.0f64, |m, x| m.max(x.abs()));
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        for (j, (a, b)) in g.iter().zip(w).enumerate() {
            assert!((a - b).abs() <= rtol * scale, "{what}: [{i}][{j}] = {a}, expected {b}\n{got:?}\n{want:?}");
        }
    }
}

fn knowns_with_torque() -> Vec<&'static str> {
    STATE.iter().copied().chain(["torque"]).collect()
}

#[test]
fn the_plants_directional_derivatives_are_its_jacobian_in_initialization_mode() {
    let slave = Slave::in_state("SegwayPlant", State::InitializationMode);
    let points = [([0.3, -1.2, 0.4, 2.5], 1.7), ([0.0, 0.0, 0.26, 0.0], 0.0), ([-2.0, 0.7, -2.9, -6.0], -3.0)];
    for dynamics in [1, 2, 3] {
        slave.ok(slave.set_integer("dynamics", dynamics), "fmi2SetInteger(dynamics)");
        for hold in [false, true] {
            slave.ok(slave.set_boolean("hold", hold), "fmi2SetBoolean(hold)");
            for (s, torque) in points {
                let want = numerical_jacobian(&slave, s, torque);
                rates_at(&slave, s, torque);
                let got = jacobian(&slave, &RATES, &knowns_with_torque());
                assert_close_matrices(&got, &want, 1e-7, &format!("dynamics {dynamics}, hold {hold}, at {s:?}"));
            }
        }
    }
}

#[test]
fn at_upright_rest_the_jacobian_is_the_papers_state_space() {
    // docs/model.md: A(2,3) = −3.720016830, A(4,3) = +6.742530504, B(2) = 4.373517798, B(4) = −2.927001010.
    let slave = Slave::in_state("SegwayPlant", State::InitializationMode);
    rates_at(&slave, [0.0; 4], 0.0);
    let got = jacobian(&slave, &RATES, &knowns_with_torque());
    let want = vec![
        vec![0.0, 1.0, 0.0, 0.0, 0.0],
        vec![0.0, 0.0, -3.720016830, 0.0, 4.373517798],
        vec![0.0, 0.0, 0.0, 1.0, 0.0],
        vec![0.0, 0.0, 6.742530504, 0.0, -2.927001010],
    ];
    assert_close_matrices(&got, &want, 1e-9, "upright rest");
}

#[test]
fn at_a_communication_point_the_jacobian_holds_and_outputs_are_their_states() {
    let slave = Slave::initialized("SegwayPlant");
    slave.ok(slave.set_real("torque", 1.0), "fmi2SetReal(torque)");
    slave.step_to(0.0, 0.5, 0.05);
    let s: [f64; 4] = STATE.map(|n| slave.get_real(n));
    let got = jacobian(&slave, &RATES, &knowns_with_torque());
    let reference = Slave::in_state("SegwayPlant", State::InitializationMode);
    assert_close_matrices(&got, &numerical_jacobian(&reference, s, 1.0), 1e-7, "after 0.5 s under 1 N·m");
    // The outputs are the states themselves: the identity, and nothing of the torque.
    let outputs = jacobian(&slave, &STATE, &knowns_with_torque());
    for (i, row) in outputs.iter().enumerate() {
        let unit: Vec<f64> = (0..5).map(|j| if i == j { 1.0 } else { 0.0 }).collect();
        assert_eq!(row, &unit, "∂{}/∂(state, torque)", STATE[i]);
    }
    // A seed that mixes knowns gives the matching combination of columns (J·seed).
    let seed = [0.5, -2.0, 0.25, 1.5, -0.75];
    let (status, combined) = directional(&slave, &RATES, &knowns_with_torque(), &seed);
    slave.ok(status, "fmi2GetDirectionalDerivative with a mixed seed");
    for (i, row) in got.iter().enumerate() {
        let want: f64 = row.iter().zip(seed).map(|(a, b)| a * b).sum();
        assert!((combined[i] - want).abs() <= 1e-12 * (1.0 + want.abs()), "{}: {} vs {want}", RATES[i], combined[i]);
    }
}

#[test]
fn directional_derivatives_of_what_is_not_an_unknown_or_by_what_is_not_a_known_are_refused() {
    let slave = Slave::initialized("SegwayPlant");
    let (status, _) = directional(&slave, &["rod_mass"], &["torque"], &[1.0]);
    slave.refused_status(status, ERROR, &["fmi2GetDirectionalDerivative", "rod_mass", "not an unknown"]);
    let slave = Slave::initialized("SegwayPlant");
    let (status, _) = directional(&slave, &["der(v)"], &["rod_mass"], &[1.0]);
    slave.refused_status(status, ERROR, &["rod_mass", "not a known", "inputs and the continuous-time states"]);
    let slave = Slave::initialized("SegwayPlant");
    let (status, _) = directional(&slave, &["der(v)"], &["torque"], &[f64::NAN]);
    slave.refused_status(status, ERROR, &["seed", "torque", "NaN"]);
    let slave = Slave::initialized("SegwayPlant");
    let (status, _) = directional(&slave, &["der(v)"], &["hold"], &[1.0]);
    slave.refused_status(status, ERROR, &["hold", "not a Real"]);
    // In Initialization Mode the outputs x.. are knowns (initial = exact), not unknowns.
    let slave = Slave::in_state("SegwayPlant", State::InitializationMode);
    let (status, _) = directional(&slave, &["x"], &["torque"], &[1.0]);
    slave.refused_status(status, ERROR, &["'x'", "not an unknown in Initialization Mode"]);
    // Nothing asked, nothing computed.
    let slave = Slave::initialized("SegwayPlant");
    let status = unsafe { fmi2GetDirectionalDerivative(slave.c, null(), 0, null(), 0, null(), null_mut()) };
    slave.ok(status, "an empty directional derivative");
}

// ------------------------------------------------------------------------------------------------------------
// Output derivatives and input interpolation
// ------------------------------------------------------------------------------------------------------------

fn set_torque_derivatives(slave: &Slave, slope: f64, curvature: f64) {
    let vr = [slave.vr("torque"); 2];
    let status = unsafe { fmi2SetRealInputDerivatives(slave.c, vr.as_ptr(), 2, [1, 2].as_ptr(), [slope, curvature].as_ptr()) };
    slave.ok(status, "fmi2SetRealInputDerivatives(torque)");
}

#[test]
fn output_derivatives_of_order_one_are_the_state_derivatives() {
    for hold in [false, true] {
        let slave = Slave::new("SegwayPlant");
        slave.ok(slave.set_boolean("hold", hold), "fmi2SetBoolean(hold)");
        slave.initialize(None);
        slave.ok(slave.set_real("torque", 0.8), "fmi2SetReal(torque)");
        slave.step_to(0.0, 0.3, 0.1);
        let (status, rates) = slave.get_reals(&RATES);
        slave.ok(status, "fmi2GetReal(der(...))");
        assert_eq!(slave.output_derivatives(&STATE, 1), rates, "hold {hold}");
        if hold {
            assert_eq!((rates[2], rates[3]), (0.0, 0.0), "a held rod does not turn");
        }
    }
}

#[test]
fn output_derivatives_of_order_two_match_differences_of_order_one() {
    // s̈(t) against the second-order one-sided difference of ṡ at t, t + δ, t + 2δ; with a torque ramp the input
    // derivatives are set again at each point, so the torque follows T0 + T1·(t − t0) throughout.
    let delta = 1e-4;
    for (torque, slope) in [(1.0, 0.0), (0.5, 2.0), (-1.0, -3.0)] {
        for hold in [false, true] {
            let slave = Slave::new("SegwayPlant");
            slave.ok(slave.set_boolean("hold", hold), "fmi2SetBoolean(hold)");
            slave.initialize(None);
            slave.ok(slave.set_real("torque", torque), "fmi2SetReal(torque)");
            slave.step_to(0.0, 0.4, 0.1);
            let mut t = 0.4;
            let mut first = Vec::new();
            let mut second = Vec::new();
            for _ in 0..3 {
                set_torque_derivatives(&slave, slope, 0.0);
                first.push(slave.output_derivatives(&STATE, 1));
                second.push(slave.output_derivatives(&STATE, 2));
                slave.ok(slave.step(t, delta), "fmi2DoStep(δ)");
                t += delta;
            }
            for i in 0..4 {
                let difference = (-3.0 * first[0][i] + 4.0 * first[1][i] - first[2][i]) / (2.0 * delta);
                let scale = 1.0 + second[0][i].abs();
                assert!(
                    (second[0][i] - difference).abs() < 1e-6 * scale,
                    "{}: s̈ = {} but differences give {difference} (T = {torque}, T' = {slope}, hold {hold})",
                    STATE[i],
                    second[0][i]
                );
            }
        }
    }
}

#[test]
fn a_torque_ramp_within_a_step_meets_the_steps_accuracy_bar() {
    // T(t) = 1 + 2t + 3t²/2 from the paper's start, against an independent RK4 of docs/model.md's equations. One step
    // of each length from t = 0, and a run of 20 steps that gives the polynomial's derivatives at each point.
    let torque_at = |t: f64| 1.0 + 2.0 * t + 1.5 * t * t;
    let start = [0.0, 0.0, std::f64::consts::PI / 12.0, 0.0];
    let bar = |got: &[f64], want: &[f64; 4], what: &str| {
        assert!(close(got, want, 1e-9, 1e-12), "{what}: {got:?} vs {want:?}");
    };
    for h in [1e-4, 1e-2, 0.1, 0.5, 1.0] {
        let slave = Slave::initialized("SegwayPlant");
        slave.ok(slave.set_real("torque", 1.0), "fmi2SetReal(torque)");
        set_torque_derivatives(&slave, 2.0, 3.0);
        slave.ok(slave.step(0.0, h), &format!("fmi2DoStep(0, {h})"));
        let got: Vec<f64> = STATE.iter().map(|n| slave.get_real(n)).collect();
        bar(&got, &open_loop_reference_from(start, torque_at, h, 40_000), &format!("one step of {h} s"));
        // The torque reads back as the master set it, wherever its polynomial has gone.
        assert_eq!(slave.get_real("torque"), 1.0);
    }
    let slave = Slave::initialized("SegwayPlant");
    let h = 0.05;
    for n in 0..20 {
        let t = n as f64 * h;
        slave.ok(slave.set_real("torque", torque_at(t)), "fmi2SetReal(torque)");
        set_torque_derivatives(&slave, 2.0 + 3.0 * t, 3.0);
        slave.ok(slave.step(t, h), "fmi2DoStep");
    }
    let got: Vec<f64> = STATE.iter().map(|n| slave.get_real(n)).collect();
    bar(&got, &open_loop_reference_from(start, torque_at, 1.0, 40_000), "20 steps of 50 ms");
}

// How the value and the derivatives of an input combine over steps (either order at one point, in force until
// set again, read back as set) is checked in tests/conformance.rs against the standard's sentences.

#[test]
fn bad_input_and_output_derivative_calls_are_refused() {
    let cases: [(&str, i32, f64, &[&str]); 5] = [
        ("torque", 0, 1.0, &["order 0", "the orders are 1, 2, 3"]),
        ("torque", -3, 1.0, &["order -3", "the orders are 1, 2, 3"]),
        ("torque", 1, f64::INFINITY, &["inf", "not a finite number"]),
        ("x", 1, 1.0, &["'x'", "not a continuous-time Real input"]),
        ("rod_mass", 1, 1.0, &["'rod_mass'", "not a continuous-time Real input"]),
    ];
    for (name, order, value, needles) in cases {
        let slave = Slave::initialized("SegwayPlant");
        let vr = slave.vr(name);
        slave.refused(|| unsafe { fmi2SetRealInputDerivatives(slave.c, &vr, 1, &order, &value) }, ERROR, needles);
    }
    let slave = Slave::initialized("SegwayPlant");
    let vr = slave.vr("hold");
    slave.refused(|| unsafe { fmi2SetRealInputDerivatives(slave.c, &vr, 1, &1, &1.0) }, ERROR, &["'hold'", "not a Real"]);
    for (name, order, needles) in [("x", 3, &["order 3", "maxOutputDerivativeOrder = 2"][..]), ("torque", 1, &["'torque'", "not an output"][..])] {
        let slave = Slave::initialized("SegwayPlant");
        let vr = slave.vr(name);
        slave.refused(|| unsafe { fmi2GetRealOutputDerivatives(slave.c, &vr, 1, &order, &mut 0.0) }, ERROR, needles);
    }
}

// ------------------------------------------------------------------------------------------------------------
// The controller: its derivatives are the active mode's gains
// ------------------------------------------------------------------------------------------------------------

const CONTROLLER_OUTPUTS: [&str; 2] = ["torque", "x_target"];

/// ∂(torque, x_target)/∂(x, v, θ, ω) of a controller by central differences of its feed-through.
fn controller_differences(slave: &Slave, s: [f64; 4]) -> Vec<Vec<f64>> {
    let mut rows = vec![vec![0.0; 4]; 2];
    for j in 0..4 {
        let at = |sign: f64| {
            let mut s = s;
            s[j] += sign * 1e-6;
            let values: Vec<(&str, f64)> = STATE.iter().copied().zip(s).collect();
            slave.ok(slave.set_reals(&values), "fmi2SetReal(inputs)");
            let (status, out) = slave.get_reals(&CONTROLLER_OUTPUTS);
            slave.ok(status, "fmi2GetReal(outputs)");
            out
        };
        let (up, down) = (at(1.0), at(-1.0));
        for i in 0..2 {
            rows[i][j] = (up[i] - down[i]) / 2e-6;
        }
    }
    let values: Vec<(&str, f64)> = STATE.iter().copied().zip(s).collect();
    slave.ok(slave.set_reals(&values), "fmi2SetReal(inputs)");
    rows
}

fn gains(slave: &Slave, mode: u8) -> Vec<f64> {
    ["x", "v", "theta", "omega"].iter().map(|n| slave.get_real(&format!("K{mode}_{n}"))).collect()
}

#[test]
fn the_controllers_directional_derivatives_are_the_active_gains() {
    let s = [1.0, 0.8, 0.1, -0.2];
    // Mode 1 (the rider holds the rod): T = +K1·(s − s_ref1).
    let slave = Slave::initialized("SegwayController");
    let got = jacobian(&slave, &CONTROLLER_OUTPUTS, &STATE);
    assert_close_matrices(&got, &controller_differences(&slave, s), 1e-8, "mode 1");
    assert_eq!(got[0], gains(&slave, 1), "mode 1: the gradient of the torque is K1");
    // Mode 2 at the release (t_hold = 0), before the step latches the target: the target follows x + 3.2 v.
    let slave = Slave::new("SegwayController");
    slave.ok(slave.set_real("t_hold", 0.0), "fmi2SetReal(t_hold)");
    slave.initialize(None);
    let got = jacobian(&slave, &CONTROLLER_OUTPUTS, &STATE);
    assert_close_matrices(&got, &controller_differences(&slave, s), 1e-8, "mode 2 before the latch");
    assert_eq!(got[1], [1.0, 3.2, 0.0, 0.0]);
    // After the latch: T = −K2·(s − [x_f, 0, 0, 0]) with x_f fixed.
    slave.ok(slave.step(0.0, 0.01), "fmi2DoStep (latches the target)");
    let got = jacobian(&slave, &CONTROLLER_OUTPUTS, &STATE);
    assert_close_matrices(&got, &controller_differences(&slave, s), 1e-8, "mode 2");
    assert_eq!(got[0], gains(&slave, 2).iter().map(|k| -k).collect::<Vec<_>>(), "mode 2: the gradient is −K2");
    assert_eq!(got[1], [0.0; 4]);
    // Saturated: the torque does not move.
    let slave = Slave::new("SegwayController");
    slave.ok(slave.set_real("torque_limit", 1e-3), "fmi2SetReal(torque_limit)");
    slave.initialize(None);
    assert_eq!(jacobian(&slave, &["torque"], &STATE), [[0.0; 4]]);
    // In Initialization Mode too.
    let slave = Slave::in_state("SegwayController", State::InitializationMode);
    let got = jacobian(&slave, &CONTROLLER_OUTPUTS, &STATE);
    assert_close_matrices(&got, &controller_differences(&slave, s), 1e-8, "Initialization Mode");
}

#[test]
fn the_controllers_output_derivatives_follow_its_inputs_derivatives() {
    let slave = Slave::initialized("SegwayController");
    let rate = [0.5, -1.0, 0.3, 2.0];
    let vr: Vec<_> = STATE.iter().map(|n| slave.vr(n)).collect();
    let status = unsafe { fmi2SetRealInputDerivatives(slave.c, vr.as_ptr(), 4, [1; 4].as_ptr(), rate.as_ptr()) };
    slave.ok(status, "fmi2SetRealInputDerivatives");
    let out: Vec<_> = CONTROLLER_OUTPUTS.iter().map(|n| slave.vr(n)).collect();
    let mut first = [f64::NAN; 2];
    let status =
        unsafe { fmi2GetRealOutputDerivatives(slave.c, out.as_ptr(), 2, [1, 1].as_ptr(), first.as_mut_ptr()) };
    slave.ok(status, "fmi2GetRealOutputDerivatives");
    // The law is linear in the state: its change along s + δ·ṡ over δ is the derivative.
    let start: [f64; 4] = STATE.map(|n| slave.get_real(n));
    let along = |delta: f64| -> Vec<f64> {
        let values: Vec<(&str, f64)> = STATE.iter().copied().zip((0..4).map(|i| start[i] + delta * rate[i])).collect();
        slave.ok(slave.set_reals(&values), "fmi2SetReal(inputs)");
        slave.get_reals(&CONTROLLER_OUTPUTS).1
    };
    let (up, down) = (along(1e-3), along(-1e-3));
    for i in 0..2 {
        let difference = (up[i] - down[i]) / 2e-3;
        assert!((first[i] - difference).abs() < 1e-9 * (1.0 + difference.abs()), "{}: {} vs {difference}", CONTROLLER_OUTPUTS[i], first[i]);
    }
    // Second derivatives: none set, so zero.
    let mut second = [f64::NAN; 2];
    let status =
        unsafe { fmi2GetRealOutputDerivatives(slave.c, out.as_ptr(), 2, [2, 2].as_ptr(), second.as_mut_ptr()) };
    slave.ok(status, "fmi2GetRealOutputDerivatives(order 2)");
    assert_eq!(second, [0.0, 0.0]);
}

// ------------------------------------------------------------------------------------------------------------
// The closed-loop Segway: output derivatives along its trajectory
// ------------------------------------------------------------------------------------------------------------

#[test]
fn the_segways_output_derivatives_match_differences_along_its_trajectory() {
    let names = ["x", "v", "theta", "omega", "torque", "x_target"];
    let derivatives = |slave: &Slave, order: i32| -> Vec<f64> {
        let vr: Vec<_> = names.iter().map(|n| slave.vr(n)).collect();
        let mut values = vec![f64::NAN; vr.len()];
        let orders = vec![order; vr.len()];
        let status =
            unsafe { fmi2GetRealOutputDerivatives(slave.c, vr.as_ptr(), vr.len(), orders.as_ptr(), values.as_mut_ptr()) };
        slave.ok(status, "fmi2GetRealOutputDerivatives");
        values
    };
    let delta = 1e-4;
    // In mode 1 (the rod held, t = 1 s) and in mode 2 (t = 4 s, the rod swinging back).
    for t0 in [1.0, 4.0] {
        let slave = Slave::initialized("Segway");
        let mut t = slave.step_to(0.0, t0, 0.01);
        let (mut values, mut first, mut second) = (Vec::new(), Vec::new(), Vec::new());
        for _ in 0..3 {
            values.push(slave.get_reals(&names).1);
            first.push(derivatives(&slave, 1));
            second.push(derivatives(&slave, 2));
            slave.ok(slave.step(t, delta), "fmi2DoStep(δ)");
            t += delta;
        }
        let difference = |rows: &[Vec<f64>], i: usize| (-3.0 * rows[0][i] + 4.0 * rows[1][i] - rows[2][i]) / (2.0 * delta);
        for (i, name) in names.iter().enumerate() {
            let (d1, d2) = (difference(&values, i), difference(&first, i));
            assert!((first[0][i] - d1).abs() < 1e-6 * (1.0 + d1.abs()), "t = {t0}: {name}' = {} vs {d1}", first[0][i]);
            assert!((second[0][i] - d2).abs() < 1e-5 * (1.0 + d2.abs()), "t = {t0}: {name}'' = {} vs {d2}", second[0][i]);
        }
    }
}
