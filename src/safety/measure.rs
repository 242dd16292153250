//! Disturbances measured from the state history, never from a simulator's hidden truth.
//!
//! Over one control period `dt` with the input `u` held, `x_t − x_{t−1} ≈ dt·f(x̄, u, d)` at
//! the period's midpoint `x̄ = (x_{t−1} + x_t)/2` (second-order accurate for a disturbance
//! constant over the period). With the control-affine form `f = f0 + G u + H d`, the
//! measurement is the least-squares solution of `H(x̄) d = (x_t − x_{t−1})/dt − f0(x̄) −
//! G(x̄) u` over the rows that `H` drives. For the vertical quadrotor that is
//! `d = Δvz/dt − (k_t u + g + k_0)`: exact when `d` is constant over the period.
//!
//! Finite differences amplify sensor noise by `1/dt`; [`DisturbanceMeter`] averages the last
//! `window` measurements (a moving average: its delay is `window·dt/2`), which divides white
//! noise's standard deviation by `sqrt(window)`.

use crate::error::{Error, Result};
use crate::model::dynamics::AffineTerms;
use crate::solve::system::System;
use std::collections::VecDeque;

/// One measurement of `d` from two states a control period apart.
pub fn measure(system: &System, before: &[f64], u: &[f64], after: &[f64], dt: f64) -> Result<Vec<f64>> {
    let dims = system.dims();
    if before.len() != dims.state || after.len() != dims.state || u.len() != dims.control {
        return Err(Error::input("measure", "the states and the input do not match the model's dimensions"));
    }
    if !(dt.is_finite() && dt > 0.0) {
        return Err(Error::input("measure", format!("expected a control period > 0, got {dt}")));
    }
    let mid: Vec<f64> = before.iter().zip(after).map(|(a, b)| 0.5 * (a + b)).collect();
    let mut t = AffineTerms::new(dims);
    if !system.affine(&mid, &mut t) {
        return Err(Error::input("dynamics", "measuring a disturbance needs the control-affine form"));
    }
    let (n, q) = (dims.state, dims.disturbance);
    // r = Δx/dt − f0 − G u, then the normal equations HᵀH d = Hᵀ r.
    let r: Vec<f64> = (0..n)
        .map(|i| (after[i] - before[i]) / dt - t.f0[i] - (0..dims.control).map(|j| t.g[i][j] * u[j]).sum::<f64>())
        .collect();
    let hth = nalgebra::DMatrix::from_fn(q, q, |a, b| (0..n).map(|i| t.h[i][a] * t.h[i][b]).sum::<f64>());
    let htr = nalgebra::DVector::from_fn(q, |a, _| (0..n).map(|i| t.h[i][a] * r[i]).sum::<f64>());
    let d = hth.lu().solve(&htr).ok_or_else(|| {
        Error::input("dynamics", "the disturbance is not observable from the state here (H has rank < q)")
    })?;
    Ok(d.iter().copied().collect())
}

/// Measurements averaged over the last `window` control periods.
#[derive(Debug, Clone)]
pub struct DisturbanceMeter {
    window: usize,
    recent: VecDeque<Vec<f64>>,
}

impl DisturbanceMeter {
    pub fn new(window: usize) -> Result<Self> {
        if window == 0 {
            return Err(Error::input("window", "expected at least 1 measurement to average"));
        }
        Ok(DisturbanceMeter { window, recent: VecDeque::with_capacity(window) })
    }

    /// Adds one period's measurement and returns the current average.
    pub fn push(&mut self, system: &System, before: &[f64], u: &[f64], after: &[f64], dt: f64) -> Result<Vec<f64>> {
        let d = measure(system, before, u, after, dt)?;
        if self.recent.len() == self.window {
            self.recent.pop_front();
        }
        self.recent.push_back(d);
        let k = self.recent.len() as f64;
        Ok((0..self.recent[0].len()).map(|j| self.recent.iter().map(|d| d[j]).sum::<f64>() / k).collect())
    }
}
