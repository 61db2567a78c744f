//! The plant's equations of motion (docs/model.md, "Plant equations"): the nonlinear model, the paper's linear state
//! space, the MATLAB code's small-angle variant, and the rider hold.

use nalgebra::{Matrix4, SVector, Vector4};

use super::params::Coefficients;
use super::real::Real;

/// The plant state `[x, v, θ, ω]`: wheel position (m), wheel velocity (m/s), rod tilt (rad), tilt rate (rad/s).
pub type State = SVector<f64, 4>;

/// Which form of the equations of motion the plant integrates.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Dynamics {
    /// The full equations, sin θ and cos θ and the θ̇² terms.
    #[default]
    Nonlinear,
    /// The paper's state space `ṡ = A s + B T` about θ = 0.
    Linear,
    /// The MATLAB code's "linear" run: sin θ → θ, cos θ → 1, keeping the θ·ω² terms (the paper's Figure 7).
    SmallAngle,
}

impl Dynamics {
    /// All variants, in the order of their FMI enumeration values 1, 2, 3.
    pub const ALL: [Dynamics; 3] = [Dynamics::Nonlinear, Dynamics::Linear, Dynamics::SmallAngle];

    pub fn name(self) -> &'static str {
        match self {
            Dynamics::Nonlinear => "nonlinear",
            Dynamics::Linear => "linear",
            Dynamics::SmallAngle => "small_angle",
        }
    }

    pub fn description(self) -> &'static str {
        match self {
            Dynamics::Nonlinear => "full nonlinear equations of motion",
            Dynamics::Linear => "the paper's linear state space about theta = 0 (s' = A s + B T)",
            Dynamics::SmallAngle => {
                "small-angle variant of the MATLAB code: sin(theta) -> theta, cos(theta) -> 1, theta*omega^2 kept"
            }
        }
    }

    /// The 1-based FMI enumeration value.
    pub fn index(self) -> i32 {
        match self {
            Dynamics::Nonlinear => 1,
            Dynamics::Linear => 2,
            Dynamics::SmallAngle => 3,
        }
    }

    /// The variant with 1-based FMI enumeration value `i`, or `None` when there is none.
    pub fn from_index(i: i32) -> Option<Dynamics> {
        Dynamics::ALL.into_iter().find(|d| d.index() == i)
    }
}

/// The state derivative at one state, with everything but the torque worked out: the equations are affine in T,
/// `v̇ = v_gain·T + v_offset` and `ω̇ = ω_offset − ω_gain·T`. Every derivative of the crate is computed through it,
/// in the same order of operations, so that one kept from an evaluation ([`RateMemo`]) gives bit for bit the
/// derivative a fresh evaluation would give, for any torque. `T` is the scalar (a dual number to differentiate,
/// see `real.rs`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AffineRate<T = f64> {
    /// ẋ = v and θ̇ = ω (0 while held).
    x_rate: T,
    theta_rate: T,
    /// With det = k1 k4 − k2 k3 C²: v_gain = (k4 + K k2 C) / det, v_offset = (k4 k6 S ω² − k2 k5 S C) / det.
    v_gain: T,
    v_offset: T,
    /// ω_gain = (K k1 + k3 C) / det, ω_offset = (k1 k5 S − k3 k6 C S ω²) / det; both 0 while held (ω̇ = 0).
    omega_gain: T,
    omega_offset: T,
}

impl<T: Real> AffineRate<T> {
    /// `ṡ` under wheel torque `torque`.
    #[inline]
    pub fn at(&self, torque: T) -> SVector<T, 4> {
        let v_dot = self.v_gain * torque + self.v_offset;
        let omega_dot = self.omega_offset - self.omega_gain * torque;
        SVector::<T, 4>::new(self.x_rate, v_dot, self.theta_rate, omega_dot)
    }
}

/// The nonlinear pair `k1 ẍ + k2 C θ̈ = T + k6 S ω²`, `k3 C ẍ + k4 θ̈ = k5 S − K T` solved by Cramer's rule for
/// tilt `theta` and tilt rate `omega`; the variants only change which `S`, `C` and ω² terms enter.
#[inline]
fn affine<T: Real>(c: &Coefficients<T>, dynamics: Dynamics, s: &SVector<T, 4>, held: bool) -> AffineRate<T> {
    let (theta, omega) = (s[2], if held { T::zero() } else { s[3] });
    // (S, C, weight of the ω² terms)
    let (sin, cos, omega_sq) = match dynamics {
        Dynamics::Nonlinear => (theta.sin(), theta.cos(), omega * omega),
        Dynamics::Linear => (theta, T::one(), T::zero()),
        Dynamics::SmallAngle => (theta, T::one(), omega * omega),
    };
    let k = c.torque_ratio;
    // One division per state: the four coefficients share 1/det.
    let per_det = T::one() / (c.k1 * c.k4 - c.k2 * c.k3 * cos * cos);
    let (omega_gain, omega_offset) = if held {
        (T::zero(), T::zero())
    } else {
        ((k * c.k1 + c.k3 * cos) * per_det, (c.k1 * c.k5 * sin - c.k3 * c.k6 * cos * sin * omega_sq) * per_det)
    };
    AffineRate {
        x_rate: s[1],
        theta_rate: omega,
        v_gain: (c.k4 + k * c.k2 * cos) * per_det,
        v_offset: (c.k4 * c.k6 * sin * omega_sq - c.k2 * c.k5 * sin * cos) * per_det,
        omega_gain,
        omega_offset,
    }
}

/// The torque-free part of the free plant's derivative at `s` (see [`AffineRate`]).
#[inline]
pub fn affine_rate(c: &Coefficients, dynamics: Dynamics, s: &State) -> AffineRate {
    affine(c, dynamics, s, false)
}

/// The torque-free part of the derivative while the rider holds the rod (see [`held_derivative`]).
#[inline]
pub fn held_affine_rate(c: &Coefficients, dynamics: Dynamics, s: &State) -> AffineRate {
    affine(c, dynamics, s, true)
}

/// The state derivative `ṡ` of the free plant under wheel torque `torque`.
#[inline]
pub fn derivative<T: Real>(c: &Coefficients<T>, dynamics: Dynamics, s: &SVector<T, 4>, torque: T) -> SVector<T, 4> {
    affine(c, dynamics, s, false).at(torque)
}

/// The state derivative while the rider holds the rod: θ stays where it is, ω = 0, and the wheel accelerates as the
/// equations say for that fixed θ (and ω = 0). The torque the rider needs to hold the rod is not modelled.
#[inline]
pub fn held_derivative<T: Real>(c: &Coefficients<T>, dynamics: Dynamics, s: &SVector<T, 4>, torque: T) -> SVector<T, 4> {
    affine(c, dynamics, s, true).at(torque)
}

/// The last derivative evaluated (as an [`AffineRate`]), with the state and equations it belongs to. A stepper's last evaluation
/// of a communication step is often at the state the step ends in (the first evaluation of the next step), so
/// keeping it saves that evaluation whenever the next step starts from the same state, whatever torque the master
/// set in between (what it keeps does not depend on it). It is keyed by the state's bits, the equations and the hold,
/// so it can never answer for another state: a set, a restored FMU state or a reset that changes the state makes
/// it miss, and a hit gives the same bits as a fresh evaluation. The coefficients are not part of the key: whoever
/// changes them clears the memo.
///
/// Only the first evaluation of a step can be at that state, so the memo looks only there: [`RateMemo::start`]
/// before each step, and the evaluations after the first are made without comparing states (a miss would only
/// evaluate again, so this saves work and changes no result).
#[derive(Clone, Copy, Debug, Default)]
pub struct RateMemo {
    /// The bits of the state the derivative was evaluated at.
    state: [u64; 4],
    /// 0 when empty, else the equations' index (1, 2, 3) doubled, plus 1 when held.
    tag: u8,
    /// Whether the next evaluation is the first of a step (the one the memo may answer).
    looking: bool,
    rate: AffineRate,
}

impl RateMemo {
    fn tag(dynamics: Dynamics, held: bool) -> u8 {
        (dynamics.index() as u8) * 2 + held as u8
    }

    /// A step begins: its first evaluation may be answered from the memo.
    #[inline]
    pub fn start(&mut self) {
        self.looking = true;
    }

    /// The derivative at `s` (held or free) up to the torque: from the memo when this is the first evaluation
    /// since [`RateMemo::start`] and the memo holds that state, else evaluated and kept.
    #[inline]
    pub fn rate(&mut self, c: &Coefficients, dynamics: Dynamics, held: bool, s: &State) -> &AffineRate {
        let bits = [s[0].to_bits(), s[1].to_bits(), s[2].to_bits(), s[3].to_bits()];
        let tag = Self::tag(dynamics, held);
        // One test for all four components.
        let holds = || self.tag == tag && (0..4).fold(0, |d, i| d | (bits[i] ^ self.state[i])) == 0;
        if !(std::mem::take(&mut self.looking) && holds()) {
            self.rate = affine(c, dynamics, s, held);
            (self.state, self.tag) = (bits, tag);
        }
        &self.rate
    }

    /// Forget the kept derivative (the coefficients changed).
    pub fn clear(&mut self) {
        self.tag = 0;
    }
}

/// The linearisation about the upright equilibrium θ = 0: `(A, B)` with `ṡ = A s + B T`.
pub fn linearization<T: Real>(c: &Coefficients<T>) -> (Matrix4<T>, Vector4<T>) {
    let delta = c.delta();
    let k = c.torque_ratio;
    let (o, i) = (T::zero(), T::one());
    #[rustfmt::skip]
    let a = Matrix4::new(
        o, i, o, o,
        o, o, -c.k2 * c.k5 / delta, o,
        o, o, o, i,
        o, o, c.k1 * c.k5 / delta, o,
    );
    let b = Vector4::new(o, (k * c.k2 + c.k4) / delta, o, -(k * c.k1 + c.k3) / delta);
    (a, b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::segway::params::Params;

    #[test]
    fn enumeration_round_trips() {
        for (i, d) in Dynamics::ALL.into_iter().enumerate() {
            assert_eq!(d.index(), i as i32 + 1);
            assert_eq!(Dynamics::from_index(d.index()), Some(d));
        }
        assert_eq!(Dynamics::from_index(0), None);
        assert_eq!(Dynamics::from_index(4), None);
        assert_eq!(Dynamics::default().name(), "nonlinear");
    }

    #[test]
    fn linear_variant_is_a_s_plus_b_t() {
        let c = Params::default().coefficients();
        let (a, b) = linearization(&c);
        let s = State::new(0.3, -1.2, 0.4, 2.5);
        let want = a * s + b * 1.7;
        let got = derivative(&c, Dynamics::Linear, &s, 1.7);
        assert!((got - want).amax() < 1e-12);
    }

    #[test]
    fn variants_agree_to_first_order_near_upright() {
        let c = Params::default().coefficients();
        let s = State::new(0.0, 0.5, 1e-6, 1e-6);
        let n = derivative(&c, Dynamics::Nonlinear, &s, 0.3);
        for d in [Dynamics::Linear, Dynamics::SmallAngle] {
            assert!((derivative(&c, d, &s, 0.3) - n).amax() < 1e-10);
        }
    }

    #[test]
    fn nonlinear_solves_the_paper_pair() {
        // Substitute the accelerations back into the two equations of the paper.
        let c = Params::default().coefficients();
        let s = State::new(1.0, 2.0, 0.9, -3.0);
        let torque = 0.7;
        let d = derivative(&c, Dynamics::Nonlinear, &s, torque);
        let (sin, cos, w2) = (s[2].sin(), s[2].cos(), s[3] * s[3]);
        let first = c.k1 * d[1] + c.k2 * cos * d[3] - (torque + c.k6 * sin * w2);
        let second = c.k3 * cos * d[1] + c.k4 * d[3] - (c.k5 * sin - c.torque_ratio * torque);
        assert!(
            first.abs() < 1e-12 && second.abs() < 1e-12,
            "{first} {second}"
        );
        assert_eq!((d[0], d[2]), (s[1], s[3]));
    }

    #[test]
    fn memo_answers_bit_for_bit_and_only_for_its_state() {
        let c = Params::default().coefficients();
        let s = State::new(1.0, 2.0, 0.26, -3.0);
        let mut memo = RateMemo::default();
        let first = memo.rate(&c, Dynamics::Nonlinear, false, &s).at(0.7);
        // A hit under another torque is the fresh evaluation, to the bit.
        memo.start();
        assert_eq!(memo.rate(&c, Dynamics::Nonlinear, false, &s).at(-1.3), derivative(&c, Dynamics::Nonlinear, &s, -1.3));
        assert_eq!(first, derivative(&c, Dynamics::Nonlinear, &s, 0.7));
        // Another state, the hold or other equations miss.
        let moved = State::new(1.0, 2.0, 0.26 + 1e-16, -3.0);
        assert_eq!(memo.rate(&c, Dynamics::Nonlinear, false, &moved).at(0.7), derivative(&c, Dynamics::Nonlinear, &moved, 0.7));
        assert_eq!(memo.rate(&c, Dynamics::Nonlinear, true, &moved).at(0.7), held_derivative(&c, Dynamics::Nonlinear, &moved, 0.7));
        assert_eq!(memo.rate(&c, Dynamics::SmallAngle, true, &moved).at(0.7), held_derivative(&c, Dynamics::SmallAngle, &moved, 0.7));
    }

    #[test]
    fn memo_looks_only_at_the_first_evaluation_of_a_step() {
        // The coefficients are not part of the key, so other coefficients tell a hit (the kept rate) from an
        // evaluation.
        let (c, other) = (Params::default().coefficients(), Params { rod_mass: 9.0, ..Params::default() }.coefficients());
        let s = State::new(1.0, 2.0, 0.26, -3.0);
        let (kept, fresh) = (derivative(&c, Dynamics::Nonlinear, &s, 0.7), derivative(&other, Dynamics::Nonlinear, &s, 0.7));
        assert_ne!(kept, fresh);
        let mut memo = RateMemo::default();
        memo.rate(&c, Dynamics::Nonlinear, false, &s);
        // Not started: evaluated (and kept).
        assert_eq!(memo.rate(&other, Dynamics::Nonlinear, false, &s).at(0.7), fresh);
        memo.rate(&c, Dynamics::Nonlinear, false, &s);
        memo.start();
        assert_eq!(memo.rate(&other, Dynamics::Nonlinear, false, &s).at(0.7), kept, "the first evaluation of a step hits");
        assert_eq!(memo.rate(&other, Dynamics::Nonlinear, false, &s).at(0.7), fresh, "the second does not look");
    }

    #[test]
    fn hold_freezes_the_rod() {
        let c = Params::default().coefficients();
        let s = State::new(1.0, 2.0, 0.26, 0.0);
        let held = held_derivative(&c, Dynamics::Nonlinear, &s, 0.5);
        let free = derivative(&c, Dynamics::Nonlinear, &s, 0.5);
        assert_eq!(held, State::new(2.0, free[1], 0.0, 0.0));
        // A non-zero ω in the state does not leak into the held acceleration.
        let spinning = State::new(1.0, 2.0, 0.26, 5.0);
        assert_eq!(
            held_derivative(&c, Dynamics::Nonlinear, &spinning, 0.5),
            held
        );
    }
}
