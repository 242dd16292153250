//! `hjr`: solve reachability problems from config files, plot value functions, benchmark
//! the kernel. User mistakes exit with status 2 and one message naming the key.

use clap::{Parser, Subcommand};
use hjr_plugins as _;
use std::path::PathBuf;
use std::process::ExitCode;

mod bench;
mod gp;
mod learn;
mod learn10d;
mod learn_plot;
mod plot;
mod progress;

#[derive(Parser)]
#[command(
    name = "hjr",
    version,
    about = "Hamilton–Jacobi reachability: safe sets, reachable tubes, safety controllers"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Solve a config; writes DIR/report.json and DIR/<name>.npy.
    Solve {
        config: PathBuf,
        /// Output folder (default: out/<the config file's name without .toml>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override a config key: --set disturbance.hi=[0.5] (TOML values; repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// No progress output.
        #[arg(long)]
        quiet: bool,
        /// One line per convergence check on stderr instead of a progress bar.
        #[arg(long)]
        log: bool,
        /// Start from the value functions in an earlier output directory (same problem
        /// names; resampled if the grids differ).
        #[arg(long, value_name = "PREV_DIR")]
        warm_start: Option<PathBuf>,
    },
    /// Plot a 2-D slice of a solved value function with its zero level set.
    Plot {
        dir: PathBuf,
        #[arg(long)]
        name: Option<String>,
        /// The two axes to plot: state names, x<k> or indices (default 0,1).
        #[arg(long, default_value = "0,1")]
        axes: String,
        /// Where to slice the other axes: NAME=VALUE[,NAME=VALUE] (state name, x<k> or k).
        #[arg(long)]
        at: Option<String>,
        #[arg(long)]
        out: PathBuf,
    },
    /// Write a solved value on a slice of the state space as .npy: for a decomposed solve the
    /// full value max_i V_i(x_i), which no solve writes (its grid is never built).
    Slice {
        dir: PathBuf,
        /// The sliced axes (1 to 6): state names, x<k> or indices.
        #[arg(long)]
        axes: String,
        /// Where the other axes sit: NAME=VALUE[,NAME=VALUE] (default: the node nearest 0, or
        /// the middle of the axis).
        #[arg(long)]
        at: Option<String>,
        /// Nodes along each sliced axis, comma-separated (default: the config's [grid] shape).
        #[arg(long, value_delimiter = ',')]
        shape: Option<Vec<usize>>,
        /// One problem (default: the whole problem, or every subsystem combined).
        #[arg(long)]
        name: Option<String>,
        /// FILE.npy; also writes FILE.axis<j>.npy (coordinates) and FILE.json (what was sliced).
        #[arg(long)]
        out: PathBuf,
    },
    /// The paper's computation table: prior / warm / new x initial / update per subsystem.
    Table {
        config: PathBuf,
        /// Output folder (default: out/<the config file's name without .toml>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override a config key for every solve (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// The update's new setting (repeatable); default: the config's `[table.update]`,
        /// else the Box disturbance widened by 5/3.
        #[arg(long = "update-set", value_name = "KEY=VALUE")]
        update_set: Vec<String>,
        /// The local update's new setting (repeatable); default: the config's
        /// `[table.local_update]`, else no local-update rows.
        #[arg(long = "local-update-set", value_name = "KEY=VALUE")]
        local_update_set: Vec<String>,
        /// Measure only this subsystem (repeatable; default: all).
        #[arg(long = "subsystem", value_name = "NAME")]
        subsystem: Vec<String>,
        /// No per-solve progress lines on stderr.
        #[arg(long)]
        quiet: bool,
        /// Also one line per convergence check of every solve on stderr.
        #[arg(long)]
        log: bool,
    },
    /// Time the Runge–Kutta stage kernel: ns per grid node per stage.
    Bench(bench::BenchArgs),
    /// Check solved safe sets by simulation: roll out the safety controller from sampled
    /// safe states (and from unsafe ones inside the constraint set); writes DIR/verify.json.
    Verify {
        dir: PathBuf,
        #[arg(long)]
        name: Option<String>,
        #[arg(long, default_value_t = 1000, allow_negative_numbers = true)]
        samples: usize,
        /// Seconds per rollout (default: 10 for a safe set, the solve's horizon for every
        /// other mode and for a set that changes with time).
        #[arg(long, allow_negative_numbers = true)]
        horizon: Option<f64>,
        /// worst (argmax_d of the Hamiltonian; forward sets: control and disturbance both
        /// drive outward), random (uniform in the bound), gaussian (centred, std a third of
        /// the half-width, truncated to the bound) or zero. Forward sets draw the control the
        /// same way.
        #[arg(long, default_value = "worst")]
        disturbance: String,
        /// Sample away from the set's edge: from {V <= -margin} (avoid tubes: outside from
        /// {V >= margin}, inside from {V <= -margin}; forward sets: from {c_initial <= -margin}).
        #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
        margin: f64,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Seconds the controller holds each input.
        #[arg(long, default_value_t = 0.01, allow_negative_numbers = true)]
        control_period: f64,
        /// Also draw a few rollouts over a value slice (the problem of --name or the first)
        /// into this PNG.
        #[arg(long, value_name = "FILE.png")]
        plot: Option<PathBuf>,
        /// The plot's two axes, as for `hjr plot`.
        #[arg(long, default_value = "0,1")]
        axes: String,
        /// Where the plot slices the other axes, as for `hjr plot`: NAME=VALUE[,NAME=VALUE].
        #[arg(long)]
        at: Option<String>,
    },
    /// The safe-learning loop: fly, learn the disturbance, update the safe set while flying.
    Learn {
        config: PathBuf,
        /// Output folder (default: out/<the config file's name without .toml>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Seeds the run (the config's run.seed otherwise).
        #[arg(long, allow_negative_numbers = true)]
        seed: Option<u64>,
        /// Override a config key (TOML values; repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// No progress output.
        #[arg(long)]
        quiet: bool,
    },
    /// Gaussian-process disturbance models: fit measured disturbances, predict bounds.
    #[command(subcommand)]
    Gp(gp::GpCommand),
}

fn run(cli: Cli) -> hjr::Result<()> {
    // `HJR_KERNEL` picks the kernel build (for comparisons): a mistake there
    // is an error here, not a silent fallback.
    hjr::numerics::set_kernel(None)?;
    match cli.command {
        Command::Solve { config, out, set, quiet, log, warm_start } => {
            let out = out_dir(out, &config);
            let mut observer = progress::Bar::new(!quiet, log);
            let report = hjr::app::run::solve_file(&config, &set, &out, warm_start.as_deref(), &mut observer)?;
            observer.finish();
            for p in &report.problems {
                if let Some(why) = &p.no_safe_set {
                    eprintln!(
                        "warning: {}: {why}: no input keeps the state in the constraint set against it; narrow the \
                         bound, add control authority or widen the constraint",
                        p.name
                    );
                }
                // Always on stderr, --quiet or not: the set there is the extrapolation's.
                if !p.touches_boundary.is_empty() {
                    eprintln!(
                        "warning: {}: the computed set reaches the grid's faces on {}: there it depends on the \
                         extrapolation beyond the grid, not on the dynamics; widen grid.lo/grid.hi on those axes",
                        p.name,
                        p.touches_boundary.join(", ")
                    );
                }
                if p.outer_bound == Some(false) && !p.face_contacts.is_empty() {
                    let faces: Vec<String> = p
                        .face_contacts
                        .iter()
                        .map(|c| format!("the {} face of {} at t = {:.3} s", c.side, c.axis, c.first_at))
                        .collect();
                    eprintln!(
                        "warning: {}: the {} reached {}: what leaves through a face is lost (nothing flows back in), \
                         so this set is not an outer bound; widen grid.lo/grid.hi on those axes",
                        p.name,
                        p.set,
                        faces.join(", ")
                    );
                }
                if p.outer_bound == Some(false) && p.face_contacts.is_empty() {
                    eprintln!(
                        "warning: {}: the {} is dilated by one cell against the scheme's front lag, which covers it \
                         with scheme.spatial = \"weno5\" only ({} lags further): it may miss reachable nodes",
                        p.name, p.set, p.scheme
                    );
                }
                for s in p.sampling.iter().filter(|s| s.margin.is_none()) {
                    eprintln!(
                        "warning: {}: the {} shape has no Lipschitz constant, so features thinner than a cell could \
                         not be checked: a wall no node lies in would be lost",
                        p.name, s.set
                    );
                }
                if let Some(caveat) = p.finish.as_ref().and_then(|f| f.caveat.as_ref()) {
                    eprintln!("warning: {}: {caveat}", p.name);
                }
                if p.covers == "none" {
                    let why = match &p.finish {
                        Some(f) => format!(
                            "the march switched to its monotone finish at {:.3} s and did not converge within \
                             solve.horizon",
                            f.from
                        ),
                        None => "local (pseudo-time) steps did not converge within solve.horizon".to_string(),
                    };
                    eprintln!(
                        "warning: {}: {why}, so the {} answers no horizon at all: raise solve.horizon, or for the answer at the horizon use \
                         uniform steps and solve.tolerance = 0",
                        p.name, p.set
                    );
                }
                if let (Some(t), false, false) = (p.active_threshold, p.converged, p.covers == "none") {
                    eprintln!(
                        "warning: {}: not converged, and the march froze nodes moving less than {t:.2e} per step: \
                         its values may lie below the full march's and the set be larger; for a finite-horizon \
                         answer set solve.active_set = false",
                        p.name
                    );
                }
            }
            if !quiet {
                for p in &report.problems {
                    if let Some(w) = &p.warm_start {
                        let how = match (&w.note, w.used) {
                            (Some(note), _) => note.clone(),
                            (None, true) if w.continued_from.is_some() => "continued its march".to_string(),
                            (None, true) => "used: exact".to_string(),
                            (None, false) => "dropped".to_string(),
                        };
                        println!("{}: warm start from {}: {how}", p.name, w.from);
                    }
                    if let Some(twin) = &p.same_as {
                        println!("{}: identical to {twin}, solved once", p.name);
                    }
                    let delta = p.max_delta_band.map_or("-".to_string(), |d| format!("{d:.2e}"));
                    // A pseudo-time march covers no horizon: its clock is not printed as one.
                    let clock = match (p.converged, p.covers.as_str()) {
                        (true, _) if p.time_steps == hjr::solve::problem::TimeSteps::Local => {
                            format!("pseudo-time {:.3} s", p.horizon)
                        }
                        (true, _) => format!("settled at {:.3} s", p.horizon),
                        (false, "none") => format!("pseudo-time {:.3} s: no horizon", p.horizon),
                        (false, _) => format!("horizon {:.3} s", p.horizon),
                    };
                    let clock = match &p.finish {
                        Some(f) => format!(
                            "{clock} (monotone finish from {:.3} s{}, which moved the band by {:.1e} and flipped {} nodes)",
                            f.from,
                            if f.trigger == "noise" { ", begun on noise above the tolerance" } else { "" },
                            f.moved,
                            f.flips
                        ),
                        None => clock,
                    };
                    // A twin's march is its source's: its own cost is nothing, not 0 % of a march.
                    let cost = match &p.same_as {
                        Some(twin) => format!("the march of {twin}"),
                        None => format!("{:.0} % of the node updates, {:.2} s", 100.0 * p.node_share, p.seconds),
                    };
                    println!(
                        "{}: {} {}, {clock}, {} steps, {} {:.4} of the nodes, max |dV| in band {delta}, {cost} -> {}",
                        p.name,
                        p.mode,
                        match (p.converged, p.time_varying.is_empty()) {
                            (true, _) => "converged (infinite horizon)".to_string(),
                            // A finite-horizon set asked for no fixed point: it is done, not failed.
                            (false, true) if p.covers == "horizon" && p.tolerance == 0.0 => {
                                "for a finite horizon (solve.tolerance = 0)".to_string()
                            }
                            (false, true) if p.covers == "horizon" => {
                                "not converged by the horizon (the set is for the horizon)".to_string()
                            }
                            (false, true) => "not converged".to_string(),
                            (false, false) => format!("time-varying ({}; set at t = 0)", p.time_varying.join(", ")),
                        },
                        p.steps,
                        p.set,
                        p.set_fraction,
                        out.join(&p.value_file).display()
                    );
                }
            }
            Ok(())
        }
        Command::Plot { dir, name, axes, at, out } => plot::plot(&dir, name.as_deref(), &axes, at.as_deref(), &out),
        Command::Slice { dir, axes, at, shape, name, out } => {
            let spec = hjr::app::slice::SliceSpec {
                axes: &axes,
                at: at.as_deref(),
                shape: shape.as_deref(),
                name: name.as_deref(),
            };
            let slice = hjr::app::slice::slice_dir(&dir, &spec)?;
            let files = hjr::app::slice::write_slice(&slice, &out)?;
            let fixed: Vec<String> = slice.fixed.iter().map(|(n, v)| format!("{n} = {v:.4}")).collect();
            let parts: Vec<&str> = slice.parts.iter().map(|(n, _)| n.as_str()).collect();
            let (lo, hi) =
                slice.values.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
            let inside = slice.values.iter().filter(|&&v| v <= 0.0).count();
            println!(
                "{} over ({}) {:?}{}: V in [{lo:.4}, {hi:.4}], {:.4} of the slice's nodes have V <= 0",
                if parts.len() > 1 { format!("max of {}", parts.join(", ")) } else { parts[0].to_string() },
                slice.axes.join(", "),
                slice.shape(),
                if fixed.is_empty() { String::new() } else { format!(" at {}", fixed.join(", ")) },
                inside as f64 / slice.values.len() as f64
            );
            for f in files {
                println!("-> {}", f.display());
            }
            Ok(())
        }
        Command::Table { config, out, set, update_set, local_update_set, subsystem, quiet, log } => {
            let out = out_dir(out, &config);
            let text = std::fs::read_to_string(&config).map_err(|e| hjr::Error::io(&config, e))?;
            let mut table: hjr::app::config::TomlTable = toml_table(&text, &config)?;
            hjr::app::config::apply_overrides(&mut table, &set)?;
            let mut updates = hjr::app::table::updates(&table, update_set, local_update_set)?;
            updates.only = subsystem;
            if out.exists() && !out.is_dir() {
                return Err(hjr::Error::input("--out", format!("{} exists and is not a directory", out.display())));
            }
            // One line per measured solve on stderr: the paper-grid table runs for minutes.
            let mut progress = |r: &hjr::app::table::Row| {
                if !quiet {
                    let how = match &r.same_as {
                        Some(twin) => format!("same as {twin}"),
                        None => format!(
                            "{:.2} s ({:.0} % in the Runge–Kutta stages), {} steps, {}",
                            r.seconds,
                            100.0 * r.stage_seconds / r.seconds.max(f64::MIN_POSITIVE),
                            r.steps,
                            if r.converged { "converged" } else { "not converged" }
                        ),
                    };
                    eprintln!("{} {} {}: {how}", r.subsystem, r.phase, r.method);
                }
            };
            let mut checks = progress::Bar::new(false, log);
            let table = hjr::app::table::computation_table_with(&text, &set, &updates, &mut progress, &mut checks)?;
            std::fs::create_dir_all(&out).map_err(|e| hjr::Error::io(&out, e))?;
            let json = serde_json::to_string_pretty(&table).map_err(|e| hjr::Error::io(&out, e))?;
            hjr::app::output::write_atomically(&out.join("table.json"), |w| {
                std::io::Write::write_all(w, json.as_bytes())
            })?;
            println!("update: {}", table.update.join(" "));
            if !table.local_update.is_empty() {
                println!("local_update: {}", table.local_update.join(" "));
            }
            println!("\n{}", table.markdown());
            Ok(())
        }
        Command::Bench(args) => bench::run(&args),
        Command::Learn { config, out, seed, set, quiet } => {
            let out = out_dir(out, &config);
            learn::run(&config, &out, seed, &set, quiet)
        }
        Command::Gp(command) => gp::run(&command),
        Command::Verify { dir, name, samples, horizon, disturbance, margin, seed, control_period, plot, axes, at } => {
            let policy = hjr::safety::control::DisturbancePolicy::named(&disturbance, seed, "--disturbance")?;
            if samples == 0 {
                return Err(hjr::Error::input("--samples", "expected at least 1 rollout, got 0"));
            }
            let horizon = match horizon {
                Some(h) => h,
                None => hjr::app::verify_dir::default_horizon(&dir)?,
            };
            if !(horizon.is_finite() && horizon > 0.0) {
                return Err(hjr::Error::input("--horizon", format!("expected seconds > 0, got {horizon}")));
            }
            if !(margin.is_finite() && margin >= 0.0) {
                return Err(hjr::Error::input("--margin", format!("expected a value >= 0, got {margin}")));
            }
            if !(control_period.is_finite() && control_period > 0.0) {
                return Err(hjr::Error::input(
                    "--control-period",
                    format!("expected seconds > 0, got {control_period}"),
                ));
            }
            if control_period > horizon {
                return Err(hjr::Error::input(
                    "--control-period",
                    format!(
                        "expected at most the rollout's --horizon ({horizon} s), got {control_period} s: a rollout \
                         would end before the controller's first decision is over"
                    ),
                ));
            }
            let settings = hjr::safety::verify::Settings {
                samples,
                horizon,
                policy,
                margin,
                seed,
                control_period,
                ..Default::default()
            };
            if let Some(file) = &plot {
                // Mistakes in the plot's slice are named before the rollouts, not after.
                let solved = hjr::app::output::Report::read(&dir)?;
                let first = name.clone().or_else(|| solved.problems.first().map(|p| p.name.clone()));
                plot::check_slice(&dir, first.as_deref(), &axes, at.as_deref(), file)?;
            }
            let report = hjr::app::verify_dir::verify_dir(&dir, name.as_deref(), &settings)?;
            for p in &report.problems {
                if let Some(twin) = &p.same_as {
                    println!("{}: identical to {twin} (solved as one; same values): its rollouts are {twin}'s", p.name);
                    continue;
                }
                let from = if p.margin > 0.0 { format!("{{V <= -{}}}", p.margin) } else { "{V <= 0}".to_string() };
                let outside = if p.outside_samples == 0 {
                    "no unsafe-labelled state inside it was sampled".to_string()
                } else {
                    format!(
                        "{:.1}% of {} unsafe-labelled states inside it were kept safe",
                        100.0 * p.kept_safe_outside,
                        p.outside_samples
                    )
                };
                if p.mode == "avoid" {
                    let captured = if p.outside_samples == 0 {
                        "no state in the tube was sampled".to_string()
                    } else {
                        format!(
                            "{:.1}% of {} states in the tube escaped anyway (the disturbance, if any, playing its capturing strategy)",
                            100.0 * p.kept_safe_outside,
                            p.outside_samples
                        )
                    };
                    let from = if p.margin > 0.0 { format!("{{V >= {}}}", p.margin) } else { "{V >= 0}".to_string() };
                    println!(
                        "{}: {} of {} rollouts from outside the tube {from} entered the target within {} s ({} \
                         disturbance{}); {captured}; {:.2} s",
                        p.name,
                        p.violations,
                        p.samples,
                        p.horizon,
                        p.policy,
                        if p.time_indexed { ", the value for the time left" } else { "" },
                        p.seconds
                    );
                    continue;
                }
                if p.mode.starts_with("forward") {
                    let start = if p.margin > 0.0 {
                        format!("{{c_initial <= -{}}}", p.margin)
                    } else {
                        "the initial set".to_string()
                    };
                    let (held, at) = if p.mode == "forward_set" {
                        ("ended outside the forward set", "at its end")
                    } else {
                        ("left the forward tube", "along the way")
                    };
                    println!(
                        "{}: {} of {} rollouts from {start} {held} within {} s ({} inputs{}); the largest V met {at} \
                         was {:.4} (0 is the set's edge); {:.2} s",
                        p.name,
                        p.violations,
                        p.samples,
                        p.horizon,
                        p.policy,
                        if p.time_indexed { ", checked at the saved times too" } else { "" },
                        p.worst_constraint,
                        p.seconds
                    );
                    continue;
                }
                if let Some(missed) = p.missed_target {
                    let reached = if p.outside_samples == 0 {
                        "no state outside it was sampled".to_string()
                    } else {
                        format!(
                            "{:.1}% of {} states outside it reached the target anyway",
                            100.0 * p.kept_safe_outside,
                            p.outside_samples
                        )
                    };
                    let beyond = match p.solve_horizon {
                        Some(h) if p.horizon > h * (1.0 + 1e-9) => format!(
                            " (rollouts ran past the solve's {h} s horizon: evidence that the set's states reach \
                             the target at all, not within the horizon)"
                        ),
                        _ => String::new(),
                    };
                    println!(
                        "{}: {} of {} rollouts from {from} failed: {missed} never reached the target within {} s, {} \
                         entered the obstacle (a rollout may do both; {} disturbance){beyond}; {reached}; {:.2} s",
                        p.name,
                        p.violations,
                        p.samples,
                        p.horizon,
                        p.first_violation_times.len(),
                        p.policy,
                        p.seconds
                    );
                    continue;
                }
                println!(
                    "{}: {} of {} rollouts from {from} left the constraint set ({} disturbance, {} s{}); {outside}; {:.2} s",
                    p.name,
                    p.violations,
                    p.samples,
                    p.policy,
                    p.horizon,
                    if p.time_indexed { ", the value for the time left" } else { "" },
                    p.seconds
                );
            }
            println!("-> {}", dir.join("verify.json").display());
            if let Some(file) = plot {
                let first =
                    report.problems.first().ok_or_else(|| hjr::Error::input("--plot", "nothing was verified"))?;
                plot::plot_with_paths(&dir, Some(&first.name), &axes, at.as_deref(), &file, &first.example_paths)?;
                println!("-> {}", file.display());
            }
            Ok(())
        }
    }
}

/// `--out`, or `out/<config stem>` (`out/quad2d` for `examples/configs/quad2d.toml`).
fn out_dir(out: Option<PathBuf>, config: &std::path::Path) -> PathBuf {
    out.unwrap_or_else(|| {
        let stem = config.file_stem().map_or_else(|| "run".into(), |s| s.to_string_lossy().into_owned());
        PathBuf::from("out").join(stem)
    })
}

fn toml_table(text: &str, path: &std::path::Path) -> hjr::Result<hjr::app::config::TomlTable> {
    hjr::app::config::parse_table(text).map_err(|mut e| {
        e.key = path.display().to_string();
        e
    })
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // One line, whatever a library's message held.
            let text = e.to_string();
            let line: Vec<&str> = text.lines().map(str::trim).filter(|l| !l.is_empty()).collect();
            eprintln!("error: {}", line.join(": "));
            ExitCode::from(e.exit_code() as u8)
        }
    }
}
