//! Warm starts: solving from an earlier value function instead of from `c`.
//!
//! The theory the engine relies on: the viability update is monotone, so starting from any
//! `w ≥ c` gives a result `≥ V*` — a *conservative* safe set — and starting from any
//! `c ≤ w ≤ V*` gives exactly `V*`. A previous solution `w = V*_old` satisfies `w ≤ V*_new`
//! when the new disturbance set contains the old one (more disturbance, larger values), so
//! that warm start is exact. When the new set is tighter somewhere, `V*_new` may lie below
//! `w` and the march can stall at the old, smaller safe set: still safe, not tight. The
//! [`OnTighter`] policy decides what to do then.

use crate::error::{Error, Result};
use crate::grid::Grid;
use crate::problem::{Mode, Values};
use crate::sets::SetShape;
use serde::{Deserialize, Serialize};

/// What a warm start does when the new disturbance bound is tighter somewhere.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OnTighter {
    /// Restart from `c`: exact, as slow as a cold solve. The default: never report a set
    /// smaller than the solver can compute.
    #[default]
    Cold,
    /// Keep the warm start: fast and conservative, flagged `"conservative": true`.
    Keep,
    /// Reset the warm start to `c` on the nodes whose bound got tighter, dilated by the
    /// stencil width, and keep it elsewhere. Conservative, and exact where the change does
    /// not reach; with a state-independent bound every node is tighter, so it equals `cold`.
    Relax,
}

/// A serializable record of a disturbance bound, kept in `report.json` so a later warm
/// start can compare bounds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type")]
pub enum BoundRecord {
    Box {
        lo: Vec<f64>,
        hi: Vec<f64>,
    },
    Ball {
        center: Vec<f64>,
        radius: f64,
    },
    Polytope {
        vertices: Vec<Vec<f64>>,
    },
    /// A state-dependent box: every node's box lies inside `[hull_lo, hull_hi]` and holds
    /// `[core_lo, core_hi]` (empty when `core_lo > core_hi` somewhere).
    Nodes {
        hull_lo: Vec<f64>,
        hull_hi: Vec<f64>,
        core_lo: Vec<f64>,
        core_hi: Vec<f64>,
    },
}

impl BoundRecord {
    pub fn of(set: &SetShape) -> Self {
        match set {
            SetShape::Box { lo, hi } => BoundRecord::Box { lo: lo.clone(), hi: hi.clone() },
            SetShape::Ball { center, radius } => BoundRecord::Ball { center: center.clone(), radius: *radius },
            SetShape::Polytope { dim, vertices } => {
                BoundRecord::Polytope { vertices: vertices.chunks(*dim).map(<[f64]>::to_vec).collect() }
            }
        }
    }

    /// The record of any disturbance bound.
    pub fn of_bounds(bounds: &crate::disturbance::DisturbanceBounds) -> Self {
        match bounds {
            crate::disturbance::DisturbanceBounds::Uniform(set) => BoundRecord::of(set),
            crate::disturbance::DisturbanceBounds::PerNode(b) => {
                let range = |j: usize| &b.lo[j * b.nodes..(j + 1) * b.nodes];
                let upper = |j: usize| &b.hi[j * b.nodes..(j + 1) * b.nodes];
                let fold = |v: &[f64], f: fn(f64, f64) -> f64, init: f64| v.iter().cloned().fold(init, f);
                BoundRecord::Nodes {
                    hull_lo: (0..b.dim).map(|j| fold(range(j), f64::min, f64::INFINITY)).collect(),
                    hull_hi: (0..b.dim).map(|j| fold(upper(j), f64::max, f64::NEG_INFINITY)).collect(),
                    core_lo: (0..b.dim).map(|j| fold(range(j), f64::max, f64::NEG_INFINITY)).collect(),
                    core_hi: (0..b.dim).map(|j| fold(upper(j), f64::min, f64::INFINITY)).collect(),
                }
            }
        }
    }

    /// A set every admissible disturbance of this bound lies in (the hull).
    fn outer(&self) -> SetShape {
        match self {
            BoundRecord::Nodes { hull_lo, hull_hi, .. } => SetShape::Box { lo: hull_lo.clone(), hi: hull_hi.clone() },
            _ => self.shape(),
        }
    }

    /// A set admissible at every state (the core), or `None` when empty.
    fn inner(&self) -> Option<SetShape> {
        match self {
            BoundRecord::Nodes { core_lo, core_hi, .. } => core_lo
                .iter()
                .zip(core_hi)
                .all(|(l, h)| l <= h)
                .then(|| SetShape::Box { lo: core_lo.clone(), hi: core_hi.clone() }),
            _ => Some(self.shape()),
        }
    }

    fn shape(&self) -> SetShape {
        match self {
            BoundRecord::Nodes { .. } => self.outer(),
            BoundRecord::Box { lo, hi } => SetShape::Box { lo: lo.clone(), hi: hi.clone() },
            BoundRecord::Ball { center, radius } => SetShape::Ball { center: center.clone(), radius: *radius },
            BoundRecord::Polytope { vertices } => {
                SetShape::Polytope { dim: vertices.first().map_or(0, Vec::len), vertices: vertices.concat() }
            }
        }
    }
}

/// How the new bound relates to the one the warm start was computed for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BoundChange {
    /// The new set contains the old one everywhere: the warm start is exact.
    Wider,
    /// The new set is smaller somewhere (or containment could not be shown).
    Tighter,
}

/// `new ⊇ old`? Exact for boxes and balls (in any combination) and for polytopes inside
/// boxes or balls; a polytope container is checked on its own vertices' support directions
/// only, so it answers `Tighter` unless containment is certain.
///
/// State-dependent bounds are compared through their hull (old) and core (new): wider when
/// the new core holds the old hull. That is sufficient, not necessary — a per-node comparison
/// would find more warm starts exact.
pub fn compare_bounds(old: &BoundRecord, new: &BoundRecord) -> BoundChange {
    let Some(new) = new.inner() else { return BoundChange::Tighter };
    let old = old.outer();
    if old.dim() != new.dim() {
        return BoundChange::Tighter;
    }
    let tol = 1e-12;
    let contains_point = |p: &[f64]| match &new {
        SetShape::Box { lo, hi } => p.iter().zip(lo.iter().zip(hi)).all(|(v, (l, h))| *v >= l - tol && *v <= h + tol),
        SetShape::Ball { center, radius } => {
            p.iter().zip(center).map(|(a, b)| (a - b).powi(2)).sum::<f64>().sqrt() <= radius + tol
        }
        SetShape::Polytope { .. } => false,
    };
    let wider = match (&old, &new) {
        // A convex set contains a polytope iff it contains its vertices; a box's vertices are
        // its corners.
        (SetShape::Box { lo, hi }, _) => (0..1usize << lo.len()).all(|corner| {
            let p: Vec<f64> = (0..lo.len()).map(|j| if (corner >> j) & 1 == 1 { hi[j] } else { lo[j] }).collect();
            contains_point(&p)
        }),
        (SetShape::Polytope { dim, vertices }, _) => vertices.chunks(*dim).all(contains_point),
        (SetShape::Ball { center, radius }, SetShape::Box { lo, hi }) => {
            (0..center.len()).all(|j| center[j] - radius >= lo[j] - tol && center[j] + radius <= hi[j] + tol)
        }
        (SetShape::Ball { center: c0, radius: r0 }, SetShape::Ball { center: c1, radius: r1 }) => {
            c0.iter().zip(c1).map(|(a, b)| (a - b).powi(2)).sum::<f64>().sqrt() + r0 <= r1 + tol
        }
        (SetShape::Ball { .. }, SetShape::Polytope { .. }) => false,
    };
    if wider {
        BoundChange::Wider
    } else {
        BoundChange::Tighter
    }
}

/// A previous solution to start from.
#[derive(Debug, Clone)]
pub struct WarmStart {
    pub grid: Grid,
    pub values: Values,
    /// The bound it was computed for (`None`: unknown, treated as tighter).
    pub bound: Option<BoundRecord>,
    /// Where it came from, for the report.
    pub source: String,
}

/// What the report says about a warm start.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WarmReport {
    pub from: String,
    pub bound_change: BoundChange,
    pub policy: OnTighter,
    /// Whether the warm start was used (a `cold` restart drops it).
    pub used: bool,
    /// True when the result may be smaller than the solver's own answer (a kept warm start
    /// after a tighter bound).
    pub conservative: bool,
    /// Whether the warm start was resampled from another grid.
    pub resampled: bool,
}

/// Decides how to use `warm` for a problem with bound `new_bound` on `grid`, returning the
/// start values (or `None` for a cold start) and the report entry. `set_values` is `c` on
/// `grid` (used by `relax`).
pub fn prepare(
    warm: &WarmStart,
    grid: &Grid,
    mode: Mode,
    new_bound: &BoundRecord,
    policy: OnTighter,
    set_values: &[f64],
) -> Result<(Option<Values>, WarmReport)> {
    if warm.grid.ndim() != grid.ndim() {
        return Err(Error::input(
            "--warm-start",
            format!("{} holds a {}-D value function; this problem is {}-D", warm.source, warm.grid.ndim(), grid.ndim()),
        ));
    }
    let change = match &warm.bound {
        Some(old) => compare_bounds(old, new_bound),
        None => BoundChange::Tighter,
    };
    let resampled = warm.grid != *grid;
    let on_grid = || -> Result<Vec<f64>> {
        let v = warm.values.to_f64();
        if resampled {
            warm.grid.resample(&v, grid)
        } else {
            Ok(v)
        }
    };
    let report = |used, conservative| WarmReport {
        from: warm.source.clone(),
        bound_change: change,
        policy,
        used,
        conservative,
        resampled,
    };
    // Tubes (avoid/reach) only decrease V, so a warm start from a larger bound is the
    // mirror case; the containment test is only meaningful for viability.
    let tighter = change == BoundChange::Tighter && mode == Mode::Viability;
    let values = match (tighter, policy) {
        (false, _) => return Ok((Some(Values::F64(on_grid()?)), report(true, false))),
        (true, OnTighter::Cold) => return Ok((None, report(false, false))),
        (true, OnTighter::Keep) => return Ok((Some(Values::F64(on_grid()?)), report(true, true))),
        // A uniform bound is tighter at every node: the reset region is the whole grid.
        (true, OnTighter::Relax) => set_values.to_vec(),
    };
    Ok((Some(Values::F64(values)), report(true, false)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn boxed(lo: f64, hi: f64) -> BoundRecord {
        BoundRecord::Box { lo: vec![lo], hi: vec![hi] }
    }

    #[test]
    fn wider_boxes_and_balls_are_recognised() {
        assert_eq!(compare_bounds(&boxed(-0.3, 0.3), &boxed(-0.5, 0.5)), BoundChange::Wider);
        assert_eq!(compare_bounds(&boxed(-0.3, 0.3), &boxed(-0.5, 0.2)), BoundChange::Tighter);
        let ball = |r: f64| BoundRecord::Ball { center: vec![0.0, 0.0], radius: r };
        let square = |h: f64| BoundRecord::Box { lo: vec![-h, -h], hi: vec![h, h] };
        assert_eq!(compare_bounds(&ball(1.0), &square(1.0)), BoundChange::Wider);
        assert_eq!(compare_bounds(&square(1.0), &ball(1.0)), BoundChange::Tighter);
        assert_eq!(compare_bounds(&square(1.0), &ball(1.5)), BoundChange::Wider);
        assert_eq!(compare_bounds(&ball(1.0), &ball(1.2)), BoundChange::Wider);
    }

    #[test]
    fn state_dependent_bounds_compare_by_hull_and_core() {
        use crate::disturbance::{DisturbanceBounds, NodeBoxes};
        // Two nodes: [-0.2, 0.1] and [-0.4, 0.3]; hull [-0.4, 0.3], core [-0.2, 0.1].
        let nodes = BoundRecord::of_bounds(&DisturbanceBounds::PerNode(NodeBoxes {
            dim: 1,
            nodes: 2,
            lo: vec![-0.2, -0.4],
            hi: vec![0.1, 0.3],
        }));
        assert_eq!(compare_bounds(&boxed(-0.2, 0.1), &nodes), BoundChange::Wider);
        assert_eq!(compare_bounds(&boxed(-0.3, 0.1), &nodes), BoundChange::Tighter);
        assert_eq!(compare_bounds(&nodes, &boxed(-0.4, 0.3)), BoundChange::Wider);
        assert_eq!(compare_bounds(&nodes, &boxed(-0.4, 0.2)), BoundChange::Tighter);
        assert_eq!(compare_bounds(&nodes, &nodes), BoundChange::Tighter, "sufficient, not necessary");
        let disjoint =
            BoundRecord::Nodes { hull_lo: vec![-1.0], hull_hi: vec![1.0], core_lo: vec![0.5], core_hi: vec![-0.5] };
        assert_eq!(compare_bounds(&boxed(0.0, 0.0), &disjoint), BoundChange::Tighter);
    }
}
