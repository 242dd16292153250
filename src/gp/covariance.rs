//! Stationary covariance functions with one length scale per input (ARD), and their
//! derivatives with respect to the log length scales.

use serde::{Deserialize, Serialize};

/// The covariance family.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Covariance {
    /// `σ² exp(−r²/2)`, `r² = Σ_k ((x_k − x'_k)/ℓ_k)²`: infinitely smooth functions.
    #[default]
    SquaredExponential,
    /// `σ² (1 + √5 r + 5r²/3) exp(−√5 r)`: twice differentiable, rougher functions.
    Matern52,
}

const SQRT5: f64 = 2.23606797749979;

impl Covariance {
    /// `k(a, b)` for signal variance `signal` and length scales `lengths`.
    #[inline]
    pub fn value(self, a: &[f64], b: &[f64], lengths: &[f64], signal: f64) -> f64 {
        let r2 = scaled_distance2(a, b, lengths);
        self.of_r2(r2, signal)
    }

    /// `k` at scaled squared distance `r2` (`Σ_k ((a_k − b_k)/ℓ_k)²`).
    #[inline]
    pub fn of_scaled(self, r2: f64, signal: f64) -> f64 {
        self.of_r2(r2, signal)
    }

    #[inline]
    fn of_r2(self, r2: f64, signal: f64) -> f64 {
        match self {
            Covariance::SquaredExponential => signal * (-0.5 * r2).exp(),
            Covariance::Matern52 => {
                let r = r2.sqrt();
                signal * (1.0 + SQRT5 * r + 5.0 * r2 / 3.0) * (-SQRT5 * r).exp()
            }
        }
    }

    /// `k(a, b)` and `∂k/∂log ℓ_k` for every input `k` (into `grad`).
    pub fn value_and_length_gradient(
        self,
        a: &[f64],
        b: &[f64],
        lengths: &[f64],
        signal: f64,
        grad: &mut [f64],
    ) -> f64 {
        let r2 = scaled_distance2(a, b, lengths);
        // ∂r²/∂log ℓ_k = −2 d_k², so ∂k/∂log ℓ_k = −2 d_k² ∂k/∂r² = d_k²·w with:
        let w = match self {
            // ∂k/∂r² = −k/2.
            Covariance::SquaredExponential => signal * (-0.5 * r2).exp(),
            // ∂k/∂r² = −(5/6) σ² (1 + √5 r) exp(−√5 r).
            Covariance::Matern52 => {
                let r = r2.sqrt();
                signal * 5.0 / 3.0 * (1.0 + SQRT5 * r) * (-SQRT5 * r).exp()
            }
        };
        for k in 0..a.len() {
            let d = (a[k] - b[k]) / lengths[k];
            grad[k] = w * d * d;
        }
        self.of_r2(r2, signal)
    }
}

#[inline]
fn scaled_distance2(a: &[f64], b: &[f64], lengths: &[f64]) -> f64 {
    let mut r2 = 0.0;
    for k in 0..a.len() {
        let d = (a[k] - b[k]) / lengths[k];
        r2 += d * d;
    }
    r2
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn length_gradients_match_finite_differences() {
        let (a, b) = ([0.3, -1.2], [1.1, 0.4]);
        let lengths = [0.7, 2.0];
        for kind in [Covariance::SquaredExponential, Covariance::Matern52] {
            let mut grad = [0.0; 2];
            let k = kind.value_and_length_gradient(&a, &b, &lengths, 1.7, &mut grad);
            assert!((k - kind.value(&a, &b, &lengths, 1.7)).abs() < 1e-15);
            for j in 0..2 {
                let h: f64 = 1e-6;
                let mut up = lengths;
                up[j] *= h.exp();
                let mut down = lengths;
                down[j] *= (-h).exp();
                let fd = (kind.value(&a, &b, &up, 1.7) - kind.value(&a, &b, &down, 1.7)) / (2.0 * h);
                assert!((fd - grad[j]).abs() < 1e-8, "{kind:?} axis {j}: {fd} vs {}", grad[j]);
            }
        }
    }

    #[test]
    fn both_families_equal_the_signal_variance_at_zero_distance() {
        for kind in [Covariance::SquaredExponential, Covariance::Matern52] {
            assert_eq!(kind.value(&[1.0], &[1.0], &[0.5], 2.5), 2.5);
        }
        // Matérn 5/2 at r = 1: (1 + √5 + 5/3) e^{−√5}.
        let m = Covariance::Matern52.value(&[0.0], &[1.0], &[1.0], 1.0);
        assert!((m - (1.0 + SQRT5 + 5.0 / 3.0) * (-SQRT5).exp()).abs() < 1e-15);
    }
}
