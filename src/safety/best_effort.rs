//! Best effort: what a safe-learning loop flies while the value function in force is known
//! to be unsound for the data, until an update with a safe set lands.
//!
//! The least-restrictive filter is only as good as the bound its value function was solved
//! for. Two things tell a loop that this bound is broken beyond what contraction can hold:
//! - **no safe set**: an update under the learned bound came back empty
//!   ([`crate::safety::online::Event::NoSafeSet`]). No input keeps the state in the
//!   constraint set for ever; the update's march ends at the first check where every node
//!   is unsafe, and a cold uniform-step march under the same bound records per node the time
//!   `T_m` a worst case needs to bring the state to within a margin of leaving. Climbing
//!   `T_m` delays that for as long as the bound lets the controller know; within the margin,
//!   where `T_m` is 0 and flat, the value in force steers (it knows the nearby boundary).
//! - **out of time**: a measurement left the live bound, and a forecast from the state with
//!   that disturbance held and the live value's own safety input leaves the constraint set
//!   before the next update could land ([`out_of_time`]). No update can come in time; the
//!   best that is known is the live value's safety input, applied at every step instead of
//!   only at the set's edge.
//!
//! While engaged, the loop applies `u*` of the best-effort value at every control step (the
//! performance input is not used), logs the step as best effort, and ends it when an update
//! with a non-empty set lands: for no safe set, any such update; for out of time, one that
//! learned the measurements that left the bound (its landing released the contraction), and
//! until then it flies on each newer value that lands. Best effort is no guarantee: the
//! summary counts its steps, and the violations are counted as ever.

use crate::error::Result;
use crate::safety::control::{rollout_with, SafetyController};
use crate::safety::online::Live;
use crate::solve::system::System;
use serde::Serialize;
use std::sync::Arc;

/// Why a loop flies best effort.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Cause {
    /// An update under the learned bound found no safe set.
    NoSafeSet,
    /// A measurement left the bound and, held, carries the state out of the constraint set
    /// before the next update could land.
    OutOfTime,
}

impl Cause {
    pub fn name(self) -> &'static str {
        match self {
            Cause::NoSafeSet => "no_safe_set",
            Cause::OutOfTime => "out_of_time",
        }
    }
}

/// One loop's (or one subsystem's) best-effort state.
#[derive(Debug, Clone, Default)]
pub struct BestEffort {
    engaged: Option<(Cause, Arc<Live>)>,
    /// Control steps flown in best effort.
    pub steps: usize,
    /// When best effort first engaged, and why.
    pub first: Option<(f64, Cause)>,
    /// How many times it engaged from normal flight.
    pub engagements: usize,
}

impl BestEffort {
    /// Why best effort is engaged, if it is.
    pub fn cause(&self) -> Option<Cause> {
        self.engaged.as_ref().map(|(c, _)| *c)
    }

    /// The value function best effort flies on, if engaged.
    pub fn value(&self) -> Option<&Arc<Live>> {
        self.engaged.as_ref().map(|(_, v)| v)
    }

    /// Engages at time `t` with `value` (a newer reason replaces an older one: an empty
    /// update's value is better informed than the live one an out-of-time forecast used).
    pub fn engage(&mut self, cause: Cause, value: Arc<Live>, t: f64) {
        if self.engaged.is_none() {
            self.engagements += 1;
        }
        self.first.get_or_insert((t, cause));
        let keep_empty = matches!(self.engaged, Some((Cause::NoSafeSet, _))) && cause == Cause::OutOfTime;
        if !keep_empty {
            self.engaged = Some((cause, value));
        }
    }

    /// An update with a non-empty set landed and is live; `released` says whether its data
    /// held every measurement that had left the bound (its landing gave the contracted level
    /// back). Returns whether best effort ended.
    pub fn landed(&mut self, live: &Arc<Live>, released: bool) -> bool {
        match &self.engaged {
            Some((Cause::NoSafeSet, _)) => {
                self.engaged = None;
                true
            }
            Some((Cause::OutOfTime, _)) if released => {
                self.engaged = None;
                true
            }
            Some((Cause::OutOfTime, _)) => {
                self.engaged = Some((Cause::OutOfTime, live.clone()));
                false
            }
            None => false,
        }
    }

    /// The input at `x` while engaged, counted as a best-effort step; `None` in normal
    /// flight. Out of time: `u*` of the value it flies. No safe set: `u*` of the exit-time
    /// value `−T_m` ([`crate::safety::online::Exhausted::value`]) where the worst case needs
    /// at least a control `period` to come within the margin; closer, where `T_m` is flat
    /// and says nothing, `u*` of `live` (the value in force), which knows the nearby
    /// boundary.
    pub fn input(&mut self, system: &System, x: &[f64], live: &Live, period: f64) -> Result<Option<Vec<f64>>> {
        let Some((cause, value)) = &self.engaged else { return Ok(None) };
        let exit_time = SafetyController::new(system, &value.problem, &value.values);
        let flies = match cause {
            Cause::NoSafeSet if -exit_time.value(x) < period => live,
            _ => value,
        };
        let (u, _) = SafetyController::new(system, &flies.problem, &flies.values).optimal_inputs(x)?;
        self.steps += 1;
        Ok(Some(u))
    }
}

/// Whether, from `x`, the live value's safety input with the disturbance held at `d` (a
/// measurement that left the bound) leaves the constraint set within `within` seconds: then
/// no update that lands after `within` can help, and the loop should fly best effort now.
/// Leaving the grid along a non-periodic axis counts as leaving (nothing is known there).
/// Rolled out with RK4, the input held for each `period`.
pub fn out_of_time(system: &System, live: &Live, x: &[f64], d: &[f64], within: f64, period: f64) -> Result<bool> {
    let problem = &live.problem;
    let grid = &problem.grid;
    let safety = SafetyController::new(system, problem, &live.values);
    // A periodic axis wraps (the interpolation reads it modulo its period): only the others
    // can be left.
    let off_grid = |y: &[f64]| {
        y.iter().enumerate().any(|(k, &v)| !grid.is_periodic(k) && !(grid.lo()[k]..=grid.hi()[k]).contains(&v))
    };
    let outside = |y: &[f64]| off_grid(y) || grid.interpolate(&problem.set_values, y) > 0.0;
    if outside(x) {
        return Ok(true);
    }
    let mut left = false;
    let mut held: Vec<f64> = Vec::new();
    let mut choose = |_: f64, y: &[f64]| -> Result<(Vec<f64>, Vec<f64>)> {
        left |= outside(y);
        // Once out, the verdict is in: the last input is held (off the grid the value says
        // nothing).
        if !left || held.is_empty() {
            held = safety.optimal_inputs(y)?.0;
        }
        Ok((held.clone(), d.to_vec()))
    };
    let path = rollout_with(system, x, within.max(0.0), period, 2, &mut choose)?;
    Ok(left || path.last().is_some_and(|y| outside(y)))
}
