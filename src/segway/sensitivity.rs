//! Exact partial derivatives of the plant's right-hand side (dynamics.rs): the Jacobian with respect to the state
//! and the torque, for the free plant and for the rider's hold, differentiated by hand from the Cramer's-rule
//! solution of model.md. They serve the FMU's directional derivatives and the second time derivative of its
//! state (`s̈ = J ṡ + B Ṫ`).

use nalgebra::{Matrix4, Vector4};

use super::dynamics::{Dynamics, State};
use super::params::Coefficients;

/// The accelerations `(v̇, ω̇)` and their partials with respect to θ, ω and T.
struct Partials {
    /// ∂(v̇, ω̇)/∂θ
    theta: (f64, f64),
    /// ∂(v̇, ω̇)/∂ω
    omega: (f64, f64),
    /// ∂(v̇, ω̇)/∂T
    torque: (f64, f64),
}

/// With `S`, `C`, `W` the variant's sin θ, cos θ and ω² terms (nonlinear: sin θ, cos θ, ω²; linear: θ, 1, 0;
/// small angle: θ, 1, ω²):
///
/// `v̇ = N_v / D`, `N_v = (k4 + K k2 C) T + k4 k6 S W − k2 k5 S C`,
/// `ω̇ = N_ω / D`, `N_ω = k1 k5 S − (K k1 + k3 C) T − k3 k6 C S W`, `D = k1 k4 − k2 k3 C²`,
///
/// so `∂(N/D)/∂q = (∂N/∂q − (N/D) ∂D/∂q) / D`.
fn partials(c: &Coefficients, dynamics: Dynamics, theta: f64, omega: f64, torque: f64) -> Partials {
    // (S, dS/dθ, C, dC/dθ, W, dW/dω)
    let (s, ds, cos, dcos, w, dw) = match dynamics {
        Dynamics::Nonlinear => (theta.sin(), theta.cos(), theta.cos(), -theta.sin(), omega * omega, 2.0 * omega),
        Dynamics::Linear => (theta, 1.0, 1.0, 0.0, 0.0, 0.0),
        Dynamics::SmallAngle => (theta, 1.0, 1.0, 0.0, omega * omega, 2.0 * omega),
    };
    let k = c.torque_ratio;
    let d = c.k1 * c.k4 - c.k2 * c.k3 * cos * cos;
    let n_v = (c.k4 + k * c.k2 * cos) * torque + c.k4 * c.k6 * s * w - c.k2 * c.k5 * s * cos;
    let n_w = c.k1 * c.k5 * s - (k * c.k1 + c.k3 * cos) * torque - c.k3 * c.k6 * cos * s * w;
    let (a_v, a_w) = (n_v / d, n_w / d);
    let quotient = |dn_v: f64, dn_w: f64, dd: f64| ((dn_v - a_v * dd) / d, (dn_w - a_w * dd) / d);
    let theta_partial = quotient(
        k * c.k2 * dcos * torque + c.k4 * c.k6 * ds * w - c.k2 * c.k5 * (ds * cos + s * dcos),
        c.k1 * c.k5 * ds - c.k3 * dcos * torque - c.k3 * c.k6 * (dcos * s + cos * ds) * w,
        -2.0 * c.k2 * c.k3 * cos * dcos,
    );
    let omega_partial = quotient(c.k4 * c.k6 * s * dw, -c.k3 * c.k6 * cos * s * dw, 0.0);
    let torque_partial = quotient(c.k4 + k * c.k2 * cos, -(k * c.k1 + c.k3 * cos), 0.0);
    Partials { theta: theta_partial, omega: omega_partial, torque: torque_partial }
}

/// `(∂ṡ/∂s, ∂ṡ/∂T)` of the free plant (`dynamics::derivative`) at state `s` and torque `torque`.
pub fn jacobian(c: &Coefficients, dynamics: Dynamics, s: &State, torque: f64) -> (Matrix4<f64>, Vector4<f64>) {
    let p = partials(c, dynamics, s[2], s[3], torque);
    #[rustfmt::skip]
    let a = Matrix4::new(
        0.0, 1.0, 0.0, 0.0,
        0.0, 0.0, p.theta.0, p.omega.0,
        0.0, 0.0, 0.0, 1.0,
        0.0, 0.0, p.theta.1, p.omega.1,
    );
    (a, Vector4::new(0.0, p.torque.0, 0.0, p.torque.1))
}

/// `(∂ṡ/∂s, ∂ṡ/∂T)` while the rider holds the rod (`dynamics::held_derivative`): θ̇ = ω̇ = 0 whatever the state,
/// and v̇ is the free one at ω = 0, so the state's ω does not enter.
pub fn held_jacobian(c: &Coefficients, dynamics: Dynamics, s: &State, torque: f64) -> (Matrix4<f64>, Vector4<f64>) {
    let p = partials(c, dynamics, s[2], 0.0, torque);
    let mut a = Matrix4::zeros();
    a[(0, 1)] = 1.0;
    a[(1, 2)] = p.theta.0;
    (a, Vector4::new(0.0, p.torque.0, 0.0, 0.0))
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
        // model.md: A(2,3) = −3.720016830, A(4,3) = +6.742530504, B(2) = 4.373517798, B(4) = −2.927001010.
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
