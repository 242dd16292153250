//! The `GaussianProcess` disturbance model: learned, state-dependent bounds per grid node.
//!
//! Each disturbance component with data gets its own GP over chosen state coordinates; its
//! bound at a state is `mean ± confidence·std` (std of a new measurement) inside the data's
//! support — the box spanned by the samples' inputs, padded by `support_margin` length
//! scales — never narrower than `min_width`, and the `prior` bound outside it. Components
//! without data keep the prior bound.
//!
//! A grid is evaluated once per distinct tuple of input coordinates (a GP over altitude on a
//! 101 × 101 grid predicts 101 points), and fitted GPs and grid evaluations are cached for
//! the process, keyed by the data and settings: an update that changes nothing recomputes
//! nothing.

use super::{GaussianProcess, Settings, Table};
use crate::disturbance::{DisturbanceBounds, DisturbanceModel, NodeBoxes};
use crate::error::{Error, Result};
use crate::grid::Grid;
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
    /// Sample values of each missing coordinate (in `axes` order of the `None` entries).
    #[serde(skip)]
    pub missing: Vec<Vec<f64>>,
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
    /// Projected onto a subsystem, a coordinate it lacks is sampled at this many evenly
    /// spaced values over the full grid's extent; the bound is the hull over them.
    #[serde(default = "nine")]
    pub projection_samples: usize,
    #[serde(flatten)]
    pub settings: Settings,
}

fn half() -> f64 {
    0.5
}

fn nine() -> usize {
    9
}

type FitCache = Mutex<HashMap<String, Arc<GaussianProcess>>>;
type GridCache = Mutex<HashMap<String, Arc<(Vec<f64>, Vec<f64>)>>>;

fn fits() -> &'static FitCache {
    static CACHE: OnceLock<FitCache> = OnceLock::new();
    CACHE.get_or_init(Default::default)
}

fn evaluations() -> &'static GridCache {
    static CACHE: OnceLock<GridCache> = OnceLock::new();
    CACHE.get_or_init(Default::default)
}

impl GaussianProcessModel {
    /// The learned components, validated, with their component indices.
    fn learned(&self) -> Result<Vec<(usize, Component)>> {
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
        self.settings.validate()?;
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
                return Err(Error::input(format!("{key}.inputs"), "expected at least one state coordinate"));
            }
        }
        Ok(out)
    }

    /// The fitted GP of a component (cached by file content and settings).
    fn fitted(&self, c: &Component, key: &str) -> Result<Arc<GaussianProcess>> {
        let text = std::fs::read_to_string(&c.data).map_err(|e| Error::io(&c.data, e))?;
        let id = format!("{:?}|{:?}|{}", self.settings, c.inputs, text);
        if let Some(gp) = fits().lock().expect("no panics while holding the cache").get(&id) {
            return Ok(gp.clone());
        }
        let table = Table::parse(&text, &c.data.display().to_string())?;
        let samples = table.samples(&c.inputs, &format!("{key}.inputs"))?;
        let gp = Arc::new(GaussianProcess::fit(&samples, self.settings.clone())?);
        fits().lock().expect("no panics while holding the cache").insert(id, gp.clone());
        Ok(gp)
    }

    fn dim(&self) -> usize {
        self.prior.lo.len()
    }

    /// The bound of component `j` at input `x` from prediction `p`; `support` is the box
    /// of the data's inputs.
    fn bound(&self, j: usize, x: &[f64], support: &[(f64, f64)], p: &super::Prediction) -> (f64, f64) {
        if x.iter().zip(support).any(|(v, (a, b))| v < a || v > b) {
            return (self.prior.lo[j], self.prior.hi[j]);
        }
        let (lo, hi) = p.bounds(self.settings.confidence);
        let widen = 0.5 * (self.min_width - (hi - lo)).max(0.0);
        (lo - widen, hi + widen)
    }
}

#[typetag::serde(name = "GaussianProcess")]
impl DisturbanceModel for GaussianProcessModel {
    fn dim(&self) -> usize {
        self.prior.lo.len()
    }

    fn bounds(&self, grid: &Grid) -> Result<DisturbanceBounds> {
        let learned = self.learned()?;
        if learned.is_empty() {
            // Nothing learned (e.g. a subsystem whose components have no data): the prior.
            let prior = crate::sets::BoxSet { lo: self.prior.lo.clone(), hi: self.prior.hi.clone() };
            return Ok(DisturbanceBounds::Uniform(crate::sets::InputSet::compile(&prior)?));
        }
        let nodes = grid.len();
        let d = self.dim();
        let mut lo: Vec<f64> = self.prior.lo.iter().flat_map(|&l| std::iter::repeat(l).take(nodes)).collect();
        let mut hi: Vec<f64> = self.prior.hi.iter().flat_map(|&h| std::iter::repeat(h).take(nodes)).collect();
        for (i, (j, c)) in learned.iter().enumerate() {
            let key = if self.data.is_some() && i == 0 { "data".to_string() } else { format!("components[{i}]") };
            let slots: Vec<Option<usize>> =
                c.axes.clone().unwrap_or_else(|| c.inputs.iter().map(|&k| Some(k)).collect());
            let on_grid: Vec<usize> = slots.iter().flatten().copied().collect();
            if let Some(&bad) = on_grid.iter().find(|&&k| k >= grid.ndim()) {
                return Err(Error::input(
                    format!("{key}.inputs"),
                    format!("state {bad} is out of range: the grid has {} axes", grid.ndim()),
                ));
            }
            let gp = self.fitted(c, &key)?;
            // The distinct input tuples: the product of the input axes' coordinates.
            let axes: Vec<Vec<f64>> = on_grid.iter().map(|&k| grid.axis_coordinates(k)).collect();
            // Fitted GPs live in the fit cache for the process, so the pointer names the data
            // and settings.
            let id = format!(
                "{:p}|{:?}|{:?}|{:?}|{:?}|{}|{}",
                Arc::as_ptr(&gp),
                c.component,
                axes,
                c.missing,
                self.prior,
                self.min_width,
                self.support_margin
            );
            let cached = evaluations().lock().expect("no panics while holding the cache").get(&id).cloned();
            let table = match cached {
                Some(t) => t,
                None => {
                    // Every GP input tuple: the grid's tuples × the missing coordinates' samples.
                    let count: usize = axes.iter().map(Vec::len).product();
                    let combos: usize = c.missing.iter().map(Vec::len).product();
                    let mut points = Vec::with_capacity(count * combos * slots.len());
                    for t in 0..count {
                        let mut present = vec![0.0; axes.len()];
                        let mut rest = t;
                        for a in (0..axes.len()).rev() {
                            present[a] = axes[a][rest % axes[a].len()];
                            rest /= axes[a].len();
                        }
                        for m in 0..combos {
                            let (mut rest, mut next_present, mut next_missing) = (m, 0, 0);
                            let mut tuple = vec![0.0; slots.len()];
                            for (slot, axis) in slots.iter().enumerate() {
                                if axis.is_some() {
                                    tuple[slot] = present[next_present];
                                    next_present += 1;
                                } else {
                                    let values = &c.missing[next_missing];
                                    tuple[slot] = values[rest % values.len()];
                                    rest /= values.len();
                                    next_missing += 1;
                                }
                            }
                            points.extend(tuple);
                        }
                    }
                    let samples = gp.samples();
                    let support: Vec<(f64, f64)> = (0..samples.dim)
                        .map(|k| {
                            let pad = self.support_margin * gp.hyper.lengths[k];
                            let (a, b) = (0..samples.len())
                                .map(|i| samples.input(i)[k])
                                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
                            (a - pad, b + pad)
                        })
                        .collect();
                    let d = samples.dim;
                    let each: Vec<(f64, f64)> = gp
                        .predict_batch(&points)
                        .iter()
                        .enumerate()
                        .map(|(t, p)| self.bound(*j, &points[t * d..(t + 1) * d], &support, p))
                        .collect();
                    // The worst case over the missing coordinates: the hull of their bounds.
                    let (tl, th): (Vec<f64>, Vec<f64>) = each
                        .chunks(combos)
                        .map(|b| {
                            b.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &(a, z)| (l.min(a), h.max(z)))
                        })
                        .unzip();
                    let t = Arc::new((tl, th));
                    evaluations().lock().expect("no panics while holding the cache").insert(id, t.clone());
                    t
                }
            };
            let mut index = vec![0usize; grid.ndim()];
            for n in 0..nodes {
                grid.unravel(n, &mut index);
                let t = on_grid.iter().zip(&axes).fold(0, |acc, (&k, axis)| acc * axis.len() + index[k]);
                lo[j * nodes + n] = table.0[t];
                hi[j * nodes + n] = table.1[t];
            }
        }
        Ok(DisturbanceBounds::PerNode(NodeBoxes { dim: d, nodes, lo, hi }))
    }

    fn project(
        &self,
        components: &[usize],
        states: &[usize],
        ranges: &[(f64, f64)],
    ) -> Result<Box<dyn DisturbanceModel>> {
        let learned = self.learned()?;
        if self.projection_samples < 2 {
            return Err(Error::input("projection_samples", "expected at least 2 samples per missing coordinate"));
        }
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
                    let n = self.projection_samples;
                    missing.push((0..n).map(|i| lo + (hi - lo) * i as f64 / (n - 1) as f64).collect());
                }
            }
            out.components.push(Component { component: Some(position), axes: Some(axes), missing, ..c });
        }
        Ok(Box::new(out))
    }
}
