//! Total-variation-diminishing (strong-stability-preserving) Runge–Kutta schemes in Shu–Osher
//! form, as stage weights: every stage is a convex combination of the step's start and one
//! forward-Euler substep, so a scheme that is monotone under forward Euler at a CFL number
//! stays so at that CFL number per substep.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Integrator {
    Rk1,
    Rk2,
    Rk3,
    /// SSPRK(4,3) (Spiteri–Ruuth): four stages, third order, and a step twice the Euler
    /// substep (SSP coefficient 2), so a unit of time costs 2 stages per substep-length
    /// instead of TVD-RK3's 3: 1.5× fewer kernel evaluations at the same CFL number.
    Ssprk43,
    /// Forward-Euler steps in Gauss–Seidel order: each step sweeps the rows in wavefronts
    /// (rows whose leading indices sum alike), so a node reads the new values of its
    /// neighbours on the sweep's earlier side, and the sweep's direction along each leading
    /// axis turns over from step to step. Only for marches to a fixed point
    /// (`solve.time_steps = "local"`): its steps are no time steps of the equation.
    #[serde(rename = "gauss_seidel")]
    GaussSeidel,
}

impl Integrator {
    /// Stage `s` computes `keep_s·V⁰ + (1 − keep_s)·(Vˢ + dt·L(Vˢ))`; these are the `keep_s`.
    pub fn keeps(self) -> &'static [f64] {
        match self {
            Integrator::Rk1 | Integrator::GaussSeidel => &[0.0],
            Integrator::Rk2 => &[0.0, 0.5],
            Integrator::Rk3 => &[0.0, 0.75, 1.0 / 3.0],
            // u¹ = u⁰ + h/2·L(u⁰), u² = u¹ + h/2·L(u¹), u³ = ⅔u⁰ + ⅓(u² + h/2·L(u²)),
            // uⁿ⁺¹ = u³ + h/2·L(u³): every substep is h/2.
            Integrator::Ssprk43 => &[0.0, 0.0, 2.0 / 3.0, 0.0],
        }
    }

    /// How many Euler substeps of time one step covers (the SSP coefficient): each stage's
    /// `dt` is the step divided by this.
    pub fn substeps(self) -> f64 {
        match self {
            Integrator::Ssprk43 => 2.0,
            _ => 1.0,
        }
    }

    /// When each stage evaluates `L`, as a share of the step: `L(src)` of stage `s` is taken
    /// at `t + dt·stage_times()[s]` (TVD-RK3: the Euler stage at `t`, the second at `t + dt`,
    /// the third at `t + dt/2`). Only a time-varying model reads them.
    pub fn stage_times(self) -> &'static [f64] {
        match self {
            Integrator::Rk1 | Integrator::GaussSeidel => &[0.0],
            Integrator::Rk2 => &[0.0, 1.0],
            Integrator::Rk3 => &[0.0, 1.0, 0.5],
            Integrator::Ssprk43 => &[0.0, 0.5, 1.0, 0.5],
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
            Integrator::Ssprk43 => "ssprk43",
            Integrator::GaussSeidel => "gauss_seidel",
        }
    }
}
