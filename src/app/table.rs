//! The seed paper's computation table for any config: the cost of an initial solve and of
//! an update after a new disturbance bound, by three methods —
//! `prior` (cold start on the fine grid), `warm` (warm start on the fine grid, update only)
//! and `new` (coarse-to-fine, warm-started in the update) — per (sub)problem.
//!
//! Two updates: `update`, a global change (by default every Box bound widened by 5/3), and
//! optionally `local_update`, a change in one region only (the config's
//! `[table.local_update]`; for the quadrotor a wind in one corner, learned by a GP).

use crate::app::config::Config;
use crate::app::run::{same_job, solve_job, Solved};
use crate::error::{Error, Result};
use crate::solve::problem::{Observer, Silent};
use crate::solve::warm_start::{OnTighter, WarmStart};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Row {
    pub subsystem: String,
    pub phase: String,
    pub method: String,
    pub seconds: f64,
    /// Of `seconds`, those spent in the Runge–Kutta stages (the kernel); the rest is set-up,
    /// probing, convergence checks and bookkeeping.
    #[serde(default)]
    pub stage_seconds: f64,
    pub steps: usize,
    /// Nodes × stages computed (what a full march computes: steps × stages × nodes).
    #[serde(default)]
    pub node_updates: u64,
    /// The share of a full march's node updates (stages × nodes of every step taken) that
    /// the solve computed.
    #[serde(default)]
    pub node_share: f64,
    pub converged: bool,
    pub safe_fraction: f64,
    /// Share of nodes whose safe/unsafe label differs from the `prior` result of the same
    /// phase (the accuracy cost of the speed); 0 for `prior` itself.
    pub label_difference: f64,
    /// Set when this subsystem poses exactly the same problems as an earlier one (the
    /// quadrotor's `y` and `x`): its results are that one's, at no cost (`seconds`, `steps` 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub same_as: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Table {
    pub rows: Vec<Row>,
    /// The `--set` overrides that define the update.
    pub update: Vec<String>,
    /// The `--set` overrides that define the local update (empty: none measured).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub local_update: Vec<String>,
}

/// The updates a table measures, as `--set` overrides.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Updates {
    pub global: Vec<String>,
    /// Empty: no `local_update` rows.
    pub local: Vec<String>,
    /// Measure only these subsystems (empty: all).
    pub only: Vec<String>,
}

/// The updates: `global` / `local` when given (`--update-set`, `--local-update-set`), else
/// the config's `[table.update]` / `[table.local_update]`, else the default widening / none.
/// `config` is the config table with its `--set`s applied.
pub fn updates(config: &toml::Table, global: Vec<String>, local: Vec<String>) -> Result<Updates> {
    let declared = config.get("table").and_then(toml::Value::as_table);
    let section = |key: &str| -> Result<Option<Vec<String>>> {
        let Some(value) = declared.and_then(|t| t.get(key)) else { return Ok(None) };
        let replaced = value.as_table().ok_or_else(|| {
            Error::input(format!("table.{key}"), "expected a table of the top-level keys it replaces")
        })?;
        if replaced.is_empty() {
            return Err(Error::input(format!("table.{key}"), "expected at least one key to replace"));
        }
        Ok(Some(replaced.iter().map(|(k, v)| format!("{k}={v}")).collect()))
    };
    let global = match global.is_empty() {
        false => global,
        true => match section("update")? {
            Some(set) => set,
            None => default_update(config)?,
        },
    };
    let local = match local.is_empty() {
        false => local,
        true => section("local_update")?.unwrap_or_default(),
    };
    Ok(Updates { global, local, only: Vec::new() })
}

/// The default update: every Box disturbance bound widened by 5/3 (±0.3 becomes ±0.5).
pub fn default_update(config: &toml::Table) -> Result<Vec<String>> {
    let d = config.get("disturbance").and_then(toml::Value::as_table).ok_or_else(|| {
        Error::input("--update-set", "the config has no [disturbance]; give the update with --update-set")
    })?;
    if d.get("type").and_then(toml::Value::as_str) != Some("Box") {
        return Err(Error::input("--update-set", "the default update widens a Box disturbance; give --update-set"));
    }
    let widen = |key: &str| -> Result<String> {
        let values = d
            .get(key)
            .and_then(toml::Value::as_array)
            .ok_or_else(|| Error::input(format!("disturbance.{key}"), "expected an array"))?;
        let scaled: Vec<String> = values
            .iter()
            .map(|v| v.as_float().or_else(|| v.as_integer().map(|i| i as f64)).map(|x| format!("{:?}", x * 5.0 / 3.0)))
            .collect::<Option<_>>()
            .ok_or_else(|| Error::input(format!("disturbance.{key}"), "expected numbers"))?;
        Ok(format!("disturbance.{key}=[{}]", scaled.join(", ")))
    };
    Ok(vec![widen("lo")?, widen("hi")?])
}

fn label_difference(a: &Solved, b: &Solved) -> f64 {
    let (x, y) = (a.outcome.values.to_f64(), b.outcome.values.to_f64());
    x.iter().zip(&y).filter(|(p, q)| (**p <= 0.0) != (**q <= 0.0)).count() as f64 / x.len() as f64
}

/// Keeps a measured row and reports it.
fn record(rows: &mut Vec<Row>, done: &mut dyn FnMut(&Row), row: Row) {
    done(&row);
    rows.push(row);
}

/// A warm start from the solution `s` of `initial` (the job's own fine problem: a twin's
/// solution is exactly its own, and the warm start then knows it is the same problem).
fn warm_from(initial: &crate::app::resolve::Job, s: &Solved) -> WarmStart {
    let source = format!("the initial {} solve", s.problem.name);
    WarmStart::of(initial.fine(), &s.outcome, source)
}

/// Builds the table. `text` is the config, `overrides` its `--set`s, `updates` the `--set`s
/// of the updates. The `new` method uses `solve.refine` when given, else one level at
/// half resolution.
pub fn computation_table(text: &str, overrides: &[String], updates: &Updates) -> Result<Table> {
    computation_table_with(text, overrides, updates, &mut |_| {}, &mut Silent)
}

/// As [`computation_table`], calling `done` with each row as soon as it is measured (the
/// paper-grid table runs for minutes; the CLI prints these as progress) and `observer` at
/// every convergence check of every solve.
pub fn computation_table_with(
    text: &str,
    overrides: &[String],
    updates: &Updates,
    done: &mut dyn FnMut(&Row),
    observer: &mut dyn Observer,
) -> Result<Table> {
    let initial = Config::from_toml(text, overrides)?;
    // Warm starts from another bound and coarse levels speed up converging viability solves
    // only; elsewhere they are refused or dropped, and the table would measure nothing.
    if initial.solve.mode != crate::solve::problem::Mode::Viability || initial.solve.tolerance == 0.0 {
        return Err(Error::input(
            "solve.mode",
            format!(
                "the computation table measures warm starts and coarse-to-fine levels, which only converging \
                 viability solves use; this config is {} with solve.tolerance = {}",
                initial.solve.mode.name(),
                initial.solve.tolerance
            ),
        ));
    }
    let with = |update: &[String]| {
        let mut set = overrides.to_vec();
        set.extend(update.iter().cloned());
        set
    };
    let (with_update, with_local) = (with(&updates.global), with(&updates.local));
    let updated = Config::from_toml(text, &with_update)?;
    // The `new` method's levels: the config's `solve.refine`, or one level at half resolution.
    let staged = |set: &[String]| -> Result<Vec<crate::app::resolve::Job>> {
        let c = Config::from_toml(text, set)?;
        if !c.solve.refine.is_empty() {
            return c.jobs();
        }
        let half: Vec<usize> = c.grid.shape.iter().map(|&n| (n / 2 + 1).max(3)).collect();
        let mut set = set.to_vec();
        set.push(format!("solve.refine=[{half:?}]"));
        Config::from_toml(text, &set)?.jobs()
    };
    // Refinement is a property of the `new` method only.
    let fine = |c: &Config| -> Result<Vec<crate::app::resolve::Job>> {
        let mut jobs = c.jobs()?;
        for j in &mut jobs {
            j.coarse.clear();
        }
        Ok(jobs)
    };
    // A learned bound may be tighter than the old one somewhere: reset those nodes (exact
    // where the change does not reach); with a wider bound this keeps the whole warm start.
    let policy = OnTighter::Relax;
    let mut rows: Vec<Row> = Vec::new();
    let (prior_jobs, new_jobs) = (fine(&initial)?, staged(overrides)?);
    let (prior_up_jobs, new_up_jobs) = (fine(&updated)?, staged(&with_update)?);
    let local = !updates.local.is_empty();
    let (prior_loc_jobs, new_loc_jobs) = match local {
        true => (fine(&Config::from_toml(text, &with_local)?)?, staged(&with_local)?),
        false => (Vec::new(), Vec::new()),
    };
    let subsystem_name = |job: &crate::app::resolve::Job| {
        job.subsystem.as_ref().map_or_else(|| job.fine().name.clone(), |s| s.name.clone())
    };
    if let Some(unknown) = updates.only.iter().find(|o| !prior_jobs.iter().any(|j| &subsystem_name(j) == *o)) {
        let known: Vec<String> = prior_jobs.iter().map(subsystem_name).collect();
        return Err(Error::input(
            "--subsystem",
            format!("no subsystem `{unknown}`; this config has {}", known.join(", ")),
        ));
    }
    let mut names: Vec<String> = Vec::new();
    // The initial `prior` and `new` solves (the warm starts of the updates) of every
    // subsystem solved, and per subsystem which of them are its own (a twin's: the earlier
    // subsystem's that posed the same problems).
    let mut initials: Vec<(Solved, Solved)> = Vec::new();
    let mut initial_of: Vec<usize> = Vec::new();
    let mut owns: Vec<bool> = Vec::new();
    for (i, job) in prior_jobs.iter().enumerate() {
        let name = subsystem_name(job);
        names.push(name.clone());
        if !updates.only.is_empty() && !updates.only.contains(&name) {
            initial_of.push(usize::MAX); // never read: a skipped subsystem owns nothing
            owns.push(false);
            continue;
        }
        // Identical subsystems are solved once per phase: every job of those phases must
        // match (the quadrotor's x and y pose the same initial and global-update problems,
        // and different local ones when their winds differ).
        let same = |sets: &[&Vec<crate::app::resolve::Job>], j: usize| {
            sets.iter().filter(|jobs| !jobs.is_empty()).all(|jobs| same_job(&jobs[i], &jobs[j]))
        };
        let base = [&prior_jobs, &new_jobs, &prior_up_jobs, &new_up_jobs];
        let twin = (0..i).find(|&j| owns[j] && same(&base, j));
        let local_twin = twin.filter(|&j| same(&[&prior_loc_jobs, &new_loc_jobs], j));
        let copy = |j: usize, phases: &[&str], rows: &mut Vec<Row>, done: &mut dyn FnMut(&Row)| {
            let copied: Vec<Row> = rows
                .iter()
                .filter(|r| r.subsystem == names[j] && phases.contains(&r.phase.as_str()))
                .cloned()
                .collect();
            for r in copied {
                let row = Row {
                    subsystem: name.clone(),
                    seconds: 0.0,
                    stage_seconds: 0.0,
                    steps: 0,
                    node_updates: 0,
                    node_share: 0.0,
                    same_as: Some(names[j].clone()),
                    ..r
                };
                record(rows, done, row);
            }
        };
        let measure = |phase: &str, method: &str, s: &Solved, reference: &Solved| Row {
            subsystem: name.clone(),
            phase: phase.into(),
            method: method.into(),
            seconds: s.levels.iter().map(|l| l.seconds).sum(),
            stage_seconds: s.levels.iter().map(|l| l.stage_seconds).sum(),
            steps: s.levels.iter().map(|l| l.steps).sum(),
            node_updates: s.levels.iter().map(|l| l.node_updates).sum(),
            node_share: crate::app::output::share(
                s.levels.iter().map(|l| l.node_updates).sum(),
                s.levels.iter().map(|l| l.full_updates).sum(),
            ),
            converged: s.outcome.converged,
            safe_fraction: s.outcome.safe_fraction,
            label_difference: label_difference(s, reference),
            same_as: None,
        };
        match twin {
            Some(j) => {
                copy(j, &["initial", "update"], &mut rows, done);
                initial_of.push(initial_of[j]);
                owns.push(false);
            }
            None => {
                let prior = solve_job(job, None, policy, observer)?;
                record(&mut rows, done, measure("initial", "prior", &prior, &prior));
                let new = solve_job(&new_jobs[i], None, policy, observer)?;
                record(&mut rows, done, measure("initial", "new", &new, &prior));
                let prior_up = solve_job(&prior_up_jobs[i], None, policy, observer)?;
                record(&mut rows, done, measure("update", "prior", &prior_up, &prior_up));
                let warm_up = solve_job(&prior_up_jobs[i], Some(&warm_from(job, &prior)), policy, observer)?;
                record(&mut rows, done, measure("update", "warm", &warm_up, &prior_up));
                let new_up = solve_job(&new_up_jobs[i], Some(&warm_from(&new_jobs[i], &new)), policy, observer)?;
                record(&mut rows, done, measure("update", "new", &new_up, &prior_up));
                initial_of.push(initials.len());
                owns.push(true);
                initials.push((prior, new));
            }
        }
        if !local {
            continue;
        }
        if let Some(j) = local_twin {
            copy(j, &["local_update"], &mut rows, done);
            continue;
        }
        let (prior, new) = &initials[initial_of[i]];
        let prior_loc = solve_job(&prior_loc_jobs[i], None, policy, observer)?;
        record(&mut rows, done, measure("local_update", "prior", &prior_loc, &prior_loc));
        let warm_loc = solve_job(&prior_loc_jobs[i], Some(&warm_from(job, prior)), policy, observer)?;
        record(&mut rows, done, measure("local_update", "warm", &warm_loc, &prior_loc));
        let new_loc = solve_job(&new_loc_jobs[i], Some(&warm_from(&new_jobs[i], new)), policy, observer)?;
        record(&mut rows, done, measure("local_update", "new", &new_loc, &prior_loc));
    }
    Ok(Table { rows, update: updates.global.clone(), local_update: updates.local.clone() })
}

impl Table {
    /// Markdown: one row per subsystem and phase, seconds (steps, the share of a full march's
    /// node updates computed) per method, the node updates of `warm` and `new` as shares of
    /// `prior`'s, then totals per phase.
    pub fn markdown(&self) -> String {
        let mut out = String::from(
            "| subsystem | phase | prior s (steps, node share) | warm s (steps, node share) | new s (steps, node share) | node updates warm / new vs prior | new vs prior labels |\n",
        );
        out.push_str("|---|---|---|---|---|---|---|\n");
        let mut keys: Vec<(String, String)> = Vec::new();
        let mut phases: Vec<String> = Vec::new();
        for r in &self.rows {
            let k = (r.subsystem.clone(), r.phase.clone());
            if !keys.contains(&k) {
                keys.push(k);
            }
            if !phases.contains(&r.phase) {
                phases.push(r.phase.clone());
            }
        }
        let find =
            |s: &str, p: &str, m: &str| self.rows.iter().find(|r| r.subsystem == s && r.phase == p && r.method == m);
        let cell = |s: &str, p: &str, m: &str| {
            find(s, p, m).map_or("–".to_string(), |r| match &r.same_as {
                Some(twin) => format!("= {twin}"),
                None => format!("{:.3} ({}, {:.0}%)", r.seconds, r.steps, 100.0 * r.node_share),
            })
        };
        let share = |s: &str, p: &str, m: &str| match (find(s, p, m), find(s, p, "prior")) {
            (Some(r), Some(prior)) if r.same_as.is_none() && prior.node_updates > 0 => {
                format!("{:.0}%", 100.0 * r.node_updates as f64 / prior.node_updates as f64)
            }
            _ => "–".to_string(),
        };
        for (s, p) in &keys {
            let diff = find(s, p, "new").map_or(0.0, |r| r.label_difference);
            out.push_str(&format!(
                "| {s} | {p} | {} | {} | {} | {} / {} | {:.3}% |\n",
                cell(s, p, "prior"),
                cell(s, p, "warm"),
                cell(s, p, "new"),
                share(s, p, "warm"),
                share(s, p, "new"),
                100.0 * diff
            ));
        }
        for phase in &phases {
            let total = |m: &str| {
                let rows: Vec<&Row> = self.rows.iter().filter(|r| &r.phase == phase && r.method == m).collect();
                if rows.is_empty() {
                    "–".to_string()
                } else {
                    format!("{:.3}", rows.iter().map(|r| r.seconds).sum::<f64>())
                }
            };
            out.push_str(&format!(
                "| **total** | {phase} | {} | {} | {} | | |\n",
                total("prior"),
                total("warm"),
                total("new")
            ));
        }
        out
    }
}
