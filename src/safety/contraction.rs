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
use serde::{Deserialize, Serialize};

/// When an update that landed gives the level back.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Release {
    /// When the update learned from every measurement that left the bound (its data
    /// included them), even if its bound, a confidence interval, still leaves some outside
    /// as noise: [`Landing::uncovered`] counts those, for the report.
    #[default]
    Learned,
    /// Only when the update's bound holds every one of them at the state it was measured.
    Covered,
}

/// What an update's landing did to the level.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Landing {
    pub released: bool,
    /// On a release: the measurements that had left the old bound and that the new bound
    /// does not hold either.
    pub uncovered: usize,
}

/// A measurement that left the bound: its index among all observed, state and value.
#[derive(Debug, Clone, PartialEq)]
struct Outside {
    index: usize,
    x: Vec<f64>,
    d: Vec<f64>,
}

/// The level the safety filter holds the state to.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Contraction {
    level: f64,
    /// The measurements that left the bound since the last release.
    outside: Vec<Outside>,
    /// Measurements observed so far.
    observed: usize,
}

impl Contraction {
    /// `L`: 0 normally, `≤ 0` while contracted.
    pub fn level(&self) -> f64 {
        self.level
    }

    /// Whether a measurement has left the bound since the last release.
    pub fn contracted(&self) -> bool {
        !self.outside.is_empty()
    }

    /// How many measurements [`Contraction::observe`] has seen: an update whose data are
    /// the first `n` of them has learned from those with an index below `n`.
    pub fn observed(&self) -> usize {
        self.observed
    }

    /// A disturbance `d` measured at state `x`, where `V = value` and the solved bound is
    /// `bound`: outside it (beyond `tol`), `L ← min(L, value)` (never above 0) and the
    /// measurement is kept for [`Contraction::land`]. Returns whether it contracted the level.
    pub fn observe(&mut self, value: f64, x: &[f64], d: &[f64], bound: &SetShape, tol: f64) -> bool {
        let index = self.observed;
        self.observed += 1;
        if bound.contains(d, tol) {
            return false;
        }
        self.outside.push(Outside { index, x: x.to_vec(), d: d.to_vec() });
        self.level = self.level.min(value.min(0.0));
        true
    }

    /// An update landed that learned from the first `learned_from` measurements, solved for
    /// a bound that `covers(x, d)` tells about: back to `L = 0` by `rule`.
    pub fn land(&mut self, rule: Release, learned_from: usize, covers: impl Fn(&[f64], &[f64]) -> bool) -> Landing {
        if !self.contracted() {
            return Landing::default();
        }
        let uncovered = self.outside.iter().filter(|o| !covers(&o.x, &o.d)).count();
        let released = match rule {
            Release::Learned => self.outside.iter().all(|o| o.index < learned_from),
            Release::Covered => uncovered == 0,
        };
        if released {
            self.release();
        }
        Landing { released, uncovered: if released { uncovered } else { 0 } }
    }

    /// Back to `L = 0` whatever was measured.
    pub fn release(&mut self) {
        self.level = 0.0;
        self.outside.clear();
    }
}
