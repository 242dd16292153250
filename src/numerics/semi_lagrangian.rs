//! The semi-Lagrangian viability step (`[scheme] type = "SemiLagrangian"`):
//!
//! `V⁺(x) = min(cap, max(c(x), min_u max_d max(c on the path, V(y(x, u, d)))))`
//!
//! where `y` is where the model takes `x` in one step of `step` seconds with `u` and `d`
//! held (Heun's method), `V(y)` is the multilinear interpolant of the node values, and the
//! path's `c` is the interpolated `c` at `path_samples` points along the step. The step is
//! not bound by the CFL condition: a foot may land many cells away, so a march settles in
//! a few dozen steps where an explicit scheme takes hundreds. The scheme is monotone (every
//! interpolation weight is ≥ 0), so a viability march from `c` rises to a fixed point.
//!
//! What makes each part lean to the safe side, and what does not:
//! - the controller chooses among samples of its set (`control_samples` per axis of a box,
//!   a polytope's vertices, a ball's axis points), held for the step: fewer options than
//!   the continuum's, so its values can only be larger (the set smaller);
//! - the disturbance takes every vertex of its box at each node, held for the step. That
//!   the worst case over the box lies at a vertex is exact where the foot moves linearly in
//!   `d` within a cell, and is measured elsewhere (docs/numerics.md);
//! - a foot past a non-periodic face takes the largest `c` on the grid (unsafe): a
//!   trajectory leaving the grid is not followed;
//! - the constraint is checked along the step, not only at its ends (a state that leaves `K`
//!   and comes back within a step is caught); for convex `c` the interpolant is ≥ `c`.
//!
//! The feet depend on the node alone, so they are found once per solve: the march's steps
//! only gather and interpolate.

use crate::error::{Error, Result};
use crate::model::dynamics::{AffineTerms, Dynamics};
use crate::model::sets::SetShape;
use crate::numerics::field::NodeBoxes;
use crate::numerics::grid::{Grid, MAX_DIM};
use crate::numerics::scalar::Real;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// The settings of `[scheme] type = "SemiLagrangian"`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SemiLagrangianSettings {
    /// Seconds of (pseudo-)time per step. The march shortens it to divide `solve.check_every`.
    pub step: f64,
    /// Points along each step at which `c` is checked (the step's end included).
    pub path_samples: usize,
    /// Samples per axis of a box control set, its bounds included (2: the vertices).
    pub control_samples: usize,
}

/// A foot's flat index that marks "past the grid".
const OUTSIDE: u32 = u32::MAX;

/// Where each node's trajectories land after one step, for every pair of sampled control
/// and disturbance, control-major.
pub(crate) struct Feet {
    d: usize,
    /// Pairs per node.
    pairs: usize,
    /// Disturbance samples per control sample.
    per_control: usize,
    /// Per node and pair: the flat index of the landing cell's lower corner ([`OUTSIDE`]
    /// past the grid).
    base: Vec<u32>,
    /// Per node and pair: bit `k` set where axis `k`'s upper corner wraps around a periodic
    /// axis's seam.
    wrap: Vec<u8>,
    /// Per node, pair and axis: the landing point's fraction of its cell.
    frac: Vec<f32>,
    /// Per node and pair: the largest interpolated `c` along the step, rounded up.
    path: Vec<f32>,
    /// What a foot past the grid takes: the largest `c` on the grid.
    outside: f64,
    strides: [usize; MAX_DIM],
    shape: [usize; MAX_DIM],
    /// [`corner_offsets`] of a cell that wraps nowhere.
    plain: [isize; CORNERS],
}

/// The control samples of `set`: a box's tensor grid of `per_axis` points per axis (one
/// where the axis is degenerate), a polytope's vertices, a ball's centre ± radius along each
/// axis.
pub(crate) fn control_samples(set: &SetShape, per_axis: usize) -> Vec<Vec<f64>> {
    match set {
        SetShape::Box { lo, hi } => {
            let axes: Vec<Vec<f64>> = lo
                .iter()
                .zip(hi)
                .map(|(&a, &b)| match a == b {
                    true => vec![a],
                    false => (0..per_axis).map(|j| a + (b - a) * j as f64 / (per_axis - 1) as f64).collect(),
                })
                .collect();
            tensor(&axes)
        }
        SetShape::Ball { center, radius } => (0..center.len())
            .flat_map(|j| {
                [-1.0, 1.0].map(|s| {
                    let mut p = center.clone();
                    p[j] += s * radius;
                    p
                })
            })
            .collect(),
        SetShape::Polytope { dim, vertices } => vertices.chunks(*dim).map(<[f64]>::to_vec).collect(),
    }
}

/// Every combination of one value per axis, the last axis fastest.
fn tensor(axes: &[Vec<f64>]) -> Vec<Vec<f64>> {
    axes.iter().fold(vec![Vec::new()], |acc, axis| {
        acc.iter()
            .flat_map(|p| {
                axis.iter().map(move |&a| {
                    let mut q = p.clone();
                    q.push(a);
                    q
                })
            })
            .collect()
    })
}

/// The vertices of a box's `lo`/`hi` bounds (component `j` from `lo[j]` or `hi[j]`).
fn box_vertices(lo: &[f64], hi: &[f64], out: &mut [Vec<f64>]) {
    for (v, p) in out.iter_mut().enumerate() {
        for j in 0..lo.len() {
            p[j] = if (v >> j) & 1 == 1 { hi[j] } else { lo[j] };
        }
    }
}

/// The cell of `y` on `grid`: the lower corner's flat index, the wrap bits and the
/// fractions, or `None` past a non-periodic face.
fn locate(grid: &Grid, y: &[f64], frac: &mut [f32]) -> Option<(u32, u8)> {
    let (mut base, mut wrap) = (0usize, 0u8);
    for k in 0..grid.ndim() {
        let n = grid.shape()[k];
        let s = (y[k] - grid.lo()[k]) / grid.spacing()[k];
        let (i, t) = if grid.is_periodic(k) {
            let s = s.rem_euclid(n as f64);
            let i = (s.floor() as usize).min(n - 1);
            if i == n - 1 {
                wrap |= 1 << k;
            }
            (i, s - i as f64)
        } else {
            // A foot within rounding of a face is on it.
            let top = (n - 1) as f64;
            if !(s >= -1e-9 && s <= top + 1e-9) {
                return None;
            }
            let s = s.clamp(0.0, top);
            let i = (s.floor() as usize).min(n - 2);
            (i, s - i as f64)
        };
        frac[k] = t as f32;
        base += i * grid.strides()[k];
    }
    Some((base as u32, wrap))
}

/// The flat offsets of a cell's `2^d` corners from its lower one; bit `d − 1 − k` of a
/// corner's number is axis `k`'s (the last axis is the lowest bit). A `wrap` bit `k` takes
/// axis `k`'s upper corner across a periodic seam, back to index 0.
fn corner_offsets(d: usize, strides: &[usize; MAX_DIM], shape: &[usize; MAX_DIM], wrap: u8) -> [isize; CORNERS] {
    let mut offsets = [0isize; CORNERS];
    for (c, off) in offsets.iter_mut().enumerate().take(1 << d) {
        for k in 0..d {
            if (c >> (d - 1 - k)) & 1 == 1 {
                *off += match (wrap >> k) & 1 == 1 {
                    true => -(((shape[k] - 1) * strides[k]) as isize),
                    false => strides[k] as isize,
                };
            }
        }
    }
    offsets
}

/// Corners of a cell of [`MAX_DIM`] axes.
const CORNERS: usize = 1 << MAX_DIM;

/// Multilinear interpolation of `at` over a cell of `D` axes: `2^D` gathers, reduced along
/// the last axis first.
#[inline(always)]
fn interpolate<const D: usize>(
    offsets: &[isize; CORNERS],
    base: usize,
    frac: &[f32],
    at: impl Fn(usize) -> f64,
) -> f64 {
    let mut vals = [0.0f64; CORNERS];
    for c in 0..(1 << D) {
        vals[c] = at((base as isize + offsets[c]) as usize);
    }
    let mut m = 1 << D;
    for k in (0..D).rev() {
        let t = frac[k] as f64;
        m /= 2;
        for j in 0..m {
            vals[j] = vals[2 * j] + t * (vals[2 * j + 1] - vals[2 * j]);
        }
    }
    vals[0]
}

/// [`interpolate`] for a cell of `d` axes.
fn interpolate_dyn(offsets: &[isize; CORNERS], d: usize, base: usize, frac: &[f32], at: impl Fn(usize) -> f64) -> f64 {
    match d {
        1 => interpolate::<1>(offsets, base, frac, at),
        2 => interpolate::<2>(offsets, base, frac, at),
        3 => interpolate::<3>(offsets, base, frac, at),
        4 => interpolate::<4>(offsets, base, frac, at),
        5 => interpolate::<5>(offsets, base, frac, at),
        _ => interpolate::<6>(offsets, base, frac, at),
    }
}

/// The model's rate at `x` for the inputs `u`, `d`: from its control-affine terms when it has
/// them (`terms` is scratch), else from [`Dynamics::rate`].
fn rate<D: Dynamics>(model: &D, time: f64, x: &[f64], u: &[f64], d: &[f64], terms: &mut AffineTerms, out: &mut [f64]) {
    terms.clear();
    if model.affine_at(time, x, terms) {
        for (i, o) in out.iter_mut().enumerate() {
            let gu: f64 = u.iter().enumerate().map(|(j, u)| terms.g[i][j] * u).sum();
            let hd: f64 = d.iter().enumerate().map(|(j, d)| terms.h[i][j] * d).sum();
            *o = terms.f0[i] + gu + hd;
        }
    } else {
        model.rate(x, u, d, out);
    }
}

/// The largest `f32` at or above `x`.
fn f32_up(x: f64) -> f32 {
    let y = x as f32;
    if (y as f64) < x {
        f32::from_bits(if y >= 0.0 { y.to_bits() + 1 } else { y.to_bits() - 1 })
    } else {
        y
    }
}

impl Feet {
    /// Finds the feet of every node for steps of `step` seconds. `c` is the constraint's
    /// value at every node; `disturbance` is the bound's hull (a box), `node_boxes` its
    /// per-node boxes when the bound is state dependent.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn build<D: Dynamics>(
        grid: &Grid,
        model: &D,
        control: &SetShape,
        disturbance: &SetShape,
        node_boxes: Option<&NodeBoxes>,
        c: &[f64],
        settings: &SemiLagrangianSettings,
        step: f64,
        time: f64,
    ) -> Result<Feet> {
        let d = grid.ndim();
        if grid.len() >= OUTSIDE as usize {
            return Err(Error::input(
                "scheme",
                format!("the semi-Lagrangian scheme indexes nodes in 32 bits; this grid has {}", grid.len()),
            ));
        }
        let SetShape::Box { lo: dlo, hi: dhi } = disturbance else {
            return Err(Error::input(
                "disturbance",
                "the semi-Lagrangian scheme takes the disturbance's worst case at the vertices of a box; use a Box \
                 (or a Gaussian process, whose bounds are boxes) or the Lax–Friedrichs scheme",
            ));
        };
        let us = control_samples(control, settings.control_samples);
        let per_control = 1usize << dlo.len();
        let pairs = us.len() * per_control;
        let outside = c.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let n = grid.len();
        let (mut base, mut wrap) = (vec![0u32; n * pairs], vec![0u8; n * pairs]);
        let (mut frac, mut path) = (vec![0.0f32; n * pairs * d], vec![0.0f32; n * pairs]);
        let samples = settings.path_samples.max(1);
        let dims = model.dims();
        let (strides, shape) = (arr(grid.strides()), arr(grid.shape()));
        let chunk = 1024;
        base.par_chunks_mut(chunk * pairs)
            .zip(wrap.par_chunks_mut(chunk * pairs))
            .zip(frac.par_chunks_mut(chunk * pairs * d))
            .zip(path.par_chunks_mut(chunk * pairs))
            .enumerate()
            .for_each(|(ci, (((base, wrap), frac), path))| {
                let mut terms = AffineTerms::new(dims);
                let (mut x, mut y, mut p) = (vec![0.0; d], vec![0.0; d], vec![0.0; d]);
                let (mut k1, mut k2) = (vec![0.0; d], vec![0.0; d]);
                let mut ds = vec![vec![0.0; dlo.len()]; per_control];
                let mut cell = [0.0f32; MAX_DIM];
                for (j, node) in (ci * chunk..((ci + 1) * chunk).min(n)).enumerate() {
                    grid.node(node, &mut x);
                    match node_boxes {
                        Some(b) => {
                            let lo: Vec<f64> = (0..b.dim).map(|j| b.lo[j * b.nodes + node]).collect();
                            let hi: Vec<f64> = (0..b.dim).map(|j| b.hi[j * b.nodes + node]).collect();
                            box_vertices(&lo, &hi, &mut ds);
                        }
                        None => box_vertices(dlo, dhi, &mut ds),
                    }
                    for (a, u) in us.iter().enumerate() {
                        for (b, dist) in ds.iter().enumerate() {
                            let q = j * pairs + a * per_control + b;
                            rate(model, time, &x, u, dist, &mut terms, &mut k1);
                            for k in 0..d {
                                y[k] = x[k] + step * k1[k];
                            }
                            rate(model, time, &y, u, dist, &mut terms, &mut k2);
                            if !k1.iter().chain(&k2).all(|r| r.is_finite()) {
                                path[q] = f32::NAN;
                                continue;
                            }
                            // The path x + σ·step·k1 + σ²·step/2·(k2 − k1), σ ∈ (0, 1]: Heun's
                            // foot at σ = 1, and exact for a constant acceleration.
                            let mut worst = f64::NEG_INFINITY;
                            for s in 1..=samples {
                                let sigma = s as f64 / samples as f64;
                                for k in 0..d {
                                    p[k] = x[k] + sigma * step * k1[k] + 0.5 * sigma * sigma * step * (k2[k] - k1[k]);
                                }
                                let here = match locate(grid, &p, &mut cell[..d]) {
                                    None => outside,
                                    Some((at, w)) => {
                                        let offsets = corner_offsets(d, &strides, &shape, w);
                                        interpolate_dyn(&offsets, d, at as usize, &cell[..d], |i| c[i])
                                    }
                                };
                                worst = worst.max(here);
                                if s == samples {
                                    match locate(grid, &p, &mut frac[q * d..(q + 1) * d]) {
                                        Some((at, w)) => (base[q], wrap[q]) = (at, w),
                                        None => base[q] = OUTSIDE,
                                    }
                                }
                            }
                            path[q] = f32_up(worst);
                        }
                    }
                }
            });
        if let Some(q) = path.iter().position(|f| f.is_nan()) {
            let mut x = vec![0.0; d];
            grid.node(q / pairs, &mut x);
            return Err(Error::numerical(format!(
                "the model's rate is not finite on the step from the node at {x:?} (check the dynamics and scheme.step)"
            )));
        }
        Ok(Feet {
            d,
            pairs,
            per_control,
            base,
            wrap,
            frac,
            path,
            outside,
            strides,
            shape,
            plain: corner_offsets(d, &strides, &shape, 0),
        })
    }

    /// One step: `out = min(max(best, floor), ceiling, cap)` at every node, where `best` is
    /// the controller's best sampled value of the worst disturbance's foot.
    pub(crate) fn step<T: Real>(&self, v: &[T], out: &mut [T], floor: Option<&[T]>, ceiling: Option<&[T]>, cap: T) {
        match self.d {
            1 => self.step_in::<T, 1>(v, out, floor, ceiling, cap),
            2 => self.step_in::<T, 2>(v, out, floor, ceiling, cap),
            3 => self.step_in::<T, 3>(v, out, floor, ceiling, cap),
            4 => self.step_in::<T, 4>(v, out, floor, ceiling, cap),
            5 => self.step_in::<T, 5>(v, out, floor, ceiling, cap),
            _ => self.step_in::<T, 6>(v, out, floor, ceiling, cap),
        }
    }

    fn step_in<T: Real, const D: usize>(
        &self,
        v: &[T],
        out: &mut [T],
        floor: Option<&[T]>,
        ceiling: Option<&[T]>,
        cap: T,
    ) {
        let (pairs, per_control) = (self.pairs, self.per_control);
        let chunk = 1024;
        out.par_chunks_mut(chunk).enumerate().for_each(|(ci, out)| {
            for (j, o) in out.iter_mut().enumerate() {
                let node = ci * chunk + j;
                let mut best = f64::INFINITY;
                for a in 0..pairs / per_control {
                    let mut worst = f64::NEG_INFINITY;
                    for b in 0..per_control {
                        let q = node * pairs + a * per_control + b;
                        let foot = match (self.base[q], self.wrap[q]) {
                            (OUTSIDE, _) => self.outside,
                            (at, 0) => {
                                interpolate::<D>(&self.plain, at as usize, &self.frac[q * D..], |i| v[i].to_f64_lossy())
                            }
                            (at, w) => {
                                let offsets = corner_offsets(D, &self.strides, &self.shape, w);
                                interpolate::<D>(&offsets, at as usize, &self.frac[q * D..], |i| v[i].to_f64_lossy())
                            }
                        };
                        worst = worst.max(foot).max(self.path[q] as f64);
                    }
                    best = best.min(worst);
                }
                let mut x = T::from_f64(best);
                if let Some(f) = floor {
                    x = x.max(f[node]);
                }
                if let Some(c) = ceiling {
                    x = x.min(c[node]);
                }
                *o = x.min(cap);
            }
        });
    }
}

fn arr(s: &[usize]) -> [usize; MAX_DIM] {
    let mut a = [0usize; MAX_DIM];
    a[..s.len()].copy_from_slice(s);
    a
}
