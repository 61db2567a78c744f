//! The SegwayController FMU through its C API, in process: the gain design against the paper's printed gains and
//! docs/model.md's eigenvalues, the gains following the parameters, the control law (sign, hold, feed-through), the
//! switch to mode 2 and the latch of the stop target, the torque limit and the refusal of impossible parameters.
//! The references are written out here from docs/model.md and the paper, not taken from the crate's domain.

mod common;

use common::{Slave, ERROR, OK};
use segway_fmu::fmi2::exports::fmi2ExitInitializationMode;
use nalgebra::{Complex, Matrix4, RowVector4, Vector4};

const ID: &str = "SegwayController";
const STATE: [&str; 4] = ["x", "v", "theta", "omega"];
const K1_NAMES: [&str; 4] = ["K1_x", "K1_v", "K1_theta", "K1_omega"];
const K2_NAMES: [&str; 4] = ["K2_x", "K2_v", "K2_theta", "K2_omega"];

/// The gains docs/model.md prints to six decimals (the paper prints them to four).
const K1_MODEL_MD: [f64; 4] = [0.0, -0.806448, -21.563439, -38.786121];
const K2_MODEL_MD: [f64; 4] = [-0.483869, -1.612896, -13.705567, -7.534684];
const K1_PAPER: [f64; 4] = [0.0, -0.8064, -21.5634, -38.7861];
const K2_PAPER: [f64; 4] = [-0.4839, -1.6129, -13.7056, -7.5347];
const V_REF: f64 = 2.681685;

fn gains(slave: &Slave, names: &[&str; 4]) -> RowVector4<f64> {
    let (status, values) = slave.get_reals(names);
    slave.ok(status, "fmi2GetReal(gains)");
    RowVector4::from_row_slice(&values)
}

/// The linear model of docs/model.md written out from the physical parameters: (A, B).
#[allow(clippy::too_many_arguments)] // the eight parameters of docs/model.md, by their symbols
fn linear_model(big_m: f64, m: f64, r: f64, i_w: f64, i_r: f64, l: f64, g: f64, k: f64) -> (Matrix4<f64>, Vector4<f64>) {
    let (k1, k2, k3, k4, k5) = ((big_m + m) * r + i_w / r, m * l * r, m * l, i_r + m * l * l, m * g * l);
    let delta = k1 * k4 - k2 * k3;
    #[rustfmt::skip]
    let a = Matrix4::new(
        0.0, 1.0, 0.0, 0.0,
        0.0, 0.0, -k2 * k5 / delta, 0.0,
        0.0, 0.0, 0.0, 1.0,
        0.0, 0.0, k1 * k5 / delta, 0.0,
    );
    (a, Vector4::new(0.0, (k * k2 + k4) / delta, 0.0, -(k * k1 + k3) / delta))
}

fn paper_model() -> (Matrix4<f64>, Vector4<f64>) {
    linear_model(3.5, 2.0, 0.05, 0.004375, 0.02667, 2.0, 9.81, 6.0)
}

fn sorted_eigenvalues(m: Matrix4<f64>) -> Vec<Complex<f64>> {
    let mut e: Vec<_> = m.complex_eigenvalues().iter().copied().collect();
    e.sort_by(|a, b| a.re.total_cmp(&b.re).then(a.im.total_cmp(&b.im)));
    e
}

/// `[a0, a1, a2, a3]` of det(sI − M) = s⁴ + a3 s³ + a2 s² + a1 s + a0, from its eigenvalues.
fn characteristic_polynomial(m: Matrix4<f64>) -> [f64; 4] {
    let mut p = vec![Complex::new(1.0, 0.0)];
    for root in sorted_eigenvalues(m) {
        let mut next = vec![Complex::new(0.0, 0.0); p.len() + 1];
        for (i, c) in p.iter().enumerate() {
            next[i] += c;
            next[i + 1] -= c * root;
        }
        p = next;
    }
    [p[4].re, p[3].re, p[2].re, p[1].re]
}

#[test]
fn gains_are_the_papers_and_readable_in_initialization_mode() {
    let slave = Slave::new(ID);
    slave.ok(slave.setup_experiment(None, 0.0, None), "fmi2SetupExperiment");
    slave.enter_initialization();
    let in_init = (gains(&slave, &K1_NAMES), gains(&slave, &K2_NAMES));
    slave.exit_initialization();
    let (k1, k2) = (gains(&slave, &K1_NAMES), gains(&slave, &K2_NAMES));
    assert_eq!(in_init, (k1, k2), "the gains a master reads in initialization mode are the ones used");
    for i in 0..4 {
        assert!((k1[i] - K1_MODEL_MD[i]).abs() < 5e-7, "K1 = {k1}");
        assert!((k2[i] - K2_MODEL_MD[i]).abs() < 5e-7, "K2 = {k2}");
        // To the digits the paper prints.
        assert!((k1[i] - K1_PAPER[i]).abs() < 5e-5 && (k2[i] - K2_PAPER[i]).abs() < 5e-5);
    }
    assert_eq!(k1[0], 0.0, "mode 1 has no position feedback");
    // docs/model.md: eig(A − B K2) = −12.7244, −0.50020, −0.88769 ± 0.79124j.
    let (a, b) = paper_model();
    let eig = sorted_eigenvalues(a - b * k2);
    let want = [Complex::new(-12.7244, 0.0), Complex::new(-0.88769, -0.79124), Complex::new(-0.88769, 0.79124), Complex::new(-0.50020, 0.0)];
    for (got, want) in eig.iter().zip(want) {
        assert!((got - want).norm() < 1e-4, "eig(A - B K2) = {eig:?}");
    }
}

#[test]
fn gains_follow_the_physical_parameters() {
    // A heavier rod and a shorter lever: the design must still give A − B K the polynomial the canonical gains
    // ask for, s⁴ + (a3 + c4) s³ + (a2 + c3) s² + (a1 + c2) s + (a0 + c1), with the open-loop a's of the new plant.
    let slave = Slave::new(ID);
    slave.ok(slave.setup_experiment(None, 0.0, None), "fmi2SetupExperiment");
    slave.enter_initialization();
    let before = gains(&slave, &K2_NAMES);
    slave.ok(slave.set_reals(&[("rod_mass", 3.0), ("rod_length", 1.5), ("torque_ratio", 4.0)]), "fmi2SetReal(parameters)");
    let in_init = gains(&slave, &K2_NAMES);
    slave.exit_initialization();
    let k2 = gains(&slave, &K2_NAMES);
    assert_eq!(in_init, k2);
    assert!((k2 - before).amax() > 1e-3, "the gains did not change: {k2}");
    let (a, b) = linear_model(3.5, 3.0, 0.05, 0.004375, 0.02667, 1.5, 9.81, 4.0);
    let open = characteristic_polynomial(a);
    let closed = characteristic_polynomial(a - b * k2);
    let canon = [9.0, 30.0, 38.0, 15.0];
    for i in 0..4 {
        assert!((closed[i] - (open[i] + canon[i])).abs() < 1e-7 * (1.0 + closed[i].abs()), "{closed:?} vs {open:?} + {canon:?}");
    }
    // Mode 1: the same recipe with [9, 15, 61, 110], then K1(1) := 0. Changing K1(1) by d adds d·num(G1) to the
    // polynomial, and G1's numerator has only s² and s⁰ terms: the s³ and s terms stay the canonical ones and the
    // constant term vanishes (a pole at the origin).
    let k1 = gains(&slave, &K1_NAMES);
    let closed = characteristic_polynomial(a - b * k1);
    let canon = [0.0, 15.0, 61.0, 110.0];
    for i in [1, 3] {
        assert!((closed[i] - (open[i] + canon[i])).abs() < 1e-7 * (1.0 + closed[i].abs()), "mode 1: {closed:?}");
    }
    assert!(closed[0].abs() < 1e-9, "mode 1 keeps a pole at the origin: {closed:?}");
}

#[test]
fn mode_1_law_has_the_codes_sign_and_feeds_through() {
    let slave = Slave::initialized(ID);
    assert!(slave.get_boolean("hold"));
    assert_eq!(slave.get_integer("mode"), 1);
    assert!((slave.get_real("v_ref") - V_REF).abs() < 1e-6);
    let theta_i = std::f64::consts::PI / 12.0;
    for (x, v) in [(0.0, 0.0), (5.0, 1.3), (2.0, 3.5)] {
        slave.ok(slave.set_reals(&[("x", x), ("v", v), ("theta", theta_i), ("omega", 0.0)]), "fmi2SetReal(state)");
        // With the rod held, T = +K1·(s − [0, v_ref, θ_i, 0]) = 0.806448·(v_ref − v), whatever x.
        let torque = slave.get_real("torque");
        assert!((torque - 0.806448 * (2.6816848 - v)).abs() < 1e-5, "T({x}, {v}) = {torque}");
        // The target it would latch now.
        assert!((slave.get_real("x_target") - (x + 3.2 * v)).abs() < 1e-12);
    }
    // Off the held tilt the θ and ω gains act with the same + sign.
    slave.ok(slave.set_reals(&[("v", V_REF), ("theta", theta_i + 0.01), ("omega", 0.1)]), "fmi2SetReal(state)");
    let want = K1_MODEL_MD[2] * 0.01 + K1_MODEL_MD[3] * 0.1;
    assert!((slave.get_real("torque") - want).abs() < 1e-5);
}

#[test]
fn switch_at_the_first_point_at_or_after_t_hold_latches_the_target() {
    let slave = Slave::initialized(ID);
    let h = 0.01;
    // The master's clock, accumulated by float addition: 300 steps of 0.01 do not add up to 3.0 exactly.
    let mut t = 0.0;
    while slave.get_integer("mode") == 1 {
        slave.ok(slave.set_reals(&[("x", t), ("v", 1.0)]), "fmi2SetReal(state)");
        assert!(slave.get_boolean("hold"));
        slave.ok(slave.step(t, h), "fmi2DoStep");
        t += h;
        assert!(t < 3.5, "no switch by t = {t}");
    }
    assert!((t - 3.0).abs() < 1e-9, "switched at t = {t}, not at the first point at or after t_hold = 3");
    assert_ne!(t, 3.0, "the test wants a drifted clock");
    assert!(!slave.get_boolean("hold"));
    // At the release point: the inputs there give the target, and the torque is mode 2's already.
    let s = [6.5, 2.4, 0.2617993877991494, 0.0];
    slave.ok(slave.set_reals(&STATE.iter().copied().zip(s).collect::<Vec<_>>()), "fmi2SetReal(state)");
    let target = 6.5 + 3.2 * 2.4;
    assert!((slave.get_real("x_target") - target).abs() < 1e-12);
    let e = [s[0] - target, s[1], s[2], s[3]];
    let want: f64 = -(0..4).map(|i| K2_MODEL_MD[i] * e[i]).sum::<f64>();
    assert!((slave.get_real("torque") - want).abs() < 1e-5, "T = {} vs {want}", slave.get_real("torque"));
    // The step from the release point latches it: later inputs do not move the target.
    slave.ok(slave.step(t, h), "fmi2DoStep");
    slave.ok(slave.set_reals(&[("x", 7.0), ("v", 2.0), ("theta", 0.1), ("omega", -0.3)]), "fmi2SetReal(state)");
    assert_eq!(slave.get_real("x_target"), target);
    assert_eq!(slave.get_integer("mode"), 2);
    let e = [7.0 - target, 2.0, 0.1, -0.3];
    let want: f64 = -(0..4).map(|i| K2_MODEL_MD[i] * e[i]).sum::<f64>();
    assert!((slave.get_real("torque") - want).abs() < 1e-5);
}

#[test]
fn a_point_well_before_t_hold_does_not_switch() {
    let slave = Slave::initialized(ID);
    slave.ok(slave.step(0.0, 3.0 - 1e-6), "fmi2DoStep");
    assert_eq!(slave.get_integer("mode"), 1);
    slave.ok(slave.step(3.0 - 1e-6, 1e-6), "fmi2DoStep");
    assert_eq!(slave.get_integer("mode"), 2);
}

/// The release tolerance, 1e-9·max(1, t_hold), at its edge: a communication point closer to t_hold than that is
/// the release, one just farther is not (for a t_hold below 1 s, where the tolerance is 1e-9 absolute, and above).
#[test]
fn the_release_tolerance_is_one_part_in_a_billion_of_t_hold_at_its_edge() {
    for t_hold in [0.5, 3.0, 40.0] {
        let tolerance = 1e-9 * f64::max(1.0, t_hold);
        for (distance, mode) in [(0.9 * tolerance, 2), (1.1 * tolerance, 1)] {
            let slave = Slave::new(ID);
            slave.ok(slave.set_real("t_hold", t_hold), "fmi2SetReal(t_hold)");
            slave.initialize(None);
            let point = t_hold - distance;
            assert!(t_hold - point > 0.85 * tolerance && t_hold - point < 1.15 * tolerance, "representable edge");
            slave.ok(slave.step(0.0, point), "fmi2DoStep to just before t_hold");
            assert_eq!(slave.get_integer("mode"), mode, "t_hold = {t_hold}, point {distance:e} before it");
            assert_eq!(slave.get_boolean("hold"), mode == 1);
        }
    }
}

#[test]
fn the_hold_lasts_t_hold_from_the_start_of_the_experiment_in_both_fmus() {
    // An experiment that starts at t = 5: the rider lets go at 5 + t_hold = 8 s, in the controller as in the
    // closed-loop FMU (which counts from its start by construction).
    for id in [ID, "Segway"] {
        let slave = Slave::new(id);
        slave.ok(slave.setup_experiment(None, 5.0, None), "fmi2SetupExperiment(start = 5)");
        slave.enter_initialization();
        slave.exit_initialization();
        assert_eq!(slave.get_integer("mode"), 1, "{id} at the start");
        let t = slave.step_to(5.0, 8.0 - 0.01, 0.01);
        assert_eq!(slave.get_integer("mode"), 1, "{id} at t = {t}, before 5 + t_hold");
        slave.ok(slave.step(t, 0.01), "fmi2DoStep to 8 s");
        assert_eq!(slave.get_integer("mode"), 2, "{id} at t = 8 = 5 + t_hold");
    }
}

#[test]
fn t_hold_zero_starts_in_mode_2() {
    let slave = Slave::new(ID);
    slave.ok(slave.set_real("t_hold", 0.0), "fmi2SetReal(t_hold)");
    slave.initialize(None);
    assert_eq!(slave.get_integer("mode"), 2);
    assert!(!slave.get_boolean("hold"));
}

#[test]
fn torque_limit_saturates() {
    let slave = Slave::new(ID);
    slave.ok(slave.set_real("torque_limit", 1.5), "fmi2SetReal(torque_limit)");
    slave.initialize(None);
    // At rest the unlimited torque is 0.806448·2.681685 = 2.1626 > 1.5.
    assert_eq!(slave.get_real("torque"), 1.5);
    slave.ok(slave.set_real("v", 5.0), "fmi2SetReal(v)");
    assert_eq!(slave.get_real("torque"), -1.5);
    slave.ok(slave.set_real("v", 2.0), "fmi2SetReal(v)");
    assert!((slave.get_real("torque") - 0.806448 * (2.6816848 - 2.0)).abs() < 1e-5);
}

#[test]
fn impossible_parameters_are_refused_naming_them() {
    // K = −k3/k1 takes the torque out of the rod's equation: B = [0, b2, 0, 0] and the plant is not controllable.
    let slave = Slave::new(ID);
    slave.ok(slave.set_real("torque_ratio", -4.0 / 0.3625), "fmi2SetReal(torque_ratio)");
    slave.ok(slave.setup_experiment(None, 0.0, None), "fmi2SetupExperiment");
    slave.enter_initialization();
    slave.refused(|| unsafe { fmi2ExitInitializationMode(slave.c) }, ERROR, &["not controllable"]);

    for (name, value, needle) in [("t_hold", -1.0, "t_hold"), ("rod_mass", 0.0, "rod_mass"), ("torque_limit", -1.0, "torque_limit")] {
        let slave = Slave::new(ID);
        if slave.set_real(name, value) != OK {
            // A `min` in the description may refuse it already at the set.
            slave.log.expect(ERROR, &[name]);
            continue;
        }
        slave.ok(slave.setup_experiment(None, 0.0, None), "fmi2SetupExperiment");
        slave.enter_initialization();
        slave.refused(|| unsafe { fmi2ExitInitializationMode(slave.c) }, ERROR, &[needle]);
    }
}
