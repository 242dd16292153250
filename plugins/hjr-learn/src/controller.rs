//! Performance controllers: what the vehicle would do without the safety filter. A config
//! names one by `type = "..."` (`[controller]`), like dynamics.

use serde::{Deserialize, Serialize};
use std::fmt::Debug;

/// What a controller sees each control step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    pub z: f64,
    pub vz: f64,
    pub reference: f64,
    /// How fast the reference moves (m/s).
    pub reference_rate: f64,
}

/// A performance controller of the vertical vehicle: thrust in `[0, 1]`.
pub trait Controller: Send {
    fn act(&mut self, obs: &Observation) -> hjr::Result<f64>;
    /// What followed `act`: the input actually applied (the filter's), the reward and the
    /// next observation. Learning controllers train here; others ignore it.
    fn learn(&mut self, _obs: &Observation, _applied: f64, _reward: f64, _next: &Observation) -> hjr::Result<()> {
        Ok(())
    }
}

/// What a config's `[controller]` table deserializes into.
#[typetag::serde(tag = "type")]
pub trait ControllerSpec: Debug + Send + Sync {
    /// A fresh controller; `seed` seeds anything random in it.
    fn build(&self, seed: u64) -> hjr::Result<Box<dyn Controller>>;
}

/// `u = hover + kp (ref − z) − kd vz`, clipped to `[0, 1]`: a baseline, and a fixed policy
/// for tests.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pd {
    #[serde(default = "kp")]
    pub kp: f64,
    #[serde(default = "kd")]
    pub kd: f64,
    /// The thrust that holds altitude: `(−g − k_0)/k_t` = 0.494 for the default quadrotor.
    #[serde(default = "hover")]
    pub hover: f64,
}

fn kp() -> f64 {
    1.5
}
fn kd() -> f64 {
    1.0
}
fn hover() -> f64 {
    0.494
}

impl Controller for Pd {
    fn act(&mut self, obs: &Observation) -> hjr::Result<f64> {
        Ok((self.hover + self.kp * (obs.reference - obs.z) - self.kd * obs.vz).clamp(0.0, 1.0))
    }
}

#[typetag::serde(name = "PD")]
impl ControllerSpec for Pd {
    fn build(&self, _seed: u64) -> hjr::Result<Box<dyn Controller>> {
        for (key, v) in [("kp", self.kp), ("kd", self.kd), ("hover", self.hover)] {
            if !v.is_finite() {
                return Err(hjr::Error::input(
                    format!("controller.{key}"),
                    format!("expected a finite number, got {v}"),
                ));
            }
        }
        Ok(Box::new(self.clone()))
    }
}

/// A fixed thrust, whatever happens: `0` is free fall, `1` full thrust. For tests of the
/// filter: a policy that would leave the constraint set at once.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Constant {
    pub thrust: f64,
}

impl Controller for Constant {
    fn act(&mut self, _obs: &Observation) -> hjr::Result<f64> {
        Ok(self.thrust)
    }
}

#[typetag::serde(name = "Constant")]
impl ControllerSpec for Constant {
    fn build(&self, _seed: u64) -> hjr::Result<Box<dyn Controller>> {
        if !(0.0..=1.0).contains(&self.thrust) {
            return Err(hjr::Error::input(
                "controller.thrust",
                format!("expected a thrust in [0, 1], got {}", self.thrust),
            ));
        }
        Ok(Box::new(self.clone()))
    }
}
