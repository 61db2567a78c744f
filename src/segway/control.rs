//! The two-mode controller (docs/model.md, "The two-mode controller"): gains by pole placement in controllable
//! canonical form, the velocity reference, the stop target and the control law, with the signs exactly as the
//! code that produced the paper's figures has them.

use std::f64::consts::PI;
use std::fmt;

use nalgebra::{Matrix4, RowVector4, SVector, Vector4};

use super::dynamics::{linearization, State};
use super::params::{check, is_finite, is_non_negative, Coefficients, ParamError, MUST_BE_FINITE};
use super::real::Real;

/// The user's and the designer's choices for the controller. `T` is the scalar (a dual number to differentiate
/// by a parameter, see `real.rs`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControllerParams<T = f64> {
    /// θ_i, the tilt the rider holds in mode 1, rad.
    pub theta_i: T,
    /// t_h, how long the rider holds the rod, s. Mode 2 starts at t = t_hold.
    pub t_hold: T,
    /// a in v_ref = a·tanh(b·θ_i), m/s.
    pub v_gain: T,
    /// b in v_ref = a·tanh(b·θ_i), 1/rad.
    pub v_slope: T,
    /// The stop target is x_f = x(t_h) + stop_factor·v(t_h), s.
    pub stop_factor: T,
    /// K_canon of mode 1 (its first entry does not matter: K1(1) is set to 0 after the transformation).
    pub canon_mode1: [T; 4],
    /// K_canon of mode 2.
    pub canon_mode2: [T; 4],
    /// |T| ≤ torque_limit, N·m; 0 means no limit.
    pub torque_limit: T,
}

/// The FMI variable names of the canonical coefficients, `canon_mode1_1` … `canon_mode2_4`.
pub const CANONICAL_GAIN_NAMES: [[&str; 4]; 2] = [
    ["canon_mode1_1", "canon_mode1_2", "canon_mode1_3", "canon_mode1_4"],
    ["canon_mode2_1", "canon_mode2_2", "canon_mode2_3", "canon_mode2_4"],
];

impl<T: Copy> ControllerParams<T> {
    /// Each field through `f`, which is given the field's FMI variable name (see `Params::map`).
    pub fn map<U>(&self, f: impl Fn(&'static str, T) -> U) -> ControllerParams<U> {
        let canon = |names: [&'static str; 4], values: [T; 4]| std::array::from_fn(|i| f(names[i], values[i]));
        ControllerParams {
            theta_i: f("theta_i", self.theta_i),
            t_hold: f("t_hold", self.t_hold),
            v_gain: f("v_gain", self.v_gain),
            v_slope: f("v_slope", self.v_slope),
            stop_factor: f("stop_factor", self.stop_factor),
            canon_mode1: canon(CANONICAL_GAIN_NAMES[0], self.canon_mode1),
            canon_mode2: canon(CANONICAL_GAIN_NAMES[1], self.canon_mode2),
            torque_limit: f("torque_limit", self.torque_limit),
        }
    }
}

impl Default for ControllerParams {
    /// docs/model.md: the MATLAB code's values, which reproduce the paper's figures.
    fn default() -> Self {
        ControllerParams {
            theta_i: PI / 12.0,
            t_hold: 3.0,
            v_gain: 10.0,
            v_slope: 1.05,
            stop_factor: 3.2,
            canon_mode1: [9.0, 15.0, 61.0, 110.0],
            canon_mode2: [9.0, 30.0, 38.0, 15.0],
            torque_limit: 0.0,
        }
    }
}

impl ControllerParams {
    /// Refuses values the controller cannot use, naming the field.
    pub fn validate(&self) -> Result<(), ParamError> {
        let finite = [
            ("theta_i", self.theta_i),
            ("v_gain", self.v_gain),
            ("v_slope", self.v_slope),
            ("stop_factor", self.stop_factor),
        ];
        for (name, value) in finite {
            check(name, value, is_finite, MUST_BE_FINITE)?;
        }
        for (name, canon) in [
            ("canon_mode1", self.canon_mode1),
            ("canon_mode2", self.canon_mode2),
        ] {
            for value in canon {
                check(name, value, is_finite, MUST_BE_FINITE)?;
            }
        }
        check(
            "t_hold",
            self.t_hold,
            is_non_negative,
            "it must be non-negative and finite",
        )?;
        check(
            "torque_limit",
            self.torque_limit,
            is_non_negative,
            "it must be non-negative and finite (0 means no limit)",
        )?;
        Ok(())
    }
}

/// Why gains could not be designed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DesignError {
    /// The controllability matrix is singular (or numerically so): `ratio` is its smallest over its largest
    /// singular value.
    Uncontrollable { ratio: f64 },
    /// The design produced a non-finite gain (from non-finite inputs).
    NotFinite,
}

impl fmt::Display for DesignError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DesignError::Uncontrollable { ratio } => write!(
                f,
                "the plant is not controllable: the controllability matrix is singular \
                 (smallest/largest singular value {ratio:e})"
            ),
            DesignError::NotFinite => write!(f, "the gain design produced a non-finite gain"),
        }
    }
}

impl std::error::Error for DesignError {}

/// Below this smallest-to-largest singular value ratio the controllability matrix counts as singular. The
/// Segway's is about 0.04; 1e-12 leaves room for wildly scaled parameters and still refuses a rank loss.
pub const SINGULAR_RATIO: f64 = 1e-12;

/// The controllability matrix `[b, A b, A² b, A³ b]`.
pub fn controllability<T: Real>(a: &Matrix4<T>, b: &Vector4<T>) -> Matrix4<T> {
    let ab = a * b;
    let a2b = a * ab;
    let a3b = a * a2b;
    Matrix4::from_columns(&[*b, ab, a2b, a3b])
}

/// The singular values of `m`, or `None` when `m` is not finite or the SVD does not converge (nalgebra's
/// unbounded SVD loops forever on NaN, hence the explicit check and iteration bound).
pub fn singular_values(m: &Matrix4<f64>) -> Option<Vector4<f64>> {
    if !m.iter().all(|v| v.is_finite()) {
        return None;
    }
    m.try_svd(false, false, f64::EPSILON, 1000)
        .map(|svd| svd.singular_values)
}

/// Smallest over largest singular value of `m` (0 for a zero matrix, NaN when it has none).
pub fn singular_value_ratio(m: &Matrix4<f64>) -> f64 {
    let Some(sv) = singular_values(m) else {
        return f64::NAN;
    };
    let largest = sv.max();
    if largest > 0.0 {
        sv.min() / largest
    } else {
        0.0
    }
}

/// The coefficients `[a0, a1, a2, a3]` of the characteristic polynomial `det(sI − A) = s⁴ + a3 s³ + a2 s² + a1 s
/// + a0` (Faddeev–LeVerrier).
pub fn characteristic_polynomial<T: Real>(a: &Matrix4<T>) -> [T; 4] {
    let mut coefficients = [T::zero(); 4];
    let mut m = Matrix4::identity();
    for k in 1..=4 {
        let am = a * m;
        let c = -am.trace() / T::constant(k as f64);
        coefficients[4 - k] = c;
        m = am + Matrix4::identity() * c;
    }
    coefficients
}

/// The companion (controllable canonical) form of `A`: ones on the superdiagonal, last row `[−a0 −a1 −a2 −a3]`.
/// For the Segway the last row is `[0 0 +6.742531 0]`.
pub fn companion<T: Real>(a: &Matrix4<T>) -> Matrix4<T> {
    let [a0, a1, a2, a3] = characteristic_polynomial(a);
    let (o, i) = (T::zero(), T::one());
    #[rustfmt::skip]
    let companion = Matrix4::new(
        o, i, o, o,
        o, o, i, o,
        o, o, o, i,
        -a0, -a1, -a2, -a3,
    );
    companion
}

/// Pole placement in controllable canonical form, as the paper does it: `K = K_canon · C_x · C_z⁻¹`, with
/// `C_z = ctrb(A, b)` and `C_x = ctrb(A_c, e4)`. `canon = [c1 c2 c3 c4]` is the gain in canonical coordinates, so
/// `A − b K` has the characteristic polynomial `s⁴ + (a3 + c4) s³ + (a2 + c3) s² + (a1 + c2) s + (a0 + c1)`.
pub fn place_canonical<T: Real>(
    a: &Matrix4<T>,
    b: &Vector4<T>,
    canon: [T; 4],
) -> Result<RowVector4<T>, DesignError> {
    let c_z = controllability(a, b);
    // Whether C_z is invertible is a question about its value (a dual number's derivative part plays no part).
    let ratio = singular_value_ratio(&c_z.map(Real::value));
    if ratio.is_nan() {
        return Err(DesignError::NotFinite);
    }
    if ratio < SINGULAR_RATIO {
        return Err(DesignError::Uncontrollable { ratio });
    }
    let c_z_inverse = c_z
        .try_inverse()
        .ok_or(DesignError::Uncontrollable { ratio })?;
    let c_x = controllability(&companion(a), &Vector4::new(T::zero(), T::zero(), T::zero(), T::one()));
    let k = RowVector4::from(canon) * c_x * c_z_inverse;
    if k.iter().all(|v| v.value().is_finite()) {
        Ok(k)
    } else {
        Err(DesignError::NotFinite)
    }
}

/// The state-feedback gains of the two modes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gains<T = f64> {
    /// Mode 1 (rider holds the rod), with K1(1) = 0: no position feedback.
    pub mode1: RowVector4<T>,
    /// Mode 2 (free motion to the stop target).
    pub mode2: RowVector4<T>,
}

impl<T: Real> Gains<T> {
    /// The `i`-th of [K1 | K2], in the order of the FMUs' K1_x .. K2_omega.
    pub fn entry(&self, i: usize) -> T {
        if i < 4 {
            self.mode1[i]
        } else {
            self.mode2[i - 4]
        }
    }

    /// The same gains as constants of the scalar `U` (derivative parts 0): gains fixed at initialization.
    pub fn constants<U: Real>(&self) -> Gains<U> {
        Gains { mode1: self.mode1.map(|k| U::constant(k.value())), mode2: self.mode2.map(|k| U::constant(k.value())) }
    }
}

/// Both gains for the plant linearised from `c`.
pub fn design_gains<T: Real>(c: &Coefficients<T>, cp: &ControllerParams<T>) -> Result<Gains<T>, DesignError> {
    let (a, b) = linearization(c);
    let mut mode1 = place_canonical(&a, &b, cp.canon_mode1)?;
    mode1[0] = T::zero();
    let mode2 = place_canonical(&a, &b, cp.canon_mode2)?;
    Ok(Gains { mode1, mode2 })
}

/// The velocity reference of mode 1, `v_ref = a·tanh(b·θ_i)`.
pub fn v_ref<T: Real>(cp: &ControllerParams<T>) -> T {
    cp.v_gain * (cp.v_slope * cp.theta_i).tanh()
}

/// The stop target latched at the release: `x_f = x + stop_factor·v`.
pub fn stop_target<T: Real>(s_at_switch: &SVector<T, 4>, cp: &ControllerParams<T>) -> T {
    s_at_switch[0] + cp.stop_factor * s_at_switch[1]
}

/// The controller's mode.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Mode 1: the rider holds the rod at θ_i; the controller tracks v_ref.
    Hold = 1,
    /// Mode 2: the rod is free; the controller balances it and stops at the target.
    Balance = 2,
}

impl Mode {
    /// The mode numbered 1 or 2, as the paper numbers them.
    pub fn from_index(i: i32) -> Option<Mode> {
        match i {
            1 => Some(Mode::Hold),
            2 => Some(Mode::Balance),
            _ => None,
        }
    }

    pub fn index(self) -> i32 {
        self as i32
    }
}

/// The unsaturated torque and its gradient with respect to the state.
///
/// Mode 1: `T = +K1·(s − [0, v_ref, θ_i, 0])` — the sign as coded; with θ held this is `0.806448·(v_ref − v)`.
/// Mode 2: `T = −K2·(s − [x_target, 0, 0, 0])`.
fn linear_law<T: Real>(
    mode: Mode,
    gains: &Gains<T>,
    cp: &ControllerParams<T>,
    s: &SVector<T, 4>,
    v_ref: T,
    x_target: T,
) -> (T, RowVector4<T>) {
    let o = T::zero();
    match mode {
        Mode::Hold => {
            let reference = SVector::<T, 4>::new(o, v_ref, cp.theta_i, o);
            ((gains.mode1 * (s - reference))[0], gains.mode1)
        }
        Mode::Balance => {
            let reference = SVector::<T, 4>::new(x_target, o, o, o);
            (-(gains.mode2 * (s - reference))[0], -gains.mode2)
        }
    }
}

/// Whether `torque` exceeds the limit (a limit of 0 is none).
fn saturated<T: Real>(torque: T, cp: &ControllerParams<T>) -> bool {
    cp.torque_limit.value() > 0.0 && torque.value().abs() > cp.torque_limit.value()
}

/// The wheel torque the controller commands in `mode` at state `s`, saturated to ±torque_limit when that is > 0.
pub fn torque<T: Real>(
    mode: Mode,
    gains: &Gains<T>,
    cp: &ControllerParams<T>,
    s: &SVector<T, 4>,
    v_ref: T,
    x_target: T,
) -> T {
    let (torque, _) = linear_law(mode, gains, cp, s, v_ref, x_target);
    match (saturated(torque, cp), torque.value() > 0.0) {
        (false, _) => torque,
        (true, true) => cp.torque_limit,
        (true, false) => -cp.torque_limit,
    }
}

/// Where the torque limit's kinks are, as two functions that cross zero there: the unsaturated law less the limit
/// (zero as the torque reaches +limit) and plus the limit (zero at −limit). Without a limit nothing crosses: both
/// are 1.
pub fn limit_indicators(
    mode: Mode,
    gains: &Gains,
    cp: &ControllerParams,
    s: &State,
    v_ref: f64,
    x_target: f64,
) -> [f64; 2] {
    if cp.torque_limit > 0.0 {
        let (torque, _) = linear_law(mode, gains, cp, s, v_ref, x_target);
        [torque - cp.torque_limit, torque + cp.torque_limit]
    } else {
        [1.0, 1.0]
    }
}

/// ∂torque/∂s at `s`: the law's gain row, zero where the torque is saturated. The references (v_ref, x_target)
/// are held constant.
pub fn torque_jacobian(
    mode: Mode,
    gains: &Gains,
    cp: &ControllerParams,
    s: &State,
    v_ref: f64,
    x_target: f64,
) -> RowVector4<f64> {
    let (torque, gradient) = linear_law(mode, gains, cp, s, v_ref, x_target);
    if saturated(torque, cp) {
        RowVector4::zeros()
    } else {
        gradient
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::segway::params::Params;

    #[test]
    fn characteristic_polynomial_of_a_companion_matrix_is_its_last_row() {
        #[rustfmt::skip]
        let a = Matrix4::new(
            0.0, 1.0, 0.0, 0.0,
            0.0, 0.0, 1.0, 0.0,
            0.0, 0.0, 0.0, 1.0,
            -4.0, -3.0, -2.0, -1.0,
        );
        assert_eq!(characteristic_polynomial(&a), [4.0, 3.0, 2.0, 1.0]);
        assert_eq!(companion(&a), a);
    }

    #[test]
    fn segway_companion_last_row() {
        let (a, _) = linearization(&Params::default().coefficients());
        let last = companion(&a).row(3).into_owned();
        assert!(
            (last - RowVector4::new(0.0, 0.0, 6.742530504, 0.0)).amax() < 1e-9,
            "{last}"
        );
    }

    #[test]
    fn uncontrollable_plant_is_refused() {
        let a = Matrix4::identity();
        let b = Vector4::new(1.0, 0.0, 0.0, 0.0);
        assert!(matches!(
            place_canonical(&a, &b, [1.0; 4]),
            Err(DesignError::Uncontrollable { .. })
        ));
        let nan = Vector4::new(f64::NAN, 0.0, 0.0, 0.0);
        assert!(place_canonical(&a, &nan, [1.0; 4]).is_err());
    }

    #[test]
    fn law_signs_and_saturation() {
        let gains = design_gains(
            &Params::default().coefficients(),
            &ControllerParams::default(),
        )
        .unwrap();
        let cp = ControllerParams::default();
        let v_ref = v_ref(&cp);
        let start = State::new(0.0, 0.0, cp.theta_i, 0.0);
        // Mode 1 at rest with θ held: T = −K1(2)·v_ref > 0 drives forward.
        let t1 = torque(Mode::Hold, &gains, &cp, &start, v_ref, 0.0);
        assert!((t1 + gains.mode1[1] * v_ref).abs() < 1e-12 && t1 > 0.0);
        let limited = ControllerParams {
            torque_limit: 1.0,
            ..cp
        };
        assert_eq!(
            torque(Mode::Hold, &gains, &limited, &start, v_ref, 0.0),
            1.0
        );
        assert_eq!(
            torque_jacobian(Mode::Hold, &gains, &limited, &start, v_ref, 0.0),
            RowVector4::zeros()
        );
        assert_eq!(
            torque_jacobian(Mode::Hold, &gains, &cp, &start, v_ref, 0.0),
            gains.mode1
        );
        // Mode 2 behind the target, upright: T = −K2(1)·(x − x_f) (negative: the rod must first lean forward).
        let behind = State::new(10.0, 0.0, 0.0, 0.0);
        let t2 = torque(Mode::Balance, &gains, &cp, &behind, v_ref, 14.0);
        assert!((t2 - gains.mode2[0] * 4.0).abs() < 1e-12 && t2 < 0.0);
        assert_eq!(
            torque_jacobian(Mode::Balance, &gains, &cp, &behind, v_ref, 14.0),
            -gains.mode2
        );
    }

    #[test]
    fn validation_names_the_field() {
        assert!(ControllerParams::default().validate().is_ok());
        let refused = |change: fn(&mut ControllerParams)| {
            let mut cp = ControllerParams::default();
            change(&mut cp);
            cp.validate().unwrap_err().name
        };
        assert_eq!(refused(|cp| cp.t_hold = -1.0), "t_hold");
        assert_eq!(refused(|cp| cp.t_hold = f64::INFINITY), "t_hold");
        assert_eq!(refused(|cp| cp.theta_i = f64::NAN), "theta_i");
        assert_eq!(refused(|cp| cp.stop_factor = f64::NAN), "stop_factor");
        assert_eq!(refused(|cp| cp.torque_limit = -2.0), "torque_limit");
        assert_eq!(refused(|cp| cp.canon_mode2[1] = f64::NAN), "canon_mode2");
    }
}
