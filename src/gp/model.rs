//! The `GaussianProcess` disturbance model: learned, state-dependent bounds at every state
//! of a lattice (a grid's nodes).
//!
//! Each disturbance component with data gets its own GP over chosen state coordinates; its
//! bound at a state is `mean ± confidence·std` (std of a new measurement) inside the data's
//! support, never narrower than `min_width`, and the `prior` bound outside it. The support
//! is either the box spanned by the samples' inputs, padded by `support_margin` length
//! scales (`support = "box"`, the default), or the points within `support_margin` length
//! scales (scaled Euclidean distance) of some sample (`support = "neighbourhood"`: for data
//! along a path through a space of several inputs, whose box is mostly unvisited, where the
//! GP's band reverts to its prior `±confidence·σ_f`). Components without data keep the
//! prior bound.
//!
//! A grid is evaluated once per distinct tuple of input coordinates (a GP over altitude on a
//! 101 × 101 grid predicts 101 points), and fitted GPs and grid evaluations are cached for
//! the process, keyed by the data and settings: an update that changes nothing recomputes
//! nothing.

use super::{GaussianProcess, Settings, Table};
use crate::error::{Error, Result};
use crate::model::disturbance::{Bound, DisturbanceModel};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::{Arc, Mutex, OnceLock};

/// One learned component.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Component {
    /// Which disturbance component (default: the position in `components`).
    #[serde(default)]
    pub component: Option<usize>,
    /// CSV: the model's state columns, then `d` (optionally `d_var`).
    pub data: PathBuf,
    /// The state coordinates the GP reads (columns of the data file).
    pub inputs: Vec<usize>,
    /// The grid axes holding those coordinates (set when projected onto a subsystem,
    /// whose grid has only its own states; otherwise the same as `inputs`). `None` entries
    /// are coordinates the subsystem lacks: the bound is the worst case over `missing`.
    #[serde(skip)]
    pub axes: Option<Vec<Option<usize>>>,
    /// The range `(lo, hi)` of each missing coordinate (in `axes` order of the `None` entries).
    #[serde(skip)]
    pub missing: Vec<(f64, f64)>,
    /// A GP fitted already (online learning): used instead of fitting `data`.
    #[serde(skip)]
    pub fitted: Option<Fitted>,
}

/// A GP handed to a [`Component`] in memory; two are equal when they are the same fit.
#[derive(Debug, Clone)]
pub struct Fitted(pub Arc<GaussianProcess>);

impl PartialEq for Fitted {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.0, &other.0)
    }
}

impl Component {
    /// A component learned online: `gp` over the state coordinates `inputs`.
    pub fn fitted(component: usize, inputs: Vec<usize>, gp: Arc<GaussianProcess>) -> Self {
        Component {
            component: Some(component),
            data: PathBuf::new(),
            inputs,
            axes: None,
            missing: Vec::new(),
            fitted: Some(Fitted(gp)),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Prior {
    pub lo: Vec<f64>,
    pub hi: Vec<f64>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GaussianProcessModel {
    /// The bound without data (and its dimension).
    pub prior: Prior,
    /// Shorthand for one component: `data` and `inputs` of component 0.
    #[serde(default)]
    pub data: Option<PathBuf>,
    #[serde(default)]
    pub inputs: Option<Vec<usize>>,
    #[serde(default)]
    pub components: Vec<Component>,
    /// The learned interval is widened to at least this (about its centre).
    #[serde(default)]
    pub min_width: f64,
    /// The data's support is the box of their inputs padded by this many length scales
    /// (near the edge of the data the GP's own band widens).
    #[serde(default = "half")]
    pub support_margin: f64,
    /// The shape of the data's support: their input box, padded, or the union of the
    /// samples' neighbourhoods (see the module's documentation).
    #[serde(default)]
    pub support: Support,
    /// Projected onto a subsystem, a coordinate it lacks is sampled over the full grid's
    /// extent at this many points per fitted length scale; the bound is the hull over the
    /// cells between samples, each widened by how far the GP can move inside one, so no
    /// feature between samples is missed (see `projected_table`). With `m` missing
    /// coordinates the std widens by about `σ_f·sqrt(m) / (2·resolution)`.
    #[serde(default = "thirty_two")]
    pub projection_resolution: f64,
    #[serde(flatten)]
    pub settings: Settings,
}

/// Where the learned bound applies (outside: the prior).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Support {
    /// The box of the samples' inputs, padded by `support_margin` length scales per axis.
    #[default]
    Box,
    /// The points within `support_margin` length scales (scaled distance
    /// `sqrt(Σ_k ((x_k − s_k)/ℓ_k)²)`) of some sample `s`.
    Neighbourhood,
}

fn half() -> f64 {
    0.5
}

fn thirty_two() -> f64 {
    32.0
}

/// The most GP evaluations one projected component may cost (each `O(n²)`, or `O(n + 48³)`
/// with many samples): past it the lattice coarsens, and the cell widening grows with it,
/// so the bound stays conservative, only looser.
const MAX_PROJECTION_POINTS: usize = 1 << 18;
/// Samples per missing coordinate at least (cheap, and it keeps the widening small when the
/// length scale is long).
const MIN_PROJECTION_SAMPLES: usize = 65;
/// Up to this many samples the std at a lattice point is exact (`O(n²)`); beyond, it is
/// bounded from above by conditioning on the nearest [`VARIANCE_NEIGHBOURS`] only.
const EXACT_VARIANCE_SAMPLES: usize = 400;
/// Samples the variance bound conditions on (see [`GaussianProcess::variance_bound`]).
const VARIANCE_NEIGHBOURS: usize = 48;

type FitCache = Mutex<HashMap<String, Arc<GaussianProcess>>>;
type GridCache = Mutex<HashMap<String, Arc<(Vec<f64>, Vec<f64>)>>>;

fn fits() -> &'static FitCache {
    static CACHE: OnceLock<FitCache> = OnceLock::new();
    CACHE.get_or_init(Default::default)
}

/// A cache's lock. Its entries are whole `Arc`s inserted in one call, so a panic elsewhere
/// while it was held cannot have left one half-written: a poisoned lock is still good.
fn lock<T>(cache: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    cache.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

fn evaluations() -> &'static GridCache {
    static CACHE: OnceLock<GridCache> = OnceLock::new();
    CACHE.get_or_init(Default::default)
}

impl GaussianProcessModel {
    /// Checks the prior, the support, the widths, the projection and the fit settings (not
    /// the components' data): every error names its key.
    pub fn check(&self) -> Result<()> {
        crate::error::check::len("prior.hi", self.prior.hi.len(), self.prior.lo.len(), "as many as `prior.lo`")?;
        for (j, (l, h)) in self.prior.lo.iter().zip(&self.prior.hi).enumerate() {
            if !(l.is_finite() && h.is_finite() && l <= h) {
                return Err(Error::input(format!("prior.lo[{j}]"), "expected finite bounds with lo <= hi"));
            }
        }
        if !(self.support_margin.is_finite() && self.support_margin >= 0.0) {
            return Err(Error::input("support_margin", "expected a finite number of length scales >= 0"));
        }
        if !(self.min_width.is_finite() && self.min_width >= 0.0) {
            return Err(Error::input("min_width", "expected a finite width >= 0"));
        }
        if !(self.projection_resolution.is_finite() && self.projection_resolution >= 1.0) {
            return Err(Error::input(
                "projection_resolution",
                format!("expected at least 1 sample per length scale, got {}", self.projection_resolution),
            ));
        }
        self.settings.validate()
    }

    /// The learned components, validated, with their component indices.
    fn learned(&self) -> Result<Vec<(usize, Component)>> {
        self.check()?;
        let mut out: Vec<(usize, Component)> = Vec::new();
        match (&self.data, &self.inputs) {
            (Some(data), Some(inputs)) => out.push((
                0,
                Component {
                    component: Some(0),
                    data: data.clone(),
                    inputs: inputs.clone(),
                    axes: None,
                    missing: Vec::new(),
                    fitted: None,
                },
            )),
            (None, None) => {}
            _ => return Err(Error::input("data", "give `data` and `inputs` together (or use `components`)")),
        }
        for (i, c) in self.components.iter().enumerate() {
            out.push((c.component.unwrap_or(i), c.clone()));
        }
        for (i, (j, c)) in out.iter().enumerate() {
            let key = if self.data.is_some() && i == 0 { "data".to_string() } else { format!("components[{i}]") };
            if *j >= self.dim() {
                return Err(Error::input(key, format!("component {j} is out of range: the prior has {}", self.dim())));
            }
            if out[..i].iter().any(|(k, _)| k == j) {
                return Err(Error::input(key, format!("component {j} is learned twice")));
            }
            if c.inputs.is_empty() {
                return Err(Error::input(self.field_key(i, "inputs"), "expected at least one state coordinate"));
            }
        }
        Ok(out)
    }

    /// The fitted GP of a component (cached by file content and settings).
    /// The config key of `field` of learned component `i`: `inputs` in the single-component
    /// form (`data` and `inputs` at the top), `components[i].inputs` otherwise.
    fn field_key(&self, i: usize, field: &str) -> String {
        if self.data.is_some() && i == 0 {
            field.to_string()
        } else {
            format!("components[{i}].{field}")
        }
    }

    fn fitted(&self, c: &Component, inputs_key: &str) -> Result<Arc<GaussianProcess>> {
        if let Some(Fitted(gp)) = &c.fitted {
            return Ok(gp.clone());
        }
        let text = std::fs::read_to_string(&c.data).map_err(|e| Error::io(&c.data, e))?;
        let id = format!("{:?}|{:?}|{}", self.settings, c.inputs, text);
        if let Some(gp) = lock(fits()).get(&id) {
            return Ok(gp.clone());
        }
        let table = Table::parse(&text, &c.data.display().to_string())?;
        let samples = table.samples(&c.inputs, inputs_key)?;
        let gp = Arc::new(GaussianProcess::fit(&samples, self.settings.clone())?);
        lock(fits()).insert(id, gp.clone());
        Ok(gp)
    }

    fn dim(&self) -> usize {
        self.prior.lo.len()
    }

    /// Whether input `x` lies in `gp`'s support (`padded` is the padded box of its data).
    fn supports(&self, gp: &GaussianProcess, padded: &[(f64, f64)], x: &[f64]) -> bool {
        match self.support {
            Support::Box => x.iter().zip(padded).all(|(v, (a, b))| v >= a && v <= b),
            Support::Neighbourhood => {
                let samples = gp.samples();
                let lengths = &gp.hyper.lengths;
                let r2 = self.support_margin * self.support_margin;
                (0..samples.len()).any(|i| {
                    let s = samples.input(i);
                    x.iter().zip(s).zip(lengths).map(|((v, c), l)| ((v - c) / l).powi(2)).sum::<f64>() <= r2
                })
            }
        }
    }

    /// The bound of component `j` at a point of the support (`inside`) or not, from
    /// prediction `p` there.
    fn bound(&self, j: usize, inside: bool, p: &super::Prediction) -> (f64, f64) {
        if !inside {
            return (self.prior.lo[j], self.prior.hi[j]);
        }
        let (lo, hi) = p.bounds(self.settings.confidence);
        let widen = 0.5 * (self.min_width - (hi - lo)).max(0.0);
        (lo - widen, hi + widen)
    }
}

/// Per distinct input tuple of a grid: the learned bound of one component (lower, upper).
type BoundTable = (Vec<f64>, Vec<f64>);

/// Every tuple of one coordinate list per axis, the last axis fastest (C order).
fn tuples(axes: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let count: usize = axes.iter().map(Vec::len).product();
    (0..count)
        .map(|t| {
            let mut rest = t;
            let mut tuple = vec![0.0; axes.len()];
            for a in (0..axes.len()).rev() {
                tuple[a] = axes[a][rest % axes[a].len()];
                rest /= axes[a].len();
            }
            tuple
        })
        .collect()
}

impl GaussianProcessModel {
    /// The box of the data's inputs, padded by `support_margin` length scales.
    fn support(&self, gp: &GaussianProcess) -> Vec<(f64, f64)> {
        let samples = gp.samples();
        (0..samples.dim)
            .map(|k| {
                let pad = self.support_margin * gp.hyper.lengths[k];
                let (a, b) = (0..samples.len())
                    .map(|i| samples.input(i)[k])
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
                (a - pad, b + pad)
            })
            .collect()
    }

    /// The bound of component `j` at every distinct tuple of the grid coordinates `axes`
    /// (every GP input is on the grid: `slots` are all `Some`).
    fn node_table(&self, j: usize, gp: &GaussianProcess, slots: &[Option<usize>], axes: &[Vec<f64>]) -> BoundTable {
        debug_assert!(slots.iter().all(Option::is_some));
        let points: Vec<f64> = tuples(axes).concat();
        let support = self.support(gp);
        let d = slots.len();
        gp.predict_batch(&points)
            .iter()
            .enumerate()
            .map(|(t, p)| {
                let x = &points[t * d..(t + 1) * d];
                self.bound(j, self.supports(gp, &support, x), p)
            })
            .unzip()
    }

    /// The bound of component `j` at every distinct tuple of the grid coordinates `axes`,
    /// as the worst case over the `missing` coordinates' ranges.
    ///
    /// Each missing coordinate is sampled on a lattice of spacing `h_k ≤ ℓ_k /
    /// projection_resolution` (both ends included). Every point of a lattice cell lies within
    /// scaled distance `r = sqrt(Σ_k (h_k/2ℓ_k)²)` of a corner, so the cell's std is at most
    /// its corners' largest plus `ρ(r)` ([`GaussianProcess::modulus`]); its mean is within
    /// `min(‖μ‖ρ(r), Σ_k M_k h_k²/8)` of its corners' range (the second: the error of
    /// multilinear interpolation for `|∂²μ/∂x_k²| ≤ M_k`). The hull of the cells' bounds
    /// therefore holds `mean ± confidence·std` over the whole range: conservative by
    /// construction, not up to sampling. The std at a corner is itself bounded from above
    /// ([`GaussianProcess::variance_bound`]). Cells that miss the data's support add nothing
    /// learned; if any part of the range lies outside the support, the prior joins the hull.
    fn projected_table(
        &self,
        j: usize,
        gp: &GaussianProcess,
        slots: &[Option<usize>],
        axes: &[Vec<f64>],
        missing: &[(f64, f64)],
    ) -> BoundTable {
        let missing_slots: Vec<usize> = (0..slots.len()).filter(|&s| slots[s].is_none()).collect();
        let m = missing_slots.len();
        let present = tuples(axes);
        // Lattice counts: the resolution asked for, coarsened evenly to the point budget (each
        // clamped first, so a tiny fitted length scale cannot overflow the product).
        let budget = (MAX_PROJECTION_POINTS / present.len().max(1)).max(1usize << m);
        let mut counts: Vec<usize> = missing_slots
            .iter()
            .zip(missing)
            .map(|(&s, &(lo, hi))| {
                let wanted = ((hi - lo) * self.projection_resolution / gp.hyper.lengths[s]).ceil();
                let wanted = if wanted.is_finite() { wanted.min(budget as f64) as usize + 1 } else { budget };
                MIN_PROJECTION_SAMPLES.max(wanted).min(budget.max(2))
            })
            .collect();
        let product = |c: &[usize]| c.iter().fold(1usize, |p, &n| p.saturating_mul(n));
        while product(&counts) > budget {
            let Some(widest) = (0..m).max_by_key(|&k| counts[k]) else { break };
            counts[widest] = 2.max(counts[widest] * 3 / 4);
        }
        let lattice: Vec<Vec<f64>> = counts
            .iter()
            .zip(missing)
            .map(|(&n, &(lo, hi))| (0..n).map(|i| lo + (hi - lo) * i as f64 / (n - 1) as f64).collect())
            .collect();
        let spacing: Vec<f64> = missing.iter().zip(&counts).map(|(&(lo, hi), &n)| (hi - lo) / (n - 1) as f64).collect();
        let half_diagonal = missing_slots
            .iter()
            .zip(&spacing)
            .map(|(&s, h)| (h / (2.0 * gp.hyper.lengths[s])).powi(2))
            .sum::<f64>()
            .sqrt();
        let std_slack = gp.modulus(half_diagonal);
        let curved: f64 = missing_slots.iter().zip(&spacing).map(|(&s, h)| gp.mean_curvature(s) * h * h / 8.0).sum();
        let mean_slack = curved.min(gp.mean_norm() * std_slack);
        let support = self.support(gp);
        let inside = |slot: usize, v: f64| v >= support[slot].0 && v <= support[slot].1;
        let neighbourhoods = (self.support == Support::Neighbourhood)
            .then(|| Neighbourhoods::new(gp, slots, &lattice, self.support_margin));
        let corners = tuples(&lattice);
        let strides: Vec<usize> = (0..m).map(|k| counts[k + 1..].iter().product()).collect();
        let confidence = self.settings.confidence;
        let half_width = 0.5 * self.min_width;
        let prior = (self.prior.lo[j], self.prior.hi[j]);
        present
            .par_iter()
            .map(|tuple| {
                // Present coordinates from the tuple, missing ones from the corner, in slot order.
                let point = |corner: &[f64]| -> Vec<f64> {
                    let (mut p, mut q) = (0, 0);
                    slots
                        .iter()
                        .map(|s| {
                            let (from, at) = if s.is_some() { (tuple.as_slice(), &mut p) } else { (corner, &mut q) };
                            *at += 1;
                            from[*at - 1]
                        })
                        .collect()
                };
                // Per sample, the present coordinates' part of the scaled squared distance.
                let near = neighbourhoods.as_ref().map(|n| n.present(tuple));
                // A present coordinate outside the support: the prior, whatever is missing.
                let present_slots = slots.iter().enumerate().filter(|(_, s)| s.is_some()).map(|(k, _)| k);
                let outside = match (&neighbourhoods, &near) {
                    (Some(n), Some(near)) => near.iter().all(|&d| d > n.r2),
                    _ => !present_slots.zip(tuple.iter()).all(|(slot, &v)| inside(slot, v)),
                };
                if outside {
                    return prior;
                }
                let range_inside = match &neighbourhoods {
                    None => missing_slots.iter().zip(missing).all(|(&s, &(lo, hi))| inside(s, lo) && inside(s, hi)),
                    // Until a cell is found not to lie in one sample's neighbourhood.
                    Some(_) => true,
                };
                let mut uncovered = false;
                // The first corner of every cell that meets the support.
                let cells: usize = counts.iter().map(|n| n - 1).product();
                let mut index = vec![0usize; m];
                let mut meeting = Vec::new();
                for cell in 0..cells {
                    let (mut first, mut rest, mut meets) = (0, cell, true);
                    for k in (0..m).rev() {
                        let i = rest % (counts[k] - 1);
                        rest /= counts[k] - 1;
                        first += i * strides[k];
                        index[k] = i;
                        let (a, b) = (lattice[k][i], lattice[k][i + 1]);
                        let (sa, sb) = support[missing_slots[k]];
                        meets &= b >= sa && a <= sb;
                    }
                    if let (Some(n), Some(near)) = (&neighbourhoods, &near) {
                        let (touches, covered) = n.cell(near, &index);
                        meets = touches;
                        uncovered |= !covered;
                    }
                    if meets {
                        meeting.push(first);
                    }
                }
                let corner_of = |first: usize, corner: usize| {
                    first + (0..m).filter(|k| corner >> k & 1 == 1).map(|k| strides[k]).sum::<usize>()
                };
                // The GP at the corners of those cells only (a neighbourhood support is a thin
                // tube around the data: most corners are never needed).
                let mut needed = vec![false; corners.len()];
                for &first in &meeting {
                    (0..1usize << m).for_each(|corner| needed[corner_of(first, corner)] = true);
                }
                let values: Vec<(f64, f64)> = corners
                    .iter()
                    .zip(&needed)
                    .map(|(corner, &need)| {
                        if !need {
                            return (f64::NAN, f64::NAN);
                        }
                        let x = point(corner);
                        if gp.samples().len() <= EXACT_VARIANCE_SAMPLES {
                            let p = gp.predict(&x);
                            (p.mean, p.std)
                        } else {
                            (gp.mean(&x), gp.variance_bound(&x, VARIANCE_NEIGHBOURS).sqrt())
                        }
                    })
                    .collect();
                let (mut lo, mut hi) = if range_inside { (f64::INFINITY, f64::NEG_INFINITY) } else { prior };
                for &first in &meeting {
                    let (mut mean_lo, mut mean_hi, mut std) = (f64::INFINITY, f64::NEG_INFINITY, 0.0f64);
                    for corner in 0..1usize << m {
                        let (mu, sd) = values[corner_of(first, corner)];
                        mean_lo = mean_lo.min(mu);
                        mean_hi = mean_hi.max(mu);
                        std = std.max(sd);
                    }
                    let spread = (confidence * (std + std_slack)).max(half_width);
                    lo = lo.min(mean_lo - mean_slack - spread);
                    hi = hi.max(mean_hi + mean_slack + spread);
                }
                // Part of the range outside every neighbourhood (or none of it inside): the
                // prior joins the hull.
                if uncovered || lo > hi {
                    lo = lo.min(prior.0);
                    hi = hi.max(prior.1);
                }
                (lo, hi)
            })
            .unzip()
    }
}

/// The samples' neighbourhoods (scaled radius `sqrt(r2)`) against the cells of a
/// projection lattice over the missing coordinates.
struct Neighbourhoods {
    r2: f64,
    /// Per present slot (in slot order): its sample coordinates scaled by `1/ℓ`, and `1/ℓ`.
    present: Vec<(Vec<f64>, f64)>,
    /// Per missing coordinate and lattice interval `i`: each sample's least and greatest
    /// scaled squared distance to `[a_i, a_{i+1}]` (`[i * n + s]`).
    near: Vec<Vec<f64>>,
    far: Vec<Vec<f64>>,
    samples: usize,
}

impl Neighbourhoods {
    fn new(gp: &GaussianProcess, slots: &[Option<usize>], lattice: &[Vec<f64>], margin: f64) -> Self {
        let samples = gp.samples();
        let n = samples.len();
        let lengths = &gp.hyper.lengths;
        let column = |k: usize| (0..n).map(move |s| samples.input(s)[k]);
        let present = (0..slots.len())
            .filter(|&k| slots[k].is_some())
            .map(|k| (column(k).map(|v| v / lengths[k]).collect(), 1.0 / lengths[k]))
            .collect();
        let (mut near, mut far) = (Vec::new(), Vec::new());
        for (k, axis) in (0..slots.len()).filter(|&k| slots[k].is_none()).zip(lattice) {
            let (mut lo, mut hi) = (Vec::new(), Vec::new());
            for w in axis.windows(2) {
                for c in column(k) {
                    let gap = (w[0] - c).max(c - w[1]).max(0.0) / lengths[k];
                    let reach = (c - w[0]).abs().max((w[1] - c).abs()) / lengths[k];
                    lo.push(gap * gap);
                    hi.push(reach * reach);
                }
            }
            near.push(lo);
            far.push(hi);
        }
        Neighbourhoods { r2: margin * margin, present, near, far, samples: n }
    }

    /// Per sample, the scaled squared distance over the present coordinates `tuple`.
    fn present(&self, tuple: &[f64]) -> Vec<f64> {
        let mut d = vec![0.0; self.samples];
        for ((scaled, inverse), &v) in self.present.iter().zip(tuple) {
            let x = v * inverse;
            for (d, c) in d.iter_mut().zip(scaled) {
                *d += (x - c).powi(2);
            }
        }
        d
    }

    /// Whether the cell with lattice intervals `index` meets some sample's neighbourhood,
    /// and whether it lies wholly inside one.
    fn cell(&self, present: &[f64], index: &[usize]) -> (bool, bool) {
        let (mut meets, mut covered) = (false, false);
        for (s, &p) in present.iter().enumerate() {
            if p > self.r2 {
                continue;
            }
            let mut near = p;
            let mut far = p;
            for (k, &i) in index.iter().enumerate() {
                near += self.near[k][i * self.samples + s];
                far += self.far[k][i * self.samples + s];
            }
            meets |= near <= self.r2;
            covered |= far <= self.r2;
            if covered {
                break;
            }
        }
        (meets, covered)
    }
}

#[typetag::serde(name = "GaussianProcess")]
impl DisturbanceModel for GaussianProcessModel {
    fn dim(&self) -> usize {
        self.prior.lo.len()
    }

    fn bounds(&self, lattice: &[Vec<f64>]) -> Result<Bound> {
        let learned = self.learned()?;
        if learned.is_empty() {
            // Nothing learned (e.g. a subsystem whose components have no data): the prior.
            let prior = crate::model::sets::BoxSet { lo: self.prior.lo.clone(), hi: self.prior.hi.clone() };
            return Ok(Bound::Uniform(crate::model::sets::InputSet::compile(&prior)?));
        }
        let nodes: usize = lattice.iter().map(Vec::len).product();
        let d = self.dim();
        let mut lo: Vec<f64> = self.prior.lo.iter().flat_map(|&l| std::iter::repeat(l).take(nodes)).collect();
        let mut hi: Vec<f64> = self.prior.hi.iter().flat_map(|&h| std::iter::repeat(h).take(nodes)).collect();
        for (i, (j, c)) in learned.iter().enumerate() {
            let inputs_key = self.field_key(i, "inputs");
            let slots: Vec<Option<usize>> =
                c.axes.clone().unwrap_or_else(|| c.inputs.iter().map(|&k| Some(k)).collect());
            let on_grid: Vec<usize> = slots.iter().flatten().copied().collect();
            if let Some(&bad) = on_grid.iter().find(|&&k| k >= lattice.len()) {
                return Err(Error::input(
                    inputs_key,
                    format!("state {bad} is out of range: the grid has {} axes", lattice.len()),
                ));
            }
            let gp = self.fitted(c, &inputs_key)?;
            // The distinct input tuples: the product of the input axes' coordinates.
            let axes: Vec<Vec<f64>> = on_grid.iter().map(|&k| lattice[k].clone()).collect();
            // Fitted GPs live in the fit cache for the process, so the pointer names the data
            // and settings.
            let id = format!(
                "{:p}|{:?}|{:?}|{:?}|{:?}|{}|{}|{:?}|{}",
                Arc::as_ptr(&gp),
                c.component,
                axes,
                c.missing,
                self.prior,
                self.min_width,
                self.support_margin,
                self.support,
                self.projection_resolution
            );
            // In-memory fits are not cached: their address may be reused once dropped.
            let cacheable = c.fitted.is_none();
            let cached = if cacheable { lock(evaluations()).get(&id).cloned() } else { None };
            let table = match cached {
                Some(t) => t,
                None => {
                    let t = Arc::new(if c.missing.is_empty() {
                        self.node_table(*j, &gp, &slots, &axes)
                    } else {
                        self.projected_table(*j, &gp, &slots, &axes, &c.missing)
                    });
                    if cacheable {
                        lock(evaluations()).insert(id, t.clone());
                    }
                    t
                }
            };
            let mut index = vec![0usize; lattice.len()];
            for n in 0..nodes {
                let mut rest = n;
                for k in (0..lattice.len()).rev() {
                    index[k] = rest % lattice[k].len();
                    rest /= lattice[k].len();
                }
                let t = on_grid.iter().zip(&axes).fold(0, |acc, (&k, axis)| acc * axis.len() + index[k]);
                lo[j * nodes + n] = table.0[t];
                hi[j * nodes + n] = table.1[t];
            }
        }
        Ok(Bound::Boxes { dim: d, lo, hi })
    }

    fn project(
        &self,
        components: &[usize],
        states: &[usize],
        ranges: &[(f64, f64)],
    ) -> Result<Box<dyn DisturbanceModel>> {
        let learned = self.learned()?;
        let mut out = GaussianProcessModel {
            prior: Prior {
                lo: components.iter().map(|&j| self.prior.lo[j]).collect(),
                hi: components.iter().map(|&j| self.prior.hi[j]).collect(),
            },
            data: None,
            inputs: None,
            components: Vec::new(),
            ..self.clone()
        };
        for (j, c) in learned {
            let Some(position) = components.iter().position(|&k| k == j) else { continue };
            // Subsystem grids hold the subsystem's states only; the data file keeps the full
            // model's columns, so the GP reads the same columns from other axes, and the
            // coordinates the subsystem lacks are sampled over the full grid's extent.
            let axes: Vec<Option<usize>> = c.inputs.iter().map(|k| states.iter().position(|s| s == k)).collect();
            let mut missing = Vec::new();
            for (&k, axis) in c.inputs.iter().zip(&axes) {
                if axis.is_none() {
                    let &(lo, hi) = ranges.get(k).ok_or_else(|| {
                        Error::input(
                            "inputs",
                            format!("state {k} is out of range: the model has {} states", ranges.len()),
                        )
                    })?;
                    missing.push((lo, hi));
                }
            }
            out.components.push(Component { component: Some(position), axes: Some(axes), missing, ..c });
        }
        Ok(Box::new(out))
    }
}
