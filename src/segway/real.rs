//! The scalar the domain computes with: `f64` for values, and forward-mode dual numbers (`num_dual::Dual64`,
//! value plus first derivative) for exact partial derivatives. The physics, the gain design and the control law
//! are written once, generic over [`Real`]; evaluating them with one input seeded (derivative part 1) gives the
//! value and the partial derivative with respect to that input, to rounding, with no hand-written derivative to
//! keep in step with the equations.

use nalgebra::RealField;
pub use num_dual::Dual64;

/// A real scalar for the domain code: a nalgebra `RealField` (so that matrices of it multiply and invert) whose
/// value can be read as an `f64`, for the decisions that are not differentiable (a mode, a saturation, a
/// singularity test).
pub trait Real: RealField + Copy {
    /// The value (for a dual number, its real part).
    fn value(self) -> f64;

    /// The constant `x`.
    fn constant(x: f64) -> Self {
        nalgebra::convert(x)
    }
}

impl Real for f64 {
    #[inline]
    fn value(self) -> f64 {
        self
    }
}

impl Real for Dual64 {
    #[inline]
    fn value(self) -> f64 {
        self.re
    }
}

/// `value` as a dual number whose derivative part is 1 where `name` is the input differentiated by (`by`), 0
/// elsewhere: the seed of one forward-mode evaluation.
pub fn seed(by: &str, name: &str, value: f64) -> Dual64 {
    Dual64::new(value, if name == by { 1.0 } else { 0.0 })
}
