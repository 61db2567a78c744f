//! The stepper the plant uses inside a communication step: one classical RK4 step where its embedded error
//! estimate allows, else Gragg–Bulirsch–Stoer extrapolation of the modified midpoint rule, with step-size and order
//! control (after Hairer, Nørsett & Wanner, *Solving ODEs I*, II.9, ODEX).
//!
//! Why this method:
//! - The bar is tight: per communication step (1e-4 s to 1 s, input held or ramped), every component within
//!   1e-9 relative plus 1e-12 absolute of a tight reference, on a rod that falls over. That asks for a high order.
//!   Extrapolation gives orders 4, 6, …, 18 from one very simple base method.
//! - It has no tableau of magic constants: the whole method is the step-number sequence 2, 4, 6, … and the
//!   Aitken–Neville recurrence, so there is nothing to mistype, and the test references (DOP853, the matrix
//!   exponential) are independent of it.
//! - The order adapts to the step: a short communication step converges after two or three columns (10–17
//!   right-hand-side calls at h = 1e-4 s), a long one uses orders 12–16 and a few macro steps. Fixed substeps
//!   of a fixed-order method would either waste work on short steps or fail the bar when parameters make the
//!   plant faster (the error control sees the plant's own time scales).
//! - Short steps need far less: at h = 1 ms the rod's time scales make one RK4 step exact to about 1e-13, a
//!   thousandth of the bar. So the first macro step tries RK4 over the whole communication step first, judged by
//!   its embedded third-order companion against the promise itself ([`PROBE_RELAXATION`]); that costs four
//!   evaluations and one at the end of the step, which is where the next step starts: a caller that keeps it
//!   (the plant does, see `segway::RateMemo`) spends four per step, as plain RK4 would. When the estimate refuses,
//!   the extrapolation goes on from the two evaluations they share; three are lost.
//! - It is deterministic (no state survives between calls) and allocation-free (fixed arrays on the stack).
//!
//! Error control: the difference between the last two diagonal entries of the extrapolation table, scaled per
//! component by `atol + rtol·max(|y_start|, |y_end|)` and measured in the max norm (the bar is per component).
//! The estimate belongs to the lower of the two orders, so accepting the higher one leaves a margin. See
//! [`Stepper::default`] for the measured figures behind the default tolerance.

use nalgebra::SVector;

/// Columns of the extrapolation table at most: step numbers 2, 4, …, 18, extrapolated order up to 18.
/// Beyond this, roundoff in the extrapolation starts to dominate at the tolerances we allow.
const MAX_COLUMNS: usize = 9;

/// The step number of column `k` (0-based): the harmonic-even sequence 2, 4, 6, … (Deuflhard's choice for
/// Gragg's method; it has the smallest work per order among the usual sequences).
#[inline]
fn step_number(k: usize) -> usize {
    2 * (k + 1)
}

/// Right-hand-side calls to build columns 0..=k, counting the call at the start of the next macro step.
#[inline]
fn cost(k: usize) -> f64 {
    // Column j costs n_j − 1 calls after the shared f(t, y); Σ_{j≤k} (2j + 1) = (k + 1)².
    (1 + (k + 1) * (k + 1)) as f64
}

/// The tightest relative tolerance accepted: below it the extrapolation drowns in roundoff.
pub const TIGHTEST_TOLERANCE: f64 = 1e-13;
/// The loosest relative tolerance accepted: looser asks would not save much and risk the closed loop.
pub const LOOSEST_TOLERANCE: f64 = 1e-3;
/// Absolute tolerance per unit relative tolerance: the bar allows 1e-12 absolute against 1e-9 relative.
const ABSOLUTE_PER_RELATIVE: f64 = 1e-3;
/// The default relative tolerance (see [`Stepper::default`]).
pub const DEFAULT_TOLERANCE: f64 = 1e-12;
/// Macro-step attempts per second of `advance`'s step (and at least this many for shorter steps) before giving
/// up (then the result is NaN and [`Advance::gave_up`] says why). The promise's scenarios take at most 166
/// attempts for a step of 2 s (the falling rod spinning, at the default tolerance), so this leaves a margin of
/// twelve; a system that needs more is too stiff for an explicit method, and crawling on would only make the
/// master wait (seconds for a step of 0.1 ms on a loop with extreme gains) before a result it should not trust.
const ATTEMPTS_PER_SECOND: f64 = 1_000.0;
/// And at most this many for any step, however long (the spinning rod needs about 83 a second, so a single step
/// of 24 s still fits, where the promise covers steps up to 1 s): the work of one call stays bounded, at about
/// 80 ms at the deepest columns.
const MAX_ATTEMPTS: f64 = 2_000.0;
/// The smallest macro step, as a fraction of the communication step, before giving up.
const MIN_STEP_FRACTION: f64 = 1e-12;

/// An integrator for one communication step. `Copy`, no state between calls.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stepper {
    rtol: f64,
    atol: f64,
    /// The tolerance the extrapolation works to (relative, absolute): tighter than `rtol` to cover the
    /// accumulation over macro steps.
    local: (f64, f64),
    /// The tolerance of the RK4 probe (see [`rk4_probe`]).
    probe: (f64, f64),
    /// The first target column, from the tolerance (worked out once, not at every call).
    initial_target: usize,
}

/// The result of [`Stepper::advance`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Advance<const N: usize> {
    /// The state at the end of the step.
    pub y: SVector<f64, N>,
    /// Right-hand-side calls made.
    pub evaluations: u32,
    /// Why the stepper stopped before the end of the step, when it did (then `y` is NaN).
    pub gave_up: Option<GaveUp>,
}

/// Why [`Stepper::advance`] stopped before the end of its step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum GaveUp {
    /// The error control wanted more macro steps than the step's budget allows (the system is too stiff here).
    TooManySubsteps { t: f64, substeps: u32, last_substep: f64 },
    /// The error control shrank the macro step below [`MIN_STEP_FRACTION`] of the step (a singularity).
    SubstepTooSmall { t: f64, last_substep: f64 },
}

impl std::fmt::Display for GaveUp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            GaveUp::TooManySubsteps { t, substeps, last_substep } => write!(
                f,
                "the stepper gave up at t = {t} after {substeps} substeps (the last {last_substep:e} s long): the \
                 system is too stiff here for its error control (shorter communication steps or milder \
                 parameters help)"
            ),
            GaveUp::SubstepTooSmall { t, last_substep } => write!(
                f,
                "the stepper gave up at t = {t}: its error control asked for a substep of {last_substep:e} s, \
                 which means the solution is singular there or the system too stiff for its error control"
            ),
        }
    }
}

impl Default for Stepper {
    /// Relative tolerance [`DEFAULT_TOLERANCE`] = 1e-12, chosen from measurements (tests/domain.rs,
    /// `work_precision`): one step of h from states along the falling rod (T = 1 and a ramp 1 → 3 N·m, θ0 = π/12,
    /// up to t = 4 s where the rod spins at 7 rad/s), all three plant variants, against DOP853 at rtol 1e-13.
    /// Worst error in units of the bar (1e-9 relative + 1e-12 absolute per component) and most right-hand-side
    /// calls per step:
    ///
    /// | tolerance | worst / bar | h = 1e-4 | 1e-3 | 1e-2 | 0.1 | 0.5 | 1 |
    /// |---|---|---|---|---|---|---|---|
    /// | 1e-10 | 0.39 | 10 | 26 | 65 | 447 | 900 | 1406 |
    /// | 1e-11 | 0.13 | 17 | 26 | 65 | 512 | 1021 | 1605 |
    /// | 1e-12 | 0.007 | 17 | 26 | 82 | 577 | 1151 | 1824 |
    ///
    /// (measured before the RK4 probe, which now adds three calls where it fails: 20, 29, 85, 580, 1154, 1827
    /// at most for 1e-12, worst 0.003 of the bar; where it succeeds, a step costs 5 calls.) 1e-11 misses the
    /// required 10x margin; 1e-12 keeps 150x for 10–25 % more work. The worst cases are components passing near
    /// zero (v = −0.2 m/s while the rod spins), where the bar is nearly absolute. The closed loop (continuous
    /// feedback in both modes, and the plant under a held controller torque) is easier: worst 0.003 of the bar
    /// with at most 5, 20, 29, 85, 442, 834 calls for the same step sizes. From the upright start, 1 s of falling
    /// rod in one call takes 330 calls (error 1.7e-13; at tolerance 1e-6: 118 calls, error 4.9e-8).
    fn default() -> Self {
        DEFAULT_STEPPER
    }
}

/// [`Stepper::with_tolerance`]`(DEFAULT_TOLERANCE)`, worked out once (a unit test checks it): models that step
/// with the default make one per communication step, and the logarithm in `with_tolerance` is not free.
const DEFAULT_STEPPER: Stepper = Stepper {
    rtol: DEFAULT_TOLERANCE,
    atol: DEFAULT_TOLERANCE * ABSOLUTE_PER_RELATIVE,
    local: (DEFAULT_TOLERANCE * LOCAL_SAFETY, DEFAULT_TOLERANCE * LOCAL_SAFETY * ABSOLUTE_PER_RELATIVE),
    probe: (DEFAULT_TOLERANCE * PROBE_RELAXATION, DEFAULT_TOLERANCE * PROBE_RELAXATION * ABSOLUTE_PER_RELATIVE),
    initial_target: MAX_TARGET,
};

/// The extrapolation's local tolerance as a fraction of the requested one.
const LOCAL_SAFETY: f64 = 0.1;
/// The RK4 probe's tolerance as a multiple of the requested one: 1e-10 at the default, a tenth of the promised
/// 1e-9. Its estimate is of the third-order companion, an order below the result taken, which is more accurate
/// by about λ·h for a solution of time scale 1/λ: measured over the falling rod and the closed loop at
/// h = 1e-4 and 1e-3 s (tests/domain.rs, `integrator_meets_the_bar`), the steps it accepts err by at most 0.001
/// of the bar.
pub const PROBE_RELAXATION: f64 = 100.0;

impl Stepper {
    /// A stepper aiming at relative accuracy `rtol` per step (absolute `rtol`·1e-3). Values outside
    /// [[`TIGHTEST_TOLERANCE`], [`LOOSEST_TOLERANCE`]] are clamped; NaN gives the default.
    pub fn with_tolerance(rtol: f64) -> Stepper {
        let rtol = if rtol.is_nan() {
            DEFAULT_TOLERANCE
        } else {
            rtol.clamp(TIGHTEST_TOLERANCE, LOOSEST_TOLERANCE)
        };
        let with_absolute = |r: f64| (r, r * ABSOLUTE_PER_RELATIVE);
        let local = rtol * LOCAL_SAFETY;
        // About 0.6 columns per decade of tolerance, as ODEX does.
        let initial_target = ((-local.log10() * 0.6 + 0.5) as usize).clamp(MIN_TARGET, MAX_TARGET);
        Stepper {
            rtol,
            atol: rtol * ABSOLUTE_PER_RELATIVE,
            local: with_absolute(local),
            probe: with_absolute(rtol * PROBE_RELAXATION),
            initial_target,
        }
    }

    /// The relative tolerance in force (after clamping).
    pub fn tolerance(&self) -> f64 {
        self.rtol
    }

    /// The absolute tolerance in force.
    pub fn absolute_tolerance(&self) -> f64 {
        self.atol
    }

    /// Integrates `y' = f(t, y)` from `(t0, y0)` over `h`, returning the state at `t0 + h`.
    /// `h <= 0` or non-finite returns `y0` unchanged. A non-finite state is returned as it is.
    pub fn advance<const N: usize, F: FnMut(f64, &SVector<f64, N>) -> SVector<f64, N>>(
        &self,
        mut f: F,
        t0: f64,
        y0: &SVector<f64, N>,
        h: f64,
    ) -> Advance<N> {
        let mut evaluations = 0u32;
        let mut rhs = |t: f64, y: &SVector<f64, N>| {
            evaluations += 1;
            f(t, y)
        };
        if !positive_and_finite(h) {
            return Advance {
                y: *y0,
                evaluations: 0,
                gave_up: None,
            };
        }
        let y = *y0;
        let slope = rhs(t0, &y);
        // The first attempt is the whole communication step by classical RK4 (see `rk4_probe`), tried here ahead
        // of the adaptive loop's bookkeeping: on short steps it is the only attempt. When it fails, the
        // extrapolation's first macro step (the same whole step) starts from the midpoint column it leaves.
        // A state or slope that is not finite fails the probe's test (its estimate is NaN or its scale infinite),
        // and the adaptive loop then passes it on as it is: no test of its own is needed here.
        let first_column = match rk4_probe(&mut rhs, t0, &y, &slope, h, self.probe) {
            Ok(y_rk4) => return Advance { y: y_rk4, evaluations, gave_up: None },
            Err(column) => Some(column),
        };
        let (y, gave_up) = self.adapt(&mut rhs, t0, y, slope, h, first_column);
        Advance { y, evaluations, gave_up }
    }

    /// The adaptive extrapolation over the step from `(t0, y)` with `slope = f(t0, y)`, continuing from the
    /// probe's `first_column` where it has one. Out of line: short steps never get here, and kept apart the probe's
    /// path compiles to a small function the registers can hold.
    #[inline(never)]
    fn adapt<const N: usize, F: FnMut(f64, &SVector<f64, N>) -> SVector<f64, N>>(
        &self,
        mut rhs: F,
        t0: f64,
        mut y: SVector<f64, N>,
        mut slope: SVector<f64, N>,
        h: f64,
        mut first_column: Option<SVector<f64, N>>,
    ) -> (SVector<f64, N>, Option<GaveUp>) {
        // Time is tracked as the part of h already done, so the last macro step ends exactly at t0 + h.
        let mut done = 0.0;
        let mut step = h;
        let mut target = self.initial_target;
        let mut attempts = 0;
        let max_attempts = (ATTEMPTS_PER_SECOND * h.max(1.0)).min(MAX_ATTEMPTS) as u32;
        let mut gave_up = None;
        loop {
            if !is_finite(&y) {
                break;
            }
            if !is_finite(&slope) {
                // Pass the non-finite derivative on into the state, where the caller looks.
                y += slope * (h - done);
                break;
            }
            let remaining = h - done;
            // Stretch a step that would leave a sliver behind; the 0.94 safety factor covers the 1 %.
            let last = step * 1.01 >= remaining;
            if last {
                step = remaining;
            }
            attempts += 1;
            // A step this small relative to h means the solution is singular here (or the problem is
            // pathologically stiff): give up rather than crawl.
            if attempts > max_attempts || step < h * MIN_STEP_FRACTION {
                let t = t0 + done;
                gave_up = Some(if attempts > max_attempts {
                    GaveUp::TooManySubsteps { t, substeps: attempts - 1, last_substep: step }
                } else {
                    GaveUp::SubstepTooSmall { t, last_substep: step }
                });
                y = SVector::repeat(f64::NAN);
                break;
            }
            let t = t0 + done;
            // Only the first macro step continues from the probe.
            let first_column = first_column.take();
            match self.macro_step(&mut rhs, t, &y, &slope, step, target, last, first_column) {
                Attempt::Accepted {
                    y: y_new,
                    next_step,
                    next_target,
                } => {
                    y = y_new;
                    if last {
                        break;
                    }
                    done += step;
                    step = next_step;
                    target = next_target;
                    slope = rhs(t0 + done, &y);
                }
                Attempt::Rejected { next_step } => {
                    step = next_step;
                }
            }
        }
        (y, gave_up)
    }

    /// One extrapolation step of length `step` from `(t, y)` with `slope = f(t, y)`, aiming to converge at
    /// column `target`.
    #[allow(clippy::too_many_arguments)]
    fn macro_step<const N: usize, F: FnMut(f64, &SVector<f64, N>) -> SVector<f64, N>>(
        &self,
        rhs: &mut F,
        t: f64,
        y: &SVector<f64, N>,
        slope: &SVector<f64, N>,
        step: f64,
        target: usize,
        last: bool,
        first_column: Option<SVector<f64, N>>,
    ) -> Attempt<N> {
        // table[j] holds T_{k,j} of the current row k (Aitken–Neville in place, from the left).
        let mut table = [SVector::<f64, N>::zeros(); MAX_COLUMNS];
        // The step each column's error proposes, and the work per unit time that step would cost.
        let mut proposed = [0.0f64; MAX_COLUMNS];
        let mut work = [f64::INFINITY; MAX_COLUMNS];
        let last_column = target + 1;
        let mut k = 0;
        loop {
            let mut next = match (k, first_column) {
                (0, Some(column)) => column,
                _ => midpoint(rhs, t, y, slope, step, step_number(k)),
            };
            // Extrapolate row k in h²: T_{k,j} = T_{k,j-1} + (T_{k,j-1} − T_{k-1,j-1}) / ((n_k / n_{k-j})² − 1).
            for j in 1..=k {
                let ratio = step_number(k) as f64 / step_number(k - j) as f64;
                let extrapolated = next + (next - table[j - 1]) / (ratio * ratio - 1.0);
                table[j - 1] = next;
                next = extrapolated;
            }
            table[k] = next;
            if k > 0 {
                // Non-finite values make the error infinite: a rejection, not a result.
                let error = scaled_error(self.local, y, &table[k], &table[k - 1]);
                if error <= 1.0 && last {
                    // The communication step is done: no next step to plan.
                    return Attempt::Accepted { y: table[k], next_step: step, next_target: target };
                }
                // The estimate is of T_{k,k-1}, order 2k: local error ∝ step^(2k+1).
                let factor = if error > 0.0 {
                    0.94 * (0.65 / error).powf(1.0 / (2 * k + 1) as f64)
                } else {
                    4.0
                };
                proposed[k] = step * factor.clamp(0.05, 4.0);
                work[k] = cost(k) / proposed[k];
                if error <= 1.0 {
                    let (next_step, next_target) = choose_next(k, target, step, &proposed, &work);
                    return Attempt::Accepted {
                        y: table[k],
                        next_step,
                        next_target,
                    };
                }
                if k == last_column || hopeless(k, target, error) {
                    // Keep the order (a failed step says the step was too long, not the order too high), and take
                    // the step the target column proposes: lower columns propose far too short steps.
                    return Attempt::Rejected {
                        next_step: proposed[k.min(target)].min(0.9 * step),
                    };
                }
            }
            k += 1;
        }
    }

}

/// The error scale of one component: atol + rtol·max(|y|, |a|) for `tolerance` = (rtol, atol).
#[inline(always)]
fn scale((rtol, atol): (f64, f64), y: f64, a: f64) -> f64 {
    atol + rtol * y.abs().max(a.abs())
}

/// max_i |a_i − b_i| / (atol + rtol·max(|y_i|, |a_i|)) for `tolerance` = (rtol, atol); infinite when `a` or `b` is
/// not finite (`f64::max` would silently skip a NaN).
#[inline]
fn scaled_error<const N: usize>(
    (rtol, atol): (f64, f64),
    y: &SVector<f64, N>,
    a: &SVector<f64, N>,
    b: &SVector<f64, N>,
) -> f64 {
    let mut worst = 0.0f64;
    for i in 0..N {
        if !(a[i].is_finite() && b[i].is_finite()) {
            return f64::INFINITY;
        }
        worst = worst.max((a[i] - b[i]).abs() / scale((rtol, atol), y[i], a[i]));
    }
    worst
}

/// `h > 0` and finite, in two floating-point comparisons: written as `h < ∞` (or with `is_finite`) the test
/// compiles to a dozen integer operations on the bits, on every step. `h · 0` is 0 for every finite `h` and NaN for
/// ±∞ and NaN, and nothing may fold it without fast-math.
#[inline(always)]
pub(crate) fn positive_and_finite(h: f64) -> bool {
    h > 0.0 && h * 0.0 == 0.0
}

/// Whether [`scaled_error`]`(tolerance, y, a, b) <= 1`, without its divisions (the probe needs only the answer).
#[inline]
fn within<const N: usize>((rtol, atol): (f64, f64), y: &SVector<f64, N>, a: &SVector<f64, N>, b: &SVector<f64, N>) -> bool {
    (0..N).all(|i| {
        let scale = scale((rtol, atol), y[i], a[i]);
        // False for a NaN anywhere; the scale is infinite where `a` or `y` is, and a difference of infinities NaN.
        (a[i] - b[i]).abs() <= scale && scale < f64::INFINITY
    })
}

/// Classical RK4 over `step` from `(t, y)` with `slope = f(t, y)`, accepted when its embedded third-order
/// companion (weights 1/6, 1/3, 1/3, 0, 1/6 on the four stages and on f at the end; Hairer, Nørsett & Wanner,
/// II.4) agrees with it within `tolerance`: the estimate is of the third-order solution, so the fourth-order one
/// taken keeps a margin of about 1/(λ·step) for a solution of time scale 1/λ. On short communication steps it is
/// the cheapest way to the bar: four evaluations and the one at the end, which is where the next step starts
/// (a caller that keeps it, as the plant does, gets that one back). It costs three evaluations when it fails;
/// the extrapolation then goes on from the shared first two (`f(t, y)` and the midpoint's): the error is the
/// first column of the extrapolation table, `y + step·f(t + step/2, y + step/2·slope)`, bit for bit.
#[inline]
fn rk4_probe<const N: usize, F: FnMut(f64, &SVector<f64, N>) -> SVector<f64, N>>(
    rhs: &mut F,
    t: f64,
    y: &SVector<f64, N>,
    slope: &SVector<f64, N>,
    step: f64,
    tolerance: (f64, f64),
) -> Result<SVector<f64, N>, SVector<f64, N>> {
    let half = 0.5 * step;
    let k2 = rhs(t + half, &(y + slope * half));
    let k3 = rhs(t + half, &(y + k2 * half));
    let k4 = rhs(t + step, &(y + k3 * step));
    let sixth = step / 6.0;
    let next = y + (slope + (k2 + k3) * 2.0 + k4) * sixth;
    let k5 = rhs(t + step, &next);
    let companion = next + (k5 - k4) * sixth;
    if within(tolerance, y, &next, &companion) {
        Ok(next)
    } else {
        Err(y + k2 * step)
    }
}

enum Attempt<const N: usize> {
    Accepted {
        y: SVector<f64, N>,
        next_step: f64,
        next_target: usize,
    },
    Rejected {
        next_step: f64,
    },
}

/// The lowest target column: order 6. Lower orders need tiny steps at our tolerances, and a target that drifts
/// down after a rejection would never climb back (measured: a death spiral to steps of 1e-6 s).
const MIN_TARGET: usize = 3;
/// The highest target column; one more column above it is computed before a step is rejected.
const MAX_TARGET: usize = MAX_COLUMNS - 2;

/// Whether column `k`'s error cannot plausibly fall below 1 by column `target + 1`: each further column divides it
/// by about (n_{j} / n_0)² (ODEX's test). Saves the work of columns that would be thrown away.
fn hopeless(k: usize, target: usize, error: f64) -> bool {
    let gain = |j: usize| (step_number(j) as f64 / step_number(0) as f64).powi(2);
    if k == target {
        error > gain(target + 1)
    } else {
        false
    }
}

/// After acceptance at column `k` of a step of length `step` aimed at `target`: the next target column and step,
/// by least work per unit time among the neighbouring columns (ODEX's rule).
fn choose_next(
    k: usize,
    target: usize,
    step: f64,
    proposed: &[f64; MAX_COLUMNS],
    work: &[f64; MAX_COLUMNS],
) -> (f64, usize) {
    if k + 1 < target {
        // Converged early: the step was short for this order. Keep the order; let the step grow.
        return (4.0 * step, target);
    }
    let next_target = if k >= 2 && work[k - 1] < 0.8 * work[k] {
        k - 1
    } else if k >= target && work[k] < 0.9 * work[k - 1] {
        k + 1
    } else {
        k
    };
    let next_target = next_target.clamp(MIN_TARGET, MAX_TARGET);
    // A column not computed in this step proposes the step of the highest one, stretched by the work ratio.
    let next_step = if next_target <= k {
        proposed[next_target]
    } else {
        proposed[k] * cost(next_target) / cost(k)
    };
    (next_step.min(4.0 * step), next_target)
}

/// Gragg's modified midpoint rule over `step` in `n` (even) substeps, given `slope = f(t, y)`.
#[inline]
fn midpoint<const N: usize, F: FnMut(f64, &SVector<f64, N>) -> SVector<f64, N>>(
    rhs: &mut F,
    t: f64,
    y: &SVector<f64, N>,
    slope: &SVector<f64, N>,
    step: f64,
    n: usize,
) -> SVector<f64, N> {
    let h = step / n as f64;
    let mut previous = *y;
    let mut current = y + slope * h;
    for m in 1..n {
        let next = previous + rhs(t + m as f64 * h, &current) * (2.0 * h);
        previous = current;
        current = next;
    }
    current
}

#[inline]
fn is_finite<const N: usize>(y: &SVector<f64, N>) -> bool {
    y.iter().all(|v| v.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    #[test]
    fn positive_and_finite_is_the_two_comparisons_it_stands_for() {
        for h in [1e-3, 1.0, f64::MAX, f64::MIN_POSITIVE, 5e-324] {
            assert!(positive_and_finite(h), "{h:e}");
        }
        for h in [0.0, -0.0, -1e-3, f64::INFINITY, f64::NEG_INFINITY, f64::NAN, -f64::NAN, -5e-324] {
            assert!(!positive_and_finite(h), "{h:e}");
        }
    }

    #[test]
    fn harmonic_oscillator_over_one_second() {
        let stepper = Stepper::default();
        for h in [1e-4, 1e-2, 1.0] {
            let out = stepper.advance(
                |_, y: &Vector2<f64>| Vector2::new(y[1], -y[0]),
                0.0,
                &Vector2::new(1.0, 0.0),
                h,
            );
            let exact = Vector2::new(h.cos(), -h.sin());
            assert!(
                (out.y - exact).amax() < 1e-11,
                "h = {h}: {:?}",
                out.y - exact
            );
        }
    }

    #[test]
    fn time_dependent_right_hand_side() {
        // y' = 3 t², y(0) = 0 → y = t³, exact for the method after one extrapolation.
        let out = Stepper::default().advance(
            |t, _: &SVector<f64, 1>| SVector::from([3.0 * t * t]),
            1.0,
            &SVector::from([1.0]),
            0.5,
        );
        assert!((out.y[0] - 1.5f64.powi(3)).abs() < 1e-13);
    }

    #[test]
    fn degenerate_steps_and_non_finite_states() {
        let y0 = Vector2::new(1.0, 2.0);
        let s = Stepper::default();
        assert_eq!(s.advance(|_, y: &Vector2<f64>| *y, 0.0, &y0, 0.0).y, y0);
        assert_eq!(
            s.advance(|_, y: &Vector2<f64>| *y, 0.0, &y0, f64::NAN)
                .evaluations,
            0
        );
        let blown = s.advance(
            |_, _: &Vector2<f64>| Vector2::new(f64::NAN, 0.0),
            0.0,
            &y0,
            0.1,
        );
        assert!(blown.y[0].is_nan());
        // Finite-time blow-up y' = y², y(0) = 1 at t = 1: the result is non-finite or the call gives up, but ends.
        let out = s.advance(
            |_, y: &SVector<f64, 1>| SVector::from([y[0] * y[0]]),
            0.0,
            &SVector::from([1.0]),
            2.0,
        );
        assert!(
            !out.y[0].is_finite() || out.y[0] < 0.0 || out.y[0] > 1e10,
            "{:?}",
            out.y
        );
    }

    #[test]
    fn a_stiff_system_is_given_up_within_the_budget() {
        // y' = −1e9·y over 0.1 ms: stability alone asks an explicit method for ~1e5 substeps.
        let out = Stepper::default().advance(|_, y: &SVector<f64, 1>| y * -1e9, 0.0, &SVector::from([1.0]), 1e-4);
        assert!(out.y[0].is_nan());
        match out.gave_up {
            Some(GaveUp::TooManySubsteps { substeps, .. }) => assert_eq!(substeps as f64, ATTEMPTS_PER_SECOND),
            other => panic!("{other:?}"),
        }
        assert!(out.gave_up.unwrap().to_string().contains("too stiff"));
        // The budget bounds the work: at most the deepest column (82 calls) per attempt.
        assert!(out.evaluations as f64 <= ATTEMPTS_PER_SECOND * (cost(MAX_COLUMNS - 1) + 5.0), "{}", out.evaluations);
        // A mild system over the same step is not given up.
        let mild = Stepper::default().advance(|_, y: &SVector<f64, 1>| y * -1e3, 0.0, &SVector::from([1.0]), 1e-4);
        assert_eq!(mild.gave_up, None);
        assert!((mild.y[0] - (-0.1f64).exp()).abs() < 1e-13);
    }

    #[test]
    fn the_default_is_the_default_tolerance() {
        assert_eq!(Stepper::default(), Stepper::with_tolerance(DEFAULT_TOLERANCE));
    }

    #[test]
    fn tolerances_are_clamped() {
        assert_eq!(Stepper::with_tolerance(0.0).tolerance(), TIGHTEST_TOLERANCE);
        assert_eq!(Stepper::with_tolerance(1.0).tolerance(), LOOSEST_TOLERANCE);
        assert_eq!(Stepper::with_tolerance(f64::NAN), Stepper::with_tolerance(DEFAULT_TOLERANCE));
        assert_eq!(
            Stepper::with_tolerance(-1.0).tolerance(),
            TIGHTEST_TOLERANCE
        );
    }
}
