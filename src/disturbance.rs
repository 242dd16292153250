//! Disturbance models: what bounds `d ∈ D(x)` the solver assumes at each state.

use crate::error::Result;
use crate::grid::Grid;
use crate::sets::{BoxSet, InputSet, SetShape};
use serde::{Deserialize, Serialize};
use std::fmt::Debug;

/// A disturbance bound, possibly state dependent (learned models come later).
#[typetag::serde(tag = "type")]
pub trait DisturbanceModel: Debug + Send + Sync {
    fn dim(&self) -> usize;
    /// The bound on `grid` (keys in errors are relative to the model's table).
    fn bounds(&self, grid: &Grid) -> Result<DisturbanceBounds>;
    /// The model of the `components` seen by a subsystem with `states` (a state-dependent
    /// bound takes the worst case over the coordinates the subsystem does not have, which
    /// range over `ranges`: `(lo, hi)` of every state of the full model).
    fn project(
        &self,
        components: &[usize],
        states: &[usize],
        ranges: &[(f64, f64)],
    ) -> Result<Box<dyn DisturbanceModel>>;
}

/// The disturbance set the kernels see.
#[derive(Debug, Clone, PartialEq)]
pub enum DisturbanceBounds {
    /// The same set at every state.
    Uniform(SetShape),
    /// A box at every node of the problem's grid (learned, state-dependent bounds).
    PerNode(NodeBoxes),
}

/// Boxes `lo ≤ d ≤ hi` per grid node, component-major: component `j` at node `n` is
/// `lo[j * nodes + n]` (nodes in C order), so a row of nodes is a contiguous slice.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeBoxes {
    pub dim: usize,
    pub nodes: usize,
    pub lo: Vec<f64>,
    pub hi: Vec<f64>,
}

impl NodeBoxes {
    /// Component `j` of the lower and upper bounds over `len` nodes from `start`.
    #[inline]
    pub fn rows(&self, j: usize, start: usize, len: usize) -> (&[f64], &[f64]) {
        let at = j * self.nodes + start;
        (&self.lo[at..at + len], &self.hi[at..at + len])
    }

    /// The box at node `n`.
    pub fn at(&self, n: usize) -> SetShape {
        SetShape::Box {
            lo: (0..self.dim).map(|j| self.lo[j * self.nodes + n]).collect(),
            hi: (0..self.dim).map(|j| self.hi[j * self.nodes + n]).collect(),
        }
    }

    /// Writes the box at node `n` into `set`, reusing its storage when it is already a box
    /// of this dimension (the per-node paths call this for every node).
    pub fn write_at(&self, n: usize, set: &mut SetShape) {
        match set {
            SetShape::Box { lo, hi } if lo.len() == self.dim && hi.len() == self.dim => {
                for j in 0..self.dim {
                    lo[j] = self.lo[j * self.nodes + n];
                    hi[j] = self.hi[j * self.nodes + n];
                }
            }
            _ => *set = self.at(n),
        }
    }

    /// The smallest box holding the boxes of `nodes`.
    pub fn hull(&self, nodes: impl Iterator<Item = usize> + Clone) -> SetShape {
        SetShape::Box {
            lo: (0..self.dim)
                .map(|j| nodes.clone().map(|n| self.lo[j * self.nodes + n]).fold(f64::INFINITY, f64::min))
                .collect(),
            hi: (0..self.dim)
                .map(|j| nodes.clone().map(|n| self.hi[j * self.nodes + n]).fold(f64::NEG_INFINITY, f64::max))
                .collect(),
        }
    }
}

impl DisturbanceBounds {
    /// No disturbance at all (a model without disturbance inputs).
    pub fn none() -> Self {
        DisturbanceBounds::Uniform(SetShape::Box { lo: vec![], hi: vec![] })
    }

    pub fn dim(&self) -> usize {
        match self {
            DisturbanceBounds::Uniform(s) => s.dim(),
            DisturbanceBounds::PerNode(b) => b.dim,
        }
    }

    /// A set holding the bound at every node (the bound itself when uniform).
    pub fn hull(&self) -> SetShape {
        match self {
            DisturbanceBounds::Uniform(s) => s.clone(),
            DisturbanceBounds::PerNode(b) => b.hull(0..b.nodes),
        }
    }

    /// The bound at a point of `grid`: per-node bounds take the hull over the corners of
    /// the cell holding `x` (conservative between nodes).
    pub fn at_point(&self, grid: &Grid, x: &[f64]) -> SetShape {
        match self {
            DisturbanceBounds::Uniform(s) => s.clone(),
            DisturbanceBounds::PerNode(b) => b.hull(grid.cell_corners(x).into_iter()),
        }
    }
}

/// A constant box `lo ≤ d ≤ hi`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxDisturbance {
    pub lo: Vec<f64>,
    pub hi: Vec<f64>,
}

#[typetag::serde(name = "Box")]
impl DisturbanceModel for BoxDisturbance {
    fn dim(&self) -> usize {
        self.lo.len()
    }
    fn project(
        &self,
        components: &[usize],
        _states: &[usize],
        _ranges: &[(f64, f64)],
    ) -> Result<Box<dyn DisturbanceModel>> {
        crate::error::check::len("hi", self.hi.len(), self.lo.len(), "as many as `lo`")?;
        Ok(Box::new(BoxDisturbance {
            lo: components.iter().map(|&j| self.lo[j]).collect(),
            hi: components.iter().map(|&j| self.hi[j]).collect(),
        }))
    }
    fn bounds(&self, _grid: &Grid) -> Result<DisturbanceBounds> {
        let set = BoxSet { lo: self.lo.clone(), hi: self.hi.clone() }.compile()?;
        Ok(DisturbanceBounds::Uniform(set))
    }
}
