//! The library's front door: config in, solved problems and files out. The CLI and the
//! examples call these. Coarse-to-fine levels and warm starts are driven here.

use crate::app::config::Config;
use crate::app::output::{write_npy, LevelReport, ProblemReport, Report};
use crate::app::resolve::Job;
use crate::error::{Error, Result};
use crate::numerics::field::DisturbanceBounds;
use crate::numerics::scalar::Values;
use crate::solve::problem::{Observer, Outcome, Problem};
use crate::solve::system::System;
use crate::solve::warm_start::{prepare, OnTighter, Prepared, WarmReport, WarmStart};
use std::path::Path;
use std::time::Instant;

/// A solved problem with the model it was solved for.
pub struct Solved {
    pub system: System,
    pub problem: Problem,
    pub outcome: Outcome,
    /// One entry per refinement level, coarsest first (the last is `outcome`'s).
    pub levels: Vec<LevelReport>,
    pub warm_start: Option<WarmReport>,
    /// Set when this problem was identical to an earlier one and reuses its solution.
    pub same_as: Option<String>,
}

impl Solved {
    pub fn report(&self) -> ProblemReport {
        let mut r = ProblemReport::new(&self.problem, self.system.state_names(), &self.outcome);
        r.seconds = self.levels.iter().map(|l| l.seconds).sum();
        r.stage_seconds = self.levels.iter().map(|l| l.stage_seconds).sum();
        r.node_updates = self.levels.iter().map(|l| l.node_updates).sum();
        r.full_updates = self.levels.iter().map(|l| l.full_updates).sum();
        r.node_share = crate::app::output::share(r.node_updates, r.full_updates);
        r.levels = self.levels.clone();
        r.warm_start = self.warm_start.clone();
        r.same_as = self.same_as.clone();
        r
    }
}

/// Solves a job: each refinement level to convergence, resampled to warm-start the next;
/// the first level starts from `warm` (per `policy`) or from `c`.
pub fn solve_job(
    job: &Job,
    warm: Option<&WarmStart>,
    policy: OnTighter,
    observer: &mut dyn Observer,
) -> Result<Solved> {
    let first = job.coarse.first().unwrap_or(&job.fine);
    let (mut start, warm_report) = match warm {
        // Refused whatever the start (the README's promise), not only when one is used: a
        // time-varying problem starts from its set at the horizon.
        Some(_) if first.time_varying.is_some() => {
            return Err(Error::input(
                "--warm-start",
                "a time-varying problem starts from its set at the horizon: it has no warm start",
            ))
        }
        Some(w) => {
            let (values, report) = prepare(w, first, policy)?;
            (values, Some(report))
        }
        None => (None, None),
    };
    let mut levels = Vec::with_capacity(job.coarse.len() + 1);
    let mut solve_level = |problem: &Problem, start: &Option<Prepared>| -> Result<Outcome> {
        let from = start.as_ref().map(Prepared::start);
        let outcome = job.system.solve_from(problem, from, observer)?;
        levels.push(LevelReport {
            shape: problem.grid.shape().to_vec(),
            converged: outcome.converged,
            horizon: outcome.horizon,
            steps: outcome.steps,
            node_updates: outcome.node_updates,
            full_updates: outcome.full_updates,
            seconds: outcome.seconds,
            stage_seconds: outcome.stage_seconds,
        });
        Ok(outcome)
    };
    for (i, problem) in job.coarse.iter().enumerate() {
        let outcome = solve_level(problem, &start)?;
        // A finer level continues a converged coarser one (same problem: its pseudo-time
        // clock goes on); a level the horizon cut off says nothing about the finer grid's
        // answer at that horizon, so the next one starts from c.
        let next = job.coarse.get(i + 1).unwrap_or(&job.fine);
        start = if outcome.converged {
            let v = outcome.values.to_f64();
            Some(Prepared::new(Values::F64(problem.grid.resample(&v, &next.grid)?), outcome.horizon))
        } else {
            None
        };
    }
    let (outcome, problem) = (solve_level(&job.fine, &start)?, &job.fine);
    Ok(Solved {
        system: job.system.clone(),
        problem: problem.clone(),
        outcome,
        levels,
        warm_start: warm_report,
        same_as: None,
    })
}

/// Validates and solves every problem a config defines.
pub fn solve_config(config: &Config, observer: &mut dyn Observer) -> Result<Vec<Solved>> {
    solve_config_from(config, None, observer)
}

/// As [`solve_config`], warm-starting each problem from the same-named problem in
/// `previous` (a directory written by an earlier solve).
pub fn solve_config_from(config: &Config, previous: Option<&Path>, observer: &mut dyn Observer) -> Result<Vec<Solved>> {
    let jobs = config.jobs()?;
    let warm: Vec<Option<WarmStart>> = jobs
        .iter()
        .map(|job| previous.map(|dir| load_warm_start(dir, &job.fine().name)).transpose())
        .collect::<Result<_>>()?;
    let mut solved: Vec<Solved> = Vec::with_capacity(jobs.len());
    for (i, (job, w)) in jobs.iter().zip(&warm).enumerate() {
        // Identical subsystems (the quadrotor's x and y) are solved once.
        let twin = (0..i).find(|&j| same_warm_start(w.as_ref(), warm[j].as_ref()) && same_job(job, &jobs[j]));
        let result = match twin {
            Some(j) => {
                let source = &solved[j];
                let mut problem = source.problem.clone();
                problem.name = job.fine().name.clone();
                problem.fingerprint = job.fine().fingerprint.clone();
                Solved {
                    system: job.system.clone(),
                    problem,
                    outcome: source.outcome.clone(),
                    levels: source
                        .levels
                        .iter()
                        .map(|l| LevelReport {
                            seconds: 0.0,
                            stage_seconds: 0.0,
                            node_updates: 0,
                            full_updates: 0,
                            ..l.clone()
                        })
                        .collect(),
                    warm_start: source.warm_start.clone(),
                    same_as: Some(source.problem.name.clone()),
                }
            }
            None => solve_job(job, w.as_ref(), config.solve.on_tighter, observer)?,
        };
        solved.push(result);
    }
    Ok(solved)
}

fn same_warm_start(a: Option<&WarmStart>, b: Option<&WarmStart>) -> bool {
    match (a, b) {
        (None, None) => true,
        (Some(a), Some(b)) => {
            a.grid == b.grid
                && a.values == b.values
                && a.bound == b.bound
                && a.horizon == b.horizon
                && a.converged == b.converged
        }
        _ => false,
    }
}

/// Two jobs pose the same problem: equal levels (grids, `c`, bounds, settings) and models
/// whose control sets and control-affine terms agree at every node of every level's grid —
/// exactly what the solver reads, so the solutions are identical.
pub fn same_job(a: &Job, b: &Job) -> bool {
    use rayon::prelude::*;
    let same_levels = a.coarse.len() == b.coarse.len()
        && a.levels().zip(b.levels()).all(|(p, q)| {
            p.grid == q.grid
                && p.mode == q.mode
                && p.scheme == q.scheme
                && p.stop == q.stop
                && p.precision == q.precision
                && p.disturbance == q.disturbance
                && p.set_values == q.set_values
                && p.value_cap == q.value_cap
                && p.obstacle_values == q.obstacle_values
                // A time-varying problem is never shared: its shapes have no equality.
                && p.time_varying.is_none()
                && q.time_varying.is_none()
        });
    if !same_levels || a.system.dims() != b.system.dims() || a.system.control() != b.system.control() {
        return false;
    }
    let dims = a.system.dims();
    a.levels().all(|level| {
        let grid = &level.grid;
        // Buffers per rayon job, not per node: this compares millions of nodes.
        let buffers = || {
            let terms = || crate::model::dynamics::AffineTerms::new(dims);
            (vec![0.0; grid.ndim()], terms(), terms())
        };
        (0..grid.len())
            .into_par_iter()
            .map_init(buffers, |(x, s, t), n| {
                grid.node(n, x);
                s.clear();
                t.clear();
                a.system.affine(x, s) && b.system.affine(x, t) && s.f0 == t.f0 && s.g == t.g && s.h == t.h
            })
            .all(|same| same)
    })
}

/// Reads problem `name` of an earlier solve as a warm start.
pub fn load_warm_start(dir: &Path, name: &str) -> Result<WarmStart> {
    let (entry, grid, values) = Report::load(dir, Some(name)).map_err(|e| {
        if e.key == "--name" {
            Error::input("--warm-start", e.message)
        } else {
            e
        }
    })?;
    let node_bounds = entry.read_bounds(dir, &grid)?;
    let source = dir.join(&entry.value_file).display().to_string();
    Ok(WarmStart {
        grid,
        values,
        bound: entry.disturbance,
        node_bounds,
        fingerprint: entry.fingerprint,
        horizon: entry.horizon,
        converged: entry.converged,
        source,
    })
}

/// Writes `DIR/<name>.npy` per problem and `DIR/report.json`.
pub fn write_outputs(dir: &Path, solved: &[Solved], seconds: f64) -> Result<Report> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let mut problems = Vec::with_capacity(solved.len());
    for s in solved {
        let grid = &s.problem.grid;
        write_npy(&dir.join(format!("{}.npy", s.problem.name)), grid.shape(), &s.outcome.values)?;
        let mut report = s.report();
        if let DisturbanceBounds::PerNode(b) = &s.problem.disturbance {
            let file = format!("{}.bounds.npy", s.problem.name);
            let shape: Vec<usize> = [2, b.dim].into_iter().chain(grid.shape().iter().copied()).collect();
            write_npy(&dir.join(&file), &shape, &Values::F64([b.lo.as_slice(), b.hi.as_slice()].concat()))?;
            report.bounds_file = Some(file);
        }
        if !s.outcome.saved.is_empty() {
            let file = format!("{}.times.npy", s.problem.name);
            let shape: Vec<usize> = [s.outcome.saved.len()].into_iter().chain(grid.shape().iter().copied()).collect();
            write_npy(&dir.join(&file), &shape, &Values::stacked(&s.outcome.saved))?;
            report.times_file = Some(file);
        }
        for k in 0..grid.ndim() {
            let file = format!("{}.axis{k}.npy", s.problem.name);
            write_npy(&dir.join(&file), &[grid.shape()[k]], &Values::F64(grid.axis_coordinates(k)))?;
            report.axis_files.push(file);
        }
        problems.push(report);
    }
    let report = Report { problems, seconds };
    report.write(dir)?;
    Ok(report)
}

/// `hjr solve`: load, validate, solve, write. Nothing is written unless everything before
/// the write succeeded.
pub fn solve_file(
    path: &Path,
    overrides: &[String],
    out: &Path,
    warm_start: Option<&Path>,
    observer: &mut dyn Observer,
) -> Result<Report> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    solve_toml(&text, &path.display().to_string(), overrides, out, warm_start, observer)
}

/// [`solve_file`] on a config's text; `source` names it where an error has no key.
pub fn solve_toml(
    text: &str,
    source: &str,
    overrides: &[String],
    out: &Path,
    warm_start: Option<&Path>,
    observer: &mut dyn Observer,
) -> Result<Report> {
    let clock = Instant::now();
    let config = Config::from_toml(text, overrides).map_err(|mut e| {
        if e.key.is_empty() {
            e.key = source.to_string();
        }
        e
    })?;
    if out.exists() && !out.is_dir() {
        return Err(Error::input("--out", format!("{} exists and is not a directory", out.display())));
    }
    let effective = Config::effective_toml(text, overrides)?;
    let solved = solve_config_from(&config, warm_start, observer)?;
    let report = write_outputs(out, &solved, clock.elapsed().as_secs_f64())?;
    crate::app::output::write_atomically(&out.join("config.toml"), |w| {
        std::io::Write::write_all(w, effective.as_bytes())
    })?;
    // A verification of the previous solve in this folder describes another solve now.
    let stale = out.join("verify.json");
    if stale.exists() {
        std::fs::remove_file(&stale).map_err(|e| Error::io(&stale, e))?;
    }
    Ok(report)
}
