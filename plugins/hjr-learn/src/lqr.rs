//! Linear–quadratic regulators, solved in code: the gain a sampled controller applies every
//! control period to a linear model `x' = A x + B u`.
//!
//! The model is discretized exactly for a zero-order hold over the period `h` (the matrix
//! exponential of `[[A, B], [0, 0]]·h` holds `A_d` and `B_d`), and the discrete algebraic
//! Riccati equation `P = Q + A_dᵀ P A_d − A_dᵀ P B_d (R + B_dᵀ P B_d)⁻¹ B_dᵀ P A_d` is solved by
//! iterating it from `P = Q` (the value of the finite-horizon problem, which increases to the
//! stabilizing solution when `(A_d, B_d)` is stabilizable and `Q > 0`). The gain is
//! `K = (R + B_dᵀ P B_d)⁻¹ B_dᵀ P A_d`, applied as `u = −K x`.

use hjr::{Error, Result};
use nalgebra::DMatrix;

/// A solved regulator.
#[derive(Debug, Clone, PartialEq)]
pub struct Lqr {
    /// `u = −K x` (controls × states).
    pub gain: DMatrix<f64>,
    /// The Riccati solution (cost-to-go `xᵀ P x`).
    pub cost: DMatrix<f64>,
    /// The discretized model the gain was solved for.
    pub a_d: DMatrix<f64>,
    pub b_d: DMatrix<f64>,
}

/// The zero-order-hold discretization of `x' = A x + B u` over `h` seconds.
pub fn discretize(a: &DMatrix<f64>, b: &DMatrix<f64>, h: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let (n, m) = (a.nrows(), b.ncols());
    let mut block = DMatrix::zeros(n + m, n + m);
    block.view_mut((0, 0), (n, n)).copy_from(&(a * h));
    block.view_mut((0, n), (n, m)).copy_from(&(b * h));
    let e = block.exp();
    (e.view((0, 0), (n, n)).into_owned(), e.view((0, n), (n, m)).into_owned())
}

/// The discrete-time LQR gain of `x' = A x + B u` sampled every `h` seconds, with stage cost
/// `xᵀ Q x + uᵀ R u` per period. Errors (keyed by `key`) when the sizes disagree, `R` is not
/// positive definite or the iteration does not settle (an unstabilizable model).
pub fn lqr(a: &DMatrix<f64>, b: &DMatrix<f64>, q: &DMatrix<f64>, r: &DMatrix<f64>, h: f64, key: &str) -> Result<Lqr> {
    let (n, m) = (a.nrows(), b.ncols());
    if a.ncols() != n || b.nrows() != n || q.shape() != (n, n) || r.shape() != (m, m) {
        return Err(Error::input(key, format!("expected A {n}×{n}, B {n}×{m}, Q {n}×{n} and R {m}×{m}")));
    }
    if !(h.is_finite() && h > 0.0) {
        return Err(Error::input(key, format!("expected a control period > 0, got {h}")));
    }
    let (a_d, b_d) = discretize(a, b, h);
    let mut p = q.clone();
    for _ in 0..200_000 {
        let s = r + b_d.transpose() * &p * &b_d;
        let s_inv = s
            .clone()
            .cholesky()
            .ok_or_else(|| Error::input(key, "expected a positive definite R (the input weights)"))?
            .inverse();
        let gain = &s_inv * b_d.transpose() * &p * &a_d;
        let next = q + a_d.transpose() * &p * (&a_d - &b_d * &gain);
        let next = 0.5 * (&next + next.transpose());
        let change = (&next - &p).abs().max();
        p = next;
        if !p.iter().all(|v| v.is_finite()) {
            break;
        }
        if change <= 1e-12 * (1.0 + p.abs().max()) {
            let s = r + b_d.transpose() * &p * &b_d;
            let gain = s.cholesky().expect("R + BᵀPB stays positive definite").inverse() * b_d.transpose() * &p * &a_d;
            return Ok(Lqr { gain, cost: p, a_d, b_d });
        }
    }
    Err(Error::input(key, "the Riccati iteration did not settle: is the model stabilizable by its input?"))
}

/// The largest eigenvalue modulus of a square matrix (< 1: the sampled loop is stable).
pub fn spectral_radius(m: &DMatrix<f64>) -> f64 {
    m.complex_eigenvalues().iter().map(|z| z.norm()).fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Scalar `x' = a x + b u`: `a_d = e^{ah}`, `b_d = b (e^{ah} − 1)/a`, and the Riccati
    /// equation is the quadratic `b_d² p² + (r(1 − a_d²) − q b_d²) p − q r = 0`.
    #[test]
    fn a_scalar_regulator_solves_its_quadratic() {
        for (a, b, q, r, h) in [(0.5, 2.0, 1.0, 0.1, 0.01), (-1.0, 1.0, 3.0, 2.0, 0.1), (2.0, 0.5, 1.0, 1.0, 0.05)] {
            let m = |v: f64| DMatrix::from_element(1, 1, v);
            let out = lqr(&m(a), &m(b), &m(q), &m(r), h, "test").unwrap();
            let ad: f64 = (a * h).exp();
            let bd = b * (ad - 1.0) / a;
            assert!((out.a_d[(0, 0)] - ad).abs() < 1e-12 && (out.b_d[(0, 0)] - bd).abs() < 1e-12);
            let (qa, qb, qc) = (bd * bd, r * (1.0 - ad * ad) - q * bd * bd, -q * r);
            let p = (-qb + (qb * qb - 4.0 * qa * qc).sqrt()) / (2.0 * qa);
            let k = bd * p * ad / (r + bd * bd * p);
            assert!((out.cost[(0, 0)] - p).abs() <= 1e-8 * p, "a = {a}: P {} vs {p}", out.cost[(0, 0)]);
            assert!((out.gain[(0, 0)] - k).abs() <= 1e-8 * k.abs(), "a = {a}: K {} vs {k}", out.gain[(0, 0)]);
            assert!((ad - bd * k).abs() < 1.0, "the closed loop is stable");
        }
    }

    /// The near-hover lateral axis (`px' = vx`, `vx' = g θ`, `θ' = −d1 θ + ω`,
    /// `ω' = −d0 θ + n0 S`): the gain makes the sampled loop stable and satisfies the Riccati
    /// equation it came from.
    #[test]
    fn the_lateral_axis_regulator_is_stabilizing_and_satisfies_its_riccati_equation() {
        let (g, d0, d1, n0) = (9.81, 10.0, 8.0, 10.0);
        #[rustfmt::skip]
        let a = DMatrix::from_row_slice(4, 4, &[
            0.0, 1.0, 0.0, 0.0,
            0.0, 0.0, g, 0.0,
            0.0, 0.0, -d1, 1.0,
            0.0, 0.0, -d0, 0.0,
        ]);
        let b = DMatrix::from_row_slice(4, 1, &[0.0, 0.0, 0.0, n0]);
        let q = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![4.0, 1.0, 0.5, 0.1]));
        let r = DMatrix::from_element(1, 1, 2.0);
        let out = lqr(&a, &b, &q, &r, 0.01, "test").unwrap();
        let closed = &out.a_d - &out.b_d * &out.gain;
        assert!(spectral_radius(&closed) < 1.0, "radius {}", spectral_radius(&closed));
        assert!(spectral_radius(&out.a_d) >= 1.0, "the open loop is not stable (a double integrator)");
        let (ad, bd, p) = (&out.a_d, &out.b_d, &out.cost);
        let s = &r + bd.transpose() * p * bd;
        let residual = q.clone() + ad.transpose() * p * ad
            - ad.transpose() * p * bd * s.try_inverse().unwrap() * bd.transpose() * p * ad
            - p;
        assert!(residual.abs().max() <= 1e-8 * p.abs().max(), "residual {}", residual.abs().max());
    }

    #[test]
    fn an_input_that_cannot_reach_an_unstable_state_is_an_error() {
        // x2' = x2 (unstable), and u drives x1 only.
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 0.0, 0.0, 1.0]);
        let b = DMatrix::from_row_slice(2, 1, &[1.0, 0.0]);
        let e = lqr(&a, &b, &DMatrix::identity(2, 2), &DMatrix::identity(1, 1), 0.1, "controller").unwrap_err();
        assert_eq!(e.key, "controller");
        assert!(e.message.contains("stabilizable"), "{}", e.message);
        let e = lqr(&a, &b, &DMatrix::identity(2, 2), &DMatrix::identity(2, 2), 0.1, "controller").unwrap_err();
        assert!(e.message.contains("R 1×1"), "{}", e.message);
    }
}
