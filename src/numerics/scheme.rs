//! Numerical schemes a config can choose (`[scheme] type = "LaxFriedrichs"`).

use crate::error::{Error, Result};
use crate::numerics::boundary::Boundary;
use crate::numerics::stencil::Spatial;
use crate::numerics::time_integration::Integrator;
use serde::{Deserialize, Serialize};
use std::fmt::Debug;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DissipationKind {
    /// One coefficient per axis: the bound's maximum over the grid (most robust, most smearing).
    Global,
    /// Coefficients from the bound at each node (sharper fronts).
    Local,
}

/// The numerical settings every scheme resolves to (the solver's one settings value).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SchemeSettings {
    pub spatial: Spatial,
    pub time: Integrator,
    pub dissipation: DissipationKind,
    pub cfl: f64,
    pub boundary: Boundary,
}

impl SchemeSettings {
    /// The accurate default: WENO5, TVD-RK3, global Lax–Friedrichs, CFL 0.75.
    pub fn very_high_accuracy() -> Self {
        SchemeSettings {
            spatial: Spatial::Weno5,
            time: Integrator::Rk3,
            dissipation: DissipationKind::Global,
            cfl: 0.75,
            boundary: Boundary::default(),
        }
    }

    /// The cheap setting: first-order upwind, forward Euler.
    pub fn low_accuracy() -> Self {
        SchemeSettings { spatial: Spatial::First, time: Integrator::Rk1, ..Self::very_high_accuracy() }
    }
}

/// A config-selectable scheme.
#[typetag::serde(tag = "type")]
pub trait Scheme: Debug + Send + Sync {
    fn settings(&self) -> Result<SchemeSettings>;
}

/// Lax–Friedrichs numerical Hamiltonian with an upwind spatial stencil and TVD-RK time steps.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LaxFriedrichs {
    #[serde(default = "weno5")]
    pub spatial: Spatial,
    #[serde(default = "rk3")]
    pub time: Integrator,
    #[serde(default = "global")]
    pub dissipation: DissipationKind,
    #[serde(default = "cfl")]
    pub cfl: f64,
    #[serde(default)]
    pub boundary: Boundary,
}

fn weno5() -> Spatial {
    Spatial::Weno5
}
fn rk3() -> Integrator {
    Integrator::Rk3
}
fn global() -> DissipationKind {
    DissipationKind::Global
}
fn cfl() -> f64 {
    0.75
}

impl Default for LaxFriedrichs {
    fn default() -> Self {
        let s = SchemeSettings::very_high_accuracy();
        LaxFriedrichs { spatial: s.spatial, time: s.time, dissipation: s.dissipation, cfl: s.cfl, boundary: s.boundary }
    }
}

#[typetag::serde]
impl Scheme for LaxFriedrichs {
    fn settings(&self) -> Result<SchemeSettings> {
        if !(self.cfl.is_finite() && self.cfl > 0.0 && self.cfl <= 1.0) {
            return Err(Error::input("cfl", format!("expected a number in (0, 1], got {}", self.cfl)));
        }
        Ok(SchemeSettings {
            spatial: self.spatial,
            time: self.time,
            dissipation: self.dissipation,
            cfl: self.cfl,
            boundary: self.boundary,
        })
    }
}
