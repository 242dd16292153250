//! The library's front door: config in, solved problems and files out. The CLI and the
//! examples call these.

use crate::config::Config;
use crate::dynamics::System;
use crate::error::{Error, Result};
use crate::output::{write_npy, ProblemReport, Report};
use crate::problem::{Observer, Outcome, Problem};
use std::path::Path;
use std::time::Instant;

/// A solved problem with the model it was solved for.
pub struct Solved {
    pub system: System,
    pub problem: Problem,
    pub outcome: Outcome,
}

impl Solved {
    pub fn report(&self) -> ProblemReport {
        ProblemReport::new(&self.problem, self.system.state_names(), &self.outcome)
    }
}

/// Validates and solves every problem a config defines (one today; decomposed configs
/// will define one per subsystem).
pub fn solve_config(config: &Config, observer: &mut dyn Observer) -> Result<Vec<Solved>> {
    let (system, problem) = config.resolve()?;
    let outcome = system.solve(&problem, None, observer)?;
    Ok(vec![Solved { system, problem, outcome }])
}

/// Writes `DIR/<name>.npy` per problem and `DIR/report.json`.
pub fn write_outputs(dir: &Path, solved: &[Solved], seconds: f64) -> Result<Report> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    for s in solved {
        write_npy(&dir.join(format!("{}.npy", s.problem.name)), s.problem.grid.shape(), &s.outcome.values)?;
    }
    let report = Report { problems: solved.iter().map(Solved::report).collect(), seconds };
    report.write(dir)?;
    Ok(report)
}

/// `hjr solve`: load, validate, solve, write. Nothing is written unless everything before
/// the write succeeded.
pub fn solve_file(path: &Path, overrides: &[String], out: &Path, observer: &mut dyn Observer) -> Result<Report> {
    let clock = Instant::now();
    let config = Config::from_file(path, overrides)?;
    if out.exists() && !out.is_dir() {
        return Err(Error::input("--out", format!("{} exists and is not a directory", out.display())));
    }
    let solved = solve_config(&config, observer)?;
    write_outputs(out, &solved, clock.elapsed().as_secs_f64())
}
