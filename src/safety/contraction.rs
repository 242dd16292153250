//! Contraction: while a measured disturbance has left the bound the value function was
//! solved for, the vehicle is held to the smaller set `{V ≤ L}`, `L ≤ 0`, around the state
//! where the guarantee was last known to hold.
//!
//! Every sub-level set `{V ≤ L}` of a viability value is itself safe and invariant under the
//! safety input (for the bound it was solved for). When a measurement at `x_t` falls outside
//! that bound, the bound is wrong somewhere near `x_t`; taking `L ← min(L, V(x_t))` keeps the
//! vehicle inside the level set it is in now, the most the old guarantee still says, until an
//! update solved for a bound that covers the new data lands and `L` returns to 0.
//!
//! "Learned from" means the update's data held the measurement itself, by its index among all
//! observed, not just that it came after it: a loop that keeps a window of the newest samples
//! may have dropped it by then. Such a loop keeps every sample that
//! [`Contraction::awaits_release`] names (it pins them), so that the next update can learn them.

use crate::model::sets::SetShape;
use serde::{Deserialize, Serialize};

/// When an update that landed gives the level back.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Release {
    /// When the update learned from every measurement that left the bound (its data held
    /// each of them, see [`DataHeld`]), even if its bound, a confidence interval, still
    /// leaves some outside as noise: [`Landing::uncovered`] counts those, for the report.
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

/// Which measurements an update's data held, by their index among all observed
/// ([`Contraction::observed`] counts them).
pub trait DataHeld {
    fn holds(&self, index: usize) -> bool;
}

/// A range of measurements (`0..n`: data that keep every sample from the start). A bare
/// count is not accepted: "the first n" is what a window that forgets breaks.
impl DataHeld for std::ops::Range<usize> {
    fn holds(&self, index: usize) -> bool {
        self.contains(&index)
    }
}

/// Exactly these measurements: a window of samples, each with the index it was observed
/// under.
impl DataHeld for &[usize] {
    fn holds(&self, index: usize) -> bool {
        self.contains(&index)
    }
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

    /// How many measurements [`Contraction::observe`] has seen: the next one's index.
    pub fn observed(&self) -> usize {
        self.observed
    }

    /// Whether measurement `index` left the bound and no landing has released it yet: data
    /// for a later update must keep it, or under [`Release::Learned`] no update can release
    /// the level.
    pub fn awaits_release(&self, index: usize) -> bool {
        self.outside.iter().any(|o| o.index == index)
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

    /// An update landed whose GP data held the measurements `data` tells about, solved for
    /// a bound that `covers(x, d)` tells about: back to `L = 0` by `rule`.
    pub fn land(&mut self, rule: Release, data: impl DataHeld, covers: impl Fn(&[f64], &[f64]) -> bool) -> Landing {
        if !self.contracted() {
            return Landing::default();
        }
        let uncovered = self.outside.iter().filter(|o| !covers(&o.x, &o.d)).count();
        let released = match rule {
            Release::Learned => self.outside.iter().all(|o| data.holds(o.index)),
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

#[cfg(test)]
mod tests {
    use super::*;

    fn contracted() -> Contraction {
        let bound = SetShape::Box { lo: vec![-0.3], hi: vec![0.3] };
        let mut c = Contraction::default();
        c.observe(-0.1, &[0.0], &[0.1], &bound, 1e-9); // inside: 0
        c.observe(-0.4, &[0.859], &[0.713], &bound, 1e-9); // outside: 1
        c.observe(-0.2, &[1.0], &[0.2], &bound, 1e-9); // inside: 2
        c.observe(-0.2, &[1.1], &[0.25], &bound, 1e-9); // inside: 3
        c
    }

    #[test]
    fn an_update_whose_window_dropped_the_measurement_does_not_release_under_learned() {
        // The update came after the measurement (it saw 4), but its window held only the
        // newest two: it was not fitted to d = 0.713, and its bound is the prior there.
        let prior = |_: &[f64], d: &[f64]| d[0].abs() <= 0.3;
        let mut c = contracted();
        let window: &[usize] = &[2, 3];
        assert_eq!(c.land(Release::Learned, window, prior), Landing { released: false, uncovered: 0 });
        assert_eq!((c.level(), c.contracted()), (-0.4, true));
        // A window that kept (pinned) it releases, and says its bound still leaves it out.
        let pinned: &[usize] = &[1, 2, 3];
        assert_eq!(c.land(Release::Learned, pinned, prior), Landing { released: true, uncovered: 1 });
        assert_eq!((c.level(), c.contracted()), (0.0, false));
    }

    #[test]
    fn the_measurements_that_left_the_bound_await_release_until_a_landing_gives_the_level_back() {
        let mut c = contracted();
        assert_eq!((0..4).map(|i| c.awaits_release(i)).collect::<Vec<_>>(), [false, true, false, false]);
        let before: &[usize] = &[0];
        assert!(!c.land(Release::Learned, before, |_, _| true).released);
        assert!(c.awaits_release(1), "a landing that did not release keeps it awaited");
        assert!(c.land(Release::Covered, before, |_, _| true).released, "covered does not ask for the data");
        assert!(!(0..4).any(|i| c.awaits_release(i)));
    }

    #[test]
    fn a_range_holds_its_indices_and_a_window_exactly_its_own() {
        assert!((0..3).holds(2) && !(0..3).holds(3));
        let some: &[usize] = &[1, 5];
        assert!(some.holds(5) && !some.holds(2));
    }
}
