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

/// A wind in one corner of a room, for vehicles that move in 3-D (`(px, py, pz)`).
///
/// Before `start_time`: zero-mean Gaussian noise of std `noise` per component. From then
/// on, the acceleration `(dx, dy, dz)` is drawn each control step from a normal distribution
/// with mean `strength · direction · f(r)` and std `noise + spread · strength · f(r)` per
/// component, where `r` is the distance from `corner` and the profile is `f(r) = 1` within
/// `edge` of it and `exp(−(r − edge)/decay)` beyond: the mean's norm is `strength` at the
/// corner's edge and decays with distance. `direction` is normalized (default: a fan in the
/// corner blowing into the room, `(1, 1, 1)/√3` for the `(−x, −y, low z)` corner).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CornerWind {
    /// When the wind starts (s).
    pub start_time: f64,
    /// Std of the calm wind, per component (m/s²).
    #[serde(default = "tenth")]
    pub noise: f64,
    /// The corner the wind blows in, `(px, py, pz)` (m).
    #[serde(default = "corner")]
    pub corner: [f64; 3],
    /// The norm of the mean acceleration at the corner's edge (m/s²).
    #[serde(default = "strength")]
    pub strength: f64,
    /// The direction the wind pushes.
    #[serde(default = "out_of_corner")]
    pub direction: [f64; 3],
    /// The radius around `corner` where the wind blows at full strength (m).
    #[serde(default = "edge")]
    pub edge: f64,
    /// The distance beyond the edge over which the mean falls by a factor e (m).
    #[serde(default = "corner_decay")]
    pub decay: f64,
    /// The wind's extra std, as a share of its mean's norm there.
    #[serde(default = "spread")]
    pub spread: f64,
}

fn corner() -> [f64; 3] {
    [-2.5, -2.5, 0.35]
}
fn strength() -> f64 {
    3.9
}
fn out_of_corner() -> [f64; 3] {
    [1.0, 1.0, 1.0]
}
fn edge() -> f64 {
    0.5
}
fn corner_decay() -> f64 {
    0.5
}

impl CornerWind {
    /// The profile `f` at position `p`: 1 within the edge, decaying beyond.
    pub fn profile(&self, p: [f64; 3]) -> f64 {
        let r = (0..3).map(|k| (p[k] - self.corner[k]).powi(2)).sum::<f64>().sqrt();
        (-(r - self.edge).max(0.0) / self.decay).exp()
    }

    /// Mean and std of `(dx, dy, dz)` at position `p` and time `t`.
    pub fn distribution(&self, p: [f64; 3], t: f64) -> ([f64; 3], f64) {
        if t < self.start_time {
            return ([0.0; 3], self.noise);
        }
        let f = self.profile(p);
        let norm = self.direction.iter().map(|v| v * v).sum::<f64>().sqrt();
        let mean = self.direction.map(|v| self.strength * f * v / norm);
        (mean, self.noise + self.spread * self.strength * f)
    }

    pub fn validate(&self, duration: f64) -> hjr::Result<()> {
        let finite_at_least_zero = |key: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(hjr::Error::input(format!("wind.{key}"), format!("expected a finite number >= 0, got {v}")))
            }
        };
        finite_at_least_zero("noise", self.noise)?;
        finite_at_least_zero("strength", self.strength)?;
        finite_at_least_zero("spread", self.spread)?;
        finite_at_least_zero("edge", self.edge)?;
        if !(self.decay.is_finite() && self.decay > 0.0) {
            return Err(hjr::Error::input("wind.decay", format!("expected a distance > 0, got {}", self.decay)));
        }
        if !self.corner.iter().all(|v| v.is_finite()) {
            return Err(hjr::Error::input(
                "wind.corner",
                format!("expected finite coordinates, got {:?}", self.corner),
            ));
        }
        let norm = self.direction.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !(norm.is_finite() && norm > 0.0) {
            return Err(hjr::Error::input(
                "wind.direction",
                format!("expected a non-zero finite vector, got {:?}", self.direction),
            ));
        }
        if !(self.start_time.is_finite() && self.start_time >= 0.0 && self.start_time < duration) {
            return Err(hjr::Error::input(
                "wind.start_time",
                format!("expected a time in [0, run.duration = {duration}), got {}", self.start_time),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wind() -> CornerWind {
        toml::from_str("start_time = 5.0").unwrap()
    }

    #[test]
    fn the_corner_wind_has_its_strength_at_the_edge_and_decays_beyond() {
        let w = wind();
        let norm = |m: [f64; 3]| m.iter().map(|v| v * v).sum::<f64>().sqrt();
        // Calm before the start.
        assert_eq!(w.distribution([-2.5, -2.5, 0.35], 4.9), ([0.0; 3], 0.1));
        // Full strength inside the edge and on it, out of the corner.
        for p in [[-2.5, -2.5, 0.35], [-2.0, -2.5, 0.35], [-2.5, -2.2, 0.75]] {
            let (m, std) = w.distribution(p, 5.0);
            assert!((norm(m) - 3.9).abs() < 1e-12, "{p:?}: {m:?}");
            assert!(m.iter().all(|&v| v > 0.0));
            assert!((std - (0.1 + 0.2 * 3.9)).abs() < 1e-12);
        }
        // One decay length beyond the edge: e times weaker; far away, calm.
        let (m, _) = w.distribution([-2.5 + 1.0, -2.5, 0.35], 6.0);
        assert!((norm(m) - 3.9 / std::f64::consts::E).abs() < 1e-12, "{m:?}");
        let (m, std) = w.distribution([2.5, 2.5, 2.8], 6.0);
        assert!(norm(m) < 1e-3 && (std - 0.1).abs() < 1e-3);
    }

    #[test]
    fn a_corner_wind_without_direction_or_decay_is_refused() {
        let mut w = wind();
        w.direction = [0.0; 3];
        assert_eq!(w.validate(10.0).unwrap_err().key, "wind.direction");
        let mut w = wind();
        w.decay = 0.0;
        assert_eq!(w.validate(10.0).unwrap_err().key, "wind.decay");
        assert_eq!(wind().validate(5.0).unwrap_err().key, "wind.start_time");
        assert!(wind().validate(10.0).is_ok());
    }
}
