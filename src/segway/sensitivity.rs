//! Exact partial derivatives of the plant's right-hand side (dynamics.rs): the Jacobian with respect to the state
//! and the torque, for the free plant and for the rider's hold, by forward-mode automatic differentiation of the
//! same functions the stepper integrates (one evaluation in dual numbers per column, see `real.rs`). They serve
//! the FMU's directional derivatives and the second time derivative of its state (`s̈ = J ṡ + B Ṫ`).

use nalgebra::{Matrix4, SVector, Vector4};

use super::dynamics::{derivative, held_derivative, Dynamics, State};
use super::params::Coefficients;
use super::real::Dual64;

/// `(∂f/∂s, ∂f/∂T)` of the right-hand side `f(c, dynamics, s, T)` at `(s, torque)`: column j seeds s_j, the last
/// seeds T.
fn jacobian_of(
    f: fn(&Coefficients<Dual64>, Dynamics, &SVector<Dual64, 4>, Dual64) -> SVector<Dual64, 4>,
    c: &Coefficients,
    dynamics: Dynamics,
    s: &State,
    torque: f64,
) -> (Matrix4<f64>, Vector4<f64>) {
    let c = c.constants::<Dual64>();
    let column = |seeded: usize| {
        let dual = |i: usize, x: f64| Dual64::new(x, if i == seeded { 1.0 } else { 0.0 });
        let s = SVector::<Dual64, 4>::from_fn(|i, _| dual(i, s[i]));
        f(&c, dynamics, &s, dual(4, torque)).map(|d| d.eps)
    };
    let a = Matrix4::from_columns(&[column(0), column(1), column(2), column(3)]);
    (a, column(4))
}

/// `(∂ṡ/∂s, ∂ṡ/∂T)` of the free plant (`dynamics::derivative`) at state `s` and torque `torque`.
pub fn jacobian(c: &Coefficients, dynamics: Dynamics, s: &State, torque: f64) -> (Matrix4<f64>, Vector4<f64>) {
    jacobian_of(derivative, c, dynamics, s, torque)
}

/// `(∂ṡ/∂s, ∂ṡ/∂T)` while the rider holds the rod (`dynamics::held_derivative`): θ̇ = ω̇ = 0 whatever the state,
/// and v̇ is the free one at ω = 0, so the state's ω does not enter.
pub fn held_jacobian(c: &Coefficients, dynamics: Dynamics, s: &State, torque: f64) -> (Matrix4<f64>, Vector4<f64>) {
    jacobian_of(held_derivative, c, dynamics, s, torque)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::segway::dynamics::{derivative, held_derivative, linearization};
    use crate::segway::params::Params;

    /// Central differences of `f` at `(s, torque)`, step `h` relative to each coordinate's size.
    fn numerical(f: impl Fn(&State, f64) -> State, s: &State, torque: f64) -> (Matrix4<f64>, Vector4<f64>) {
        let step = |x: f64| 1e-6 * x.abs().max(1.0);
        let mut a = Matrix4::zeros();
        for j in 0..4 {
            let h = step(s[j]);
            let (mut up, mut down) = (*s, *s);
            up[j] += h;
            down[j] -= h;
            a.set_column(j, &((f(&up, torque) - f(&down, torque)) / (2.0 * h)));
        }
        let h = step(torque);
        (a, (f(s, torque + h) - f(s, torque - h)) / (2.0 * h))
    }

    #[test]
    fn jacobians_match_central_differences() {
        let c = Params::default().coefficients();
        let states = [State::new(0.3, -1.2, 0.4, 2.5), State::new(-2.0, 0.7, -2.9, -6.0), State::new(0.0, 0.0, 1.4, 0.1)];
        for dynamics in Dynamics::ALL {
            for s in &states {
                for torque in [0.0, 1.7, -3.0] {
                    let (a, b) = jacobian(&c, dynamics, s, torque);
                    let (na, nb) = numerical(|s, t| derivative(&c, dynamics, s, t), s, torque);
                    let scale = 1.0 + na.amax();
                    assert!((a - na).amax() < 1e-7 * scale && (b - nb).amax() < 1e-7 * scale, "{dynamics:?} {s} {torque}");
                    let (a, b) = held_jacobian(&c, dynamics, s, torque);
                    let (na, nb) = numerical(|s, t| held_derivative(&c, dynamics, s, t), s, torque);
                    assert!((a - na).amax() < 1e-7 * scale && (b - nb).amax() < 1e-7 * scale, "held {dynamics:?} {s}");
                }
            }
        }
    }

    #[test]
    fn jacobian_at_upright_rest_is_the_papers_state_space() {
        // docs/model.md: A(2,3) = −3.720016830, A(4,3) = +6.742530504, B(2) = 4.373517798, B(4) = −2.927001010.
        let c = Params::default().coefficients();
        let (a_lin, b_lin) = linearization(&c);
        for dynamics in Dynamics::ALL {
            let (a, b) = jacobian(&c, dynamics, &State::zeros(), 0.0);
            assert!((a - a_lin).amax() < 1e-15 && (b - b_lin).amax() < 1e-15, "{dynamics:?}");
        }
        let (a, b) = jacobian(&c, Dynamics::Nonlinear, &State::zeros(), 0.0);
        assert!((a[(1, 2)] + 3.720016830).abs() < 1e-9 && (a[(3, 2)] - 6.742530504).abs() < 1e-9);
        assert!((b[1] - 4.373517798).abs() < 1e-9 && (b[3] + 2.927001010).abs() < 1e-9);
    }
}
