//! The seed paper's computation table for any config: the cost of an initial solve and of
//! an update after a new disturbance bound, by three methods —
//! `prior` (cold start on the fine grid), `warm` (warm start on the fine grid, update only)
//! and `new` (coarse-to-fine, warm-started in the update) — per (sub)problem.

use crate::app::config::Config;
use crate::app::run::{same_job, solve_job, Solved};
use crate::error::{Error, Result};
use crate::solve::problem::Silent;
use crate::solve::warm_start::{OnTighter, WarmStart};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Row {
    pub subsystem: String,
    pub phase: String,
    pub method: String,
    pub seconds: f64,
    pub steps: usize,
    /// Nodes × stages computed (what a full march computes: steps × stages × nodes).
    #[serde(default)]
    pub node_updates: u64,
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

fn warm_from(s: &Solved) -> WarmStart {
    let source = format!("the initial {} solve", s.problem.name);
    WarmStart::of(&s.problem, &s.outcome, source)
}

/// Builds the table. `text` is the config, `overrides` its `--set`s, `update` the `--set`s
/// of the update. The `new` method uses `solve.refine` when given, else one level at
/// half resolution.
pub fn computation_table(text: &str, overrides: &[String], update: &[String]) -> Result<Table> {
    computation_table_with(text, overrides, update, &mut |_| {})
}

/// As [`computation_table`], calling `done` with each row as soon as it is measured (the
/// paper-grid table runs for minutes; the CLI prints these as progress).
pub fn computation_table_with(
    text: &str,
    overrides: &[String],
    update: &[String],
    done: &mut dyn FnMut(&Row),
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
    let mut with_update = overrides.to_vec();
    with_update.extend(update.iter().cloned());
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
    let policy = OnTighter::Keep;
    let mut rows: Vec<Row> = Vec::new();
    let (prior_jobs, new_jobs) = (fine(&initial)?, staged(overrides)?);
    let (prior_up_jobs, new_up_jobs) = (fine(&updated)?, staged(&with_update)?);
    let mut names: Vec<String> = Vec::new();
    for (i, job) in prior_jobs.iter().enumerate() {
        let name = job.subsystem.as_ref().map_or_else(|| job.fine().name.clone(), |s| s.name.clone());
        names.push(name.clone());
        // Identical subsystems are solved once: every job of the table must match.
        let all = [&prior_jobs, &new_jobs, &prior_up_jobs, &new_up_jobs];
        if let Some(j) = (0..i).find(|&j| all.iter().all(|jobs| same_job(&jobs[i], &jobs[j]))) {
            let twin: Vec<Row> = rows.iter().filter(|r| r.subsystem == names[j]).cloned().collect();
            for r in twin {
                let row = Row {
                    subsystem: name.clone(),
                    seconds: 0.0,
                    steps: 0,
                    node_updates: 0,
                    same_as: Some(names[j].clone()),
                    ..r
                };
                done(&row);
                rows.push(row);
            }
            continue;
        }
        let mut push = |phase: &str, method: &str, s: &Solved, reference: &Solved| {
            let row = Row {
                subsystem: name.clone(),
                phase: phase.into(),
                method: method.into(),
                seconds: s.levels.iter().map(|l| l.seconds).sum(),
                steps: s.levels.iter().map(|l| l.steps).sum(),
                node_updates: s.levels.iter().map(|l| l.node_updates).sum(),
                converged: s.outcome.converged,
                safe_fraction: s.outcome.safe_fraction,
                label_difference: label_difference(s, reference),
                same_as: None,
            };
            done(&row);
            rows.push(row);
        };
        let prior = solve_job(job, None, policy, &mut Silent)?;
        push("initial", "prior", &prior, &prior);
        let new = solve_job(&new_jobs[i], None, policy, &mut Silent)?;
        push("initial", "new", &new, &prior);
        let prior_up = solve_job(&prior_up_jobs[i], None, policy, &mut Silent)?;
        push("update", "prior", &prior_up, &prior_up);
        let warm_up = solve_job(&prior_up_jobs[i], Some(&warm_from(&prior)), policy, &mut Silent)?;
        push("update", "warm", &warm_up, &prior_up);
        let new_up = solve_job(&new_up_jobs[i], Some(&warm_from(&new)), policy, &mut Silent)?;
        push("update", "new", &new_up, &prior_up);
    }
    Ok(Table { rows, update: update.to_vec() })
}

impl Table {
    /// Markdown: one row per subsystem and phase, seconds (steps) per method, then totals.
    pub fn markdown(&self) -> String {
        let mut out = String::from(
            "| subsystem | phase | prior s (steps) | warm s (steps) | new s (steps) | new vs prior labels |\n",
        );
        out.push_str("|---|---|---|---|---|---|\n");
        let mut keys: Vec<(String, String)> = Vec::new();
        for r in &self.rows {
            let k = (r.subsystem.clone(), r.phase.clone());
            if !keys.contains(&k) {
                keys.push(k);
            }
        }
        let cell = |s: &str, p: &str, m: &str| {
            self.rows.iter().find(|r| r.subsystem == s && r.phase == p && r.method == m).map_or(
                "–".to_string(),
                |r| match &r.same_as {
                    Some(twin) => format!("= {twin}"),
                    None => format!("{:.3} ({})", r.seconds, r.steps),
                },
            )
        };
        for (s, p) in &keys {
            let diff = self
                .rows
                .iter()
                .find(|r| &r.subsystem == s && &r.phase == p && r.method == "new")
                .map_or(0.0, |r| r.label_difference);
            out.push_str(&format!(
                "| {s} | {p} | {} | {} | {} | {:.3}% |\n",
                cell(s, p, "prior"),
                cell(s, p, "warm"),
                cell(s, p, "new"),
                100.0 * diff
            ));
        }
        for phase in ["initial", "update"] {
            let total = |m: &str| {
                let rows: Vec<&Row> = self.rows.iter().filter(|r| r.phase == phase && r.method == m).collect();
                if rows.is_empty() {
                    "–".to_string()
                } else {
                    format!("{:.3}", rows.iter().map(|r| r.seconds).sum::<f64>())
                }
            };
            out.push_str(&format!(
                "| **total** | {phase} | {} | {} | {} | |\n",
                total("prior"),
                total("warm"),
                total("new")
            ));
        }
        out
    }
}
