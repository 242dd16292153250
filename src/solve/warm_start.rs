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
use crate::model::sets::SetShape;
use crate::numerics::field::{DisturbanceBounds, NodeBoxes};
use crate::numerics::grid::Grid;
use crate::numerics::scalar::Values;
use crate::solve::problem::{Mode, Outcome, Problem};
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
    /// `[core_lo, core_hi]`, the intersection of all of them — absent when that is empty
    /// (a learned mean that moves more than the band is wide has no common core).
    Nodes {
        hull_lo: Vec<f64>,
        hull_hi: Vec<f64>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        core_lo: Option<Vec<f64>>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        core_hi: Option<Vec<f64>>,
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
    pub fn of_bounds(bounds: &crate::numerics::field::DisturbanceBounds) -> Self {
        match bounds {
            crate::numerics::field::DisturbanceBounds::Uniform(set) => BoundRecord::of(set),
            crate::numerics::field::DisturbanceBounds::PerNode(b) => {
                let range = |j: usize| &b.lo[j * b.nodes..(j + 1) * b.nodes];
                let upper = |j: usize| &b.hi[j * b.nodes..(j + 1) * b.nodes];
                let fold = |v: &[f64], f: fn(f64, f64) -> f64, init: f64| v.iter().cloned().fold(init, f);
                let core_lo: Vec<f64> = (0..b.dim).map(|j| fold(range(j), f64::max, f64::NEG_INFINITY)).collect();
                let core_hi: Vec<f64> = (0..b.dim).map(|j| fold(upper(j), f64::min, f64::INFINITY)).collect();
                let core = core_lo.iter().zip(&core_hi).all(|(l, h)| l <= h);
                BoundRecord::Nodes {
                    hull_lo: (0..b.dim).map(|j| fold(range(j), f64::min, f64::INFINITY)).collect(),
                    hull_hi: (0..b.dim).map(|j| fold(upper(j), f64::max, f64::NEG_INFINITY)).collect(),
                    core_lo: core.then_some(core_lo),
                    core_hi: core.then_some(core_hi),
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
            BoundRecord::Nodes { core_lo: Some(lo), core_hi: Some(hi), .. } => {
                lo.iter().zip(hi).all(|(l, h)| l <= h).then(|| SetShape::Box { lo: lo.clone(), hi: hi.clone() })
            }
            BoundRecord::Nodes { .. } => None,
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
    /// The same bound at every node (each contains the other).
    Same,
    /// The new set contains the old one everywhere: a viability warm start is exact.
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
    /// The [`Problem::fingerprint`] it was solved for (`None`: unknown, another problem).
    pub fingerprint: Option<String>,
    /// The backward time its march covered.
    pub horizon: f64,
    /// Whether its march converged (a converged start continues on any grid).
    pub converged: bool,
    /// Where it came from, for the report.
    pub source: String,
}

impl WarmStart {
    /// The warm start a solution gives: its grid, values, bound, problem and horizon.
    pub fn of(problem: &Problem, outcome: &Outcome, source: impl Into<String>) -> Self {
        let bounds = &problem.disturbance;
        WarmStart {
            grid: problem.grid.clone(),
            values: outcome.values.clone(),
            bound: Some(BoundRecord::of_bounds(bounds)),
            node_bounds: match bounds {
                DisturbanceBounds::PerNode(b) => Some(b.clone()),
                DisturbanceBounds::Uniform(_) => None,
            },
            fingerprint: Some(problem.fingerprint.clone()),
            horizon: outcome.horizon,
            converged: outcome.converged,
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
/// one), and is it looser (does the old one fail to contain it)? `None` when the bounds are
/// not boxes or the old one is unknown.
fn node_changes(warm: &WarmStart, grid: &Grid, new: &DisturbanceBounds) -> Option<(Vec<bool>, Vec<bool>)> {
    use rayon::prelude::*;
    let both: Option<Vec<(bool, bool)>> = (0..grid.len())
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
                if lo.len() != nl.len() {
                    return Some((true, true));
                }
                let tighter = (0..lo.len()).any(|j| nl[j] > lo[j] + tol || nh[j] < hi[j] - tol);
                let looser = (0..lo.len()).any(|j| nl[j] < lo[j] - tol || nh[j] > hi[j] + tol);
                Some((tighter, looser))
            },
        )
        .collect();
    both.map(|b| b.into_iter().unzip())
}

/// A start a warm start hands the march: values on the problem's grid, the backward time
/// they already cover, and where the problem changed since they were solved.
#[derive(Debug, Clone)]
pub struct Prepared {
    pub values: Values,
    pub elapsed: f64,
    /// Nodes whose disturbance bound moved (or whose value was reset); `None`: anywhere.
    pub changed: Option<Vec<bool>>,
}

impl Prepared {
    pub fn new(values: Values, elapsed: f64) -> Self {
        Prepared { values, elapsed, changed: None }
    }
    pub fn start(&self) -> crate::solve::problem::Start<'_> {
        crate::solve::problem::Start { values: &self.values, elapsed: self.elapsed, changed: self.changed.as_deref() }
    }
}

fn either(a: &[bool], b: &[bool]) -> Vec<bool> {
    a.iter().zip(b).map(|(x, y)| *x || *y).collect()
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
    /// after a tighter bound, a start resampled from another grid).
    pub conservative: bool,
    /// Whether the warm start was resampled from another grid.
    pub resampled: bool,
    /// Whether it was solved for the same problem (dynamics, set, scheme, precision, mode).
    #[serde(default)]
    pub same_problem: bool,
    /// The march continued the start's own, from this backward time (same problem, same
    /// bound): the horizon counts from the start's, not from 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub continued_from: Option<f64>,
    /// Why the start was dropped or is not exact, in words.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

/// Decides how to use `warm` for `problem`, returning the start (values on the problem's
/// grid and the backward time they already cover) or `None` for a cold start, and the
/// report entry.
///
/// The rules, per mode:
/// - **viability**: any start `w ≥ c` converges to a conservative set, and `c ≤ w ≤ V*` to
///   the exact one: a start from the same problem with the same or a wider bound is exact
///   (up to resampling, which is flagged conservative). Otherwise (a tighter bound, another
///   problem, an unknown bound) `on_tighter` decides.
/// - **tubes** (`reach`, `avoid`) and **`reach_set`**: a tube's values only decrease, so a
///   start from any other problem keeps whatever set it had, whichever way that errs; and a
///   fixed-horizon set means the horizon elapsed since `c`. Only a start from the same
///   problem, bound and grid is used, continuing its march from its horizon; any other is
///   dropped (`on_tighter = cold`) or refused (`keep`, `relax` cannot be made sound).
pub fn prepare(warm: &WarmStart, problem: &Problem, policy: OnTighter) -> Result<(Option<Prepared>, WarmReport)> {
    let grid = &problem.grid;
    let new_bounds = &problem.disturbance;
    if warm.grid.ndim() != grid.ndim() {
        return Err(Error::input(
            "--warm-start",
            format!("{} holds a {}-D value function; this problem is {}-D", warm.source, warm.grid.ndim(), grid.ndim()),
        ));
    }
    let new_bound = &BoundRecord::of_bounds(new_bounds);
    // State-dependent bounds are compared node by node (uniform ones by their sets).
    let per_node = matches!(new_bounds, DisturbanceBounds::PerNode(_)) || warm.node_bounds.is_some();
    let masks = if per_node { node_changes(warm, grid, new_bounds) } else { None };
    let change = match (&masks, &warm.bound) {
        (Some((tighter, looser)), _) => match (tighter.contains(&true), looser.contains(&true)) {
            (true, _) => BoundChange::Tighter,
            (false, true) => BoundChange::Wider,
            (false, false) => BoundChange::Same,
        },
        (None, None) => BoundChange::Tighter,
        (None, Some(old)) => match (compare_bounds(old, new_bound), compare_bounds(new_bound, old)) {
            (BoundChange::Tighter, _) => BoundChange::Tighter,
            (_, BoundChange::Tighter) => BoundChange::Wider,
            _ => BoundChange::Same,
        },
    };
    let resampled = warm.grid != *grid;
    let same_problem = warm.fingerprint.as_deref() == Some(problem.fingerprint.as_str());
    let on_grid = || -> Result<Vec<f64>> {
        let v = warm.values.to_f64();
        if resampled {
            warm.grid.resample(&v, grid)
        } else {
            Ok(v)
        }
    };
    let report = |used: bool, conservative: bool, continued_from: Option<f64>, note: Option<String>| WarmReport {
        from: warm.source.clone(),
        bound_change: change,
        policy,
        used,
        conservative,
        resampled,
        same_problem,
        continued_from,
        note,
    };
    // The march goes on from the start's horizon only if the start is a point on this
    // problem's own march: same problem and bound, not past the horizon asked for, and on
    // this grid unless it converged (a converged start is the fixed point, whatever grid).
    let within = warm.horizon <= problem.stop.horizon * (1.0 + 1e-12);
    let continuation = same_problem && change == BoundChange::Same && within && (!resampled || warm.converged);
    if problem.mode != Mode::Viability {
        // A forward result is dilated after its march, and faces it reached are not in the
        // file: marching on from it would compound the dilation and forget the faces.
        if continuation && !resampled && !problem.mode.forward() {
            let values = Values::F64(on_grid()?);
            return Ok((Some(Prepared::new(values, warm.horizon)), report(true, false, Some(warm.horizon), None)));
        }
        let why = if !same_problem {
            "it was solved for another problem (dynamics, target, scheme or precision differ, or unknown)".to_string()
        } else if problem.mode.forward() && continuation {
            "a forward result is dilated after its march (a march from it would dilate it again)".to_string()
        } else if change != BoundChange::Same {
            "it was solved for another disturbance bound".to_string()
        } else if !within {
            format!("it covers {} s, past this horizon of {} s", warm.horizon, problem.stop.horizon)
        } else {
            "it lies on another grid".to_string()
        };
        let mode = problem.mode.name();
        if policy != OnTighter::Cold {
            return Err(Error::input(
                "solve.on_tighter",
                format!(
                    "a {mode} warm start can only continue the same problem's march, and {why}: its values would \
                     carry its set over whichever way it errs; use on_tighter = \"cold\" or solve without --warm-start"
                ),
            ));
        }
        let note = format!("dropped: a {mode} start can only continue the same problem's march, and {why}");
        return Ok((None, report(false, false, None, Some(note))));
    }
    // Where the bound moved: a start from the same problem on this grid is the old fixed
    // point everywhere else, so the march's active set starts from these nodes.
    let moved = match (&masks, same_problem && !resampled) {
        (Some((tighter, looser)), true) => Some(either(tighter, looser)),
        _ => None,
    };
    let exact = same_problem && change != BoundChange::Tighter;
    if exact {
        // Not a continuation (a wider bound, or a start the horizon cut off on another grid):
        // a fresh march from a start ≥ c, whose clock starts at 0.
        let elapsed = if continuation { warm.horizon } else { 0.0 };
        let note = resampled.then(|| "resampled from another grid: conservative, not exact".to_string());
        let continued = continuation.then_some(elapsed);
        let start = Prepared { values: Values::F64(on_grid()?), elapsed, changed: moved };
        return Ok((Some(start), report(true, resampled, continued, note)));
    }
    let why = if same_problem {
        "the bound is tighter somewhere".to_string()
    } else {
        "it was solved for another problem (dynamics, constraint, scheme or precision differ, or unknown)".to_string()
    };
    match policy {
        OnTighter::Cold => Ok((None, report(false, false, None, Some(format!("dropped: {why}"))))),
        OnTighter::Keep => {
            let note = format!("kept although {why}: conservative");
            let start = Prepared { values: Values::F64(on_grid()?), elapsed: 0.0, changed: moved };
            Ok((Some(start), report(true, true, None, Some(note))))
        }
        OnTighter::Relax => match (&masks, same_problem) {
            // Reset to c where the bound tightened, grown by the stencil reach; keep the rest.
            // Starting from any w ≥ c stays conservative; c ≤ V*_new where reset.
            (Some((tighter, looser)), true) => {
                let reset = grid.dilate(tighter, crate::numerics::stencil::GHOST);
                let changed = (!resampled).then(|| either(&reset, looser));
                let everywhere = !reset.contains(&false);
                let mut v = on_grid()?;
                v.iter_mut()
                    .zip(&reset)
                    .zip(&problem.set_values)
                    .filter(|((_, r), _)| **r)
                    .for_each(|((v, _), c)| *v = *c);
                let note = (!everywhere)
                    .then(|| "reset to c where the bound tightened, kept elsewhere: conservative".to_string());
                let start = Prepared { values: Values::F64(v), elapsed: 0.0, changed };
                Ok((Some(start), report(true, !everywhere || resampled, None, note)))
            }
            // A uniform bound is tighter at every node, and another problem differs
            // everywhere: the reset region is the whole grid.
            _ => Ok((
                Some(Prepared::new(Values::F64(problem.set_values.clone()), 0.0)),
                report(true, false, None, Some(format!("reset to c everywhere: {why}"))),
            )),
        },
    }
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
        use crate::numerics::field::{DisturbanceBounds, NodeBoxes};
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
        let disjoint = BoundRecord::Nodes {
            hull_lo: vec![-1.0],
            hull_hi: vec![1.0],
            core_lo: Some(vec![0.5]),
            core_hi: Some(vec![-0.5]),
        };
        assert_eq!(compare_bounds(&boxed(0.0, 0.0), &disjoint), BoundChange::Tighter);
    }
}
