//! Gaussian-process regression of measured disturbances, for learned bounds
//! `d(x) ∈ [μ(x) − kσ(x), μ(x) + kσ(x)]` (k = 3: the 99.7 % interval of a new measurement).
//!
//! One GP models one disturbance component over a chosen subset of state coordinates. Prior
//! mean zero or a fitted constant; squared-exponential or Matérn 5/2 covariance with one
//! length scale per input (ARD); Gaussian noise with one fitted variance plus optional known
//! per-sample variances. Hyper-parameters maximize the log marginal likelihood (analytic
//! gradient, bounded log-parameters, a data-driven start plus seeded random restarts).
//!
//! Cost stays bounded as data grows: the posterior conditions on the newest `max_samples`
//! samples (`O(n³)` once per refit, `O(n²)` per prediction), and hyper-parameters are fitted
//! on at most `fit_samples` of those, spread evenly over them.

pub mod covariance;
pub mod data;
mod fit;
pub mod model;

pub use covariance::Covariance;
pub use data::{Samples, Table};
pub use fit::log_marginal_and_gradient;

use crate::error::{Error, Result};
use nalgebra::{Cholesky, DVector, Dyn};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// The prior mean of the disturbance.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PriorMean {
    #[default]
    Zero,
    /// A constant, fitted with the other hyper-parameters.
    Constant,
}

/// Hyper-parameters in natural units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Hyper {
    /// Signal variance `σ_f²`.
    pub signal: f64,
    /// One length scale per input.
    pub lengths: Vec<f64>,
    /// Fitted noise variance `σ_n²` (known per-sample variances come on top).
    pub noise: f64,
    /// The constant prior mean (0 for a zero mean).
    pub mean: f64,
}

/// How a GP is fitted and how wide its bound is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Settings {
    #[serde(default)]
    pub covariance: Covariance,
    #[serde(default)]
    pub mean: PriorMean,
    /// The bound is `mean ± confidence·std` (std of a new measurement: latent plus noise).
    #[serde(default = "three")]
    pub confidence: f64,
    /// Random restarts of the fit besides the data-driven start.
    #[serde(default = "four")]
    pub restarts: usize,
    /// The posterior conditions on at most this many of the newest samples.
    #[serde(default = "two_thousand")]
    pub max_samples: usize,
    /// Hyper-parameters are fitted on at most this many samples.
    #[serde(default = "three_hundred")]
    pub fit_samples: usize,
    /// Seeds the restarts (fits are reproducible).
    #[serde(default)]
    pub seed: u64,
    /// The fitted signal variance `σ_f²` is at most this multiple of the samples' second
    /// moment about the prior mean (their mean square for a zero mean, their variance for a
    /// constant one): a hyper-prior against fits that explain data along a path by a huge
    /// signal the data never show (whose band, away from the path, is `±confidence·σ_f`).
    #[serde(default = "thousand")]
    pub max_signal: f64,
    /// Each fitted length scale is at most this multiple of the samples' extent along its
    /// input: a hyper-prior against fits that call an input irrelevant (a length scale far
    /// beyond the data), which a support measured in length scales would then extend to
    /// the whole axis.
    #[serde(default = "hundred")]
    pub max_length: f64,
}

fn hundred() -> f64 {
    100.0
}

fn thousand() -> f64 {
    1e3
}

fn three() -> f64 {
    3.0
}
fn four() -> usize {
    4
}
fn two_thousand() -> usize {
    2000
}
fn three_hundred() -> usize {
    300
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            covariance: Covariance::default(),
            mean: PriorMean::default(),
            confidence: three(),
            restarts: four(),
            max_samples: two_thousand(),
            fit_samples: three_hundred(),
            seed: 0,
            max_signal: thousand(),
            max_length: hundred(),
        }
    }
}

impl Settings {
    pub fn validate(&self) -> Result<()> {
        if !(self.confidence.is_finite() && self.confidence > 0.0) {
            return Err(Error::input("confidence", format!("expected a number > 0, got {}", self.confidence)));
        }
        if !(self.max_signal.is_finite() && self.max_signal > 1e-3) {
            return Err(Error::input(
                "max_signal",
                format!("expected a multiple of the samples' second moment > 0.001, got {}", self.max_signal),
            ));
        }
        if !(self.max_length.is_finite() && self.max_length > 0.01) {
            return Err(Error::input(
                "max_length",
                format!("expected a multiple of the samples' extent > 0.01, got {}", self.max_length),
            ));
        }
        if self.max_samples == 0 || self.fit_samples < 2 {
            return Err(Error::input("max_samples", "expected max_samples >= 1 and fit_samples >= 2"));
        }
        Ok(())
    }
}

/// A prediction at one point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prediction {
    pub mean: f64,
    /// Standard deviation of the latent function.
    pub latent_std: f64,
    /// Standard deviation of a new measurement: `sqrt(latent² + σ_n²)`.
    pub std: f64,
}

impl Prediction {
    /// `mean ∓ confidence·std`.
    pub fn bounds(&self, confidence: f64) -> (f64, f64) {
        (self.mean - confidence * self.std, self.mean + confidence * self.std)
    }
}

/// A fitted GP, conditioned on its samples.
#[derive(Debug, Clone)]
pub struct GaussianProcess {
    pub settings: Settings,
    samples: Samples,
    pub hyper: Hyper,
    /// The log marginal likelihood of the samples the hyper-parameters were fitted on.
    pub log_marginal: f64,
    chol: Cholesky<f64, Dyn>,
    alpha: DVector<f64>,
    /// `‖μ − m‖` in the kernel's native space (`sqrt(αᵀ K α)`, K without noise): bounds the
    /// posterior mean's derivatives, see [`GaussianProcess::mean_curvature`].
    mean_norm: f64,
}

impl GaussianProcess {
    /// Fits hyper-parameters to `samples` (the newest `max_samples`) and conditions on them.
    pub fn fit(samples: &Samples, settings: Settings) -> Result<GaussianProcess> {
        settings.validate()?;
        if samples.is_empty() {
            return Err(Error::input("data", "a GP needs at least one sample"));
        }
        let mut window = samples.clone();
        window.keep_last(settings.max_samples);
        let (hyper, log_marginal) = fit_hyper(&window.subset(settings.fit_samples), &settings)?;
        GaussianProcess::condition(window, settings, hyper, log_marginal)
    }

    /// Conditions on `samples` with given hyper-parameters (no fitting).
    pub fn with_hyper(samples: &Samples, settings: Settings, hyper: Hyper) -> Result<GaussianProcess> {
        settings.validate()?;
        if hyper.lengths.len() != samples.dim {
            return Err(Error::input(
                "lengths",
                format!("expected {} length scales, got {}", samples.dim, hyper.lengths.len()),
            ));
        }
        let mut window = samples.clone();
        window.keep_last(settings.max_samples);
        let (lml, _) = log_marginal_and_gradient(&window, settings.covariance, settings.mean, &hyper)?;
        GaussianProcess::condition(window, settings, hyper, lml)
    }

    fn condition(samples: Samples, settings: Settings, hyper: Hyper, log_marginal: f64) -> Result<GaussianProcess> {
        let mut hyper = hyper;
        if settings.mean == PriorMean::Zero {
            hyper.mean = 0.0;
        }
        let (chol, signal_part) = fit::factor(&samples, settings.covariance, &hyper)?;
        let r = DVector::from_iterator(samples.len(), samples.y.iter().map(|y| y - hyper.mean));
        let alpha = chol.solve(&r);
        let mean_norm = alpha.dot(&(&signal_part * &alpha)).max(0.0).sqrt();
        Ok(GaussianProcess { settings, samples, hyper, log_marginal, chol, alpha, mean_norm })
    }

    pub fn samples(&self) -> &Samples {
        &self.samples
    }

    pub fn dim(&self) -> usize {
        self.samples.dim
    }

    /// Adds samples and re-conditions with the current hyper-parameters (cheap next to a
    /// refit); the window keeps the newest `max_samples`.
    pub fn add_samples(&mut self, more: &Samples) -> Result<()> {
        let mut all = self.samples.clone();
        for j in 0..more.len() {
            all.push(more.input(j), more.y[j], more.noise.as_ref().map_or(0.0, |v| v[j]))?;
        }
        all.keep_last(self.settings.max_samples);
        *self = GaussianProcess::condition(all, self.settings.clone(), self.hyper.clone(), self.log_marginal)?;
        Ok(())
    }

    /// Refits the hyper-parameters on the current window.
    pub fn refit(&mut self) -> Result<()> {
        *self = GaussianProcess::fit(&self.samples.clone(), self.settings.clone())?;
        Ok(())
    }

    /// Mean and standard deviations at `x`; `scratch` holds `n` values.
    fn predict_with(&self, x: &[f64], scratch: &mut [f64]) -> Prediction {
        let n = self.samples.len();
        let cov = self.settings.covariance;
        let h = &self.hyper;
        for j in 0..n {
            scratch[j] = cov.value(x, self.samples.input(j), &h.lengths, h.signal);
        }
        let mean = h.mean + scratch.iter().zip(self.alpha.iter()).map(|(k, a)| k * a).sum::<f64>();
        // v = L⁻¹ k* by forward substitution down L's (contiguous) columns; var = k** − |v|².
        let l = self.chol.l_dirty();
        for j in 0..n {
            let vj = scratch[j] / l[(j, j)];
            scratch[j] = vj;
            let column = &l.as_slice()[j * n..(j + 1) * n];
            for i in j + 1..n {
                scratch[i] -= column[i] * vj;
            }
        }
        let latent = (h.signal - scratch.iter().map(|v| v * v).sum::<f64>()).max(0.0);
        Prediction { mean, latent_std: latent.sqrt(), std: (latent + h.noise).sqrt() }
    }

    /// The posterior mean alone (`O(n)`).
    pub fn mean(&self, x: &[f64]) -> f64 {
        let (cov, h) = (self.settings.covariance, &self.hyper);
        h.mean
            + (0..self.samples.len())
                .map(|j| cov.value(x, self.samples.input(j), &h.lengths, h.signal) * self.alpha[j])
                .sum::<f64>()
    }

    /// An upper bound on the predictive variance (latent plus noise) at `x`: the variance
    /// given only the `nearest` samples closest to `x` in scaled distance. Conditioning a
    /// Gaussian on fewer observations never lowers its variance, so this bounds the full
    /// posterior's variance from above, at `O(n + nearest³)` instead of `O(n²)`.
    pub fn variance_bound(&self, x: &[f64], nearest: usize) -> f64 {
        let (cov, h) = (self.settings.covariance, &self.hyper);
        let n = self.samples.len();
        let prior = h.signal + h.noise;
        let scaled = |j: usize| -> f64 {
            self.samples.input(j).iter().zip(x).zip(&h.lengths).map(|((a, b), l)| ((a - b) / l).powi(2)).sum()
        };
        let mut order: Vec<(f64, usize)> = (0..n).map(|j| (scaled(j), j)).collect();
        let m = nearest.min(n);
        if m == 0 {
            return prior;
        }
        if m < n {
            order.select_nth_unstable_by(m - 1, |a, b| a.0.total_cmp(&b.0));
        }
        let picked: Vec<usize> = order[..m].iter().map(|&(_, j)| j).collect();
        let noise = |j: usize| h.noise + self.samples.noise.as_ref().map_or(0.0, |v| v[j]);
        let k = nalgebra::DMatrix::from_fn(m, m, |a, b| {
            let v = cov.value(self.samples.input(picked[a]), self.samples.input(picked[b]), &h.lengths, h.signal);
            if a == b {
                v + noise(picked[a])
            } else {
                v
            }
        });
        let Some(chol) = Cholesky::new(k) else { return prior };
        let ks = DVector::from_iterator(
            m,
            picked.iter().map(|&j| cov.value(x, self.samples.input(j), &h.lengths, h.signal)),
        );
        let v = chol.l().solve_lower_triangular(&ks).unwrap_or_else(|| DVector::zeros(m));
        (h.signal - v.norm_squared()).clamp(0.0, h.signal) + h.noise
    }

    /// How far the posterior can move between inputs `r` apart in scaled distance
    /// (`r² = Σ_k ((x_k − y_k)/ℓ_k)²`): `ρ(r) = sqrt(2(k(0) − k(r)))`, the distance of their
    /// features. With `f` the GP and `Y` the data, the predictive std is the norm of `f(x) −
    /// E[f(x) | Y]`, a contraction of `f(x)`, so `|σ(x) − σ(y)| ≤ ρ(r)` (the noise only adds
    /// a constant under the root, which keeps the bound); and `μ(x) − m = E[f(x) W]` for `W =
    /// Σ α_j f(x_j)`, so `|μ(x) − μ(y)| ≤ ‖μ‖·ρ(r)` with [`GaussianProcess::mean_norm`].
    pub fn modulus(&self, r: f64) -> f64 {
        (2.0 * (self.hyper.signal - self.settings.covariance.of_scaled(r * r, self.hyper.signal))).max(0.0).sqrt()
    }

    /// `sqrt(αᵀKα)`: the posterior mean's norm in the kernel's native space.
    pub fn mean_norm(&self) -> f64 {
        self.mean_norm
    }

    /// A bound on `|∂²μ/∂x_k²|` along input `k`, everywhere: `μ'' = E[f''(x) W]`, so it is at
    /// most `‖μ‖·sqrt(k⁗(0))`, where `sqrt(k⁗(0))` is `sqrt(3)·σ/ℓ²` for the squared
    /// exponential and `5σ/ℓ²` for Matérn 5/2 (σ² the signal variance).
    pub fn mean_curvature(&self, k: usize) -> f64 {
        let (s, l2) = (self.hyper.signal, self.hyper.lengths[k].powi(2));
        let fourth = match self.settings.covariance {
            Covariance::SquaredExponential => 3.0,
            Covariance::Matern52 => 25.0,
        };
        self.mean_norm * (fourth * s).sqrt() / l2
    }

    pub fn predict(&self, x: &[f64]) -> Prediction {
        self.predict_with(x, &mut vec![0.0; self.samples.len()])
    }

    /// Predictions at many points (`points` row-major, `dim` per point), in parallel.
    pub fn predict_batch(&self, points: &[f64]) -> Vec<Prediction> {
        let d = self.dim();
        points
            .par_chunks(d * 64)
            .flat_map_iter(|block| {
                let mut scratch = vec![0.0; self.samples.len()];
                block.chunks(d).map(|x| self.predict_with(x, &mut scratch)).collect::<Vec<_>>()
            })
            .collect()
    }
}

/// Maximizes the log marginal likelihood over the bounded parameters from the data-driven
/// start and `restarts` seeded random points; returns the best.
fn fit_hyper(samples: &Samples, settings: &Settings) -> Result<(Hyper, f64)> {
    let (cov, mean, dim) = (settings.covariance, settings.mean, samples.dim);
    let (lo, hi) = fit::bounds(samples, mean, settings.max_signal, settings.max_length);
    let mut objective = |p: &[f64]| log_marginal_and_gradient(samples, cov, mean, &fit::from_vector(p, dim, mean));
    let mut rng = crate::numerics::rng::SplitMix(settings.seed ^ 0x5EED);
    let mut best: Option<(Vec<f64>, f64)> = None;
    for r in 0..=settings.restarts {
        let start = if r == 0 {
            fit::default_start(&lo, &hi, dim, mean)
        } else {
            lo.iter().zip(&hi).map(|(a, b)| a + (b - a) * rng.uniform()).collect()
        };
        // A start where the matrix does not factor is skipped, not fatal.
        if let Ok((p, v)) = fit::maximize(&mut objective, &start, &lo, &hi, 300) {
            if best.as_ref().map_or(true, |(_, b)| v > *b) {
                best = Some((p, v));
            }
        }
    }
    let (p, v) = best.ok_or_else(|| Error::numerical("the GP fit failed from every start"))?;
    Ok((fit::from_vector(&p, dim, mean), v))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_posterior_equals_the_closed_form_on_two_points() {
        // Two samples, SE kernel: K = [[s+n, c], [c, s+n]] with c = s·exp(−Δ²/2ℓ²).
        let mut samples = Samples::new(1);
        samples.push(&[0.0], 1.0, 0.0).unwrap();
        samples.push(&[1.0], -1.0, 0.0).unwrap();
        let hyper = Hyper { signal: 2.0, lengths: vec![0.8], noise: 0.1, mean: 0.0 };
        let gp = GaussianProcess::with_hyper(&samples, Settings::default(), hyper).unwrap();
        let x = 0.3;
        let k = |a: f64, b: f64| 2.0 * (-(a - b) * (a - b) / (2.0 * 0.64)).exp();
        let (a, c) = (2.0 + 0.1, k(0.0, 1.0));
        let det = a * a - c * c;
        let inv = [[a / det, -c / det], [-c / det, a / det]];
        let ks = [k(x, 0.0), k(x, 1.0)];
        let y = [1.0, -1.0];
        let mean: f64 = (0..2).map(|i| (0..2).map(|j| ks[i] * inv[i][j] * y[j]).sum::<f64>()).sum();
        let var = 2.0 - (0..2).map(|i| (0..2).map(|j| ks[i] * inv[i][j] * ks[j]).sum::<f64>()).sum::<f64>();
        let p = gp.predict(&[x]);
        assert!((p.mean - mean).abs() < 1e-12, "{} vs {mean}", p.mean);
        assert!((p.latent_std - var.sqrt()).abs() < 1e-12);
        assert!((p.std - (var + 0.1).sqrt()).abs() < 1e-12);
        // Far from the data: the prior.
        let far = gp.predict(&[100.0]);
        assert!(far.mean.abs() < 1e-12 && (far.latent_std - 2f64.sqrt()).abs() < 1e-12);
        let batch = gp.predict_batch(&[x, 100.0]);
        assert_eq!(batch, vec![p, far]);
    }
}
