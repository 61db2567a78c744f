//! The domain against independent references: a tight DOP853 integration (the `ode_solvers` crate, a different
//! method from ours), the matrix exponential, closed forms, and the figures of model.md and the paper.

use std::f64::consts::PI;

use ode_solvers::{Dop853, OutputType, System};
use segway_fmu::integrate::Stepper;
use segway_fmu::segway::{derivative, Coefficients, Dynamics, Params, State};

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

#[test]
fn integrator_meets_the_bar_on_the_falling_rod() {
    let (worst, report) = run_bar(&Stepper::default(), &falling_rod_cases());
    eprintln!("falling rod, default stepper:\n{report}worst: {worst:.3} of the bar");
    assert!(worst < 0.1, "the margin is 10x");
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
