//! The log marginal likelihood with its analytic gradient, and its maximization over
//! bounded hyper-parameters (projected gradient ascent with Barzilai–Borwein steps and an
//! Armijo backtrack, from a data-driven start and seeded random restarts).

use super::covariance::Covariance;
use super::data::Samples;
use super::{Hyper, PriorMean};
use crate::error::{Error, Result};
use nalgebra::{Cholesky, DMatrix, DVector, Dyn};

/// `K + diag(noise + noise_j)` with a little jitter added until it factors.
pub(crate) fn factor(samples: &Samples, cov: Covariance, hyper: &Hyper) -> Result<(Cholesky<f64, Dyn>, DMatrix<f64>)> {
    let n = samples.len();
    let mut k = DMatrix::<f64>::zeros(n, n);
    for j in 0..n {
        for i in j..n {
            let v = cov.value(samples.input(i), samples.input(j), &hyper.lengths, hyper.signal);
            k[(i, j)] = v;
            k[(j, i)] = v;
        }
    }
    let signal_part = k.clone();
    for j in 0..n {
        k[(j, j)] += hyper.noise + samples.noise.as_ref().map_or(0.0, |v| v[j]);
    }
    let mut jitter = 0.0;
    for _ in 0..6 {
        let mut m = k.clone();
        for j in 0..n {
            m[(j, j)] += jitter;
        }
        if let Some(c) = Cholesky::new(m) {
            return Ok((c, signal_part));
        }
        jitter = if jitter == 0.0 { 1e-10 * hyper.signal.max(1e-300) } else { jitter * 100.0 };
    }
    Err(Error::numerical("the GP covariance matrix is not positive definite, even with jitter"))
}

/// The parameter vector the optimizer moves: `[ln σ², ln ℓ_1..ℓ_D, ln σ_n², (m)]`.
pub(crate) fn to_vector(h: &Hyper, mean: PriorMean) -> Vec<f64> {
    let mut p = vec![h.signal.ln()];
    p.extend(h.lengths.iter().map(|l| l.ln()));
    p.push(h.noise.ln());
    if mean == PriorMean::Constant {
        p.push(h.mean);
    }
    p
}

pub(crate) fn from_vector(p: &[f64], dim: usize, mean: PriorMean) -> Hyper {
    Hyper {
        signal: p[0].exp(),
        lengths: p[1..1 + dim].iter().map(|v| v.exp()).collect(),
        noise: p[1 + dim].exp(),
        mean: if mean == PriorMean::Constant { p[2 + dim] } else { 0.0 },
    }
}

/// `ln p(y | X, θ)` and its gradient with respect to [`to_vector`]'s parameters.
pub fn log_marginal_and_gradient(
    samples: &Samples,
    cov: Covariance,
    mean: PriorMean,
    hyper: &Hyper,
) -> Result<(f64, Vec<f64>)> {
    let n = samples.len();
    let d = samples.dim;
    let (chol, signal_part) = factor(samples, cov, hyper)?;
    // A zero prior mean ignores whatever `hyper.mean` holds.
    let m = if mean == PriorMean::Constant { hyper.mean } else { 0.0 };
    let r = DVector::from_iterator(n, samples.y.iter().map(|y| y - m));
    let alpha = chol.solve(&r);
    let log_det: f64 = chol.l_dirty().diagonal().iter().map(|v| v.ln()).sum::<f64>() * 2.0;
    let lml = -0.5 * r.dot(&alpha) - 0.5 * log_det - 0.5 * n as f64 * (2.0 * std::f64::consts::PI).ln();
    // ∂/∂θ = ½ tr(W ∂K/∂θ) with W = ααᵀ − K⁻¹ (symmetric: off-diagonal pairs count twice).
    let inverse = chol.inverse();
    let mut grad = vec![0.0; to_vector(hyper, mean).len()];
    let mut dk = vec![0.0; d];
    for j in 0..n {
        for i in j..n {
            let w = alpha[i] * alpha[j] - inverse[(i, j)];
            let w = if i == j { 0.5 * w } else { w };
            cov.value_and_length_gradient(samples.input(i), samples.input(j), &hyper.lengths, hyper.signal, &mut dk);
            grad[0] += w * signal_part[(i, j)];
            for k in 0..d {
                grad[1 + k] += w * dk[k];
            }
            if i == j {
                grad[1 + d] += w * hyper.noise;
            }
        }
    }
    if mean == PriorMean::Constant {
        grad[2 + d] = alpha.sum();
    }
    Ok((lml, grad))
}

/// Box bounds on the parameters, scaled by the data: signal variance within 10⁻⁶…10³ of
/// the sample variance, length scales within 10⁻²…10² of each input's range, noise variance
/// within 10⁻⁸…10 of the sample variance, a constant mean within the samples' range.
pub(crate) fn bounds(samples: &Samples, mean: PriorMean, max_signal: f64, max_length: f64) -> (Vec<f64>, Vec<f64>) {
    let n = samples.len() as f64;
    let avg = samples.y.iter().sum::<f64>() / n;
    let var = (samples.y.iter().map(|y| (y - avg).powi(2)).sum::<f64>() / n).max(1e-12 * (1.0 + avg * avg));
    // The signal's scale: the second moment about the prior mean (about 0 for a zero mean).
    let scale = if mean == PriorMean::Constant { var } else { var + avg * avg };
    let (mut lo, mut hi) = (vec![(1e-6 * var).ln()], vec![(max_signal * scale).ln().max((1e-6 * var).ln())]);
    for k in 0..samples.dim {
        let (a, b) = (0..samples.len())
            .map(|j| samples.input(j)[k])
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(x), b.max(x)));
        let range = (b - a).max(1e-9);
        lo.push((1e-2 * range).ln());
        hi.push((max_length.max(1e-2) * range).ln());
    }
    lo.push((1e-8 * var).ln());
    hi.push((10.0 * var).ln());
    if mean == PriorMean::Constant {
        let (a, b) = samples.y.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &y| (a.min(y), b.max(y)));
        lo.push(a);
        hi.push(b);
    }
    (lo, hi)
}

/// The data-driven start: signal = sample variance, lengths = ranges/3, noise = variance/10.
pub(crate) fn default_start(lo: &[f64], hi: &[f64], dim: usize, mean: PriorMean) -> Vec<f64> {
    let ln10 = 10f64.ln();
    let mut p = vec![lo[0] + 6.0 * ln10];
    p.extend((0..dim).map(|k| 0.5 * (lo[1 + k] + hi[1 + k]) - 3f64.ln()));
    p.push(lo[1 + dim] + 7.0 * ln10);
    if mean == PriorMean::Constant {
        p.push(0.5 * (lo[2 + dim] + hi[2 + dim]));
    }
    p
}

/// A function to maximize: its value and gradient at a point.
pub(crate) type Objective<'a> = dyn FnMut(&[f64]) -> Result<(f64, Vec<f64>)> + 'a;

/// Maximizes `f` (value and gradient) over the box `[lo, hi]` from `start`: projected
/// BFGS — variables held at a bound by the gradient are frozen, the rest take a quasi-Newton
/// step with an Armijo backtrack along the projected path.
pub(crate) fn maximize(
    f: &mut Objective,
    start: &[f64],
    lo: &[f64],
    hi: &[f64],
    iterations: usize,
) -> Result<(Vec<f64>, f64)> {
    let n = start.len();
    let clamp = |p: &mut [f64]| p.iter_mut().enumerate().for_each(|(k, v)| *v = v.clamp(lo[k], hi[k]));
    let mut p = start.to_vec();
    clamp(&mut p);
    let (mut fp, mut g) = f(&p)?;
    // Inverse Hessian of −f, row-major; starts as a scaled identity.
    let identity =
        |scale: f64| -> Vec<f64> { (0..n * n).map(|i| if i % (n + 1) == 0 { scale } else { 0.0 }).collect() };
    let mut h = identity(1.0 / g.iter().map(|v| v.abs()).fold(1.0, f64::max));
    for _ in 0..iterations {
        let free: Vec<bool> =
            (0..n).map(|k| !((p[k] <= lo[k] && g[k] < 0.0) || (p[k] >= hi[k] && g[k] > 0.0))).collect();
        let projected = (0..n).filter(|&k| free[k]).map(|k| g[k].abs()).fold(0.0, f64::max);
        if projected < 1e-6 * (1.0 + fp.abs()) {
            break;
        }
        let mut d: Vec<f64> = (0..n)
            .map(|i| if free[i] { (0..n).filter(|&j| free[j]).map(|j| h[i * n + j] * g[j]).sum() } else { 0.0 })
            .collect();
        if d.iter().zip(&g).map(|(a, b)| a * b).sum::<f64>() <= 0.0 {
            h = identity(1.0 / projected);
            d = (0..n).map(|k| if free[k] { g[k] / projected } else { 0.0 }).collect();
        }
        let mut t = 1.0;
        let mut accepted = None;
        while t > 1e-12 {
            let mut q: Vec<f64> = p.iter().zip(&d).map(|(a, b)| a + t * b).collect();
            clamp(&mut q);
            let moved: f64 = q.iter().zip(&p).zip(&g).map(|((a, b), c)| (a - b) * c).sum();
            if moved <= 0.0 {
                break;
            }
            // A region where the matrix does not factor counts as a failed step.
            if let Ok((fq, gq)) = f(&q) {
                if fq >= fp + 1e-4 * moved {
                    accepted = Some((q, fq, gq));
                    break;
                }
            }
            t *= 0.5;
        }
        let Some((q, fq, gq)) = accepted else { break };
        let s: Vec<f64> = q.iter().zip(&p).map(|(a, b)| a - b).collect();
        let y: Vec<f64> = g.iter().zip(&gq).map(|(a, b)| a - b).collect();
        let sy: f64 = s.iter().zip(&y).map(|(a, b)| a * b).sum();
        let gain = fq - fp;
        (p, fp, g) = (q, fq, gq);
        if sy > 1e-12 {
            // H ← (I − ρ s yᵀ) H (I − ρ y sᵀ) + ρ s sᵀ.
            let rho = 1.0 / sy;
            let hy: Vec<f64> = (0..n).map(|i| (0..n).map(|j| h[i * n + j] * y[j]).sum()).collect();
            let yhy: f64 = y.iter().zip(&hy).map(|(a, b)| a * b).sum();
            for i in 0..n {
                for j in 0..n {
                    h[i * n + j] += -rho * (hy[i] * s[j] + s[i] * hy[j]) + (rho * rho * yhy + rho) * s[i] * s[j];
                }
            }
        }
        if s.iter().map(|v| v.abs()).fold(0.0, f64::max) < 1e-9 || gain < 1e-12 * (1.0 + fp.abs()) {
            break;
        }
    }
    Ok((p, fp))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn data() -> Samples {
        let mut s = Samples::new(2);
        for j in 0..12 {
            let (a, b) = (j as f64 * 0.37 % 2.0, (j * j) as f64 * 0.11 % 1.5);
            s.push(&[a, b], (2.0 * a).sin() + 0.3 * b, if j % 4 == 0 { 0.01 } else { 0.0 }).unwrap();
        }
        s
    }

    #[test]
    fn the_gradient_matches_finite_differences() {
        let s = data();
        for (cov, mean) in
            [(Covariance::SquaredExponential, PriorMean::Zero), (Covariance::Matern52, PriorMean::Constant)]
        {
            let h = Hyper { signal: 0.8, lengths: vec![0.6, 1.3], noise: 0.05, mean: 0.2 };
            let (_, grad) = log_marginal_and_gradient(&s, cov, mean, &h).unwrap();
            let p = to_vector(&h, mean);
            for k in 0..p.len() {
                let e = 1e-6;
                let at = |x: f64| {
                    let mut q = p.clone();
                    q[k] = x;
                    log_marginal_and_gradient(&s, cov, mean, &from_vector(&q, 2, mean)).unwrap().0
                };
                let fd = (at(p[k] + e) - at(p[k] - e)) / (2.0 * e);
                assert!((fd - grad[k]).abs() < 1e-6 * (1.0 + fd.abs()), "{cov:?} parameter {k}: {fd} vs {}", grad[k]);
            }
        }
    }

    #[test]
    fn the_optimizer_finds_the_maximum_of_a_concave_quadratic_in_a_box() {
        let mut f = |p: &[f64]| {
            Ok((-(p[0] - 1.0).powi(2) - 4.0 * (p[1] + 0.5).powi(2), vec![-2.0 * (p[0] - 1.0), -8.0 * (p[1] + 0.5)]))
        };
        let (p, v) = maximize(&mut f, &[0.0, 0.0], &[-3.0, -3.0], &[3.0, 3.0], 200).unwrap();
        assert!((p[0] - 1.0).abs() < 1e-5 && (p[1] + 0.5).abs() < 1e-5 && v > -1e-9, "{p:?}");
        // With the maximum outside the box, it stops on the face.
        let (p, _) = maximize(&mut f, &[0.0, 0.0], &[-3.0, 0.0], &[0.5, 3.0], 200).unwrap();
        assert!((p[0] - 0.5).abs() < 1e-9 && p[1].abs() < 1e-9, "{p:?}");
    }
}
