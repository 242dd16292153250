//! Least-restrictive safety filters: let a performance input through while the state is well
//! inside the safe set `{V ≤ L}`, and correct it near the boundary.
//!
//! Both rules keep `{V ≤ L}` invariant for the value function's model and bound (viability
//! mode: `V ≤ L` is safe for every `L ≤ 0`, and `u*` keeps `∇V·f ≤ 0` at its boundary):
//! - **switch**: the performance input while `V(x) < L − margin`, the optimal safety input
//!   `u*(x)` otherwise;
//! - **minimally invasive**: while `V(x) < L − band`, the performance input; otherwise the
//!   input closest to it (`min ‖u − u_perf‖²`) among those with `∇V·f(x, u, d) ≤ 0` for the
//!   worst `d` of the bound at `x`, solved with Clarabel over the control set's conic form.
//!   When no input satisfies it (the gradient is interpolated, so the condition can be a
//!   hair out of reach at a corner of the grid), `u*` — the best there is.

use crate::error::{Error, Result};
use crate::model::sets::ConicForm;
use crate::safety::control::SafetyController;

/// Which rule a filter applies.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FilterRule {
    /// `u_perf` while `V(x) < L − margin`, else `u*(x)`.
    Switch { margin: f64 },
    /// `u_perf` while `V(x) < L − band`, else the nearest input that does not let `V` rise.
    MinimallyInvasive { band: f64 },
}

/// What a filter did at one state.
#[derive(Debug, Clone, PartialEq)]
pub struct Filtered {
    /// The input to apply.
    pub u: Vec<f64>,
    /// Whether it differs from the performance input (by more than 1e-9 per component).
    pub overridden: bool,
    /// `V(x)`.
    pub value: f64,
}

/// A safety filter on a solved viability value function.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafetyFilter {
    pub rule: FilterRule,
}

impl SafetyFilter {
    pub fn switch(margin: f64) -> Self {
        SafetyFilter { rule: FilterRule::Switch { margin } }
    }
    pub fn minimally_invasive(band: f64) -> Self {
        SafetyFilter { rule: FilterRule::MinimallyInvasive { band } }
    }

    /// The input to apply at `x` for the performance input `u_perf`, keeping `{V ≤ level}`.
    pub fn apply(&self, safety: &SafetyController, level: f64, x: &[f64], u_perf: &[f64]) -> Result<Filtered> {
        let m = safety.system.dims().control;
        if u_perf.len() != m {
            return Err(Error::input("u_perf", format!("expected {m} components, got {}", u_perf.len())));
        }
        if safety.mode != crate::solve::problem::Mode::Viability || safety.time_varying {
            return Err(Error::input(
                "mode",
                format!(
                    "a safety filter keeps the state in a safe set: it needs a time-invariant viability value \
                     function, not {}{}",
                    safety.mode.set_words(),
                    if safety.time_varying { " that changes with time" } else { "" }
                ),
            ));
        }
        let value = safety.value(x);
        let pass = Filtered { u: u_perf.to_vec(), overridden: false, value };
        let differs = |u: &[f64]| u.iter().zip(u_perf).any(|(a, b)| (a - b).abs() > 1e-9);
        match self.rule {
            FilterRule::Switch { margin } if value < level - margin => Ok(pass),
            FilterRule::Switch { .. } => {
                let (u, _) = safety.optimal_inputs(x)?;
                Ok(Filtered { overridden: differs(&u), u, value })
            }
            FilterRule::MinimallyInvasive { band } if value < level - band => Ok(pass),
            FilterRule::MinimallyInvasive { .. } => {
                let (t, p) = safety.terms(x)?;
                let dims = t.dims;
                // ∇V·f = p·f0 + (Gᵀp)·u + max_d (Hᵀp)·d ≤ 0, linear in u.
                let a: Vec<f64> = (0..m).map(|j| (0..dims.state).map(|i| t.g[i][j] * p[i]).sum()).collect();
                let hp: Vec<f64> =
                    (0..dims.disturbance).map(|j| (0..dims.state).map(|i| t.h[i][j] * p[i]).sum()).collect();
                let drift: f64 = (0..dims.state).map(|i| t.f0[i] * p[i]).sum();
                let worst = safety.disturbance.at_point(safety.grid, x).support_value(&hp);
                let u = match nearest_with(safety.system.control_conic(), u_perf, &a, -drift - worst)? {
                    Some(u) => u,
                    None => safety.optimal_inputs(x)?.0,
                };
                Ok(Filtered { overridden: differs(&u), u, value })
            }
        }
    }
}

/// `argmin ‖u − target‖²` over `u ∈ U` (the conic form) with `a·u ≤ b`; `None` when that set
/// is empty.
fn nearest_with(form: &ConicForm, target: &[f64], a: &[f64], b: f64) -> Result<Option<Vec<f64>>> {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
    let (n, m) = (form.vars, form.dim);
    // ½‖u‖² − target·u: P = I on the u block.
    let p = CscMatrix::new(n, n, (0..=n).map(|c| c.min(m)).collect(), (0..m).collect(), vec![1.0; m]);
    let mut q = vec![0.0; n];
    q[..m].iter_mut().zip(target).for_each(|(q, t)| *q = -t);
    let mut rows = form.a.clone();
    rows.push((0..n).map(|j| if j < m { a[j] } else { 0.0 }).collect());
    let mut rhs = form.b.clone();
    rhs.push(b);
    let matrix = crate::model::sets::csc_from_rows(&rows, n);
    let mut cones = crate::model::sets::clarabel_cones(&form.cones);
    cones.push(SupportedConeT::NonnegativeConeT(1));
    let settings = crate::model::sets::clarabel_settings()?;
    let mut solver = DefaultSolver::new(&p, &q, &matrix, &rhs, &cones, settings)
        .map_err(|e| Error::numerical(format!("clarabel setup: {e:?}")))?;
    solver.solve();
    Ok(match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => Some(solver.solution.x[..m].to_vec()),
        _ => None,
    })
}
