//! Ghost values beyond the non-periodic faces of the grid (periodic axes wrap instead).

use crate::numerics::scalar::Real;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Boundary {
    /// Linear extrapolation whose slope points away from zero: `φ_e + m·|φ_e − φ_{e∓1}|·sign(φ_e)`
    /// (ToolboxLS `addGhostExtrapolate`, hj_reachability `extrapolate_away_from_zero`).
    /// Where the edge value is positive (outside the set) the ghosts grow outward, so beyond
    /// the face looks no better than the edge. Where it is **negative** — the computed set
    /// reaches the face — the ghosts grow more negative outward: beyond the grid looks *safer*
    /// than the edge, whatever the dynamics would do there. The set near such a face is then
    /// the extrapolation's, not the dynamics', and may be too large; solves report the axes
    /// where this happens (`touches_boundary`) so the grid can be grown.
    #[default]
    ExtrapolateAwayFromZero,
    /// Plain linear extrapolation `φ_e + m·(φ_e − φ_{e∓1})`.
    Extrapolate,
}

impl Boundary {
    /// Ghost value `m` nodes beyond an edge value `edge` whose inner neighbour is `inner`.
    #[inline(always)]
    pub fn ghost<T: Real>(self, edge: T, inner: T, m: T) -> T {
        match self {
            Boundary::Extrapolate => edge + m * (edge - inner),
            Boundary::ExtrapolateAwayFromZero => {
                let sign = if edge > T::zero() {
                    T::one()
                } else if edge < T::zero() {
                    -T::one()
                } else {
                    T::zero()
                };
                edge + m * (edge - inner).abs() * sign
            }
        }
    }

    /// Fills `out` with the ghost row `m` nodes beyond the `edge` row.
    #[inline(always)]
    pub fn ghost_row<T: Real>(self, edge: &[T], inner: &[T], m: usize, out: &mut [T]) {
        let m = T::from_f64(m as f64);
        for ((o, &e), &i) in out.iter_mut().zip(edge).zip(inner) {
            *o = self.ghost(e, i, m);
        }
    }
}
