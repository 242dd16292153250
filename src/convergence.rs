//! Where convergence is decided: the change of `V` near its zero level set, away from the
//! outer boundary layer, and whether any node changed sides.

use crate::error::{Error, Result};
use crate::grid::{Grid, MAX_DIM};
use crate::scalar::Real;
use crate::stencil::GHOST;
use rayon::prelude::*;

/// Which nodes count as "near the zero level set".
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Band {
    /// Nodes with `|V| ≤ width` (old or new), in value units.
    Value(f64),
    /// Nodes within this many cells (along any axis) of a sign change of the new `V`:
    /// free of units, so it suits value functions whose slopes differ by axis.
    Cells(usize),
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Comparison {
    /// Max |new − old| over the band's nodes at least GHOST nodes from a non-periodic face
    /// (ghost extrapolation keeps moving values there, harmlessly).
    pub max_delta_band: f64,
    /// Nodes (outside the boundary layer) whose `V ≤ 0` label changed.
    pub membership_changes: usize,
    /// How many of those entered the set (`V > 0` → `V ≤ 0`). A monotone scheme only lets
    /// viability sets shrink, so these are the scheme's oscillation, not the set's motion.
    pub entered: usize,
}

/// Whether node `n` (multi-index `index`) lies within `cells` of a sign change of `v`.
fn near_sign_change<T: Real>(grid: &Grid, v: &[T], n: usize, index: &[usize], cells: usize) -> bool {
    let inside = v[n] <= T::zero();
    for k in 0..grid.ndim() {
        let (len, stride) = (grid.shape()[k], grid.strides()[k]);
        let i = index[k];
        for o in 1..=cells {
            for j in [i as isize - o as isize, (i + o) as isize] {
                let j = if grid.is_periodic(k) {
                    j.rem_euclid(len as isize) as usize
                } else if (0..len as isize).contains(&j) {
                    j as usize
                } else {
                    continue;
                };
                if (v[n - i * stride + j * stride] <= T::zero()) != inside {
                    return true;
                }
            }
        }
    }
    false
}

/// Compares two successive value functions; NaN anywhere is a numerical error.
pub fn compare<T: Real>(grid: &Grid, old: &[T], new: &[T], band: Band) -> Result<Comparison> {
    type Acc = (f64, usize, usize, bool);
    let (delta, changes, entered, nan) = (0..new.len())
        .into_par_iter()
        .fold(
            || ((0.0f64, 0usize, 0usize, false), [0usize; MAX_DIM]),
            |((delta, changes, entered, nan), mut index), n| {
                let (a, b) = (old[n], new[n]);
                if b.is_nan() {
                    return ((delta, changes, entered, true), index);
                }
                let d = grid.ndim();
                grid.unravel(n, &mut index[..d]);
                if grid.boundary_distance(&index[..d]) < GHOST {
                    return ((delta, changes, entered, nan), index);
                }
                let flipped = (a <= T::zero()) != (b <= T::zero());
                let in_band = match band {
                    Band::Value(w) => a.abs() <= T::from_f64(w) || b.abs() <= T::from_f64(w),
                    Band::Cells(c) => flipped || near_sign_change(grid, new, n, &index[..d], c),
                };
                let delta = if in_band { delta.max((b - a).abs().to_f64_lossy()) } else { delta };
                let entered = entered + (flipped && b <= T::zero()) as usize;
                ((delta, changes + flipped as usize, entered, nan), index)
            },
        )
        .map(|(acc, _)| acc)
        .reduce(|| (0.0, 0, 0, false), |a: Acc, b: Acc| (a.0.max(b.0), a.1 + b.1, a.2 + b.2, a.3 || b.3));
    if nan {
        return Err(Error::numerical("the value function became NaN (check the dynamics and the CFL number)"));
    }
    Ok(Comparison { max_delta_band: delta, membership_changes: changes, entered })
}
