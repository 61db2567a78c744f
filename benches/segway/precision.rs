//! Work against precision: the plant's stepper against plain RK4, per communication step and over the whole
//! closed-loop scenario, both measured against an independent reference (DOP853 of the `ode_solvers` crate at
//! rtol 1e-15, a different method from ours; its own uncertainty is estimated as its change from rtol 1e-14 and
//! printed beside every error). Deterministic: no timing here, the work is counted in
//! right-hand-side evaluations.

use ode_solvers::{Dop853, OutputType, System};
use segway_fmu::integrate::Stepper;
use segway_fmu::segway::control::stop_target;
use segway_fmu::segway::scenario::ClosedLoop;
use segway_fmu::segway::{derivative, Coefficients, Dynamics, Mode, Params, State};

use crate::paper::{self, SCENARIO_END};
use crate::stats::{array, num, object};

// ---------------------------------------------------------------------------------------------------------------
// The reference

/// ode_solvers works on its own nalgebra version: its vectors are converted at the border. Every right-hand side
/// here is autonomous (the torque is constant in a step, the controller is state feedback), so no time component
/// is needed.
type RefVector = ode_solvers::Vector4<f64>;

struct Rhs<F>(F);

impl<F: Fn(&State) -> State> System<f64, RefVector> for Rhs<F> {
    fn system(&self, _: f64, y: &RefVector, dy: &mut RefVector) {
        let d = (self.0)(&State::new(y[0], y[1], y[2], y[3]));
        *dy = RefVector::new(d[0], d[1], d[2], d[3]);
    }
}

/// The reference's tolerance, and the looser one whose difference from it estimates the reference's error.
const REFERENCE_RTOL: f64 = 1e-15;
const CHECK_RTOL: f64 = 1e-14;

/// `y(span)` of the autonomous `y' = f(y)` from `y0`, by DOP853 at `rtol` (atol = rtol·1e-3).
fn reference_with(rtol: f64, f: impl Fn(&State) -> State, y0: &State, span: f64) -> State {
    let y = RefVector::new(y0[0], y0[1], y0[2], y0[3]);
    #[rustfmt::skip]
    let mut solver = Dop853::from_param(
        Rhs(f), 0.0, span, span, y, rtol, rtol * 1e-3,
        0.9, 0.0, 0.333, 6.0, span, 0.0, 100_000_000, u32::MAX, OutputType::Sparse,
    );
    solver.integrate().expect("the reference integration succeeds");
    let last = solver.y_out().last().expect("an output");
    State::new(last[0], last[1], last[2], last[3])
}

fn reference(f: impl Fn(&State) -> State, y0: &State, span: f64) -> State {
    reference_with(REFERENCE_RTOL, f, y0, span)
}

/// The error measure of the table: the largest `|error| / (|reference| + 1e-3)` over the four components —
/// relative where a component is large, absolute (×1e3) near zero; the plant's accuracy bar (1e-9 relative plus
/// 1e-12 absolute) is 1e-9 on this scale.
fn scaled_error(got: &State, want: &State) -> f64 {
    (0..4).map(|i| (got[i] - want[i]).abs() / (want[i].abs() + 1e-3)).fold(0.0, f64::max)
}

// ---------------------------------------------------------------------------------------------------------------
// The baseline a user would write: classical RK4 at fixed substeps

/// `n` classical RK4 steps over `span`; 4n right-hand-side evaluations.
fn rk4(f: impl Fn(&State) -> State, y0: &State, span: f64, n: usize) -> State {
    let h = span / n as f64;
    let mut y = *y0;
    for _ in 0..n {
        let k1 = f(&y);
        let k2 = f(&(y + k1 * (h / 2.0)));
        let k3 = f(&(y + k2 * (h / 2.0)));
        let k4 = f(&(y + k3 * h));
        y += (k1 + (k2 + k3) * 2.0 + k4) * (h / 6.0);
    }
    y
}

/// RK4 substep counts of the sweeps: 1, 2, 4, …, 2^max_power.
fn substeps(max_power: u32) -> impl Iterator<Item = usize> {
    (0..=max_power).map(|p| 1usize << p)
}

/// Stepper tolerances of the sweeps, from the loosest to the tightest it accepts.
const TOLERANCES: [f64; 11] = [1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11, 1e-12, 1e-13];

/// One point of a work–precision curve.
#[derive(Clone, Copy, Debug)]
struct Point {
    /// Right-hand-side evaluations.
    work: f64,
    error: f64,
    /// The stepper's tolerance or RK4's substep count.
    setting: f64,
}

fn points(points: &[Point]) -> String {
    array(points.iter().map(|p| {
        object(&[("work", num(p.work)), ("error", num(p.error)), ("setting", num(p.setting))])
    }))
}


// ---------------------------------------------------------------------------------------------------------------
// One communication step of the plant

/// The torque of the one-step cases, N·m: the paper's open-loop step (docs/model.md, Figure 2).
const STEP_TORQUE: f64 = 1.0;

/// Start states of the one-step cases: the paper's start, and the falling rod of the open-loop step at t = 1 s
/// (θ = −0.66 rad, ω = −2.5 rad/s) and t = 2 s (past the horizontal, spinning).
fn step_starts(c: &Coefficients) -> Vec<State> {
    let start = State::new(0.0, 0.0, segway_fmu::fmus::plant::PAPER_TILT, 0.0);
    let f = |s: &State| derivative(c, Dynamics::Nonlinear, s, STEP_TORQUE);
    vec![start, reference(f, &start, 1.0), reference(f, &start, 2.0)]
}

/// The plant's accuracy bar on the error scale of [`scaled_error`].
const BAR: f64 = 1e-9;

/// Errors below this, relative (about ten units in the last place of a double), or below twice the reference's
/// uncertainty, cannot be told from roundoff: no integrator is "more accurate" there, so no work is matched.
const FLOOR_RELATIVE: f64 = 2e-15;

/// The error below which a result is at the floor, for results of size `scale`.
fn floor(uncertainty: f64, scale: f64) -> f64 {
    (2.0 * uncertainty).max(FLOOR_RELATIVE * scale)
}

/// The fewest RK4 substeps whose error is at most `target`: doubling, then bisection (the error falls
/// monotonically with the substeps until roundoff takes over); `None` beyond 2^max_power.
fn rk4_substeps_for(error_at: impl Fn(usize) -> f64, target: f64, max_power: u32) -> Option<usize> {
    // A blown-up (NaN) run is not within any target.
    let within = |substeps: usize| error_at(substeps) <= target;
    let mut hi = 1;
    while !within(hi) {
        if hi >= 1 << max_power {
            return None;
        }
        hi *= 2;
    }
    let mut lo = hi / 2; // error_at(lo) > target, or lo = 0
    while hi - lo > 1 {
        let mid = (lo + hi) / 2;
        if !within(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(hi)
}

/// Per communication step h: the stepper's work and error at its default tolerance; RK4's error at the same work;
/// the RK4 work that reaches the stepper's error (when that error is above the reference's uncertainty) and the
/// bar; the fewest evaluations within the bar on the stepper's tolerance sweep; and both curves.
fn one_step(quick: bool) -> (String, String) {
    let c = Params::default().coefficients();
    let f = |s: &State| derivative(&c, Dynamics::Nonlinear, s, STEP_TORQUE);
    let starts = step_starts(&c);
    let step_sizes: &[f64] = if quick { &[1e-3, 0.1] } else { &[1e-4, 1e-3, 1e-2, 0.1, 0.5, 1.0] };
    let max_power = if quick { 10 } else { 16 };
    let mut console = format!(
        "  {:<6} | {:>5} | {:>8} | {:>16} | {:>22} | {:>14} | {:>15} | {}\n",
        "h [s]", "evals", "error", "RK4, same work", "RK4 for the same error", "RK4 in the bar",
        "stepper in bar", "ref. uncertainty"
    );
    let mut rows = Vec::new();
    for &h in step_sizes {
        let references: Vec<State> = starts.iter().map(|s| reference(f, s, h)).collect();
        let uncertainty = starts
            .iter()
            .zip(&references)
            .map(|(s, want)| scaled_error(&reference_with(CHECK_RTOL, f, s, h), want))
            .fold(0.0, f64::max);
        // Worst error and most work over the start states.
        let stepper_at = |stepper: Stepper| {
            let mut point = Point { work: 0.0, error: 0.0, setting: stepper.tolerance() };
            for (s, want) in starts.iter().zip(&references) {
                let out = stepper.advance(|_, y| derivative(&c, Dynamics::Nonlinear, y, STEP_TORQUE), 0.0, s, h);
                point.work = point.work.max(out.evaluations as f64);
                point.error = point.error.max(scaled_error(&out.y, want));
            }
            point
        };
        let rk4_error = |n: usize| {
            let errors = starts.iter().zip(&references).map(|(s, want)| scaled_error(&rk4(f, s, h, n), want));
            errors.fold(0.0, f64::max)
        };
        let rk4_at = |n: usize| Point { work: 4.0 * n as f64, error: rk4_error(n), setting: n as f64 };
        let ours = stepper_at(Stepper::default());
        let stepper_curve: Vec<Point> = TOLERANCES.iter().map(|&tol| stepper_at(Stepper::with_tolerance(tol))).collect();
        let rk4_curve: Vec<Point> = substeps(max_power).map(rk4_at).collect();
        let same_work = rk4_at(((ours.work / 4.0).round() as usize).max(1));
        // The error scale is relative already.
        let resolved = ours.error > floor(uncertainty, 1.0);
        let rk4_for_ours = resolved.then(|| rk4_substeps_for(rk4_error, ours.error, max_power)).flatten();
        let rk4_for_bar = rk4_substeps_for(rk4_error, BAR, max_power);
        let stepper_for_bar = stepper_curve.iter().filter(|p| p.error <= BAR).map(|p| p.work).fold(f64::INFINITY, f64::min);
        let substeps_text = |n: Option<usize>| n.map_or("not reached".to_string(), |n| format!("{}", 4 * n));
        console += &format!(
            "  {h:<6} | {:>5} | {:>8.1e} | {:>16.1e} | {:>22} | {:>14} | {:>15} | {uncertainty:.1e}\n",
            ours.work,
            ours.error,
            same_work.error,
            if resolved { substeps_text(rk4_for_ours) } else { "(at the floor)".to_string() },
            substeps_text(rk4_for_bar),
            stepper_for_bar,
        );
        let optional = |n: Option<usize>| n.map_or("null".into(), |n| num(4.0 * n as f64));
        rows.push(object(&[
            ("h", num(h)),
            ("reference_uncertainty", num(uncertainty)),
            ("resolved", (if resolved { "true" } else { "false" }).into()),
            ("stepper", points(&[ours])),
            ("rk4_same_work", points(&[same_work])),
            ("rk4_work_for_stepper_error", optional(rk4_for_ours)),
            ("rk4_work_for_bar", optional(rk4_for_bar)),
            ("stepper_work_for_bar", num(stepper_for_bar)),
            ("stepper_curve", points(&stepper_curve)),
            ("rk4_curve", points(&rk4_curve)),
        ]));
    }
    console += &format!(
        "  reference: DOP853 at rtol {REFERENCE_RTOL:e}; its uncertainty is its change from rtol {CHECK_RTOL:e}\n"
    );
    let json = object(&[
        ("torque", num(STEP_TORQUE)),
        ("bar", num(BAR)),
        ("starts", array(starts.iter().map(|s| array(s.iter().map(|&x| num(x)))))),
        ("rows", array(rows)),
    ]);
    (json, console)
}

// ---------------------------------------------------------------------------------------------------------------
// The 20 s closed-loop scenario

/// x(20) of the scenario with each mode's span integrated by `integrate(f, y0, span)`, `f` the closed loop's
/// right-hand side in that mode (the domain's `ClosedLoop::derivative`): for the integrators that are not the
/// plant's. The switch latches the stop target from the state at t_h, as `ClosedLoop::advance` does.
fn run_by_spans(mut integrate: impl FnMut(&dyn Fn(&State) -> State, &State, f64) -> State) -> State {
    let rhs_of = |at: ClosedLoop| {
        move |s: &State| {
            let mut here = at;
            here.s = *s;
            here.derivative()
        }
    };
    let start = paper::closed_loop();
    let t_hold = start.cp.t_hold;
    let at_switch = integrate(&rhs_of(start), &start.s, t_hold);
    let released = ClosedLoop {
        s: at_switch,
        t: t_hold,
        mode: Mode::Balance,
        x_target: stop_target(&at_switch, &start.cp),
        ..start
    };
    integrate(&rhs_of(released), &at_switch, SCENARIO_END - t_hold)
}

/// The scenario's x(20) error against work: the stepper driven as the closed-loop FMU drives it (one `advance`
/// per communication step h, default tolerance), the stepper over whole mode spans at each tolerance, and RK4 at
/// fixed steps (the switch on a step boundary).
fn closed_loop(quick: bool) -> (String, String) {
    let want = run_by_spans(|f, y0, span| reference(f, y0, span));
    let check = run_by_spans(|f, y0, span| reference_with(CHECK_RTOL, f, y0, span));
    let error = |s: &State| (s[0] - want[0]).abs();

    // The domain's closed loop, advanced as the closed-loop FMU advances it.
    let advanced = |stepper: Stepper, h: f64| {
        let mut closed_loop = paper::closed_loop();
        let mut work = 0u64;
        for _ in 0..(SCENARIO_END / h).round() as usize {
            work += closed_loop.advance(h, &stepper).expect("the scenario runs") as u64;
        }
        (work as f64, error(&closed_loop.s))
    };
    let per_communication_step = |stepper: Stepper, h: f64| {
        let (work, error) = advanced(stepper, h);
        Point { work, error, setting: h }
    };
    let communication_steps: &[f64] = if quick { &[0.1] } else { &[1e-3, 1e-2, 0.1, 1.0] };
    let fmu_points: Vec<Point> =
        communication_steps.iter().map(|&h| per_communication_step(Stepper::default(), h)).collect();
    let stepper_curve: Vec<Point> = TOLERANCES
        .iter()
        .map(|&tol| {
            // One advance over the whole 20 s: the closed loop splits it at t_h.
            let (work, error) = advanced(Stepper::with_tolerance(tol), SCENARIO_END);
            Point { work, error, setting: tol }
        })
        .collect();
    // RK4 at n steps per second: the switch at 3 s is always on a step boundary.
    let rk4_run = |n: usize| {
        let mut work = 0u64;
        let end = run_by_spans(|f, y0, span| {
            let steps = (span * n as f64).round() as usize;
            work += 4 * steps as u64;
            rk4(f, y0, span, steps)
        });
        Point { work: work as f64, error: error(&end), setting: 1.0 / n as f64 }
    };
    let max_power = if quick { 10 } else { 16 };
    let rk4_curve: Vec<Point> = substeps(max_power).map(rk4_run).collect();
    let uncertainty = (check[0] - want[0]).abs();
    let mut console = format!(
        "  reference x(20) = {:.9} m (DOP853 rtol {REFERENCE_RTOL:e}; change from rtol {CHECK_RTOL:e}: {uncertainty:.1e} m)\n",
        want[0],
    );
    console += "  stepper per communication step (as the closed-loop FMU), default tolerance:\n";
    let mut rk4_for_fmu = Vec::new();
    let at_floor = floor(uncertainty, want[0].abs());
    for p in &fmu_points {
        let rk4_steps = (p.error > at_floor)
            .then(|| rk4_substeps_for(|n| rk4_run(n).error, p.error, max_power))
            .flatten();
        let rk4_work = rk4_steps.map(|n| rk4_run(n).work);
        rk4_for_fmu.push(rk4_work.map_or("null".into(), num));
        console += &format!(
            "    h = {:<6} work {:>9} error {:.2e} m; RK4 for the same error: {}\n",
            p.setting,
            p.work,
            p.error,
            match rk4_work {
                Some(w) => format!("{w:.0} evaluations"),
                None if p.error <= at_floor => "(at the floor of double precision)".into(),
                None => "not reached".into(),
            }
        );
    }
    let json = object(&[
        ("x20", num(want[0])),
        ("reference_uncertainty", num(uncertainty)),
        ("per_communication_step", points(&fmu_points)),
        ("rk4_work_for_per_communication_step", array(rk4_for_fmu)),
        ("floor", num(at_floor)),
        ("stepper_curve", points(&stepper_curve)),
        ("rk4_curve", points(&rk4_curve)),
    ]);
    (json, console)
}

/// Both studies: (JSON, console text).
pub fn run(quick: bool) -> (String, String) {
    let (step_json, step_console) = one_step(quick);
    let (loop_json, loop_console) = closed_loop(quick);
    let json = object(&[("one_step", step_json), ("closed_loop", loop_json)]);
    let console = format!(
        "2. Work against precision (error = max |e| / (|ref| + 1e-3); the plant's bar is 1e-9)\n\
         one communication step, T = {STEP_TORQUE} N.m, worst of {} start states:\n{step_console}\
         20 s closed-loop scenario, error in x(20):\n{loop_console}",
        3
    );
    (json, console)
}
