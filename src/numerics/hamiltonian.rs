//! The min–max Hamiltonian `H(x, p) = ext_u ext_d p·f(x, u, d)` in closed form for
//! control-affine models, and the partial-derivative bounds Lax–Friedrichs needs.
//!
//! With `f = f0 + G u + H d`: `H(x,p) = p·f0 + ext_{u∈U} (Gᵀp)·u + ext_{d∈D} (Hᵀp)·d`,
//! where `max_{u∈U} c·u = σ_U(c)` and `min_{u∈U} c·u = −σ_U(−c)`.

use crate::model::dynamics::AffineTerms;
use crate::model::sets::SetShape;

pub use crate::model::dynamics::MAX_INPUT;

/// Which way a player optimizes the Hamiltonian.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Goal {
    Minimize,
    Maximize,
}

impl Goal {
    /// `ext_{u ∈ S} c·u` and the extremizer.
    #[inline]
    pub fn extremize(self, set: &SetShape, c: &mut [f64], arg: &mut [f64]) -> f64 {
        match self {
            Goal::Maximize => set.support(c, arg),
            Goal::Minimize => {
                c.iter_mut().for_each(|v| *v = -*v);
                -set.support(c, arg)
            }
        }
    }

    /// `ext_{u ∈ S} c·u` without the extremizer, for sets that are not boxes.
    #[inline]
    pub(crate) fn extreme_value(self, set: &SetShape, c: &mut [f64]) -> f64 {
        match self {
            Goal::Maximize => set.support_value(c),
            Goal::Minimize => {
                c.iter_mut().for_each(|v| *v = -*v);
                -set.support_value(c)
            }
        }
    }

    /// The better of two values for this player (no NaN handling: the hot path).
    #[inline(always)]
    pub(crate) fn pick(self, a: f64, b: f64) -> f64 {
        match self {
            Goal::Maximize => {
                if a > b {
                    a
                } else {
                    b
                }
            }
            Goal::Minimize => {
                if a < b {
                    a
                } else {
                    b
                }
            }
        }
    }
}

/// `ext_{w ∈ S} (Mᵀp)·w` for a term matrix `M` (rows = states, `cols` inputs). Boxes are
/// separable, so each input is extremized alone with no scratch vector (a masked store to
/// a stack array followed by scalar loads stalls store forwarding in the per-node loop).
#[inline(always)]
fn input_term(mat: &[[f64; MAX_INPUT]], cols: usize, p: &[f64], set: &SetShape, goal: Goal) -> f64 {
    if let SetShape::Box { lo, hi } = set {
        let mut total = 0.0;
        for j in 0..cols {
            let mut c = 0.0;
            for (row, &pk) in mat.iter().zip(p) {
                c += row[j] * pk;
            }
            total += goal.pick(c * lo[j], c * hi[j]);
        }
        return total;
    }
    let mut c = [0.0; MAX_INPUT];
    transpose_times(mat, cols, p, &mut c);
    goal.extreme_value(set, &mut c[..cols])
}

/// The two players' goals.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Players {
    pub control: Goal,
    pub disturbance: Goal,
}

/// `Mᵀp` for a term matrix `M` (rows = states) into `out[..cols]`.
#[inline]
fn transpose_times(mat: &[[f64; MAX_INPUT]], cols: usize, p: &[f64], out: &mut [f64; MAX_INPUT]) {
    out[..cols].iter_mut().for_each(|v| *v = 0.0);
    for (row, &pi) in mat.iter().zip(p) {
        for j in 0..cols {
            out[j] += row[j] * pi;
        }
    }
}

/// `H(x, p)` for control-affine terms evaluated at `x`.
#[inline(always)]
pub fn hamiltonian(t: &AffineTerms, p: &[f64], control: &SetShape, disturbance: &SetShape, players: Players) -> f64 {
    let n = p.len();
    let mut h: f64 = 0.0;
    for k in 0..n {
        h += t.f0[k] * p[k];
    }
    h += input_term(&t.g[..n], t.dims.control, p, control, players.control);
    h += input_term(&t.h[..n], t.dims.disturbance, p, disturbance, players.disturbance);
    h
}

/// The optimal control and disturbance for costate `p` (the safety controller's choice
/// and the worst-case disturbance, in viability mode).
pub fn optimal_inputs(
    t: &AffineTerms,
    p: &[f64],
    control: &SetShape,
    disturbance: &SetShape,
    players: Players,
    u: &mut [f64],
    d: &mut [f64],
) {
    let n = p.len();
    let mut c = [0.0; MAX_INPUT];
    let m = t.dims.control;
    if m > 0 {
        transpose_times(&t.g[..n], m, p, &mut c);
        players.control.extremize(control, &mut c[..m], u);
    }
    let q = t.dims.disturbance;
    if q > 0 {
        transpose_times(&t.h[..n], q, p, &mut c);
        players.disturbance.extremize(disturbance, &mut c[..q], d);
    }
}

/// `α_k(x) = max_{u,d} |f_k(x,u,d)| ≥ |∂H/∂p_k|`, exactly: `f_k` ranges over
/// `[f0_k − σ_U(−g_k) − σ_D(−h_k), f0_k + σ_U(g_k) + σ_D(h_k)]` (`g_k`, `h_k` the rows of `G`,
/// `H`), so `α_k` is the larger magnitude of the two ends. Tighter than
/// `|f0_k| + max|g_k·u| + max|h_k·d|` whenever the drift and the inputs point differently
/// (gravity against thrust), which lengthens the CFL step.
#[inline]
pub fn partial_bounds(t: &AffineTerms, control: &SetShape, disturbance: &SetShape, out: &mut [f64]) {
    let (m, q) = (t.dims.control, t.dims.disturbance);
    let mut c = [0.0; MAX_INPUT];
    // (σ(r), σ(−r)) of a row over a set.
    let extent = |set: &SetShape, row: &[f64], c: &mut [f64; MAX_INPUT]| {
        let k = row.len();
        if k == 0 {
            return (0.0, 0.0);
        }
        c[..k].copy_from_slice(row);
        let up = set.support_value(&c[..k]);
        c[..k].iter_mut().for_each(|v| *v = -*v);
        (up, set.support_value(&c[..k]))
    };
    for (i, o) in out.iter_mut().enumerate() {
        let (gu, gd) = extent(control, &t.g[i][..m], &mut c);
        let (hu, hd) = extent(disturbance, &t.h[i][..q], &mut c);
        let (lo, hi) = (t.f0[i] - gd - hd, t.f0[i] + gu + hu);
        *o = lo.abs().max(hi.abs());
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::dynamics::Dims;

    fn di_terms() -> AffineTerms {
        // x1' = x2, x2' = u + d at x = (0, 2).
        let mut t = AffineTerms::new(Dims { state: 2, control: 1, disturbance: 1 });
        t.f0[0] = 2.0;
        t.set_g(1, 0, 1.0);
        t.set_h(1, 0, 1.0);
        t
    }

    #[test]
    fn viability_hamiltonian_brakes_against_the_worst_disturbance() {
        let u = SetShape::Box { lo: vec![-1.0], hi: vec![1.0] };
        let d = SetShape::Box { lo: vec![-0.2], hi: vec![0.2] };
        let players = Players { control: Goal::Minimize, disturbance: Goal::Maximize };
        // p = (1, 1): p·f0 = 2, min_u u = -1, max_d d = 0.2.
        let h = hamiltonian(&di_terms(), &[1.0, 1.0], &u, &d, players);
        assert!((h - 1.2).abs() < 1e-12);
        let (mut us, mut ds) = ([0.0], [0.0]);
        optimal_inputs(&di_terms(), &[1.0, -1.0], &u, &d, players, &mut us, &mut ds);
        assert_eq!((us[0], ds[0]), (1.0, -0.2));
    }

    #[test]
    fn partial_bounds_are_the_largest_rate_magnitudes() {
        let u = SetShape::Box { lo: vec![-1.0], hi: vec![0.5] };
        let d = SetShape::Ball { center: vec![0.0], radius: 0.2 };
        let mut a = [0.0; 2];
        partial_bounds(&di_terms(), &u, &d, &mut a);
        // x2' = u + d ranges over [−1.2, 0.7].
        assert!((a[0] - 2.0).abs() < 1e-12 && (a[1] - 1.2).abs() < 1e-12);
        // Drift against the input: x2' = −3.69 + 7.47 u + d, u ∈ [0, 1], |d| ≤ 0.3 ranges over
        // [−3.99, 4.08], not ±11.46.
        let mut t = di_terms();
        t.f0[1] = -3.69;
        t.set_g(1, 0, 7.47);
        let u = SetShape::Box { lo: vec![0.0], hi: vec![1.0] };
        let d = SetShape::Box { lo: vec![-0.3], hi: vec![0.3] };
        partial_bounds(&t, &u, &d, &mut a);
        assert!((a[1] - 4.08).abs() < 1e-12, "{}", a[1]);
    }
}
