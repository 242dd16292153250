//! Where convergence is decided: the change of `V` near its zero level set, away from the
//! outer boundary layer, and whether any node changed sides.

use crate::error::{Error, Result};
use crate::grid::{Grid, MAX_DIM};
use crate::scalar::Real;
use crate::stencil::GHOST;
use rayon::prelude::*;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Comparison {
    /// Max |new − old| over nodes with |V| ≤ band (old or new) at least GHOST nodes from a
    /// non-periodic face (ghost extrapolation keeps moving values there, harmlessly).
    pub max_delta_band: f64,
    /// Nodes (outside the boundary layer) whose `V ≤ 0` label changed.
    pub membership_changes: usize,
}

/// Compares two successive value functions; NaN anywhere is a numerical error.
pub fn compare<T: Real>(grid: &Grid, old: &[T], new: &[T], band: f64) -> Result<Comparison> {
    let band = T::from_f64(band);
    let (delta, changes, nan) = (0..new.len())
        .into_par_iter()
        .fold(
            || (0.0f64, 0usize, false, [0usize; MAX_DIM]),
            |(delta, changes, nan, mut index), n| {
                let (a, b) = (old[n], new[n]);
                if b.is_nan() {
                    return (delta, changes, true, index);
                }
                grid.unravel(n, &mut index[..grid.ndim()]);
                if grid.boundary_distance(&index[..grid.ndim()]) < GHOST {
                    return (delta, changes, nan, index);
                }
                let flipped = (a <= T::zero()) != (b <= T::zero());
                let in_band = a.abs() <= band || b.abs() <= band;
                let delta = if in_band { delta.max((b - a).abs().to_f64_lossy()) } else { delta };
                (delta, changes + flipped as usize, nan, index)
            },
        )
        .map(|(d, c, nan, _)| (d, c, nan))
        .reduce(|| (0.0, 0, false), |a, b| (a.0.max(b.0), a.1 + b.1, a.2 || b.2));
    if nan {
        return Err(Error::numerical("the value function became NaN (check the dynamics and the CFL number)"));
    }
    Ok(Comparison { max_delta_band: delta, membership_changes: changes })
}
