//! The wind the simulator applies (hidden from the loop, which only measures it).
//!
//! Before `shift_time`: zero-mean Gaussian noise of std `noise`. From then on, a fan on the
//! ground: a vertical acceleration drawn each control step from a normal distribution whose
//! mean is `fan_mean · exp(−(z − floor)/fan_decay)` (up, away from the ground: `fan_mean` at
//! `z = floor`, decaying with height) and whose std is `noise + fan_spread · mean`.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Wind {
    /// Std of the calm wind (m/s²).
    #[serde(default = "tenth")]
    pub noise: f64,
    /// When the fan starts (s).
    pub shift_time: f64,
    /// The fan's mean acceleration at `fan_floor` (m/s², up).
    #[serde(default = "three")]
    pub fan_mean: f64,
    /// The altitude where the fan blows hardest (m).
    #[serde(default = "floor")]
    pub fan_floor: f64,
    /// The height over which the mean falls by a factor e (m).
    #[serde(default = "decay")]
    pub fan_decay: f64,
    /// The fan's extra std, as a share of its mean there.
    #[serde(default = "spread")]
    pub fan_spread: f64,
}

fn tenth() -> f64 {
    0.1
}
fn three() -> f64 {
    3.0
}
fn floor() -> f64 {
    0.35
}
fn decay() -> f64 {
    0.4
}
fn spread() -> f64 {
    0.2
}

impl Wind {
    /// Mean and std of the vertical wind at altitude `z` and time `t`.
    pub fn distribution(&self, z: f64, t: f64) -> (f64, f64) {
        if t < self.shift_time {
            return (0.0, self.noise);
        }
        let mean = self.fan_mean * (-(z - self.fan_floor).max(0.0) / self.fan_decay).exp();
        (mean, self.noise + self.fan_spread * mean)
    }

    pub fn validate(&self, duration: f64) -> hjr::Result<()> {
        for (key, v) in [("noise", self.noise), ("fan_mean", self.fan_mean), ("fan_spread", self.fan_spread)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(hjr::Error::input(
                    format!("wind.{key}"),
                    format!("expected a finite number >= 0, got {v}"),
                ));
            }
        }
        if !(self.fan_decay.is_finite() && self.fan_decay > 0.0) {
            return Err(hjr::Error::input("wind.fan_decay", format!("expected a height > 0, got {}", self.fan_decay)));
        }
        if !(self.shift_time.is_finite() && self.shift_time >= 0.0 && self.shift_time < duration) {
            return Err(hjr::Error::input(
                "wind.shift_time",
                format!("expected a time in [0, run.duration = {duration}), got {}", self.shift_time),
            ));
        }
        Ok(())
    }
}
