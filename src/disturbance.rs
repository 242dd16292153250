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
    /// bound takes the worst case over the coordinates the subsystem does not have).
    fn project(&self, components: &[usize], states: &[usize]) -> Result<Box<dyn DisturbanceModel>>;
}

/// The disturbance set the kernels see.
#[derive(Debug, Clone, PartialEq)]
pub enum DisturbanceBounds {
    /// The same set at every state.
    Uniform(SetShape),
}

impl DisturbanceBounds {
    /// No disturbance at all (a model without disturbance inputs).
    pub fn none() -> Self {
        DisturbanceBounds::Uniform(SetShape::Box { lo: vec![], hi: vec![] })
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
    fn project(&self, components: &[usize], _states: &[usize]) -> Result<Box<dyn DisturbanceModel>> {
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
