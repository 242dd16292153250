//! The min–max Hamiltonian `H(x, p) = ext_u ext_d p·f(x, u, d)` in closed form for
//! control-affine models, and the partial-derivative bounds Lax–Friedrichs needs.
//!
//! With `f = f0 + G u + H d`: `H(x,p) = p·f0 + ext_{u∈U} (Gᵀp)·u + ext_{d∈D} (Hᵀp)·d`,
//! where `max_{u∈U} c·u = σ_U(c)` and `min_{u∈U} c·u = −σ_U(−c)`.

use crate::dynamics::AffineTerms;
use crate::sets::SetShape;

/// Largest control or disturbance dimension the kernels support (stack scratch).
pub const MAX_INPUT: usize = 8;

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

    #[inline]
    fn extreme_value(self, set: &SetShape, c: &mut [f64]) -> f64 {
        match self {
            Goal::Maximize => set.support_value(c),
            Goal::Minimize => {
                c.iter_mut().for_each(|v| *v = -*v);
                -set.support_value(c)
            }
        }
    }
}

/// The two players' goals.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Players {
    pub control: Goal,
    pub disturbance: Goal,
}

/// `Gᵀp` (or `Hᵀp`) into `out[..cols]`.
#[inline]
fn transpose_times(mat: &[f64], cols: usize, p: &[f64], out: &mut [f64]) {
    out[..cols].iter_mut().for_each(|v| *v = 0.0);
    for (i, &pi) in p.iter().enumerate() {
        let row = &mat[i * cols..(i + 1) * cols];
        for (o, &m) in out[..cols].iter_mut().zip(row) {
            *o += m * pi;
        }
    }
}

/// `H(x, p)` for control-affine terms evaluated at `x`.
#[inline]
pub fn hamiltonian(t: &AffineTerms, p: &[f64], control: &SetShape, disturbance: &SetShape, players: Players) -> f64 {
    let mut h: f64 = t.f0.iter().zip(p).map(|(a, b)| a * b).sum();
    let mut c = [0.0; MAX_INPUT];
    let m = t.dims.control;
    if m > 0 {
        transpose_times(&t.g, m, p, &mut c);
        h += players.control.extreme_value(control, &mut c[..m]);
    }
    let q = t.dims.disturbance;
    if q > 0 {
        transpose_times(&t.h, q, p, &mut c);
        h += players.disturbance.extreme_value(disturbance, &mut c[..q]);
    }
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
    let mut c = [0.0; MAX_INPUT];
    let m = t.dims.control;
    if m > 0 {
        transpose_times(&t.g, m, p, &mut c);
        players.control.extremize(control, &mut c[..m], u);
    }
    let q = t.dims.disturbance;
    if q > 0 {
        transpose_times(&t.h, q, p, &mut c);
        players.disturbance.extremize(disturbance, &mut c[..q], d);
    }
}

/// `α_k(x) ≥ max_{u,d} |f_k(x,u,d)| ≥ |∂H/∂p_k|`, exactly `|f0_k| + max |(G u)_k| + max |(H d)_k|`
/// computed with support functions of each row.
pub fn partial_bounds(t: &AffineTerms, control: &SetShape, disturbance: &SetShape, out: &mut [f64]) {
    let (m, q) = (t.dims.control, t.dims.disturbance);
    let mut c = [0.0; MAX_INPUT];
    let row_bound = |set: &SetShape, row: &[f64], c: &mut [f64; MAX_INPUT]| {
        let k = row.len();
        if k == 0 {
            return 0.0;
        }
        c[..k].copy_from_slice(row);
        let up = set.support_value(&c[..k]);
        c[..k].iter_mut().for_each(|v| *v = -*v);
        let down = set.support_value(&c[..k]);
        // r·u ranges over [−σ(−r), σ(r)], so max |r·u| = max(|σ(r)|, |σ(−r)|).
        up.abs().max(down.abs())
    };
    for (i, o) in out.iter_mut().enumerate().take(t.dims.state) {
        *o = t.f0[i].abs()
            + row_bound(control, &t.g[i * m..(i + 1) * m], &mut c)
            + row_bound(disturbance, &t.h[i * q..(i + 1) * q], &mut c);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::Dims;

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
    fn partial_bounds_add_the_largest_input_contributions() {
        let u = SetShape::Box { lo: vec![-1.0], hi: vec![0.5] };
        let d = SetShape::Ball { center: vec![0.0], radius: 0.2 };
        let mut a = [0.0; 2];
        partial_bounds(&di_terms(), &u, &d, &mut a);
        assert!((a[0] - 2.0).abs() < 1e-12 && (a[1] - 1.2).abs() < 1e-12);
    }
}
