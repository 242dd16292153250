//! Per-node fields over a grid: the disturbance boxes the kernels read at each node, and
//! a disturbance model's bound put on a grid.

use crate::error::{Error, Result};
use crate::model::disturbance::{Bound, DisturbanceModel};
use crate::model::sets::SetShape;
use crate::numerics::grid::Grid;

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
    /// `model`'s bound at every node of `grid` (errors keyed as the model's).
    pub fn of(model: &dyn DisturbanceModel, grid: &Grid) -> Result<Self> {
        let axes: Vec<Vec<f64>> = (0..grid.ndim()).map(|k| grid.axis_coordinates(k)).collect();
        Ok(match model.bounds(&axes)? {
            Bound::Uniform(set) => DisturbanceBounds::Uniform(set),
            Bound::Boxes { dim, lo, hi } => {
                if lo.len() != dim * grid.len() || hi.len() != lo.len() {
                    return Err(Error::input(
                        "",
                        format!("the model gave {} bounds for {dim} components at {} nodes", lo.len(), grid.len()),
                    ));
                }
                DisturbanceBounds::PerNode(NodeBoxes { dim, nodes: grid.len(), lo, hi })
            }
        })
    }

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

    /// The bound's extremes over the grid, per component, for messages: `d0 in [lo, hi]`.
    pub fn extremes(&self) -> String {
        let hull = self.hull();
        let dim = hull.dim();
        if dim == 0 {
            return "no disturbance".to_string();
        }
        let range = |j: usize| {
            let mut e = vec![0.0; dim];
            e[j] = 1.0;
            let hi = hull.support_value(&e);
            e[j] = -1.0;
            (-hull.support_value(&e), hi)
        };
        (0..dim)
            .map(|j| {
                let (lo, hi) = range(j);
                let name = if dim == 1 { "d".to_string() } else { format!("d{j}") };
                format!("{name} in [{lo:.3}, {hi:.3}]")
            })
            .collect::<Vec<_>>()
            .join(", ")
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
