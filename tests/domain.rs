//! The domain against independent references: a tight DOP853 integration (the `ode_solvers` crate, a different
//! method from ours), the matrix exponential, closed forms, and the figures of docs/model.md and the paper.

use std::f64::consts::PI;

use nalgebra::{Complex, Matrix2, Matrix4, Matrix5, RowVector4, Vector2, Vector4, Vector5};
use ode_solvers::{Dop853, OutputType, System};
use segway_fmu::integrate::Stepper;
use segway_fmu::segway::analysis::{
    controllability_matrix, open_loop_poles, rank, transfer_functions, TransferFunction,
};
use segway_fmu::segway::control::{self, place_canonical, stop_target};
use segway_fmu::segway::{
    derivative, design_gains, held_derivative, linearization, ClosedLoop, Coefficients,
    ControllerParams, Dynamics, Gains, Mode, Params, State,
};

// ---------------------------------------------------------------------------------------------------------------
// The reference integrator

/// ode_solvers works on its own nalgebra version; its vectors are converted at the border. The reference
/// integrates the autonomous form `[s, t]' = [f(t, s), 1]`: ode_solvers 0.6.2's DOP853 has the nodes c12 = c13 = 0
/// instead of 1 (srenevey/ode-solvers pull request 42), which corrupts non-autonomous right-hand sides (a torque
/// ramp) while leaving autonomous ones exact.
type RefVector = ode_solvers::Vector5<f64>;

struct Rhs<F>(F);

impl<F: Fn(f64, &State) -> State> System<f64, RefVector> for Rhs<F> {
    fn system(&self, _: f64, y: &RefVector, dy: &mut RefVector) {
        let d = (self.0)(y[4], &State::new(y[0], y[1], y[2], y[3]));
        *dy = RefVector::new(d[0], d[1], d[2], d[3], 1.0);
    }
}

/// Relative tolerance of the reference. Its own error is checked against a 10x looser run in
/// `reference_is_converged`.
const REFERENCE_RTOL: f64 = 1e-13;

/// `y(t1)` of `y' = f(t, y)`, `y(t0) = y0` by DOP853 at `rtol`, `atol = rtol·1e-3`.
fn reference_with(
    rtol: f64,
    f: impl Fn(f64, &State) -> State,
    t0: f64,
    y0: &State,
    t1: f64,
) -> State {
    let span = t1 - t0;
    if span == 0.0 {
        return *y0;
    }
    let y = RefVector::new(y0[0], y0[1], y0[2], y0[3], t0);
    // The time component's scale is |t|, which would loosen its share of the error norm; it is exact anyway
    // (t' = 1 is integrated without error by every stage).
    #[rustfmt::skip]
    let mut solver = Dop853::from_param(
        Rhs(f), 0.0, span, span, y, rtol, rtol * 1e-3,
        0.9, 0.0, 0.333, 6.0, span, 0.0, 10_000_000, u32::MAX, OutputType::Sparse,
    );
    solver
        .integrate()
        .expect("the reference integration succeeds");
    let last = solver.y_out().last().expect("an output");
    assert!(
        (last[4] - t1).abs() <= 1e-12 * t1.abs().max(1.0),
        "the reference ends at t1"
    );
    State::new(last[0], last[1], last[2], last[3])
}

fn reference(f: impl Fn(f64, &State) -> State, t0: f64, y0: &State, t1: f64) -> State {
    reference_with(REFERENCE_RTOL, f, t0, y0, t1)
}

/// How far `got` is from `want` in units of the bar: 1e-9 relative plus 1e-12 absolute, per component.
fn bar_ratio(got: &State, want: &State) -> f64 {
    (0..4)
        .map(|i| (got[i] - want[i]).abs() / (1e-9 * want[i].abs() + 1e-12))
        .fold(0.0, f64::max)
}

/// The largest relative error of a component (absolute where the component is below 1e-3).
fn relative_error(got: &State, want: &State) -> f64 {
    (0..4)
        .map(|i| (got[i] - want[i]).abs() / want[i].abs().max(1e-3))
        .fold(0.0, f64::max)
}

fn coefficients() -> Coefficients {
    Params::default().coefficients()
}

fn open_loop_start() -> State {
    State::new(0.0, 0.0, PI / 12.0, 0.0)
}

// ---------------------------------------------------------------------------------------------------------------
// The integrator's accuracy bar

const STEP_SIZES: [f64; 6] = [1e-4, 1e-3, 1e-2, 0.1, 0.5, 1.0];

/// A right-hand side `(t, s, t0, h)` for a step that starts at t0 and is h long (for inputs that ramp within it).
type StepRhs = Box<dyn Fn(f64, &State, f64, f64) -> State>;

/// One case of the bar: a right-hand side and the start states to step from.
struct BarCase {
    name: &'static str,
    rhs: StepRhs,
    starts: Vec<(f64, State)>,
}

/// For every case, start and step size: our step against the reference. Returns (worst ratio, report).
fn run_bar(stepper: &Stepper, cases: &[BarCase]) -> (f64, String) {
    let (worst, report) = run_bar_unchecked(stepper, cases);
    assert!(worst < 1.0, "the bar fails:\n{report}");
    (worst, report)
}

fn run_bar_unchecked(stepper: &Stepper, cases: &[BarCase]) -> (f64, String) {
    let mut worst = 0.0f64;
    let mut report = String::new();
    for h in STEP_SIZES {
        let mut worst_here = 0.0f64;
        let mut worst_at = String::new();
        let mut worst_relative = 0.0f64;
        let mut evaluations = 0u32;
        let mut runs = 0u32;
        for case in cases {
            for &(t0, s0) in &case.starts {
                let rhs = |t: f64, s: &State| (case.rhs)(t, s, t0, h);
                let got = stepper.advance(rhs, t0, &s0, h);
                let want = reference(rhs, t0, &s0, t0 + h);
                let ratio = bar_ratio(&got.y, &want);
                if ratio > worst_here {
                    worst_here = ratio;
                    worst_at = format!(
                        "{} from t0 = {t0}: {:?} vs {:?}",
                        case.name,
                        got.y.as_slice(),
                        want.as_slice()
                    );
                }
                worst_relative = worst_relative.max(relative_error(&got.y, &want));
                evaluations = evaluations.max(got.evaluations);
                runs += 1;
            }
        }
        worst = worst.max(worst_here);
        report += &format!(
            "h = {h:>6}: worst {worst_here:.3} of the bar, worst relative error {worst_relative:.2e}, at most {evaluations} rhs calls ({runs} runs)\n    worst: {worst_at}\n"
        );
    }
    (worst, report)
}

fn falling_rod_cases() -> Vec<BarCase> {
    let c = coefficients();
    let constant_torque = move |_: f64, s: &State| derivative(&c, Dynamics::Nonlinear, s, 1.0);
    // Start states along the falling rod: leaning, falling, turning over, spinning.
    let starts: Vec<(f64, State)> = [0.0, 0.5, 1.0, 1.5, 2.0, 3.0]
        .iter()
        .map(|&t| (t, reference(constant_torque, 0.0, &open_loop_start(), t)))
        .collect();
    let mut cases = vec![
        BarCase {
            name: "falling rod, T = 1",
            rhs: Box::new(move |t, s, _, _| constant_torque(t, s)),
            starts: starts.clone(),
        },
        BarCase {
            name: "falling rod, torque ramp from 1 to 3 N m across the step",
            rhs: Box::new(move |t, s, t0, h| {
                derivative(&c, Dynamics::Nonlinear, s, 1.0 + 2.0 * (t - t0) / h)
            }),
            starts: starts.clone(),
        },
    ];
    for dynamics in [Dynamics::Linear, Dynamics::SmallAngle] {
        cases.push(BarCase {
            name: dynamics.name(),
            rhs: Box::new(move |_, s, _, _| derivative(&c, dynamics, s, 1.0)),
            starts: starts.clone(),
        });
    }
    cases
}

/// The closed loop's states to step from: continuous feedback in both modes (the rider hold in mode 1), and the
/// free plant under the torque the controller commands at the start of the step, held (as a co-simulation
/// master holds it).
fn closed_loop_cases() -> Vec<BarCase> {
    let c = coefficients();
    let gains = paper_gains();
    let law = PaperLaw::new(&gains);
    let at = |times: &[f64]| -> Vec<(f64, State)> {
        times.iter().map(|&t| (t, law.reference_at(t))).collect()
    };
    let mut cases = vec![
        BarCase {
            name: "closed loop, mode 1 (rider hold)",
            rhs: Box::new(move |_, s, _, _| {
                held_derivative(&c, Dynamics::Nonlinear, s, law.mode1(s))
            }),
            starts: at(&[0.0, 1.0, 2.0]),
        },
        BarCase {
            name: "closed loop, mode 2",
            rhs: Box::new(move |_, s, _, _| derivative(&c, Dynamics::Nonlinear, s, law.mode2(s))),
            starts: at(&[3.0, 3.3, 4.0, 6.0, 10.0]),
        },
    ];
    for (t0, s0) in at(&[3.0, 3.3, 4.6, 8.0]) {
        let held_torque = law.mode2(&s0);
        cases.push(BarCase {
            name: "plant under the closed loop's torque, held",
            rhs: Box::new(move |_, s, _, _| derivative(&c, Dynamics::Nonlinear, s, held_torque)),
            starts: vec![(t0, s0)],
        });
    }
    cases
}

#[test]
fn integrator_meets_the_bar() {
    let (worst_rod, report) = run_bar(&Stepper::default(), &falling_rod_cases());
    eprintln!("falling rod (nonlinear, ramp, linear, small angle), default stepper:\n{report}");
    let (worst_loop, report) = run_bar(&Stepper::default(), &closed_loop_cases());
    eprintln!("closed loop, default stepper:\n{report}");
    let worst = worst_rod.max(worst_loop);
    eprintln!("worst: {worst:.4} of the bar (1e-9 relative + 1e-12 absolute per component)");
    assert!(worst < 0.1, "the margin is 10x");
}

#[test]
fn integrator_is_deterministic() {
    let c = coefficients();
    let rhs = |_: f64, s: &State| derivative(&c, Dynamics::Nonlinear, s, 1.0);
    let first = Stepper::default().advance(rhs, 0.0, &open_loop_start(), 0.37);
    for _ in 0..3 {
        assert_eq!(
            Stepper::default().advance(rhs, 0.0, &open_loop_start(), 0.37),
            first
        );
    }
}

#[test]
fn tighter_tolerance_is_more_accurate() {
    let c = coefficients();
    let rhs = |_: f64, s: &State| derivative(&c, Dynamics::Nonlinear, s, 1.0);
    let want = reference(rhs, 0.0, &open_loop_start(), 1.0);
    let error = |tol: f64| {
        let got = Stepper::with_tolerance(tol).advance(rhs, 0.0, &open_loop_start(), 1.0);
        (relative_error(&got.y, &want), got.evaluations)
    };
    let (loose, loose_work) = error(1e-6);
    let (tight, tight_work) = error(1e-12);
    eprintln!("1 s of falling rod: tolerance 1e-6 -> {loose:.1e} ({loose_work} calls), 1e-12 -> {tight:.1e} ({tight_work} calls)");
    assert!(loose < 1e-4 && tight < 1e-10 && tight < loose / 100.0);
    assert!(loose_work < tight_work);
}

#[test]
fn reference_is_converged() {
    // The reference at rtol 1e-13 against itself at 1e-12 and 1e-14 over the hardest interval: its own error
    // is far below the bar it is used to check.
    let c = coefficients();
    let rhs = |_: f64, s: &State| derivative(&c, Dynamics::Nonlinear, s, 1.0);
    let s0 = open_loop_start();
    let base = reference(rhs, 0.0, &s0, 3.0);
    for rtol in [1e-12, 1e-14] {
        let other = reference_with(rtol, rhs, 0.0, &s0, 3.0);
        assert!(bar_ratio(&other, &base) < 0.01, "{other} vs {base}");
    }
}

// ---------------------------------------------------------------------------------------------------------------
// The plant

#[test]
fn linear_variant_matches_the_matrix_exponential() {
    let c = coefficients();
    let (a, b) = linearization(&c);
    let torque = 1.0;
    // d/dt [s; 1] = [A, B T; 0, 0] [s; 1]: the exact solution for a constant torque is exp(M h) [s0; 1].
    let mut m = Matrix5::zeros();
    m.fixed_view_mut::<4, 4>(0, 0).copy_from(&a);
    m.fixed_view_mut::<4, 1>(0, 4).copy_from(&(b * torque));
    let mut worst = 0.0f64;
    for s0 in [open_loop_start(), State::new(1.0, -0.5, -0.1, 0.7)] {
        for h in STEP_SIZES {
            let augmented = (m * h).exp() * Vector5::new(s0[0], s0[1], s0[2], s0[3], 1.0);
            let exact = State::new(augmented[0], augmented[1], augmented[2], augmented[3]);
            let rhs = |_: f64, s: &State| derivative(&c, Dynamics::Linear, s, torque);
            let got = Stepper::default().advance(rhs, 0.0, &s0, h);
            worst = worst.max(bar_ratio(&got.y, &exact));
        }
    }
    eprintln!("linear variant against expm: worst {worst:.4} of the bar");
    assert!(worst < 0.1);
}

#[test]
fn nonlinear_plant_reproduces_the_open_loop_step() {
    // docs/model.md "Open-loop step" (paper Figure 2): T = 1, s(0) = [0, 0, π/12, 0], at t = 1 s.
    let c = coefficients();
    let rhs = |_: f64, s: &State| derivative(&c, Dynamics::Nonlinear, s, 1.0);
    let independent = |_: f64, s: &State| paper_pair(&c, s, 1.0, false);
    let want = reference(independent, 0.0, &open_loop_start(), 1.0);
    let published = State::new(1.8473, 3.6751, -0.6582, -2.4942);
    assert!((want - published).amax() < 0.5e-4, "{want} vs {published}");
    // Ours, in communication steps of 0.01 s, against the reference.
    let mut s = open_loop_start();
    for i in 0..100 {
        s = Stepper::default().advance(rhs, i as f64 * 0.01, &s, 0.01).y;
    }
    assert!(bar_ratio(&s, &want) < 1.0, "{s} vs {want}");
}

#[test]
fn dynamics_match_the_paper_pair() {
    let c = coefficients();
    for s in [
        open_loop_start(),
        State::new(1.0, -2.0, 2.5, -6.0),
        State::new(0.0, 0.3, -1.2, 0.4),
    ] {
        for torque in [-3.0, 0.0, 1.0] {
            let free = derivative(&c, Dynamics::Nonlinear, &s, torque);
            let held = held_derivative(&c, Dynamics::Nonlinear, &s, torque);
            assert!((free - paper_pair(&c, &s, torque, false)).amax() < 1e-12);
            assert!((held - paper_pair(&c, &s, torque, true)).amax() < 1e-12);
        }
    }
}

#[test]
fn linear_model_matrices_and_controllability() {
    let c = coefficients();
    let (a, b) = linearization(&c);
    let close = |x: f64, y: f64| (x - y).abs() < 1e-9;
    assert!(
        close(a[(1, 2)], -3.720016830) && close(a[(3, 2)], 6.742530504),
        "{a}"
    );
    assert!(close(b[1], 4.373517798) && close(b[3], -2.927001010), "{b}");
    assert_eq!((a[(0, 1)], a[(2, 3)]), (1.0, 1.0));
    #[rustfmt::skip]
    let published = Matrix4::new(
        0.0, 4.3735, 0.0, 10.8885,
        4.3735, 0.0, 10.8885, 0.0,
        0.0, -2.9270, 0.0, -19.7354,
        -2.9270, 0.0, -19.7354, 0.0,
    );
    let ctrb = controllability_matrix(&c);
    assert!((ctrb - published).amax() < 0.5e-4, "{ctrb}");
    assert_eq!(rank(&ctrb), 4);
    assert_eq!(
        rank(&Matrix4::from_diagonal(&Vector4::new(1.0, 1.0, 0.0, 1.0))),
        3
    );
}

// ---------------------------------------------------------------------------------------------------------------
// Open-loop analysis

fn assert_roots(got: &[Complex<f64>], want: &[f64], tolerance: f64) {
    assert_eq!(got.len(), want.len(), "{got:?} vs {want:?}");
    for (g, w) in got.iter().zip(want) {
        assert!(
            (g.re - w).abs() < tolerance && g.im.abs() < tolerance,
            "{got:?} vs {want:?}"
        );
    }
}

/// G(s0) of the transfer function against C (s0 I − A)⁻¹ B, by a complex linear solve.
fn assert_matches_state_space(tf: &TransferFunction, output: usize, s0: Complex<f64>) {
    let c = coefficients();
    let (a, b) = linearization(&c);
    let eval = |p: &[f64]| {
        p.iter()
            .fold(Complex::new(0.0, 0.0), |acc, &k| acc * s0 + k)
    };
    let g = eval(&tf.num) / eval(&tf.den);
    let resolvent = Matrix4::<Complex<f64>>::identity() * s0 - a.map(|x| Complex::new(x, 0.0));
    let x = resolvent
        .lu()
        .solve(&b.map(|x| Complex::new(x, 0.0)))
        .unwrap();
    assert!(
        (g - x[output]).norm() < 1e-12 * x[output].norm().max(1.0),
        "G{}: {g} vs {}",
        output + 1,
        x[output]
    );
}

#[test]
fn transfer_functions_match_tables_3_and_4() {
    let c = coefficients();
    let [g1, g2, g3, g4] = transfer_functions(&c);
    for (i, tf) in [&g1, &g2, &g3, &g4].into_iter().enumerate() {
        assert_matches_state_space(tf, i, Complex::new(1.3, 0.7));
        assert_matches_state_space(tf, i, Complex::new(-0.4, 2.0));
    }
    // Table 2's closed forms, from the coefficients.
    let zero = (c.k5 / (c.k4 + c.torque_ratio * c.k2)).sqrt();
    let pole = (c.k1 * c.k5 / c.delta()).sqrt();
    let poles = [pole, 0.0, 0.0, -pole];
    for tf in [&g1, &g2, &g3, &g4] {
        assert_roots(&tf.poles(), &poles, 1e-9);
    }
    assert_roots(&g1.zeros(), &[zero, -zero], 1e-9);
    assert_roots(&g2.zeros(), &[zero, 0.0, -zero], 1e-9);
    assert_roots(&g3.zeros(), &[0.0, 0.0], 1e-9);
    assert_roots(&g4.zeros(), &[0.0, 0.0, 0.0], 1e-9);
    // Tables 3 and 4, to the printed digits.
    assert!((pole - 2.596638).abs() < 0.5e-6 && (zero - 2.062).abs() < 0.5e-3);
    assert!((g1.gain() - 4.3735).abs() < 0.5e-4 && (g2.gain() - 4.3735).abs() < 0.5e-4);
    assert!((g3.gain() + 2.927).abs() < 0.5e-3 && (g4.gain() + 2.927).abs() < 0.5e-3);
    assert_eq!(
        g1.to_string(),
        "4.3735 (s-2.062)(s+2.062) / (s^2 (s-2.597)(s+2.597))"
    );
    assert_eq!(
        g2.to_string(),
        "4.3735 s (s-2.062)(s+2.062) / (s^2 (s-2.597)(s+2.597))"
    );
    assert_eq!(g3.to_string(), "-2.9270 s^2 / (s^2 (s-2.597)(s+2.597))");
    assert_eq!(g4.to_string(), "-2.9270 s^3 / (s^2 (s-2.597)(s+2.597))");
    assert_roots(&open_loop_poles(&c), &poles, 1e-6);
}

// ---------------------------------------------------------------------------------------------------------------
// The controller design

fn paper_gains() -> Gains {
    design_gains(&coefficients(), &ControllerParams::default()).expect("the paper's design works")
}

/// Eigenvalues of A − B K, sorted by real part then imaginary part.
fn closed_loop_eigenvalues(k: &RowVector4<f64>) -> Vec<Complex<f64>> {
    let (a, b) = linearization(&coefficients());
    let mut eig: Vec<_> = (a - b * k).complex_eigenvalues().iter().copied().collect();
    eig.sort_by(|x, y| x.re.total_cmp(&y.re).then(x.im.total_cmp(&y.im)));
    eig
}

/// Roots of the monic quartic s⁴ + p3 s³ + p2 s² + p1 s + p0 from its companion matrix, sorted likewise.
fn quartic_roots(p: [f64; 4]) -> Vec<Complex<f64>> {
    #[rustfmt::skip]
    let companion = Matrix4::new(
        -p[3], -p[2], -p[1], -p[0],
        1.0, 0.0, 0.0, 0.0,
        0.0, 1.0, 0.0, 0.0,
        0.0, 0.0, 1.0, 0.0,
    );
    let mut r: Vec<_> = companion.complex_eigenvalues().iter().copied().collect();
    r.sort_by(|x, y| x.re.total_cmp(&y.re).then(x.im.total_cmp(&y.im)));
    r
}

#[test]
fn gains_match_model_md() {
    let gains = paper_gains();
    let k1 = RowVector4::new(0.0, -0.806448, -21.563439, -38.786121);
    let k2 = RowVector4::new(-0.483869, -1.612896, -13.705567, -7.534684);
    assert!((gains.mode1 - k1).amax() < 0.5e-6, "{}", gains.mode1);
    assert!((gains.mode2 - k2).amax() < 0.5e-6, "{}", gains.mode2);
    // The paper's text names K_canon = [0, 15, 61, 110]: that changes K1(3) only.
    let (a, b) = linearization(&coefficients());
    let text = place_canonical(&a, &b, [0.0, 15.0, 61.0, 110.0]).unwrap();
    assert!((text[2] + 20.840444).abs() < 0.5e-6, "{text}");
    // eig(A − B K2) of docs/model.md.
    let eig = closed_loop_eigenvalues(&gains.mode2);
    let published = [
        Complex::new(-12.7244, 0.0),
        Complex::new(-0.88769, -0.79124),
        Complex::new(-0.88769, 0.79124),
        Complex::new(-0.50020, 0.0),
    ];
    for (e, p) in eig.iter().zip(published) {
        assert!((e - p).norm() < 1e-4, "{eig:?}");
    }
    // And the canonical promise in general: canon [c1..c4] gives s⁴ + c4 s³ + (c3 − 6.742531) s² + c2 s + c1.
    let a43 = a[(3, 2)];
    for canon in [
        [9.0, 30.0, 38.0, 15.0],
        [9.0, 15.0, 61.0, 110.0],
        [1.0, 2.0, 30.0, 4.0],
    ] {
        let k = place_canonical(&a, &b, canon).unwrap();
        let want = quartic_roots([canon[0], canon[1], canon[2] - a43, canon[3]]);
        for (e, w) in closed_loop_eigenvalues(&k).iter().zip(&want) {
            assert!(
                (e - w).norm() < 1e-6 * w.norm().max(1.0),
                "{canon:?}: {e} vs {w}"
            );
        }
    }
}

#[test]
fn gains_follow_the_parameters() {
    // Another plant: the design is computed, not copied. The closed loop still has the promised polynomial.
    let params = Params {
        rod_length: 1.0,
        torque_ratio: 3.0,
        ..Params::default()
    };
    let c = params.coefficients();
    let (a, b) = linearization(&c);
    let gains = design_gains(&c, &ControllerParams::default()).unwrap();
    let canon = ControllerParams::default().canon_mode2;
    let mut eig: Vec<_> = (a - b * gains.mode2)
        .complex_eigenvalues()
        .iter()
        .copied()
        .collect();
    eig.sort_by(|x, y| x.re.total_cmp(&y.re).then(x.im.total_cmp(&y.im)));
    let want = quartic_roots([canon[0], canon[1], canon[2] - a[(3, 2)], canon[3]]);
    for (e, w) in eig.iter().zip(&want) {
        assert!((e - w).norm() < 1e-6 * w.norm().max(1.0), "{e} vs {w}");
    }
    assert!((gains.mode2 - paper_gains().mode2).amax() > 0.1);
}

// ---------------------------------------------------------------------------------------------------------------
// The closed loop against an independent reference

/// The paper's pair `k1 ẍ + k2 C θ̈ = T + k6 S θ̇²`, `k3 C ẍ + k4 θ̈ = k5 S − K T` solved numerically: an
/// implementation independent of `dynamics.rs`. `held`: the rider holds the rod, so θ̇ = 0 and the pair is solved
/// with ω = 0 for ẍ; θ̈ is discarded (the rider's torque that cancels it is not modelled).
fn paper_pair(c: &Coefficients, s: &State, torque: f64, held: bool) -> State {
    let omega = if held { 0.0 } else { s[3] };
    let (sin, cos) = s[2].sin_cos();
    let mass = Matrix2::new(c.k1, c.k2 * cos, c.k3 * cos, c.k4);
    let forces = Vector2::new(
        torque + c.k6 * sin * omega * omega,
        c.k5 * sin - c.torque_ratio * torque,
    );
    let acc = mass
        .lu()
        .solve(&forces)
        .expect("the mass matrix is regular");
    if held {
        State::new(s[1], acc[0], 0.0, 0.0)
    } else {
        State::new(s[1], acc[0], s[3], acc[1])
    }
}

/// docs/model.md's control law written out again, with the gains the design produced (checked against the printed
/// ones in `gains_match_model_md`) and the scenario constants of docs/model.md.
#[derive(Clone, Copy)]
struct PaperLaw {
    k1: RowVector4<f64>,
    k2: RowVector4<f64>,
    theta_i: f64,
    v_ref: f64,
    /// x_f, from the reference integration up to t_h.
    x_f: f64,
}

const T_HOLD: f64 = 3.0;

impl PaperLaw {
    fn new(gains: &Gains) -> PaperLaw {
        let theta_i = PI / 12.0;
        let mut law = PaperLaw {
            k1: gains.mode1,
            k2: gains.mode2,
            theta_i,
            v_ref: 10.0 * (1.05 * theta_i).tanh(),
            x_f: 0.0,
        };
        let at_switch = law.reference_at(T_HOLD);
        law.x_f = at_switch[0] + 3.2 * at_switch[1];
        law
    }

    fn mode1(&self, s: &State) -> f64 {
        (self.k1 * (s - State::new(0.0, self.v_ref, self.theta_i, 0.0)))[0]
    }

    fn mode2(&self, s: &State) -> f64 {
        -(self.k2 * (s - State::new(self.x_f, 0.0, 0.0, 0.0)))[0]
    }

    /// The reference closed loop at `t`: the held plant to min(t, t_h), then the free plant, by DOP853.
    fn reference_at(&self, t: f64) -> State {
        let c = coefficients();
        let s0 = State::new(0.0, 0.0, self.theta_i, 0.0);
        let held = reference(
            |_, s| paper_pair(&c, s, self.mode1(s), true),
            0.0,
            &s0,
            t.min(T_HOLD),
        );
        if t <= T_HOLD {
            return held;
        }
        reference(
            |_, s| paper_pair(&c, s, self.mode2(s), false),
            T_HOLD,
            &held,
            t,
        )
    }
}

fn paper_closed_loop() -> ClosedLoop {
    ClosedLoop::from_rest(
        Params::default(),
        Dynamics::Nonlinear,
        ControllerParams::default(),
    )
    .expect("the paper's scenario is valid")
}

/// Advances `closed_loop` to `t` in steps of (at most) `h`, the last one shortened.
fn run_to(closed_loop: &mut ClosedLoop, t: f64, h: f64) {
    let steps = ((t - closed_loop.t) / h - 1e-9).ceil().max(0.0) as usize;
    let start = closed_loop.t;
    for i in 1..=steps {
        let next = if i == steps { t } else { start + i as f64 * h };
        closed_loop
            .advance(next - closed_loop.t, &Stepper::default())
            .unwrap();
    }
}

#[test]
fn closed_loop_reproduces_the_reference_table() {
    let law = PaperLaw::new(&paper_gains());
    let at_switch = law.reference_at(T_HOLD);
    // The reference against docs/model.md's table, to its printed digits (and never looser than 1e-6).
    let close = |got: f64, want: f64, half_unit: f64| (got - want).abs() <= half_unit.max(1e-6);
    assert!(close(law.v_ref, 2.681685, 0.5e-6));
    assert!(
        close(at_switch[0], 6.544749, 0.5e-6) && close(at_switch[1], 2.416747, 0.5e-6),
        "{at_switch}"
    );
    assert!(close(law.x_f, 14.27834, 0.5e-5), "{}", law.x_f);
    assert!(close(law.reference_at(20.0)[0], 14.27733, 0.5e-5));
    assert!(
        close(law.mode1(&at_switch), 0.21366, 0.5e-5)
            && close(law.mode2(&at_switch), 3.74403, 0.5e-5)
    );
    let rows = [
        (0.0, [0.0, 0.0, 0.2617993878, 0.0, 2.162639402]),
        (
            1.0,
            [1.734048839, 2.338117454, 0.2617993878, 0.0, 0.2770693405],
        ),
        (
            3.1,
            [
                6.839444977,
                3.310935914,
                0.2323499306,
                -0.4818299568,
                1.294796391,
            ],
        ),
        (
            5.0,
            [
                12.16770279,
                1.55896555,
                -0.1674409318,
                0.0507843499,
                -0.4190516173,
            ],
        ),
        (
            10.0,
            [
                14.12609553,
                0.07188075899,
                -0.004823444599,
                0.001741277369,
                -0.01071871554,
            ],
        ),
    ];
    for (t, row) in rows {
        let s = law.reference_at(t);
        let torque = if t < T_HOLD {
            law.mode1(&s)
        } else {
            law.mode2(&s)
        };
        for (got, want) in s.iter().chain([torque].iter()).zip(row) {
            assert!(close(*got, want, 0.0), "t = {t}: {got} vs {want}");
        }
    }

    // ClosedLoop, in steps of 0.01 s and in steps of 0.7 s that straddle the switch, against the reference.
    for h in [0.01, 0.7] {
        let mut closed_loop = paper_closed_loop();
        for (t, _) in rows.iter().skip(1) {
            run_to(&mut closed_loop, *t, h);
            let want = law.reference_at(*t);
            let error = (closed_loop.s - want).abs().max();
            assert!(
                error < 1e-8,
                "h = {h}, t = {t}: {} vs {want}",
                closed_loop.s
            );
            let want_torque = if *t < T_HOLD {
                law.mode1(&want)
            } else {
                law.mode2(&want)
            };
            assert!((closed_loop.torque() - want_torque).abs() < 1e-8);
        }
        assert!(
            (closed_loop.x_target - law.x_f).abs() < 1e-9,
            "the latched target"
        );
        run_to(&mut closed_loop, 20.0, h);
        assert!((closed_loop.s[0] - law.reference_at(20.0)[0]).abs() < 1e-8);
    }

    // The switch instant: at t = t_h exactly the mode is already 2; the torque jumps from mode 1's to mode 2's.
    let mut closed_loop = paper_closed_loop();
    run_to(&mut closed_loop, T_HOLD, 0.25);
    assert_eq!(closed_loop.mode, Mode::Balance);
    assert!((closed_loop.s - at_switch).abs().max() < 1e-9);
    let before = control::torque(
        Mode::Hold,
        &closed_loop.gains,
        &closed_loop.cp,
        &closed_loop.s,
        closed_loop.v_ref,
        0.0,
    );
    assert!((before - 0.21366).abs() < 0.5e-5 && (closed_loop.torque() - 3.74403).abs() < 0.5e-5);
    assert_eq!(
        closed_loop.x_target,
        stop_target(&closed_loop.s, &closed_loop.cp)
    );
}

#[test]
fn closed_loop_peak_velocity_and_lowest_tilt() {
    // docs/model.md: peak v after release 3.652 m/s at t ≈ 3.31 s; min θ −0.1781 rad at t ≈ 4.62 s.
    let mut closed_loop = paper_closed_loop();
    run_to(&mut closed_loop, T_HOLD, 0.5);
    let (mut peak_v, mut peak_t, mut min_theta, mut min_t) = (0.0f64, 0.0, 0.0f64, 0.0);
    while closed_loop.t < 6.0 {
        closed_loop.advance(1e-3, &Stepper::default()).unwrap();
        if closed_loop.s[1] > peak_v {
            (peak_v, peak_t) = (closed_loop.s[1], closed_loop.t);
        }
        if closed_loop.s[2] < min_theta {
            (min_theta, min_t) = (closed_loop.s[2], closed_loop.t);
        }
    }
    assert!(
        (peak_v - 3.652).abs() < 0.5e-3 && (peak_t - 3.31).abs() < 0.005,
        "{peak_v} at {peak_t}"
    );
    assert!(
        (min_theta + 0.1781).abs() < 0.5e-4 && (min_t - 4.62).abs() < 0.005,
        "{min_theta} at {min_t}"
    );
}

#[test]
#[ignore = "measurement: cargo test --release --test domain work_precision -- --ignored --nocapture"]
fn work_precision() {
    for tol in [1e-8, 1e-9, 1e-10, 1e-11, 1e-12, 1e-13, 1e-14] {
        let (worst, report) =
            run_bar_unchecked(&Stepper::with_tolerance(tol), &falling_rod_cases());
        eprintln!("tolerance {tol:e}: worst {worst:.4} of the bar\n{report}");
    }
}
