//! The paper's open-loop analysis (Section III), computed from the parameters: the transfer functions of the
//! linear model, their poles and zeros, the open-loop poles and controllability.

use std::fmt;

use nalgebra::{Complex, DMatrix, Matrix4, Vector4};

/// The controllability matrix `[B AB A²B A³B]` of any (A, B); it lives with the pole placement that needs it.
pub use super::control::controllability;
use super::control::{
    characteristic_polynomial, singular_value_ratio, singular_values, SINGULAR_RATIO,
};
use super::dynamics::linearization;
use super::params::Coefficients;

/// A rational transfer function `num(s) / den(s)`, coefficients highest power first.
#[derive(Clone, Debug, PartialEq)]
pub struct TransferFunction {
    pub num: Vec<f64>,
    pub den: Vec<f64>,
}

/// Coefficients this small relative to the largest are roundoff and count as zero.
const NEGLIGIBLE: f64 = 1e-12;

impl TransferFunction {
    /// The roots of the numerator.
    pub fn zeros(&self) -> Vec<Complex<f64>> {
        roots(&self.num)
    }

    /// The roots of the denominator.
    pub fn poles(&self) -> Vec<Complex<f64>> {
        roots(&self.den)
    }

    /// The ratio of the leading coefficients: the factor in front of the factored form.
    pub fn gain(&self) -> f64 {
        let num = trim_leading(&self.num);
        let den = trim_leading(&self.den);
        match (num.first(), den.first()) {
            (Some(n), Some(d)) => n / d,
            _ => 0.0,
        }
    }
}

/// The coefficients without leading (negligible) zeros.
fn trim_leading(coefficients: &[f64]) -> &[f64] {
    let scale = coefficients.iter().fold(0.0f64, |m, c| m.max(c.abs()));
    let first = coefficients
        .iter()
        .position(|c| c.abs() > NEGLIGIBLE * scale);
    match first {
        Some(i) => &coefficients[i..],
        None => &[],
    }
}

/// The roots of a polynomial (highest power first): exact zeros for negligible trailing coefficients, the rest
/// as the eigenvalues of the companion matrix. Sorted by descending real part, then imaginary part.
pub fn roots(coefficients: &[f64]) -> Vec<Complex<f64>> {
    let p = trim_leading(coefficients);
    let scale = p.iter().fold(0.0f64, |m, c| m.max(c.abs()));
    let zero_roots = p
        .iter()
        .rev()
        .take_while(|c| c.abs() <= NEGLIGIBLE * scale)
        .count();
    let p = &p[..p.len() - zero_roots];
    let mut found = vec![Complex::new(0.0, 0.0); zero_roots];
    let degree = p.len().saturating_sub(1);
    if degree > 0 {
        let mut companion = DMatrix::<f64>::zeros(degree, degree);
        for i in 1..degree {
            companion[(i, i - 1)] = 1.0;
        }
        for j in 0..degree {
            companion[(0, j)] = -p[j + 1] / p[0];
        }
        found.extend(companion.complex_eigenvalues().iter().copied());
    }
    found.sort_by(|a, b| b.re.total_cmp(&a.re).then(b.im.total_cmp(&a.im)));
    found
}

/// The four transfer functions `G1 = X/T, G2 = V/T, G3 = θ/T, G4 = ω/T` of the linear model, each
/// `e_iᵀ adj(sI − A) B / det(sI − A)` with the adjugate from Faddeev–LeVerrier: nothing is taken from the paper's
/// closed forms, which the tests then check.
pub fn transfer_functions(c: &Coefficients) -> [TransferFunction; 4] {
    let (a, b) = linearization(c);
    let [a0, a1, a2, a3] = characteristic_polynomial(&a);
    let den = vec![1.0, a3, a2, a1, a0];
    // adj(sI − A) = N0 s³ + N1 s² + N2 s + N3 with N0 = I, N_k = A N_{k−1} + a_{4−k} I.
    let mut n = Matrix4::identity();
    let mut columns = [Vector4::zeros(); 4];
    for (k, column) in columns.iter_mut().enumerate() {
        if k > 0 {
            n = a * n + Matrix4::identity() * [a3, a2, a1][k - 1];
        }
        *column = n * b;
    }
    std::array::from_fn(|output| TransferFunction {
        num: trim_leading(&columns.map(|col| col[output])).to_vec(),
        den: den.clone(),
    })
}

/// The eigenvalues of A: 0, 0 and ±√(k1 k5 / Δ); the positive one makes the plant unstable for any physical
/// parameters.
pub fn open_loop_poles(c: &Coefficients) -> Vec<Complex<f64>> {
    let (a, _) = linearization(c);
    let mut poles: Vec<_> = a.complex_eigenvalues().iter().copied().collect();
    poles.sort_by(|a, b| b.re.total_cmp(&a.re).then(b.im.total_cmp(&a.im)));
    poles
}

/// The controllability matrix `[B AB A²B A³B]` of the linear model.
pub fn controllability_matrix(c: &Coefficients) -> Matrix4<f64> {
    let (a, b) = linearization(c);
    controllability(&a, &b)
}

/// The numerical rank of a 4×4 matrix: singular values above `SINGULAR_RATIO` times the largest (0 for a
/// matrix that is not finite).
pub fn rank(m: &Matrix4<f64>) -> usize {
    let Some(sv) = singular_values(m) else {
        return 0;
    };
    let largest = sv.max();
    sv.iter().filter(|&&s| s > SINGULAR_RATIO * largest).count()
}

/// Whether the linear model is controllable (its controllability matrix has full rank).
pub fn is_controllable(c: &Coefficients) -> bool {
    singular_value_ratio(&controllability_matrix(c)) >= SINGULAR_RATIO
}

/// `x` to `digits` significant digits (the paper prints roots to four, gains to five).
fn significant(x: f64, digits: usize) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let magnitude = x.abs().log10().floor() as i32;
    let decimals = (digits as i32 - 1 - magnitude).max(0) as usize;
    format!("{x:.decimals$}")
}

/// The factored polynomial without its gain: `s^2 (s-2.597)(s+2.597)`; complex pairs as quadratics.
fn factored(roots: &[Complex<f64>]) -> String {
    let zero_roots = roots.iter().filter(|r| r.norm() == 0.0).count();
    let mut factors = Vec::new();
    match zero_roots {
        0 => {}
        1 => factors.push("s".to_string()),
        n => factors.push(format!("s^{n}")),
    }
    let mut linear = String::new();
    for r in roots.iter().filter(|r| r.norm() != 0.0) {
        if r.im.abs() <= NEGLIGIBLE * r.norm() {
            let sign = if r.re > 0.0 { '-' } else { '+' };
            linear += &format!("(s{sign}{})", significant(r.re.abs(), 4));
        } else if r.im > 0.0 {
            // (s − r)(s − r̄) = s² − 2 Re r s + |r|²
            let b = -2.0 * r.re;
            let sign = if b < 0.0 { '-' } else { '+' };
            linear += &format!(
                "(s^2{sign}{}s+{})",
                significant(b.abs(), 4),
                significant(r.norm_sqr(), 4)
            );
        }
    }
    if !linear.is_empty() {
        factors.push(linear);
    }
    factors.join(" ")
}

impl fmt::Display for TransferFunction {
    /// The factored form of docs/model.md: `4.3735 (s-2.062)(s+2.062) / (s^2 (s-2.597)(s+2.597))`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let gain = significant(self.gain(), 5);
        let num = factored(&self.zeros());
        let den = factored(&self.poles());
        let num = if num.is_empty() {
            gain
        } else {
            format!("{gain} {num}")
        };
        // Parentheses around a denominator of several factors only.
        let single_factor = !den.contains(' ') && !den.contains(")(");
        if den.is_empty() {
            write!(f, "{num}")
        } else if single_factor {
            write!(f, "{num} / {den}")
        } else {
            write!(f, "{num} / ({den})")
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roots_of_simple_polynomials() {
        let r = roots(&[1.0, 0.0, -4.0, 0.0, 0.0]);
        assert_eq!(r.len(), 4);
        assert!((r[0].re - 2.0).abs() < 1e-12 && (r[3].re + 2.0).abs() < 1e-12);
        assert_eq!(
            (r[1], r[2]),
            (Complex::new(0.0, 0.0), Complex::new(0.0, 0.0))
        );
        let complex = roots(&[1.0, 2.0, 5.0]); // −1 ± 2j
        assert!((complex[0] - Complex::new(-1.0, 2.0)).norm() < 1e-12);
        assert!(roots(&[0.0, 3.0]).is_empty());
    }

    #[test]
    fn display_of_a_complex_pair_and_a_constant() {
        let tf = TransferFunction {
            num: vec![2.0],
            den: vec![1.0, 2.0, 5.0],
        };
        assert_eq!(tf.to_string(), "2.0000 / (s^2+2.000s+5.000)");
        let integrator = TransferFunction {
            num: vec![3.0],
            den: vec![1.0, 0.0],
        };
        assert_eq!(integrator.to_string(), "3.0000 / s");
    }
}
