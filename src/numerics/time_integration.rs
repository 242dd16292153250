//! Total-variation-diminishing Runge–Kutta schemes (Shu–Osher), as stage weights.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Integrator {
    Rk1,
    Rk2,
    Rk3,
}

impl Integrator {
    /// Stage `s` computes `keep_s·V⁰ + (1 − keep_s)·(Vˢ + dt·L(Vˢ))`; these are the `keep_s`.
    pub fn keeps(self) -> &'static [f64] {
        match self {
            Integrator::Rk1 => &[0.0],
            Integrator::Rk2 => &[0.0, 0.5],
            Integrator::Rk3 => &[0.0, 0.75, 1.0 / 3.0],
        }
    }

    /// When each stage evaluates `L`, as a share of the step: `L(src)` of stage `s` is taken
    /// at `t + dt·stage_times()[s]` (TVD-RK3: the Euler stage at `t`, the second at `t + dt`,
    /// the third at `t + dt/2`). Only a time-varying model reads them.
    pub fn stage_times(self) -> &'static [f64] {
        match self {
            Integrator::Rk1 => &[0.0],
            Integrator::Rk2 => &[0.0, 1.0],
            Integrator::Rk3 => &[0.0, 1.0, 0.5],
        }
    }

    pub fn stages(self) -> usize {
        self.keeps().len()
    }

    pub fn name(self) -> &'static str {
        match self {
            Integrator::Rk1 => "rk1",
            Integrator::Rk2 => "rk2",
            Integrator::Rk3 => "rk3",
        }
    }
}
