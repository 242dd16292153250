//! Disturbance models: what bounds `d ∈ D(x)` a user describes, at any set of states.

use crate::error::Result;
use crate::model::sets::{BallSet, BoxSet, InputSet, SetShape};
use serde::{Deserialize, Serialize};
use std::fmt::Debug;

/// A disturbance bound, possibly state dependent (a learned model).
#[typetag::serde(tag = "type")]
pub trait DisturbanceModel: Debug + Send + Sync {
    fn dim(&self) -> usize;
    /// The bound at every state of a lattice: `axes[k]` lists the values state `k` takes,
    /// and the lattice is their product, last axis fastest (keys in errors are relative to
    /// the model's table). Knows nothing of the solver's grids; `numerics::field` puts it on
    /// one.
    fn bounds(&self, axes: &[Vec<f64>]) -> Result<Bound>;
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

/// A disturbance bound over a lattice of states.
#[derive(Debug, Clone, PartialEq)]
pub enum Bound {
    /// The same set at every state.
    Uniform(SetShape),
    /// A box per lattice point, component-major: component `j` at point `n` is
    /// `lo[j * points + n]`, `points` the lattice's size.
    Boxes { dim: usize, lo: Vec<f64>, hi: Vec<f64> },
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
    fn bounds(&self, _axes: &[Vec<f64>]) -> Result<Bound> {
        let set = BoxSet { lo: self.lo.clone(), hi: self.hi.clone() }.compile()?;
        Ok(Bound::Uniform(set))
    }
}

/// A constant ball `|d − center| ≤ radius` (Euclidean): a disturbance of bounded magnitude in
/// any direction, such as a wind of at most `radius` m/s².
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BallDisturbance {
    pub center: Vec<f64>,
    pub radius: f64,
}

#[typetag::serde(name = "Ball")]
impl DisturbanceModel for BallDisturbance {
    fn dim(&self) -> usize {
        self.center.len()
    }
    /// A subsystem sees the ball's shadow on its components: the ball of the same radius
    /// about the projected centre. Each subsystem then plays it independently, which allows
    /// more than the ball jointly (their product holds it): conservative, never optimistic.
    fn project(
        &self,
        components: &[usize],
        _states: &[usize],
        _ranges: &[(f64, f64)],
    ) -> Result<Box<dyn DisturbanceModel>> {
        Ok(Box::new(BallDisturbance {
            center: components.iter().map(|&j| self.center[j]).collect(),
            radius: self.radius,
        }))
    }
    fn bounds(&self, _axes: &[Vec<f64>]) -> Result<Bound> {
        let set = BallSet { center: self.center.clone(), radius: self.radius }.compile()?;
        Ok(Bound::Uniform(set))
    }
}
