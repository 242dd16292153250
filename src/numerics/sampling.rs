//! Sets sampled at the grid's nodes, soundly for what they are used for.
//!
//! A solve sees a shape only through `c` at the nodes. Two things can make that optimistic:
//! - **Periodic axes.** A state on a circle is every one of its images `x + k·P`, so the set
//!   there is the union of the shape's images: `c` is the minimum over them. A shape whose
//!   images further than a period away still matter (a half-space across the angle) has no
//!   meaning on the circle and is refused.
//! - **Features thinner than a cell.** A wall between two nodes holds no node, so at the
//!   nodes it is gone. Every point lies within the cell's half-diagonal `r` of a node, so a
//!   shape with Lipschitz constant `L` that has a point `p` has `c ≤ L·r` at the node nearest
//!   `p`; such a node must have a node of the set within `3r`, or the config is refused, naming
//!   the shape and where. (Moving `c` by `L·r` instead keeps such a wall at the nodes, but
//!   a barrier one or two nodes thick is lower than the scheme's smear: x' = u past walls of
//!   one and two nodes, step 0.01, leaked with first, eno2 and weno3, and eno2 leaked through
//!   two nodes a cell deep. So refining the grid is the remedy, not a shifted sampling.)

use crate::error::{Error, Result};
use crate::model::shape::Shape;
use crate::numerics::grid::Grid;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Which way a set may err without making the answer optimistic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// The set must not shrink: an obstacle, a target to avoid, a forward initial set.
    MayGrow,
    /// The set must not grow (its complement must not shrink): a viability constraint, a
    /// target to reach.
    MayShrink,
}

/// How one set was sampled, for the report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SamplingNote {
    /// The config table (`constraint`, `target`, `obstacle`, `initial`).
    pub set: String,
    /// How it was taken: `nodes` (`c` at the nodes, checked for features no node lies in)
    /// or `nodes, unchecked` (the shape has no Lipschitz constant).
    pub method: String,
    /// `L·r`: how far from every node a part of the set was looked for (`None`: unchecked).
    pub margin: Option<f64>,
    /// Periodic axes the shape was wrapped on (their images were folded in).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub wrapped: Vec<usize>,
}

/// Half the diagonal of one cell: every point of the grid's box lies within it of a node.
pub fn half_diagonal(grid: &Grid) -> f64 {
    0.5 * grid.spacing().iter().map(|h| h * h).sum::<f64>().sqrt()
}

/// The periodic axes `shape` reads (all periodic axes when it does not say).
fn wrapped_axes(grid: &Grid, shape: &dyn Shape) -> Vec<usize> {
    let reads = shape.axes();
    grid.periodic_axes().into_iter().filter(|k| reads.as_ref().map_or(true, |r| r.contains(k))).collect()
}

/// `c(x, t)` on the grid's topology: the minimum over the images of `x` within `reach`
/// periods on each periodic axis in `axes` whose shift is at most one, and apart the minimum over
/// images two periods away on some axis, which must change nothing.
fn images(grid: &Grid, shape: &dyn Shape, axes: &[usize], x: &[f64], t: f64, reach: i32) -> (f64, f64) {
    let mut y = x.to_vec();
    let per = (2 * reach + 1) as usize;
    let (mut near, mut far) = (f64::INFINITY, f64::INFINITY);
    for combo in 0..per.pow(axes.len() as u32) {
        let (mut rest, mut outer) = (combo, false);
        for &k in axes {
            let shift = (rest % per) as i32 - reach;
            rest /= per;
            outer |= shift.abs() > 1;
            y[k] = x[k] + shift as f64 * (grid.hi()[k] - grid.lo()[k]);
        }
        let v = shape.value_at(&y, t);
        if outer {
            far = far.min(v);
        } else {
            near = near.min(v);
        }
    }
    (near, far)
}

/// The minimum over the images within one period on each periodic axis in `axes`.
fn over_images(grid: &Grid, shape: &dyn Shape, axes: &[usize], x: &[f64], t: f64) -> f64 {
    images(grid, shape, axes, x, t, 1).0
}

/// `c(x, t)` at any point, on the grid's topology (periodic coordinates wrapped into the
/// grid's period first): what rollouts and plots compare with the solved set.
pub fn value_on_grid(grid: &Grid, shape: &dyn Shape, x: &[f64], t: f64) -> f64 {
    let axes = wrapped_axes(grid, shape);
    if axes.is_empty() {
        return shape.value_at(x, t);
    }
    let mut y = x.to_vec();
    for &k in &axes {
        let (lo, period) = (grid.lo()[k], grid.hi()[k] - grid.lo()[k]);
        y[k] = lo + (x[k] - lo).rem_euclid(period);
    }
    over_images(grid, shape, &axes, &y, t)
}

/// `c` at every node at time `t` for a set of `role` named `key`, shifted by `shift` (a
/// moving set's widening): on the circle along periodic axes, and refused where a feature
/// of the guarded side holds no node.
pub fn sample(
    grid: &Grid,
    shape: &dyn Shape,
    t: f64,
    shift: f64,
    role: Role,
    key: &str,
) -> Result<(Vec<f64>, SamplingNote)> {
    let axes = wrapped_axes(grid, shape);
    let values = match axes.is_empty() {
        true => grid.map_nodes(|x| shape.value_at(x, t) + shift),
        false => {
            // Images one period away are folded in; two periods away must change nothing.
            let near_far = grid.map_nodes(|x| images(grid, shape, &axes, x, t, 2));
            if let Some(n) = near_far.iter().position(|(near, far)| far < near) {
                let mut x = vec![0.0; grid.ndim()];
                grid.node(n, &mut x);
                return Err(Error::input(
                    key,
                    format!(
                        "the shape runs past a whole period of the periodic axes {axes:?} (at x = {x:?} its image two \
                         periods away is nearer than every closer one), so it has no meaning on the circle: write it \
                         within one period, or make the axis non-periodic"
                    ),
                ));
            }
            near_far.into_iter().map(|(near, _)| near + shift).collect()
        }
    };
    if let Some(n) = values.iter().position(|v| v.is_nan()) {
        let mut x = vec![0.0; grid.ndim()];
        grid.node(n, &mut x);
        return Err(Error::input(key, format!("the shape evaluates to NaN at x = {x:?} (t = {t})")));
    }
    let margin = shape.lipschitz().map(|l| l * half_diagonal(grid));
    let method = if margin.is_some() { "nodes" } else { "nodes, unchecked" };
    if let Some(m) = margin {
        let at = |x: &[f64]| match axes.is_empty() {
            true => shape.value_at(x, t) + shift,
            false => over_images(grid, shape, &axes, x, t) + shift,
        };
        let lipschitz = shape.lipschitz().unwrap_or(f64::INFINITY);
        let found = hidden_feature(grid, &values, role, m)
            .map(|n| {
                let mut x = vec![0.0; grid.ndim()];
                grid.node(n, &mut x);
                x
            })
            .or_else(|| feature_on_an_edge(grid, &values, role, lipschitz, &at));
        if let Some(x) = found {
            let what = match role {
                Role::MayGrow => {
                    format!("the {key} has a feature thinner than a cell near x = {x:?}: no node lies in it")
                }
                Role::MayShrink => {
                    format!(
                        "the {key} excludes a sliver thinner than a cell near x = {x:?}: no node lies outside it there"
                    )
                }
            };
            return Err(Error::input(
                key,
                format!(
                    "{what}, so at the nodes it would be lost and the answer could be optimistic: refine the grid until \
                     nodes lie in it (a barrier needs a few nodes across to hold against the scheme's smear), or make \
                     it thicker (widening what must not shrink is conservative)"
                ),
            ));
        }
    }
    Ok((values, SamplingNote { set: key.to_string(), method: method.to_string(), margin, wrapped: axes }))
}

/// Points along each edge between two nodes, for [`feature_on_an_edge`] (every eighth).
const EDGE_POINTS: usize = 7;

/// A point on an edge between two unguarded nodes that lies on the guarded side by at least
/// a tenth of the edge (times `L`): a wall across the edge that both nodes miss, even one
/// beside another part of the set (which masks it from [`hidden_feature`]). A wall crossing a
/// cell crosses one of its edges; the depth allowance keeps a large curved boundary that
/// grazes an edge (sagitta `h²/8R`) from counting, so walls under about a third of a cell
/// thick beside another part of the set can still pass.
fn feature_on_an_edge(
    grid: &Grid,
    c: &[f64],
    role: Role,
    lipschitz: f64,
    at: &(dyn Fn(&[f64]) -> f64 + Sync),
) -> Option<Vec<f64>> {
    let d = grid.ndim();
    let (shape, strides, h) = (grid.shape(), grid.strides(), grid.spacing());
    // The guarded side, by `depth` or more.
    let deep = |v: f64, depth: f64| match role {
        Role::MayGrow => v <= -depth,
        Role::MayShrink => v >= depth,
    };
    let guarded = |v: f64| match role {
        Role::MayGrow => v <= 0.0,
        Role::MayShrink => v > 0.0,
    };
    (0..c.len()).into_par_iter().find_map_first(|n| {
        if guarded(c[n]) {
            return None;
        }
        let mut x = vec![0.0; d];
        grid.node(n, &mut x);
        let mut index = vec![0usize; d];
        grid.unravel(n, &mut index);
        for k in 0..d {
            let next = match (index[k] + 1 == shape[k], grid.is_periodic(k)) {
                (true, false) => continue,
                (true, true) => n - index[k] * strides[k],
                (false, _) => n + strides[k],
            };
            if guarded(c[next]) {
                continue;
            }
            let depth = 0.1 * lipschitz * h[k];
            // Along the edge c stays within L·h/2 of the nearer end: nothing deep enough there.
            let nearest = match role {
                Role::MayGrow => c[n].min(c[next]),
                Role::MayShrink => -c[n].max(c[next]),
            };
            if nearest - lipschitz * 0.5 * h[k] > -depth {
                continue;
            }
            let mut y = x.clone();
            for j in 1..=EDGE_POINTS {
                y[k] = x[k] + h[k] * j as f64 / (EDGE_POINTS + 1) as f64;
                if deep(at(&y), depth) {
                    return Some(y);
                }
            }
        }
        None
    })
}

/// A node within `margin` of a part of the role's guarded side (the set for `MayGrow`, its
/// complement for `MayShrink`) with no guarded node within three half-diagonals `r`: the sign
/// of a feature the nodes miss. (Past a flat boundary at most `r` away, the cell around a
/// point just across it has a corner across it too, within `2r` of that point: a boundary
/// the nodes see always passes, whatever the cells' aspect.) Nodes on the faces of
/// non-periodic axes are not checked.
fn hidden_feature(grid: &Grid, c: &[f64], role: Role, margin: f64) -> Option<usize> {
    // `guarded(c)`: the node lies on the side that must not be lost.
    let guarded = |v: f64| match role {
        Role::MayGrow => v <= 0.0,
        Role::MayShrink => v > 0.0,
    };
    let near = |v: f64| match role {
        Role::MayGrow => v > 0.0 && v <= margin,
        Role::MayShrink => v <= 0.0 && v > -margin,
    };
    let d = grid.ndim();
    let (shape, strides, h) = (grid.shape(), grid.strides(), grid.spacing());
    let reach = 3.0 * half_diagonal(grid) * (1.0 + 1e-9);
    // Offsets within the ball, nearest first (a seen boundary is found in a step or two).
    let span: Vec<isize> = h.iter().map(|&hk| (reach / hk).floor() as isize).collect();
    let mut offsets: Vec<(f64, Vec<isize>)> = Vec::new();
    let count: usize = span.iter().map(|&m| (2 * m + 1) as usize).product();
    for combo in 0..count {
        let mut rest = combo;
        let off: Vec<isize> = span
            .iter()
            .map(|&m| {
                let w = (2 * m + 1) as usize;
                let o = (rest % w) as isize - m;
                rest /= w;
                o
            })
            .collect();
        let dist = off.iter().zip(h).map(|(&o, &hk)| (o as f64 * hk).powi(2)).sum::<f64>().sqrt();
        if dist > 0.0 && dist <= reach {
            offsets.push((dist, off));
        }
    }
    offsets.sort_by(|a, b| a.0.total_cmp(&b.0));
    (0..c.len()).into_par_iter().find_first(|&n| {
        if !near(c[n]) {
            return false;
        }
        let mut index = vec![0usize; d];
        grid.unravel(n, &mut index);
        // On a face the nearest part may lie beyond the grid (a grid that ends where K does):
        // there the answer rests on the extrapolation anyway, which the report flags.
        if (0..d).any(|k| !grid.is_periodic(k) && (index[k] == 0 || index[k] + 1 == shape[k])) {
            return false;
        }
        let seen = offsets.iter().any(|(_, off)| {
            let mut flat = 0usize;
            for k in 0..d {
                let len = shape[k] as isize;
                let mut j = index[k] as isize + off[k];
                if grid.is_periodic(k) {
                    j = j.rem_euclid(len);
                } else if !(0..len).contains(&j) {
                    return false;
                }
                flat += j as usize * strides[k];
            }
            guarded(c[flat])
        });
        !seen
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::shape::BoxShape;

    fn boxed(lo: f64, hi: f64) -> BoxShape {
        BoxShape { lo: vec![lo], hi: vec![hi] }
    }

    #[test]
    fn images_fold_a_shape_past_the_period_onto_the_circle() {
        let g = Grid::new(&[-1.0], &[1.0], &[20], &[0]).unwrap();
        let (c, note) = sample(&g, &boxed(0.8, 1.3), 0.0, 0.0, Role::MayGrow, "target").unwrap();
        assert_eq!(note.wrapped, vec![0]);
        // Nodes at -1.0, -0.9, -0.8, -0.7 are 1.0, 1.1, 1.2, 1.3 one period up.
        let inside: Vec<f64> = (0..20).filter(|&i| c[i] <= 1e-12).map(|i| g.coordinate(0, i)).collect();
        let want = [-1.0, -0.9, -0.8, -0.7, 0.8, 0.9];
        assert_eq!(inside.len(), want.len(), "{inside:?}");
        assert!(inside.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-9), "{inside:?}");
        assert!((value_on_grid(&g, &boxed(0.8, 1.3), &[-2.9], 0.0) - c[1]).abs() < 1e-12);
    }

    #[test]
    fn thick_shapes_on_long_thin_cells_are_never_refused() {
        use crate::model::shape::{BallShape, HalfSpace};
        use crate::numerics::rng::SplitMix;
        let mut rng = SplitMix(7);
        for case in 0..60 {
            let d = 2 + case % 2;
            // Cells up to 8 times longer on one axis than another.
            let shape: Vec<usize> = (0..d).map(|_| 5 + (rng.uniform() * 40.0) as usize).collect();
            let grid = Grid::new(&vec![-2.0; d], &vec![2.0; d], &shape, &[]).unwrap();
            let normal: Vec<f64> = (0..d).map(|_| rng.uniform() - 0.5).collect();
            let tilted = HalfSpace { normal, offset: rng.uniform() - 0.5 };
            let ball = BallShape { axes: None, center: vec![0.1; d], radius: 1.0 + rng.uniform() };
            for role in [Role::MayGrow, Role::MayShrink] {
                for (name, s) in [("half-space", &tilted as &dyn Shape), ("ball", &ball)] {
                    let got = sample(&grid, s, 0.0, 0.0, role, "set");
                    assert!(got.is_ok(), "{name} on {shape:?} ({role:?}): {}", got.unwrap_err());
                }
            }
        }
    }

    #[test]
    fn a_wall_between_nodes_is_refused_and_a_thick_box_is_sampled_at_the_nodes() {
        let g = Grid::new(&[0.0], &[1.0], &[11], &[]).unwrap();
        let wall = boxed(0.33, 0.36);
        let e = sample(&g, &wall, 0.0, 0.0, Role::MayGrow, "obstacle").unwrap_err();
        assert!(e.message.contains("thinner than a cell"), "{e}");
        // As a target to reach, losing it is conservative: no refusal.
        assert!(sample(&g, &wall, 0.0, 0.0, Role::MayShrink, "target").is_ok());
        // A gap between nodes in what must not grow is refused.
        let gap = crate::model::shape::Union { shapes: vec![Box::new(boxed(-1.0, 0.33)), Box::new(boxed(0.36, 2.0))] };
        assert!(sample(&g, &gap, 0.0, 0.0, Role::MayShrink, "constraint").is_err());
        // Beside thick parts of the same obstacle, the wall is still found on its edge.
        let masked = crate::model::shape::Union {
            shapes: vec![Box::new(boxed(0.0, 0.25)), Box::new(boxed(0.32, 0.37)), Box::new(boxed(0.45, 0.7))],
        };
        let e = sample(&g, &masked, 0.0, 0.0, Role::MayGrow, "obstacle").unwrap_err();
        assert!(e.message.contains("near x = [0.3"), "{e}");
        let (c, note) = sample(&g, &boxed(0.25, 0.55), 0.0, 0.0, Role::MayGrow, "obstacle").unwrap();
        assert_eq!(c.iter().filter(|v| **v <= 0.0).count(), 3);
        assert_eq!((note.method.as_str(), note.margin), ("nodes", Some(0.05)));
    }
}
