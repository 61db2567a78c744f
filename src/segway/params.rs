//! Physical parameters of the planar Segway and the derived coefficients k1..k6 of its equations of motion
//! (docs/model.md, "Parameters").

use std::fmt;

use super::real::Real;

/// The physical parameters, in SI units. Field names are the FMI variable names. `T` is the scalar (a dual
/// number to differentiate by a parameter, see `real.rs`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Params<T = f64> {
    /// M, wheel/base mass, kg.
    pub wheel_mass: T,
    /// m, rod mass, kg.
    pub rod_mass: T,
    /// R, wheel radius, m.
    pub wheel_radius: T,
    /// I_w, wheel inertia, kg m².
    pub wheel_inertia: T,
    /// I_r, rod inertia, kg m².
    pub rod_inertia: T,
    /// l, distance from the axle to the rod's centre of mass, m.
    pub rod_length: T,
    /// g, gravitational acceleration, m/s².
    pub gravity: T,
    /// K: the rod receives −K·T when the wheel receives the torque T.
    pub torque_ratio: T,
}

/// The FMI variable names of the fields of [`Params`], in declaration order.
pub const PHYSICAL_PARAMETER_NAMES: [&str; 8] = [
    "wheel_mass",
    "rod_mass",
    "wheel_radius",
    "wheel_inertia",
    "rod_inertia",
    "rod_length",
    "gravity",
    "torque_ratio",
];

impl<T: Copy> Params<T> {
    /// Each field through `f`, which is given the field's FMI variable name: `p.map(|name, v| seed(by, name, v))`
    /// is `p` with the parameter `by` seeded for differentiation.
    pub fn map<U>(&self, f: impl Fn(&'static str, T) -> U) -> Params<U> {
        let [m_w, m_r, r, i_w, i_r, l, g, k] = PHYSICAL_PARAMETER_NAMES;
        Params {
            wheel_mass: f(m_w, self.wheel_mass),
            rod_mass: f(m_r, self.rod_mass),
            wheel_radius: f(r, self.wheel_radius),
            wheel_inertia: f(i_w, self.wheel_inertia),
            rod_inertia: f(i_r, self.rod_inertia),
            rod_length: f(l, self.rod_length),
            gravity: f(g, self.gravity),
            torque_ratio: f(k, self.torque_ratio),
        }
    }
}

impl Default for Params {
    /// The paper's values (docs/model.md).
    fn default() -> Self {
        Params {
            wheel_mass: 3.5,
            rod_mass: 2.0,
            wheel_radius: 0.05,
            wheel_inertia: 0.004375,
            rod_inertia: 0.02667,
            rod_length: 2.0,
            gravity: 9.81,
            torque_ratio: 6.0,
        }
    }
}

/// The coefficients of the paper's equations of motion
/// `k1 ẍ + k2 cosθ θ̈ = T + k6 sinθ θ̇²` and `k3 cosθ ẍ + k4 θ̈ = k5 sinθ − K T`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Coefficients<T = f64> {
    /// (M + m) R + I_w / R
    pub k1: T,
    /// m l R
    pub k2: T,
    /// m l
    pub k3: T,
    /// I_r + m l²
    pub k4: T,
    /// m g l
    pub k5: T,
    /// M l R (the paper uses the wheel mass here; kept as published)
    pub k6: T,
    /// K
    pub torque_ratio: T,
}

impl<T: Real> Coefficients<T> {
    /// Δ = k1 k4 − k2 k3, the determinant of the mass matrix at θ = 0 (its smallest value over θ).
    pub fn delta(&self) -> T {
        self.k1 * self.k4 - self.k2 * self.k3
    }

    /// The same coefficients as constants of the scalar `U` (derivative parts 0).
    pub fn constants<U: Real>(&self) -> Coefficients<U> {
        let c = |k: T| U::constant(k.value());
        Coefficients {
            k1: c(self.k1),
            k2: c(self.k2),
            k3: c(self.k3),
            k4: c(self.k4),
            k5: c(self.k5),
            k6: c(self.k6),
            torque_ratio: c(self.torque_ratio),
        }
    }
}

/// A parameter value that is refused, with the FMI variable name it was given under.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParamError {
    pub name: &'static str,
    pub value: f64,
    pub reason: &'static str,
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} = {} is not allowed: {}",
            self.name, self.value, self.reason
        )
    }
}

impl std::error::Error for ParamError {}

pub(crate) const MUST_BE_POSITIVE: &str = "it must be positive and finite";
pub(crate) const MUST_BE_NON_NEGATIVE: &str = "it must be non-negative and finite";
pub(crate) const MUST_BE_FINITE: &str = "it must be finite";

/// Checks `value` with `accept`, naming it `name` in the error.
pub(crate) fn check(
    name: &'static str,
    value: f64,
    accept: fn(f64) -> bool,
    reason: &'static str,
) -> Result<(), ParamError> {
    if accept(value) {
        Ok(())
    } else {
        Err(ParamError {
            name,
            value,
            reason,
        })
    }
}

pub(crate) fn is_positive(v: f64) -> bool {
    v.is_finite() && v > 0.0
}

pub(crate) fn is_non_negative(v: f64) -> bool {
    v.is_finite() && v >= 0.0
}

pub(crate) fn is_finite(v: f64) -> bool {
    v.is_finite()
}

impl<T: Real> Params<T> {
    /// The coefficients k1..k6 and K of the equations of motion.
    pub fn coefficients(&self) -> Coefficients<T> {
        let Params {
            wheel_mass: big_m,
            rod_mass: m,
            wheel_radius: r,
            wheel_inertia: i_w,
            rod_inertia: i_r,
            rod_length: l,
            gravity: g,
            torque_ratio,
        } = *self;
        Coefficients {
            k1: (big_m + m) * r + i_w / r,
            k2: m * l * r,
            k3: m * l,
            k4: i_r + m * l * l,
            k5: m * g * l,
            k6: big_m * l * r,
            torque_ratio,
        }
    }
}

impl Params {
    /// Refuses values for which the model is not physical. Positive masses, radius and inertias keep the mass
    /// matrix determinant k1 k4 − k2 k3 cos²θ ≥ Δ > 0 (since k1 k4 > (M + m) R · m l² > m² l² R = k2 k3), so the
    /// equations of motion can always be solved for the accelerations.
    pub fn validate(&self) -> Result<(), ParamError> {
        let positive = [
            ("wheel_mass", self.wheel_mass),
            ("rod_mass", self.rod_mass),
            ("wheel_radius", self.wheel_radius),
            ("wheel_inertia", self.wheel_inertia),
            ("rod_inertia", self.rod_inertia),
            ("rod_length", self.rod_length),
        ];
        for (name, value) in positive {
            check(name, value, is_positive, MUST_BE_POSITIVE)?;
        }
        check(
            "gravity",
            self.gravity,
            is_non_negative,
            MUST_BE_NON_NEGATIVE,
        )?;
        check("torque_ratio", self.torque_ratio, is_finite, MUST_BE_FINITE)?;
        // Finite inputs can still overflow in products (1e200 * 1e200); refuse what the model cannot use.
        let c = self.coefficients();
        let derived = [c.k1, c.k2, c.k3, c.k4, c.k5, c.k6, c.delta()];
        if derived.iter().any(|k| !k.is_finite()) || c.delta() <= 0.0 {
            return Err(ParamError {
                name: "wheel_mass",
                value: self.wheel_mass,
                reason: "the parameters together overflow the model's coefficients",
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_coefficients_match_model_md() {
        let c = Params::default().coefficients();
        let expected = [0.3625, 0.2, 4.0, 8.02667, 39.24, 0.35];
        let got = [c.k1, c.k2, c.k3, c.k4, c.k5, c.k6];
        for (g, e) in got.iter().zip(expected) {
            assert!((g - e).abs() < 1e-12, "{g} vs {e}");
        }
        assert_eq!(c.torque_ratio, 6.0);
    }

    #[test]
    fn validation_names_the_variable() {
        assert!(Params::default().validate().is_ok());
        let bad = Params {
            wheel_mass: -1.0,
            ..Params::default()
        };
        let err = bad.validate().unwrap_err();
        assert_eq!(err.name, "wheel_mass");
        assert_eq!(
            err.to_string(),
            "wheel_mass = -1 is not allowed: it must be positive and finite"
        );
        let nan_length = Params {
            rod_length: f64::NAN,
            ..Params::default()
        };
        assert_eq!(nan_length.validate().unwrap_err().name, "rod_length");
        let zero_gravity = Params {
            gravity: 0.0,
            ..Params::default()
        };
        assert!(zero_gravity.validate().is_ok());
        let negative_gravity = Params {
            gravity: -9.81,
            ..Params::default()
        };
        assert_eq!(negative_gravity.validate().unwrap_err().name, "gravity");
        let negative_ratio = Params {
            torque_ratio: -2.0,
            ..Params::default()
        };
        assert!(negative_ratio.validate().is_ok());
        let infinite_ratio = Params {
            torque_ratio: f64::INFINITY,
            ..Params::default()
        };
        assert_eq!(infinite_ratio.validate().unwrap_err().name, "torque_ratio");
        let huge = Params {
            wheel_mass: 1e300,
            rod_inertia: 1e300,
            ..Params::default()
        };
        assert!(huge.validate().is_err());
    }
}
