//! Warm starts: solving from an earlier value function instead of from `c`.
//!
//! The theory the engine relies on: the viability update is monotone, so starting from any
//! `w ≥ c` gives a result `≥ V*` — a *conservative* safe set — and starting from any
//! `c ≤ w ≤ V*` gives exactly `V*`. A previous solution `w = V*_old` satisfies `w ≤ V*_new`
//! when the new disturbance set contains the old one (more disturbance, larger values), so
//! that warm start is exact. When the new set is tighter somewhere, `V*_new` may lie below
//! `w` and the march can stall at the old, smaller safe set: still safe, not tight. The
//! [`OnTighter`] policy decides what to do then.

use crate::disturbance::{DisturbanceBounds, NodeBoxes};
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
    pub(crate) fn outer(&self) -> SetShape {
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
    /// Its per-node bounds on `grid`, when they were state dependent: lets a warm start
    /// find the nodes where the bound got tighter.
    pub node_bounds: Option<NodeBoxes>,
    /// Where it came from, for the report.
    pub source: String,
}

impl WarmStart {
    /// The warm start a solution gives: its grid, values and bound.
    pub fn of(grid: &Grid, values: &Values, bounds: &DisturbanceBounds, source: impl Into<String>) -> Self {
        WarmStart {
            grid: grid.clone(),
            values: values.clone(),
            bound: Some(BoundRecord::of_bounds(bounds)),
            node_bounds: match bounds {
                DisturbanceBounds::PerNode(b) => Some(b.clone()),
                DisturbanceBounds::Uniform(_) => None,
            },
            source: source.into(),
        }
    }

    /// The old bound at node `n` of `grid` (the hull over the old cell's corners when the
    /// grids differ: never smaller than the old bound there), when it is a box.
    fn old_box_at(&self, grid: &Grid, n: usize, x: &mut [f64]) -> Option<(Vec<f64>, Vec<f64>)> {
        let shape = match (&self.node_bounds, &self.bound) {
            (Some(b), _) if self.grid == *grid => b.at(n),
            (Some(b), _) => {
                grid.node(n, x);
                b.hull(self.grid.cell_corners(x).into_iter())
            }
            (None, Some(record)) => record.outer(),
            (None, None) => return None,
        };
        match shape {
            SetShape::Box { lo, hi } => Some((lo, hi)),
            _ => None,
        }
    }
}

/// Per node of `grid`: is the new bound tighter there (does it fail to contain the old
/// one)? `None` when the bounds are not boxes or the old one is unknown.
fn tighter_nodes(warm: &WarmStart, grid: &Grid, new: &DisturbanceBounds) -> Option<Vec<bool>> {
    use rayon::prelude::*;
    (0..grid.len())
        .into_par_iter()
        .map_init(
            || vec![0.0; grid.ndim()],
            |x, n| {
                let (lo, hi) = warm.old_box_at(grid, n, x)?;
                let (nl, nh) = match new {
                    DisturbanceBounds::PerNode(b) => (
                        (0..b.dim).map(|j| b.lo[j * b.nodes + n]).collect(),
                        (0..b.dim).map(|j| b.hi[j * b.nodes + n]).collect(),
                    ),
                    DisturbanceBounds::Uniform(SetShape::Box { lo, hi }) => (lo.clone(), hi.clone()),
                    DisturbanceBounds::Uniform(_) => return None,
                };
                let tol = 1e-12;
                Some(lo.len() != nl.len() || (0..lo.len()).any(|j| nl[j] > lo[j] + tol || nh[j] < hi[j] - tol))
            },
        )
        .collect()
}

/// `mask` grown by `cells` along every axis (a box dilation, periodic axes wrapping).
fn dilate(grid: &Grid, mask: &[bool], cells: usize) -> Vec<bool> {
    let mut out = mask.to_vec();
    for k in 0..grid.ndim() {
        let (len, stride) = (grid.shape()[k], grid.strides()[k]);
        let current = out.clone();
        for n in 0..mask.len() {
            if !current[n] {
                continue;
            }
            let i = (n / stride) % len;
            for o in 1..=cells as isize {
                for j in [i as isize - o, i as isize + o] {
                    let j = if grid.is_periodic(k) {
                        j.rem_euclid(len as isize)
                    } else if (0..len as isize).contains(&j) {
                        j
                    } else {
                        continue;
                    };
                    out[n - i * stride + j as usize * stride] = true;
                }
            }
        }
    }
    out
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
    new_bounds: &DisturbanceBounds,
    policy: OnTighter,
    set_values: &[f64],
) -> Result<(Option<Values>, WarmReport)> {
    let new_bound = &BoundRecord::of_bounds(new_bounds);
    if warm.grid.ndim() != grid.ndim() {
        return Err(Error::input(
            "--warm-start",
            format!("{} holds a {}-D value function; this problem is {}-D", warm.source, warm.grid.ndim(), grid.ndim()),
        ));
    }
    // State-dependent bounds are compared node by node (uniform ones by their sets).
    let per_node = matches!(new_bounds, DisturbanceBounds::PerNode(_)) || warm.node_bounds.is_some();
    let tighter_at = if per_node { tighter_nodes(warm, grid, new_bounds) } else { None };
    let change = match (&tighter_at, &warm.bound) {
        (Some(mask), _) if !mask.contains(&true) => BoundChange::Wider,
        (Some(_), _) | (None, None) => BoundChange::Tighter,
        (None, Some(old)) => compare_bounds(old, new_bound),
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
        (true, OnTighter::Relax) => match &tighter_at {
            // Reset to c where the bound tightened, grown by the stencil reach; keep the rest.
            // Starting from any w ≥ c stays conservative; c ≤ V*_new where reset.
            Some(mask) => {
                let reset = dilate(grid, mask, crate::stencil::GHOST);
                let everywhere = !reset.contains(&false);
                let mut v = on_grid()?;
                v.iter_mut().zip(&reset).zip(set_values).filter(|((_, r), _)| **r).for_each(|((v, _), c)| *v = *c);
                return Ok((Some(Values::F64(v)), report(true, !everywhere)));
            }
            // A uniform bound is tighter at every node: the reset region is the whole grid.
            None => set_values.to_vec(),
        },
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
