//! Decomposition into self-contained subsystems.
//!
//! If `x = (x_1, …, x_k)` and each `x_i' = f_i(x_i, u_i, d_i)` depends only on its own
//! states and inputs, and the constraint is a product `c(x) = max_i c_i(x_i)`, then the
//! viability value of the whole system is exactly `V(x) = max_i V_i(x_i)` and the safety
//! control is the per-subsystem controls. Each subsystem is solved on its own grid; the
//! full grid is never built.

use crate::error::{Error, Result};
use crate::model::dynamics::{AffineTerms, Dims, Dynamics, Subsystem};
use crate::model::sets::{BoxSet, InputSet, SetShape};
use crate::solve::system::System;

/// A model restricted to one of its subsystems (the generic projection, used when the
/// model offers no dedicated subsystem model).
struct Projected {
    full: System,
    sub: Subsystem,
    control: BoxSet,
    names: Vec<String>,
}

impl Dynamics for Projected {
    fn dims(&self) -> Dims {
        Dims {
            state: self.sub.states.len(),
            control: self.sub.controls.len(),
            disturbance: self.sub.disturbances.len(),
        }
    }
    fn control_set(&self) -> &dyn InputSet {
        &self.control
    }
    fn state_names(&self) -> Vec<String> {
        self.names.clone()
    }
    fn affine(&self, x: &[f64], t: &mut AffineTerms) -> bool {
        // Coordinates outside the subsystem do not matter (checked when it is built); zero.
        let dims = self.full.dims();
        let mut full_x = [0.0; crate::model::dynamics::MAX_STATE];
        for (k, &s) in self.sub.states.iter().enumerate() {
            full_x[s] = x[k];
        }
        let mut full = AffineTerms::new(dims);
        if !self.full.affine(&full_x[..dims.state], &mut full) {
            return false;
        }
        extract(&full, &self.sub, t);
        true
    }
}

/// The subsystem's rows and columns of the full terms.
fn extract(full: &AffineTerms, sub: &Subsystem, t: &mut AffineTerms) {
    for (k, &s) in sub.states.iter().enumerate() {
        t.f0[k] = full.f0[s];
        for (j, &c) in sub.controls.iter().enumerate() {
            t.g[k][j] = full.g[s][c];
        }
        for (j, &c) in sub.disturbances.iter().enumerate() {
            t.h[k][j] = full.h[s][c];
        }
    }
}

fn check_indices(key: &str, indices: &[usize], n: usize, what: &str, used: &mut [bool]) -> Result<()> {
    for &i in indices {
        if i >= n {
            return Err(Error::input(key, format!("{what} index {i} does not exist (the model has {n})")));
        }
        if used[i] {
            return Err(Error::input(key, format!("{what} {i} belongs to two subsystems")));
        }
        used[i] = true;
    }
    Ok(())
}

/// Deterministic probe states for the self-containedness check.
fn probe_states(n: usize, count: usize) -> Vec<Vec<f64>> {
    let mut seed = 0x243F_6A88_85A3_08D3u64;
    let mut next = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    (0..count).map(|_| (0..n).map(|_| next()).collect()).collect()
}

/// The model's subsystems with checked models, for [`System::subsystems`].
pub(crate) fn subsystems(model: &System) -> Result<Vec<(Subsystem, System)>> {
    let subs = model.declared_subsystems();
    let control = model.control();
    if subs.is_empty() {
        return Ok(Vec::new());
    }
    let dims = model.dims();
    let (mut states, mut controls, mut disturbances) =
        (vec![false; dims.state], vec![false; dims.control], vec![false; dims.disturbance]);
    let names = model.state_names();
    let mut out = Vec::with_capacity(subs.len());
    for (i, sub) in subs.iter().enumerate() {
        let key = format!("subsystems[{i}]");
        if sub.states.is_empty() {
            return Err(Error::input(key, "a subsystem needs at least one state"));
        }
        check_indices(&key, &sub.states, dims.state, "state", &mut states)?;
        check_indices(&key, &sub.controls, dims.control, "control", &mut controls)?;
        check_indices(&key, &sub.disturbances, dims.disturbance, "disturbance", &mut disturbances)?;
        let system = match model.dedicated_subsystem(i) {
            Some(system) => system.clone(),
            None => {
                let SetShape::Box { lo, hi } = control else {
                    return Err(Error::input(
                        "control",
                        "a decomposed model needs a Box control set (a product over subsystems)",
                    ));
                };
                let control = BoxSet {
                    lo: sub.controls.iter().map(|&j| lo[j]).collect(),
                    hi: sub.controls.iter().map(|&j| hi[j]).collect(),
                };
                let names = sub.states.iter().map(|&s| names[s].clone()).collect();
                System::new(Projected { full: model.clone(), sub: sub.clone(), control, names })?
            }
        };
        check_self_contained(model, sub, &system).map_err(|e| e.under(&key))?;
        out.push((sub.clone(), system));
    }
    // V = max_i V_i speaks only of the subsystems' states: a state outside all of them would
    // lose its constraint and its part of the set without a word.
    if let Some(k) = states.iter().position(|used| !used) {
        return Err(Error::input(
            "subsystems",
            format!(
                "state {k} ({}) belongs to no subsystem: a decomposition must cover every state (add it to one, \
                 or set solve.decompose = false)",
                names[k]
            ),
        ));
    }
    Ok(out)
}

/// The subsystem model must reproduce the full model's rows for its states at any full
/// state, and those rows must not involve other states or inputs.
fn check_self_contained(model: &System, sub: &Subsystem, system: &System) -> Result<()> {
    let dims = model.dims();
    let sub_dims = system.dims();
    let want = Dims { state: sub.states.len(), control: sub.controls.len(), disturbance: sub.disturbances.len() };
    if sub_dims != want {
        return Err(Error::input("", format!("the subsystem model has dimensions {sub_dims:?}, expected {want:?}")));
    }
    let mut full = AffineTerms::new(dims);
    let mut expected = AffineTerms::new(sub_dims);
    let mut got = AffineTerms::new(sub_dims);
    for x in probe_states(dims.state, 16) {
        full.clear();
        model.affine(&x, &mut full);
        for (k, &s) in sub.states.iter().enumerate() {
            let foreign_control = (0..dims.control).any(|j| !sub.controls.contains(&j) && full.g[s][j] != 0.0);
            let foreign_disturbance =
                (0..dims.disturbance).any(|j| !sub.disturbances.contains(&j) && full.h[s][j] != 0.0);
            if foreign_control || foreign_disturbance {
                return Err(Error::input("", format!("the rate of state {s} depends on another subsystem's inputs")));
            }
            let _ = k;
        }
        expected.clear();
        extract(&full, sub, &mut expected);
        let x_sub: Vec<f64> = sub.states.iter().map(|&s| x[s]).collect();
        got.clear();
        system.affine(&x_sub, &mut got);
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * (1.0 + a.abs().max(b.abs()));
        for k in 0..sub_dims.state {
            let same = close(got.f0[k], expected.f0[k])
                && (0..sub_dims.control).all(|j| close(got.g[k][j], expected.g[k][j]))
                && (0..sub_dims.disturbance).all(|j| close(got.h[k][j], expected.h[k][j]));
            if !same {
                return Err(Error::input(
                    "",
                    format!(
                        "state {} of the subsystem disagrees with the full model at {x:?}: it depends on states \
                         outside the subsystem, or the subsystem model is wrong",
                        sub.states[k]
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// `V(x) = max_i V_i(x_i)`: the full value from the subsystem values (each a closure of
/// its own coordinates).
pub fn combined_value(subsystems: &[Subsystem], x: &[f64], value_of: impl Fn(usize, &[f64]) -> f64) -> f64 {
    subsystems
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let xi: Vec<f64> = s.states.iter().map(|&k| x[k]).collect();
            value_of(i, &xi)
        })
        .fold(f64::NEG_INFINITY, f64::max)
}
