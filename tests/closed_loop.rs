//! The closed-loop Segway FMU through its C API, in process, against an independent reference: the plant's
//! equations, the gain design and the two-mode law written out again here from docs/model.md, integrated by classical
//! Runge–Kutta at a fixed step of 1e-4 s whose grid holds t_hold, so the switch is exact. Scenarios beyond the
//! paper's (its Figure 9's θ_i = π/6, a negative tilt, other holding times, the linear and small-angle plants, a
//! torque limit), communication steps that straddle t_hold, and an FMU state restored across the switch.

mod common;

use std::f64::consts::PI;

use common::Slave;
use nalgebra::{Matrix4, RowVector4, Vector4};
use segway_fmu::fmi2::exports::{fmi2FMUstate, fmi2FreeFMUstate, fmi2GetFMUstate, fmi2SetFMUstate};

const ID: &str = "Segway";
const OUTPUTS: [&str; 5] = ["x", "v", "theta", "omega", "torque"];

/// docs/model.md's coefficients k1..k6 and K.
const K1C: f64 = 0.3625;
const K2C: f64 = 0.2;
const K3C: f64 = 4.0;
const K4C: f64 = 8.02667;
const K5C: f64 = 39.24;
const K6C: f64 = 0.35;
const K: f64 = 6.0;

#[derive(Clone, Copy, Debug, PartialEq)]
enum Variant {
    Nonlinear = 1,
    Linear = 2,
    SmallAngle = 3,
}

#[derive(Clone, Copy, Debug)]
struct Case {
    theta_i: f64,
    t_hold: f64,
    variant: Variant,
    torque_limit: f64,
}

/// The paper's design, written out: A and B of the linear model, det(sI − A) = s²(s² − A43), the companion form
/// with last row [0, 0, A43, 0], and K = K_canon · ctrb(A_c, e4) · ctrb(A, B)⁻¹.
fn gains() -> (RowVector4<f64>, RowVector4<f64>) {
    let delta = K1C * K4C - K2C * K3C;
    let a43 = K1C * K5C / delta;
    #[rustfmt::skip]
    let a = Matrix4::new(
        0.0, 1.0, 0.0, 0.0,
        0.0, 0.0, -K2C * K5C / delta, 0.0,
        0.0, 0.0, 0.0, 1.0,
        0.0, 0.0, a43, 0.0,
    );
    let b = Vector4::new(0.0, (K * K2C + K4C) / delta, 0.0, -(K * K1C + K3C) / delta);
    #[rustfmt::skip]
    let companion = Matrix4::new(
        0.0, 1.0, 0.0, 0.0,
        0.0, 0.0, 1.0, 0.0,
        0.0, 0.0, 0.0, 1.0,
        0.0, 0.0, a43, 0.0,
    );
    let ctrb = |m: &Matrix4<f64>, v: Vector4<f64>| Matrix4::from_columns(&[v, m * v, m * m * v, m * m * m * v]);
    let transform = ctrb(&companion, Vector4::new(0.0, 0.0, 0.0, 1.0)) * ctrb(&a, b).try_inverse().unwrap();
    let mut k1 = RowVector4::new(9.0, 15.0, 61.0, 110.0) * transform;
    k1[0] = 0.0;
    (k1, RowVector4::new(9.0, 30.0, 38.0, 15.0) * transform)
}

/// ṡ of the plant (docs/model.md), the rod held or free.
fn rhs(variant: Variant, s: &Vector4<f64>, torque: f64, held: bool) -> Vector4<f64> {
    let (theta, omega) = (s[2], if held { 0.0 } else { s[3] });
    let (sin, cos, w2) = match variant {
        Variant::Nonlinear => (theta.sin(), theta.cos(), omega * omega),
        Variant::Linear => (theta, 1.0, 0.0),
        Variant::SmallAngle => (theta, 1.0, omega * omega),
    };
    let d = K1C * K4C - K2C * K3C * cos * cos;
    let v_dot = ((K4C + K * K2C * cos) * torque + K4C * K6C * sin * w2 - K2C * K5C * sin * cos) / d;
    let omega_dot = (K1C * K5C * sin - (K * K1C + K3C * cos) * torque - K3C * K6C * cos * sin * w2) / d;
    if held {
        Vector4::new(s[1], v_dot, 0.0, 0.0)
    } else {
        Vector4::new(s[1], v_dot, s[3], omega_dot)
    }
}

/// The continuous closed loop of `case` by RK4 at `DT`: (t, state, torque) at every multiple of `every`.
const DT: f64 = 1e-4;

fn reference(case: Case, t_end: f64, every: f64) -> Vec<(f64, Vector4<f64>, f64)> {
    let (k1, k2) = gains();
    let v_ref = 10.0 * (1.05 * case.theta_i).tanh();
    let limit = |t: f64| if case.torque_limit > 0.0 { t.clamp(-case.torque_limit, case.torque_limit) } else { t };
    let mut s = Vector4::new(0.0, 0.0, case.theta_i, 0.0);
    let hold_steps = (case.t_hold / DT).round() as usize;
    assert!((hold_steps as f64 * DT - case.t_hold).abs() < 1e-12, "t_hold must lie on the reference's grid");
    let mut x_f = None;
    let mut out = Vec::new();
    let record_every = (every / DT).round() as usize;
    for n in 0..=(t_end / DT).round() as usize {
        if n == hold_steps {
            x_f = Some(s[0] + 3.2 * s[1]);
        }
        let law = |s: &Vector4<f64>| match x_f {
            None => limit((k1 * (s - Vector4::new(0.0, v_ref, case.theta_i, 0.0)))[0]),
            Some(x_f) => limit(-(k2 * (s - Vector4::new(x_f, 0.0, 0.0, 0.0)))[0]),
        };
        if n % record_every == 0 {
            out.push((n as f64 * DT, s, law(&s)));
        }
        let held = x_f.is_none();
        let f = |s: &Vector4<f64>| rhs(case.variant, s, law(s), held);
        let a = f(&s);
        let b = f(&(s + a * (DT / 2.0)));
        let c = f(&(s + b * (DT / 2.0)));
        let d = f(&(s + c * DT));
        s += (a + 2.0 * b + 2.0 * c + d) * (DT / 6.0);
    }
    out
}

fn segway(case: Case) -> Slave {
    let slave = Slave::new(ID);
    let values = [("theta_i", case.theta_i), ("t_hold", case.t_hold), ("torque_limit", case.torque_limit)];
    slave.ok(slave.set_reals(&values), "fmi2SetReal(scenario)");
    slave.ok(slave.set_integer("dynamics", case.variant as i32), "fmi2SetInteger(dynamics)");
    slave.initialize(None);
    slave
}

fn outputs(slave: &Slave) -> (Vector4<f64>, f64) {
    let (status, v) = slave.get_reals(&OUTPUTS);
    slave.ok(status, "fmi2GetReal(outputs)");
    (Vector4::new(v[0], v[1], v[2], v[3]), v[4])
}

/// Step `slave` from `t` to `t_end` by `h`, the last step shortened; returns the new time.
fn advance_to(slave: &Slave, mut t: f64, t_end: f64, h: f64) -> f64 {
    while t < t_end - 1e-12 {
        let step = h.min(t_end - t);
        slave.ok(slave.step(t, step), &format!("fmi2DoStep({t}, {step})"));
        t += step;
    }
    t
}

const CASES: [Case; 6] = [
    Case { theta_i: PI / 12.0, t_hold: 3.0, variant: Variant::Nonlinear, torque_limit: 0.0 },
    // The paper's Figure 9.
    Case { theta_i: PI / 6.0, t_hold: 3.0, variant: Variant::Nonlinear, torque_limit: 0.0 },
    Case { theta_i: -0.2, t_hold: 1.5, variant: Variant::Nonlinear, torque_limit: 0.0 },
    // The paper's Figure 7 variant, and its state space.
    Case { theta_i: PI / 12.0, t_hold: 3.0, variant: Variant::SmallAngle, torque_limit: 0.0 },
    Case { theta_i: PI / 12.0, t_hold: 2.5, variant: Variant::Linear, torque_limit: 0.0 },
    // Below the 3.744 N·m the release asks for: saturated for a while.
    Case { theta_i: PI / 12.0, t_hold: 3.0, variant: Variant::Nonlinear, torque_limit: 2.0 },
];

/// How close the FMU must come to the reference: ten times the worst measured, 9.4e-11 (θ_i = π/6, h = 0.01 s).
/// A saturated torque has a kink in time, where the extrapolation inside the FMU, whose error estimate assumes a
/// smooth right-hand side, is less accurate (measured: 9.5e-7 in v at h = 0.01; the reference moves by 1e-9 when
/// its step is quartered): five times that. docs/accuracy.md quotes both.
fn tolerance(case: &Case) -> f64 {
    if case.torque_limit > 0.0 {
        5e-6
    } else {
        9.4e-10
    }
}

#[test]
fn segway_fmu_follows_the_independent_reference_whatever_the_step() {
    for case in CASES {
        let reference = reference(case, 20.0, 0.5);
        // 0.5 s lands on every t_hold; 0.7 s straddles them; 0.01 s is a master's usual step.
        for h in [0.01, 0.5, 0.7] {
            let slave = segway(case);
            let mut t = 0.0;
            let mut worst = 0.0f64;
            for &(at, want, want_torque) in &reference {
                t = advance_to(&slave, t, at, h);
                let (s, torque) = outputs(&slave);
                let error = (s - want).amax().max((torque - want_torque).abs());
                worst = worst.max(error);
                assert!(error < tolerance(&case), "{case:?}, h = {h}, t = {at}: {s:?} {torque} vs {want:?} {want_torque}");
                let mode = slave.get_integer("mode");
                assert_eq!(mode, if at < case.t_hold { 1 } else { 2 }, "{case:?} at t = {at}");
                assert_eq!(slave.get_boolean("hold"), mode == 1);
            }
            eprintln!("{case:?}, h = {h}: max |diff| to the RK4 closed loop = {worst:.1e}");
        }
    }
}

#[test]
fn torque_limit_holds_and_the_segway_still_stops() {
    let case = CASES[5];
    let slave = segway(case);
    let mut t = 0.0;
    let mut largest = 0.0f64;
    while t < 20.0 - 1e-9 {
        t = advance_to(&slave, t, t + 0.01, 0.01);
        largest = largest.max(outputs(&slave).1.abs());
    }
    assert!((largest - 2.0).abs() < 1e-12, "largest |T| = {largest}");
    let (s, _) = outputs(&slave);
    assert!((s[0] - slave.get_real("x_target")).abs() < 0.01 && s[1].abs() < 0.01, "{s:?}");
}

#[test]
fn a_state_taken_before_the_switch_restores_mode_1_and_an_unlatched_target() {
    let slave = segway(CASES[0]);
    let t = advance_to(&slave, 0.0, 2.9, 0.1);
    let mut state: fmi2FMUstate = std::ptr::null_mut();
    slave.ok(unsafe { fmi2GetFMUstate(slave.c, &mut state) }, "fmi2GetFMUstate");
    let before = slave.real_values();
    let end = advance_to(&slave, t, 3.5, 0.1);
    let first = slave.real_values();
    assert_eq!(slave.get_integer("mode"), 2);
    slave.ok(unsafe { fmi2SetFMUstate(slave.c, state) }, "fmi2SetFMUstate");
    assert_eq!(slave.get_integer("mode"), 1);
    assert_eq!(slave.real_values(), before);
    // A different path across the switch gives the same state at 3.5 s.
    advance_to(&slave, t, end, 0.3);
    let again = slave.real_values();
    let close = first.iter().zip(&again).all(|(a, b)| (f64::from_bits(*a) - f64::from_bits(*b)).abs() < 1e-9);
    assert!(close, "{first:?} vs {again:?}");
    slave.ok(unsafe { fmi2FreeFMUstate(slave.c, &mut state) }, "fmi2FreeFMUstate");
}

#[test]
fn impossible_scenarios_are_refused_naming_the_parameter() {
    for (name, value) in [("t_hold", -1.0), ("wheel_radius", 0.0), ("torque_limit", -2.0)] {
        let slave = Slave::new(ID);
        slave.ok(slave.set_real(name, value), &format!("fmi2SetReal({name})"));
        slave.ok(slave.setup_experiment(None, 0.0, None), "fmi2SetupExperiment");
        slave.enter_initialization();
        // In initialization mode the outputs of an impossible scenario read as not-a-number.
        assert!(slave.get_real("x").is_nan(), "{name} = {value}");
        slave.refused(|| unsafe { segway_fmu::fmi2::exports::fmi2ExitInitializationMode(slave.c) }, common::ERROR, &[name]);
    }
}

/// The plant's eight physical parameters, as the FMU names them, with values off the paper's.
const OTHER_PLANT: [(&str, f64); 8] = [
    ("wheel_mass", 3.0),
    ("rod_mass", 2.6),
    ("wheel_radius", 0.055),
    ("wheel_inertia", 0.005),
    ("rod_inertia", 0.03),
    ("rod_length", 1.8),
    ("gravity", 9.7),
    ("torque_ratio", 5.0),
];

/// Everything the loop computes: the outputs and the gains.
const COMPUTED: [&str; 15] = [
    "x", "v", "theta", "omega", "torque", "v_ref", "x_target", "K1_x", "K1_v", "K1_theta", "K1_omega", "K2_x",
    "K2_v", "K2_theta", "K2_omega",
];

/// `design_<name>` = value for each plant parameter given.
fn set_design(slave: &Slave, plant: &[(&str, f64)]) {
    for &(name, value) in plant {
        slave.ok(slave.set_real(&format!("design_{name}"), value), &format!("fmi2SetReal(design_{name})"));
    }
}

/// The bits of `COMPUTED` at every communication point of the 20 s scenario at h = 0.05, set up by `configure`.
fn run_bits(configure: impl Fn(&Slave)) -> Vec<Vec<u64>> {
    let slave = Slave::new(ID);
    configure(&slave);
    slave.initialize(None);
    let read = |slave: &Slave| {
        let (status, values) = slave.get_reals(&COMPUTED);
        slave.ok(status, "fmi2GetReal(computed)");
        values.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
    };
    let mut rows = vec![read(&slave)];
    let mut t = 0.0;
    while t < 20.0 - 1e-9 {
        t = advance_to(&slave, t, t + 0.05, 0.05);
        rows.push(read(&slave));
    }
    rows
}

#[test]
fn a_controller_designed_for_the_plant_itself_runs_bit_for_bit_as_before() {
    for plant in [&[][..], &OTHER_PLANT[..]] {
        let set_plant = |slave: &Slave| slave.ok(slave.set_reals(plant), "fmi2SetReal(plant)");
        // Today's loop: design_for_plant is true by default.
        let today = run_bits(set_plant);
        // The same plant spelled out as the design (the design_ parameters start at the paper's values).
        let spelled_out = run_bits(|slave| {
            set_plant(slave);
            slave.ok(slave.set_boolean("design_for_plant", false), "fmi2SetBoolean(design_for_plant)");
            set_design(slave, plant);
        });
        // While design_for_plant is true the design_ parameters are not used, not even validated.
        let ignored = run_bits(|slave| {
            set_plant(slave);
            set_design(slave, &[("rod_mass", 9.0), ("rod_length", -1.0)]);
        });
        assert_eq!(today, spelled_out, "plant {plant:?}: the loop designed for an equal design_ plant differs");
        assert_eq!(today, ignored, "plant {plant:?}: design_ parameters changed a loop designed for the plant");
    }
}

#[test]
fn a_controller_designed_for_another_plant_has_the_gains_the_crates_design_makes_for_it() {
    use segway_fmu::segway::{design_gains, ControllerParams, Params};
    // The real plant is the paper's; the controller is designed for OTHER_PLANT.
    let slave = Slave::new(ID);
    slave.ok(slave.set_boolean("design_for_plant", false), "fmi2SetBoolean(design_for_plant)");
    set_design(&slave, &OTHER_PLANT);
    slave.initialize(None);
    let [wheel_mass, rod_mass, wheel_radius, wheel_inertia, rod_inertia, rod_length, gravity, torque_ratio] =
        OTHER_PLANT.map(|(_, value)| value);
    let design = Params { wheel_mass, rod_mass, wheel_radius, wheel_inertia, rod_inertia, rod_length, gravity, torque_ratio };
    let want = design_gains(&design.coefficients(), &ControllerParams::default()).unwrap();
    let (status, got) = slave.get_reals(&COMPUTED[7..]);
    slave.ok(status, "fmi2GetReal(gains)");
    let want: Vec<f64> = want.mode1.iter().chain(want.mode2.iter()).copied().collect();
    // The crate's own design_gains: a consistency check between the FMU and the library; the gains' independent
    // reference is the paper's (paper_k1, paper_k2 below, and the closed loop's own tests against docs/model.md).
    assert_eq!(got, want, "the gains are design_gains of the design_ parameters");
    let (paper_k1, paper_k2) = gains();
    assert!((got[1] - paper_k1[1]).abs() > 0.05 && (got[6] - paper_k2[2]).abs() > 0.5, "{got:?}: the paper's gains");
    // The loop uses them: T(0) = K1·(s − [0, v_ref, θ_i, 0]) = −K1_v·v_ref with the designed K1.
    let torque = slave.get_real("torque");
    assert_eq!(torque, -got[1] * slave.get_real("v_ref"));
    // And the loop is the paper's plant under that controller: mode 2 torque from the designed K2.
    let t = advance_to(&slave, 0.0, 4.0, 0.1);
    let (s, torque) = outputs(&slave);
    let k2 = RowVector4::new(got[4], got[5], got[6], got[7]);
    let offset = Vector4::new(s[0] - slave.get_real("x_target"), s[1], s[2], s[3]);
    assert!((torque + (k2 * offset)[0]).abs() < 1e-12, "t = {t}: T = {torque}, -K2·(s - s_ref) = {}", -(k2 * offset)[0]);
}

#[test]
fn an_impossible_design_is_refused_naming_its_parameter() {
    for (name, value) in [("rod_mass", -1.0), ("wheel_radius", 0.0), ("gravity", -9.81), ("rod_inertia", 0.0)] {
        let slave = Slave::new(ID);
        slave.ok(slave.set_boolean("design_for_plant", false), "fmi2SetBoolean(design_for_plant)");
        set_design(&slave, &[(name, value)]);
        slave.ok(slave.setup_experiment(None, 0.0, None), "fmi2SetupExperiment");
        slave.enter_initialization();
        assert!(slave.get_real("K2_x").is_nan(), "design_{name} = {value}: the gains of no design read as NaN");
        slave.refused(|| unsafe { segway_fmu::fmi2::exports::fmi2ExitInitializationMode(slave.c) }, common::ERROR, &[&format!("design_{name}")]);
    }
}
