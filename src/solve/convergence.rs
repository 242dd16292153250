//! Where convergence is decided: the change of `V` near its zero level set, and whether any
//! node changed sides.
//!
//! Every node counts, the boundary layer included. An earlier rule skipped the three nodes
//! next to each non-periodic face ("ghost extrapolation keeps moving values there"); on a
//! grid that hugs `K` the whole zero level lies in that layer, the band came out empty, and
//! a set that was still shrinking was declared converged. An empty band never converges.

use crate::error::{Error, Result};
use crate::numerics::grid::{Grid, MAX_DIM};
use crate::numerics::scalar::Real;
use crate::numerics::tiles::Tiles;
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
    /// Max |new − old| over the band's nodes (0 when the band is empty).
    pub max_delta_band: f64,
    /// How many nodes the band holds. Convergence is never declared on an empty band: a set
    /// with no zero level in sight (empty, or the whole grid) says nothing about its motion.
    pub band_nodes: usize,
    /// How many band nodes moved by `tolerance` or more.
    pub band_over: usize,
    /// Nodes whose `V ≤ 0` label changed, anywhere on the grid.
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
///
/// `frozen` (active-set marches): per tile, the motion a tile that was not computed would
/// have shown over the interval; a band node there counts it on top of its own change.
pub fn compare<T: Real>(
    grid: &Grid,
    old: &[T],
    new: &[T],
    band: Band,
    tolerance: f64,
    frozen: Option<(&Tiles, &[f64])>,
) -> Result<Comparison> {
    #[derive(Clone, Copy)]
    struct Acc {
        delta: f64,
        band: usize,
        over: usize,
        changes: usize,
        entered: usize,
        nan: bool,
    }
    let zero = Acc { delta: 0.0, band: 0, over: 0, changes: 0, entered: 0, nan: false };
    let acc = (0..new.len())
        .into_par_iter()
        .fold(
            || (zero, [0usize; MAX_DIM]),
            |(mut acc, mut index), n| {
                let (a, b) = (old[n], new[n]);
                if b.is_nan() {
                    acc.nan = true;
                    return (acc, index);
                }
                let d = grid.ndim();
                grid.unravel(n, &mut index[..d]);
                let flipped = (a <= T::zero()) != (b <= T::zero());
                let in_band = match band {
                    Band::Value(w) => a.abs() <= T::from_f64(w) || b.abs() <= T::from_f64(w),
                    Band::Cells(c) => flipped || near_sign_change(grid, new, n, &index[..d], c),
                };
                if in_band {
                    let unseen = frozen.map_or(0.0, |(tiles, motion)| motion[tiles.of_node(n)]);
                    let moved = (b - a).abs().to_f64_lossy() + unseen;
                    acc.delta = acc.delta.max(moved);
                    acc.band += 1;
                    acc.over += (moved >= tolerance) as usize;
                }
                acc.changes += flipped as usize;
                acc.entered += (flipped && b <= T::zero()) as usize;
                (acc, index)
            },
        )
        .map(|(acc, _)| acc)
        .reduce(
            || zero,
            |a, b| Acc {
                delta: a.delta.max(b.delta),
                band: a.band + b.band,
                over: a.over + b.over,
                changes: a.changes + b.changes,
                entered: a.entered + b.entered,
                nan: a.nan || b.nan,
            },
        );
    if acc.nan {
        return Err(Error::numerical("the value function became NaN (check the dynamics and the CFL number)"));
    }
    Ok(Comparison {
        max_delta_band: acc.delta,
        band_nodes: acc.band,
        band_over: acc.over,
        membership_changes: acc.changes,
        entered: acc.entered,
    })
}

/// The window a converged march must have been quiet over: its *anchor* is the value at
/// the latest check of the sequence 0, 1, 2, 3, 4, 6, 8, 12, 16, 24, … (powers of two and
/// three times them) at or before half the checks so far, so at check `n` the comparison
/// reaches back over at least the last half of the march and at most about two thirds of it.
///
/// A front creeping by less than the tolerance per check passes any rule that compares
/// successive checks alone (x′ = d, |d| ≤ 0.016, on a small disc: 0.0016 per check against a
/// tolerance of 10⁻², "converged" at 0.1 s with 35 safe nodes while the truth is empty). Over
/// half the march, motion at any constant speed grows with the march and is caught.
/// At most four snapshots are kept, each with the motion frozen tiles hid from it since it
/// was taken. (Powers of two alone made a march that settled at check 10 wait for check 32.)
///
/// The window can be restarted ([`Anchors::restart`]): checks are then counted from the
/// restart. The settling finish restarts it where it switches operators, so the high-order
/// march's noise before the switch (which the finish exists to stop) does not hold a settled
/// finish for as long again as the whole march before it.
pub(crate) struct Anchors<T> {
    /// `(check, values, unseen motion per tile since then)`, older first; checks counted
    /// from `base`.
    kept: Vec<(usize, Vec<T>, Vec<f64>)>,
    /// The check the window was (re)started at.
    base: usize,
}

impl<T: Real> Anchors<T> {
    /// Anchored at the march's start (check 0).
    pub fn new(start: &[T], tiles: usize) -> Self {
        Anchors { kept: vec![(0, start.to_vec(), vec![0.0; tiles])], base: 0 }
    }

    /// Restarts the window at check `n` with the values `v` there: later checks reach back
    /// over the last half of the checks since `n`, never before it.
    pub fn restart(&mut self, n: usize, v: &[T]) {
        let tiles = self.kept[0].2.len();
        self.kept = vec![(0, v.to_vec(), vec![0.0; tiles])];
        self.base = n;
    }

    /// The (absolute) check the comparison at check `n` reaches back to.
    pub fn anchor_check(&self, n: usize) -> usize {
        self.base + Self::anchor_of(n - self.base)
    }

    /// The check the comparison at check `n ≥ 1` reaches back to.
    pub fn anchor_of(n: usize) -> usize {
        let half = n / 2;
        if half == 0 {
            return 0;
        }
        let p = 1usize << half.ilog2();
        if p >= 2 && 3 * p / 2 <= half {
            3 * p / 2
        } else {
            p
        }
    }

    /// Whether check `n` is in the anchor sequence.
    fn kept_at(n: usize) -> bool {
        n.is_power_of_two() || (n % 3 == 0 && (n / 3).is_power_of_two())
    }

    /// The anchor for check `n`, with the unseen motion since it.
    pub fn anchor(&self, n: usize) -> (&[T], &[f64]) {
        let want = Self::anchor_of(n - self.base);
        let (_, v, unseen) = self.kept.iter().find(|(c, _, _)| *c == want).expect("the anchor of every check is kept");
        (v, unseen)
    }

    /// At a check, before its comparison: adds the motion frozen tiles hid over it to every
    /// kept snapshot.
    pub fn hide(&mut self, unseen: Option<&[f64]>) {
        if let Some(unseen) = unseen {
            for (_, _, acc) in self.kept.iter_mut() {
                acc.iter_mut().zip(unseen).for_each(|(a, u)| *a += u);
            }
        }
    }

    /// After check `n`'s comparison: keeps `v` when `n` is in the anchor sequence (what later
    /// checks anchor to), dropping what no later check needs.
    pub fn keep(&mut self, n: usize, v: &[T]) {
        let tiles = self.kept[0].2.len();
        let n = n - self.base;
        let next = Self::anchor_of(n + 1);
        self.kept.retain(|(c, _, _)| *c >= next);
        if Self::kept_at(n) {
            self.kept.push((n, v.to_vec(), vec![0.0; tiles]));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_anchor_covers_the_last_half_of_the_march_and_is_always_kept() {
        let mut anchors = Anchors::<f64>::new(&[0.0], 1);
        for n in 1..=300usize {
            let a = Anchors::<f64>::anchor_of(n);
            assert!(n - a >= n.div_ceil(2) && 3 * (n - a) <= 2 * n + 2, "check {n}: anchor {a}");
            assert!(Anchors::<f64>::anchor_of(n + 1) >= a, "check {n}: the anchor went back");
            anchors.hide(Some(&[1.0]));
            let (v, _) = anchors.anchor(n);
            assert_eq!(v[0], a as f64, "check {n}");
            anchors.keep(n, &[n as f64]);
            assert!(anchors.kept.len() <= 4, "check {n}: {} snapshots", anchors.kept.len());
        }
        // The unseen motion accumulates from the snapshot on, the current check included: the
        // anchor of check 301 (128) was taken at check 128 and has seen checks 129..=301.
        anchors.hide(Some(&[1.0]));
        assert_eq!(anchors.anchor(301).0[0], 128.0);
        assert_eq!(anchors.anchor(301).1[0], 173.0);
        assert_eq!(Anchors::<f64>::anchor_of(24), 12);
    }

    #[test]
    fn a_restarted_window_never_reaches_back_past_the_restart() {
        let mut anchors = Anchors::<f64>::new(&[0.0], 1);
        for n in 1..=20usize {
            anchors.hide(Some(&[1.0]));
            anchors.keep(n, &[n as f64]);
        }
        anchors.restart(20, &[20.0]);
        for n in 21..=60usize {
            anchors.hide(Some(&[1.0]));
            let a = anchors.anchor_check(n);
            assert!(a >= 20 && n - a >= (n - 20).div_ceil(2), "check {n}: anchor {a}");
            assert_eq!(anchors.anchor(n).0[0], a as f64, "check {n}");
            assert_eq!(anchors.anchor(n).1[0], (n - a) as f64, "check {n}: unseen motion");
            anchors.keep(n, &[n as f64]);
        }
        assert_eq!(anchors.anchor_check(21), 20);
        assert_eq!(anchors.anchor_check(44), 32);
    }
}
