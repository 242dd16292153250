//! Contraction: while a measured disturbance has left the bound the value function was
//! solved for, the vehicle is held to the smaller set `{V ≤ L}`, `L ≤ 0`, around the state
//! where the guarantee was last known to hold.
//!
//! Every sub-level set `{V ≤ L}` of a viability value is itself safe and invariant under the
//! safety input (for the bound it was solved for). When a measurement at `x_t` falls outside
//! that bound, the bound is wrong somewhere near `x_t`; taking `L ← min(L, V(x_t))` keeps the
//! vehicle inside the level set it is in now, the most the old guarantee still says, until an
//! update solved for a bound that covers the new data lands and `L` returns to 0.

use crate::model::sets::SetShape;

/// The level the safety filter holds the state to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contraction {
    level: f64,
    contracted: bool,
}

impl Default for Contraction {
    fn default() -> Self {
        Contraction { level: 0.0, contracted: false }
    }
}

impl Contraction {
    /// `L`: 0 normally, `≤ 0` while contracted.
    pub fn level(&self) -> f64 {
        self.level
    }

    /// Whether a measurement has left the bound since the last release.
    pub fn contracted(&self) -> bool {
        self.contracted
    }

    /// A disturbance `d` measured at a state where `V = value` and the solved bound is
    /// `bound`: outside it (beyond `tol`), `L ← min(L, value)` (never above 0). Returns
    /// whether this measurement contracted the level.
    pub fn observe(&mut self, value: f64, d: &[f64], bound: &SetShape, tol: f64) -> bool {
        if bound.contains(d, tol) {
            return false;
        }
        self.contracted = true;
        self.level = self.level.min(value.min(0.0));
        true
    }

    /// An update whose bound covers the data landed: back to `L = 0`.
    pub fn release(&mut self) {
        *self = Contraction::default();
    }
}
