//! `hjr learn`: run the safe-learning loop and write its log, its updates and its summary.

use hjr::app::output::write_atomically;
use hjr::safety::best_effort::Cause;
use hjr::{Error, Result};
use hjr_learn::experiment::{Step, UpdateRow};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::{IsTerminal, Write};
use std::path::Path;

/// A progress bar on a terminal's stderr (none when `quiet` or not a terminal).
pub(crate) fn progress_bar(quiet: bool) -> Option<ProgressBar> {
    (!quiet && std::io::stderr().is_terminal()).then(|| {
        let bar = ProgressBar::with_draw_target(Some(1000), ProgressDrawTarget::stderr());
        bar.set_style(
            ProgressStyle::with_template("{spinner} {msg} [{bar:30}] eta {eta}")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        bar
    })
}

pub fn run(config: &Path, out: &Path, seed: Option<u64>, set: &[String], quiet: bool) -> Result<()> {
    let mut overrides = set.to_vec();
    if let Some(seed) = seed {
        overrides.push(format!("run.seed={seed}"));
    }
    let text = std::fs::read_to_string(config).map_err(|e| Error::io(config, e))?;
    let table = hjr::app::config::parse_table(&text).map_err(|mut e| {
        e.key = config.display().to_string();
        e
    })?;
    if hjr_learn::quad10d::is_quad10d(&table) {
        let config = hjr_learn::quad10d::Quad10DConfig::from_table(table, &overrides)?;
        return crate::learn10d::run(&config, out, quiet);
    }
    let config = hjr_learn::LearnConfig::from_file(config, &overrides)?;
    if out.exists() && !out.is_dir() {
        return Err(Error::input("--out", format!("{} exists and is not a directory", out.display())));
    }
    let bar = progress_bar(quiet);
    let mut progress = |t: f64, total: f64| {
        if let Some(bar) = &bar {
            bar.set_position((t / total * 1000.0) as u64);
            bar.set_message(format!("{}: t {t:.0}/{total:.0} s", config.name));
        }
    };
    let outcome = hjr_learn::experiment::run(&config, &mut progress);
    if let Some(bar) = &bar {
        bar.finish_and_clear();
    }
    let outcome = outcome?;
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    write_atomically(&out.join("log.csv"), |w| write_log(w, &outcome.steps))?;
    write_atomically(&out.join("updates.csv"), |w| write_updates(w, &outcome.updates))?;
    let json = serde_json::to_string_pretty(&outcome.summary).map_err(|e| Error::io(out, e))?;
    write_atomically(&out.join("summary.json"), |w| w.write_all(json.as_bytes()))?;
    crate::learn_plot::figures(out, &config.name, &outcome, config.wind.shift_time)?;
    let s = &outcome.summary;
    println!(
        "{}: {} violations in {} steps; overrides {:.1}% -> {:.1}% (first/last tenth of training); tracking RMSE {:.3} -> {:.3} m; \
         {} updates (warm {:.3} s, cold {:.3} s, latency median {:.3} s), {} contractions; {:.1} s -> {}",
        config.name,
        s.violations,
        s.steps,
        100.0 * s.override_fraction_first_tenth,
        100.0 * s.override_fraction_last_tenth,
        s.rmse_early,
        s.rmse_late,
        s.updates,
        s.update_seconds_warm,
        s.update_seconds_cold,
        s.update_latency_median,
        s.contractions,
        s.wall_seconds,
        out.display()
    );
    if config.filter.margin < s.margin_needed {
        eprintln!(
            "note: filter.margin = {} is below {:.3}, the most one control period can move V near the set's edge: \
             the state may cross the level between two checks (violations counted: {}); raise filter.margin or \
             shorten run.control_period",
            config.filter.margin, s.margin_needed, s.violations
        );
    }
    if let Some(at) = s.first_no_safe_set_at {
        eprintln!(
            "warning: the learned bound leaves NO SAFE SET: {} updates came back empty, the first at t = {at:.2} s \
             (updates.csv: why); {}",
            s.no_safe_set_updates,
            if config.filter.best_effort {
                "the vehicle flew best effort until a safe set landed (log.csv: best_effort)"
            } else {
                "the filter flew on the value function in force, whose guarantee those data break (filter.best_effort = false)"
            }
        );
    }
    best_effort_warning(s.best_effort_from, s.best_effort_cause, &s.best_effort_steps.to_string());
    if s.failed_updates > s.no_safe_set_updates {
        eprintln!(
            "note: {} updates failed (e.g. did not converge by solve.horizon: their sets could be too large) and were \
             not used; the value function in force stayed, and so did a contracted level (updates.csv)",
            s.failed_updates - s.no_safe_set_updates
        );
    }
    if s.pinned_samples_max > 0 {
        eprintln!(
            "note: the GP's data kept up to {} samples past learning.max_samples = {}: their measurements had left \
             the bound, and the update that releases the level must have learned them (updates.csv: pinned)",
            s.pinned_samples_max, config.learning.max_samples
        );
    }
    if s.released_uncovered > 0 {
        eprintln!(
            "note: {} measurements that left the bound were still outside the learned bound that released the level \
             (the GP took them for noise); `--set learning.release=\"covered\"` releases only when a bound holds them all",
            s.released_uncovered
        );
    }
    check_violations(s.violations, s.first_violation_at, config.run.expect_violations)
}

/// The loud line of a run that flew best effort: when it began, why, and for how long
/// (`steps`: a count, or one per subsystem).
pub(crate) fn best_effort_warning(from: Option<f64>, cause: Option<Cause>, steps: &str) {
    if let (Some(at), Some(cause)) = (from, cause) {
        eprintln!(
            "warning: BEST EFFORT from t = {at:.2} s ({}): {steps} control steps flew the safety input of the latest \
             value function, which guarantees nothing under these data (log.csv: best_effort)",
            match cause {
                Cause::NoSafeSet => "an update found no safe set",
                Cause::OutOfTime =>
                    "a measured disturbance, held, would carry the state out before an update could land",
            }
        );
    }
}

/// A run with violations fails (exit 1, its outputs written) unless its config expects them.
pub(crate) fn check_violations(violations: usize, first: Option<f64>, expected: bool) -> Result<()> {
    match first {
        Some(at) if violations > 0 && !expected => Err(Error::numerical(format!(
            "{violations} control steps ended outside the constraint set, the first at t = {at:.2} s (the outputs \
             are written); set run.expect_violations = true for a study that expects them"
        ))),
        _ => Ok(()),
    }
}

fn write_log(w: &mut dyn Write, steps: &[Step]) -> std::io::Result<()> {
    writeln!(w, "t,z,vz,ref,u_perf,u,override,value,level,d_meas,d_lo,d_hi,wind,z_safe_lo,z_safe_hi,best_effort")?;
    for s in steps {
        writeln!(
            w,
            "{:.2},{:.6},{:.6},{:.6},{:.6},{:.6},{},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.4},{:.4},{}",
            s.t,
            s.z,
            s.vz,
            s.reference,
            s.u_perf,
            s.u,
            s.overridden as u8,
            s.value,
            s.level,
            s.d_meas,
            s.d_lo,
            s.d_hi,
            s.wind,
            s.z_safe_lo,
            s.z_safe_hi,
            s.best_effort as u8
        )?;
    }
    Ok(())
}

fn write_updates(w: &mut dyn Write, updates: &[UpdateRow]) -> std::io::Result<()> {
    writeln!(w, "t_start,t_end,seconds,method,steps,safe_fraction,trigger,why,samples,pinned,released")?;
    for u in updates {
        writeln!(
            w,
            "{:.2},{:.3},{:.4},{},{},{:.5},{},\"{}\",{},{},{}",
            u.t_start,
            u.t_end,
            u.seconds,
            u.method,
            u.steps,
            u.safe_fraction,
            u.trigger,
            u.why.replace('"', "\"\""),
            u.data.len(),
            u.pinned,
            u.released as u8
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::check_violations;

    #[test]
    fn a_run_with_violations_fails_unless_its_config_expects_them() {
        let e = check_violations(5, Some(1.234), false).unwrap_err();
        assert_eq!(e.exit_code(), 1);
        assert!(e.message.contains("5 control steps") && e.message.contains("t = 1.23 s"), "{e}");
        assert!(e.message.contains("run.expect_violations = true"), "{e}");
        assert!(check_violations(5, Some(1.234), true).is_ok());
        assert!(check_violations(0, None, false).is_ok());
    }
}
