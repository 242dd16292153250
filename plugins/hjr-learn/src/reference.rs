//! The altitude the performance controller is asked to track: it cycles between `low` and
//! `high`, holding each for half a `period`, with cosine ramps of `ramp` seconds between.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Reference {
    #[serde(default = "low")]
    pub low: f64,
    #[serde(default = "high")]
    pub high: f64,
    #[serde(default = "period")]
    pub period: f64,
    #[serde(default = "ramp")]
    pub ramp: f64,
}

fn low() -> f64 {
    0.35
}
fn high() -> f64 {
    2.3
}
fn period() -> f64 {
    8.0
}
fn ramp() -> f64 {
    1.0
}

impl Default for Reference {
    fn default() -> Self {
        Reference { low: low(), high: high(), period: period(), ramp: ramp() }
    }
}

impl Reference {
    /// Where `t` falls: the level the ramp leaves, the one it goes to, and the time since it
    /// began.
    fn segment(&self, t: f64) -> (f64, f64, f64) {
        let half = 0.5 * self.period;
        let phase = t.rem_euclid(self.period);
        if phase < half {
            (self.low, self.high, phase)
        } else {
            (self.high, self.low, phase - half)
        }
    }

    /// The reference altitude at time `t` (it starts at `high`).
    pub fn at(&self, t: f64) -> f64 {
        let (from, to, since) = self.segment(t);
        if since >= self.ramp {
            return to;
        }
        let s = 0.5 - 0.5 * (std::f64::consts::PI * since / self.ramp).cos();
        from + (to - from) * s
    }

    /// `d/dt` of [`Reference::at`].
    pub fn rate(&self, t: f64) -> f64 {
        let (from, to, since) = self.segment(t);
        if since >= self.ramp {
            return 0.0;
        }
        let w = std::f64::consts::PI / self.ramp;
        0.5 * (to - from) * w * (w * since).sin()
    }

    pub fn validate(&self) -> hjr::Result<()> {
        if !(self.period.is_finite() && self.period > 0.0 && self.ramp >= 0.0 && 2.0 * self.ramp <= self.period) {
            return Err(hjr::Error::input("reference.period", "expected period > 0 and 0 <= ramp <= period / 2"));
        }
        Ok(())
    }
}
