//! `hjr verify` on an output directory: rebuild each problem from the config `hjr solve`
//! saved there, with the disturbance bounds that were solved, check it by simulation
//! (`safety::verify`), and write `verify.json`.

use crate::error::{Error, Result};
use crate::model::shape::Shape;
use crate::safety::control::SafetyController;
use crate::safety::verify::{verify, verify_joint, Settings, Verification};
use serde::{Deserialize, Serialize};

/// The verification of a whole output directory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// Which solve was checked: the FNV-1a digest of the `report.json` beside it (`hjr solve`
    /// also removes a `verify.json` when it writes a new solve into the folder).
    #[serde(default)]
    pub solve: String,
    pub problems: Vec<Verification>,
}

/// The FNV-1a 64-bit digest of `DIR/report.json`, in hex: names the solve a derived file
/// describes.
pub fn report_digest(dir: &std::path::Path) -> Result<String> {
    let path = dir.join("report.json");
    let bytes = std::fs::read(&path).map_err(|e| Error::io(&path, e))?;
    let hash = bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| (h ^ b as u64).wrapping_mul(0x0100_0000_01b3));
    Ok(format!("{hash:016x}"))
}

/// The bounds a solve used, by problem name, with the grid they lie on.
type Recorded = std::collections::HashMap<String, (crate::numerics::grid::Grid, crate::numerics::field::NodeBoxes)>;

/// What `hjr solve` saved in `dir`: its config (only the config's own grid: coarse levels
/// need not be rebuilt), its report, and the bounds it solved (learned ones are read back,
/// never refitted from today's data file).
fn saved(dir: &std::path::Path) -> Result<(crate::app::config::Config, crate::app::output::Report, Recorded)> {
    let config_path = dir.join("config.toml");
    let text = std::fs::read_to_string(&config_path).map_err(|_| {
        Error::input(
            config_path.display().to_string(),
            "missing: hjr reads the config that `hjr solve` saves beside its outputs (re-run the solve)",
        )
    })?;
    let mut config = crate::app::config::Config::from_toml(&text, &[])?;
    config.solve.refine.clear();
    let report = crate::app::output::Report::read(dir)?;
    let mut recorded = Recorded::new();
    for entry in &report.problems {
        if let Some(bounds) = entry.read_bounds(dir, &entry.grid.grid()?)? {
            recorded.insert(entry.name.clone(), (entry.grid.grid()?, bounds));
        }
    }
    Ok((config, report, recorded))
}

/// The saved config's jobs with the bounds that were solved.
fn jobs_as_solved(config: &crate::app::config::Config, recorded: &Recorded) -> Result<Vec<crate::app::resolve::Job>> {
    config.jobs_with_bounds(&|name, grid| {
        recorded
            .get(name)
            .filter(|(g, _)| g == grid)
            .map(|(_, b)| crate::numerics::field::DisturbanceBounds::PerNode(b.clone()))
    })
}

/// The problems of a solved directory as they were solved: the saved config and its jobs,
/// with the disturbance bounds the solve used (for controllers and filters outside `hjr`).
pub fn saved_jobs(dir: &std::path::Path) -> Result<(crate::app::config::Config, Vec<crate::app::resolve::Job>)> {
    let (config, _, recorded) = saved(dir)?;
    let jobs = jobs_as_solved(&config, &recorded)?;
    Ok((config, jobs))
}

/// The rollouts' default length for a solved directory: the solve's horizon for a set that
/// claims one (every mode but a time-invariant safe set), else 10 s.
pub fn default_horizon(dir: &std::path::Path) -> Result<f64> {
    let solved = crate::app::output::Report::read(dir)?;
    let finite = |p: &crate::app::output::ProblemReport| p.mode != "viability" || !p.time_varying.is_empty();
    Ok(solved.problems.iter().find(|p| finite(p)).map_or(10.0, |p| p.horizon))
}

/// Checks every viability problem of an output directory (or the one named `name`), using
/// the config `hjr solve` saved there (`DIR/config.toml`); writes `DIR/verify.json`.
pub fn verify_dir(dir: &std::path::Path, name: Option<&str>, settings: &Settings) -> Result<Report> {
    let (config, report, recorded) = saved(dir)?;
    if let Some(n) = name {
        if !report.problems.iter().any(|p| p.name == n) {
            let names: Vec<&str> = report.problems.iter().map(|p| p.name.as_str()).collect();
            return Err(Error::input(
                "--name",
                format!("no problem `{n}` in {}; it has {}", dir.display(), names.join(", ")),
            ));
        }
    }
    use crate::solve::problem::Mode;
    if config.solve.mode == Mode::ReachSet {
        return Err(Error::input(
            "solve.mode",
            "a reach set (the states that reach the target at exactly the horizon) has no simulation check yet: \
             `hjr verify` checks viability (rollouts stay in the constraint set), avoid (rollouts from outside \
             the tube stay out of the target), reach and reach_avoid (rollouts reach the target, never entering \
             the obstacle), forward_set and forward_tube (rollouts from the initial set stay in the set); solve \
             the reach tube (mode = \"reach\") to check it",
        ));
    }
    if config.solve.mode != Mode::Viability {
        return verify_tube_dir(dir, &config, &recorded, name, settings);
    }
    let full_shape =
        config.constraint.as_deref().ok_or_else(|| Error::input("constraint", "the saved config has no constraint"))?;
    let mut out: Vec<Verification> = Vec::new();
    let jobs = jobs_as_solved(&config, &recorded)?;
    let mut parts_data: Vec<(crate::model::dynamics::Subsystem, &crate::app::resolve::Job, Vec<f64>)> = Vec::new();
    for (n, job) in jobs.iter().enumerate() {
        let problem = job.fine();
        if name.is_some_and(|n| n != problem.name) || !report.problems.iter().any(|p| p.name == problem.name) {
            continue;
        }
        let (entry, grid, values) = crate::app::output::Report::load(dir, Some(&problem.name))?;
        let values = values.to_f64();
        // A subsystem identical to one already checked (the quadrotor's y to x): the same job
        // (`same_job`, what `solve` shares) with the same values rolls out the same, so its
        // result is shared.
        let twin = (0..n).find(|&i| crate::app::run::same_job(&jobs[i], job));
        let checked = twin.and_then(|i| parts_data.iter().find(|(_, j, _)| std::ptr::eq(*j, &jobs[i])));
        if let (Some((_, twin_job, twin_values)), Some(sub)) = (checked, &job.subsystem) {
            let twin_name = twin_job.fine().name.clone();
            if *twin_values == values {
                if let Some(v) = out.iter().find(|v| v.name == twin_name).cloned() {
                    out.push(Verification { name: problem.name.clone(), same_as: Some(twin_name), seconds: 0.0, ..v });
                    parts_data.push((sub.clone(), job, values));
                    continue;
                }
            }
        }
        if grid != problem.grid {
            return Err(Error::input(problem.name.clone(), "the value file's grid differs from the saved config's"));
        }
        let projected;
        let shape: &dyn Shape = match &job.subsystem {
            Some(sub) => {
                projected = full_shape.project(&sub.states)?;
                &*projected
            }
            None => full_shape,
        };
        let frames = read_frames(dir, &entry, &grid)?;
        let schedule = schedule(&entry, &grid, &frames);
        out.push(verify(&job.system, problem, shape, &values, schedule, settings)?);
        if let Some(sub) = &job.subsystem {
            parts_data.push((sub.clone(), job, values));
        }
    }
    // Decomposed: also check the full model with all subsystem controllers at once.
    if name.is_none() && !parts_data.is_empty() && parts_data.len() == jobs.len() {
        let full = config.dynamics.build()?;
        let parts: Vec<(crate::model::dynamics::Subsystem, SafetyController)> = parts_data
            .iter()
            .map(|(sub, job, values)| (sub.clone(), SafetyController::new(&job.system, job.fine(), values)))
            .collect();
        out.push(verify_joint(&format!("{} (joint)", config.name), &full, &parts, full_shape, settings)?);
    }
    written(dir, out)
}

/// A set the saved config must have, by its table's name.
fn saved_shape<'a>(key: &str, shape: &'a Option<Box<dyn Shape>>) -> Result<&'a dyn Shape> {
    shape.as_deref().ok_or_else(|| Error::input(key.to_string(), format!("the saved config has no [{key}]")))
}

/// `V` at the saved times of a solve that kept them (`solve.save_times`), stacked.
fn read_frames(
    dir: &std::path::Path,
    entry: &crate::app::output::ProblemReport,
    grid: &crate::numerics::grid::Grid,
) -> Result<Option<Vec<f64>>> {
    let Some(file) = &entry.times_file else { return Ok(None) };
    let path = dir.join(file);
    let (shape, stacked) = crate::app::output::read_npy(&path)?;
    let want: Vec<usize> = [entry.save_times.len()].into_iter().chain(grid.shape().iter().copied()).collect();
    if shape != want {
        return Err(Error::input(path.display().to_string(), format!("expected shape {want:?}, got {shape:?}")));
    }
    Ok(Some(stacked.to_f64()))
}

/// The saved values as a controller's schedule.
fn schedule<'a>(
    entry: &'a crate::app::output::ProblemReport,
    grid: &crate::numerics::grid::Grid,
    frames: &'a Option<Vec<f64>>,
) -> Option<crate::safety::control::Schedule<'a>> {
    frames.as_ref().map(|f| crate::safety::control::Schedule {
        times: &entry.save_times,
        frames: f.chunks_exact(grid.len()).collect(),
    })
}

/// `hjr verify` for an avoid, reach, reach-avoid or forward solve (one problem: these modes
/// are not decomposed).
fn verify_tube_dir(
    dir: &std::path::Path,
    config: &crate::app::config::Config,
    recorded: &Recorded,
    name: Option<&str>,
    settings: &Settings,
) -> Result<Report> {
    use crate::solve::problem::Mode;
    // Checked against the bounds that were solved, as for safe sets.
    let mut jobs = jobs_as_solved(config, recorded)?;
    if jobs.len() != 1 {
        return Err(Error::input("solve.decompose", "only a viability solve is decomposed"));
    }
    let job = jobs.remove(0);
    let (system, problem) = (job.system, job.fine);
    if name.is_some_and(|n| n != problem.name) {
        return Err(Error::input("--name", format!("no problem `{}` in {}", name.unwrap_or(""), dir.display())));
    }
    let (entry, grid, values) = crate::app::output::Report::load(dir, Some(&problem.name))?;
    if grid != problem.grid {
        return Err(Error::input(problem.name.clone(), "the value file's grid differs from the saved config's"));
    }
    // The values at the saved times, when the solve kept them: the controller then follows
    // the value for the time left.
    let frames = read_frames(dir, &entry, &grid)?;
    let schedule = schedule(&entry, &grid, &frames);
    let values = values.to_f64();
    use crate::safety::verify::{verify_avoid, verify_forward, verify_reach};
    let checked = match problem.mode {
        Mode::Avoid => {
            verify_avoid(&system, &problem, saved_shape("target", &config.target)?, &values, schedule, settings)?
        }
        Mode::ForwardSet | Mode::ForwardTube => {
            verify_forward(&system, &problem, saved_shape("initial", &config.initial)?, &values, schedule, settings)?
        }
        _ => verify_reach(
            &system,
            &problem,
            saved_shape("target", &config.target)?,
            config.obstacle.as_deref(),
            &values,
            schedule,
            settings,
        )?,
    };
    written(dir, vec![checked])
}

/// The verification of `dir`'s solve, written to `DIR/verify.json`.
fn written(dir: &std::path::Path, problems: Vec<Verification>) -> Result<Report> {
    let report = Report { solve: report_digest(dir)?, problems };
    let json = serde_json::to_string_pretty(&report).map_err(|e| Error::io(dir, e))?;
    crate::app::output::write_atomically(&dir.join("verify.json"), |w| std::io::Write::write_all(w, json.as_bytes()))?;
    Ok(report)
}
