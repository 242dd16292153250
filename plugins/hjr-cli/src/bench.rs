//! `hjr bench`: nanoseconds per grid node per Runge–Kutta stage of the fused kernel, on a
//! 4-D linearized near-hover quadrotor subsystem (px, vx, θx, ωx) in viability mode.

use hjr::app::config::Config;
use hjr::numerics::{set_kernel, KernelBuild};
use hjr::{Error, Result, Silent};

#[derive(clap::Args)]
pub struct BenchArgs {
    /// Grid shape (4 axes); several shapes separated by `;` are measured in turn.
    #[arg(long, default_value = "32,32,32,32")]
    shape: String,
    /// Spatial schemes to time, comma separated.
    #[arg(long, default_value = "weno5,first")]
    spatial: String,
    /// Precisions to time, comma separated (f64, f32).
    #[arg(long, default_value = "f64")]
    precision: String,
    /// Lax–Friedrichs dissipation: global or local.
    #[arg(long, default_value = "global")]
    dissipation: String,
    /// Time steps per measurement.
    #[arg(long, default_value_t = 10, allow_negative_numbers = true)]
    steps: usize,
    /// Measurements per case (the median is reported).
    #[arg(long, default_value_t = 5, allow_negative_numbers = true)]
    repeats: usize,
    /// Kernel builds to time, comma separated: avx512, avx2, portable, or `all` (every build
    /// this CPU runs); default: the widest.
    #[arg(long, default_value = "")]
    kernel: String,
}

/// The subsystem timed (shared with the divan benchmark, `benches/kernel.rs`).
const SUBSYSTEM: &str = include_str!("bench_subsystem.toml");

fn list(text: &str) -> Vec<String> {
    text.split(',').map(|s| s.trim().to_string()).filter(|s| !s.is_empty()).collect()
}

/// One row of the table: a shape, scheme, precision and build, with its resolved problem.
struct Case {
    shape: Vec<usize>,
    spatial: String,
    precision: String,
    build: KernelBuild,
    system: hjr::System,
    problem: hjr::Problem,
    time: &'static str,
    samples: Vec<f64>,
}

fn parse_shape(text: &str) -> Result<Vec<usize>> {
    let shape: Vec<usize> = list(text)
        .iter()
        .map(|s| s.parse().map_err(|_| Error::input("--shape", format!("expected integers, got `{s}`"))))
        .collect::<Result<_>>()?;
    if shape.len() != 4 {
        return Err(Error::input("--shape", format!("expected 4 axes, got {}", shape.len())));
    }
    Ok(shape)
}

pub fn run(args: &BenchArgs) -> Result<()> {
    let shapes: Vec<Vec<usize>> =
        args.shape.split(';').filter(|s| !s.trim().is_empty()).map(parse_shape).collect::<Result<_>>()?;
    if shapes.is_empty() {
        return Err(Error::input("--shape", "expected at least one shape"));
    }
    if args.steps == 0 || args.repeats == 0 {
        return Err(Error::input("--steps", "expected --steps and --repeats >= 1"));
    }
    let builds: Vec<KernelBuild> = match args.kernel.trim() {
        "" => vec![KernelBuild::widest()],
        "all" => KernelBuild::ALL.into_iter().filter(|b| b.supported()).collect(),
        text => list(text).iter().map(|name| KernelBuild::parse(name, "--kernel")).collect::<Result<_>>()?,
    };
    if builds.is_empty() {
        return Err(Error::input("--kernel", "expected at least one build"));
    }
    let settings = |shape: &[usize], spatial: &str, precision: &str| {
        vec![
            format!("grid.shape={shape:?}"),
            format!("scheme.spatial={spatial}"),
            format!("precision={precision}"),
            format!("scheme.dissipation={}", args.dissipation),
        ]
    };
    // Shape, precision, spatial: the table's order.
    let combinations = || {
        let mut all = Vec::new();
        for shape in &shapes {
            for precision in list(&args.precision) {
                for spatial in list(&args.spatial) {
                    all.push((shape, precision.clone(), spatial));
                }
            }
        }
        all
    };
    // Every combination is checked before the table starts, each mistake named by its flag.
    for (shape, precision, spatial) in combinations() {
        Config::from_toml(SUBSYSTEM, &settings(shape, &spatial, &precision)).map_err(|e| {
            let flag = match e.key.as_str() {
                "scheme.spatial" => "--spatial",
                "precision" => "--precision",
                "scheme.dissipation" => "--dissipation",
                "grid.shape" => "--shape",
                other => return Error { key: other.to_string(), ..e },
            };
            Error { key: flag.to_string(), ..e }
        })?;
    }
    let shown: Vec<String> = shapes.iter().map(|s| format!("{s:?}")).collect();
    println!(
        "kernel benchmark: {} grid, {} threads, {} steps x {} repeats, the cases measured in turn",
        shown.join(" / "),
        rayon::current_num_threads(),
        args.steps,
        args.repeats
    );
    let mut cases = Vec::new();
    for (shape, precision, spatial) in combinations() {
        for &build in &builds {
            set_kernel(Some(build))?;
            let base = settings(shape, &spatial, &precision);
            let config = |horizon: f64| {
                let mut set = base.clone();
                set.push(format!("solve.horizon={horizon:e}"));
                set.push(format!("solve.check_every={horizon:e}"));
                Config::from_toml(SUBSYSTEM, &set)
            };
            // One step to learn the time step (and warm the thread pool and caches).
            let (system, problem) = config(1e-9)?.resolve()?;
            let probe = system.solve(&problem, None, &mut Silent)?;
            let horizon = probe.time_step * args.steps as f64;
            let (system, problem) = config(horizon)?.resolve()?;
            let time = problem.scheme.time.name();
            let (shape, samples) = (shape.clone(), Vec::new());
            cases.push(Case {
                shape,
                spatial: spatial.clone(),
                precision: precision.clone(),
                build,
                system,
                problem,
                time,
                samples,
            });
        }
    }
    // The cases take turns, one measurement each per round, so a machine that speeds up or
    // slows down over the run (a shared host) moves every case alike, and the ratio to the
    // first case within each round cancels it.
    for _ in 0..args.repeats {
        for case in cases.iter_mut() {
            set_kernel(Some(case.build))?;
            let nodes: usize = case.shape.iter().product();
            let o = case.system.solve(&case.problem, None, &mut Silent)?;
            case.samples.push(o.stage_seconds * 1e9 / (o.steps * o.stages_per_step * nodes) as f64);
        }
    }
    set_kernel(None)?;
    println!("| shape | spatial | time | dissipation | precision | kernel | ns / node-stage (median) | min | max | vs first row (median of rounds) |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let first = cases[0].samples.clone();
    for case in &cases {
        let ratio = median(case.samples.iter().zip(&first).map(|(s, f)| s / f).collect());
        let sorted = median(case.samples.clone());
        let (lo, hi) = case.samples.iter().fold((f64::INFINITY, 0.0f64), |(l, h), &s| (l.min(s), h.max(s)));
        let shape: Vec<String> = case.shape.iter().map(|n| n.to_string()).collect();
        println!(
            "| {} | {} | {} | {} | {} | {} | {sorted:.2} | {lo:.2} | {hi:.2} | {ratio:.3} |",
            shape.join("x"),
            case.spatial,
            case.time,
            args.dissipation,
            case.precision,
            case.build.name(),
        );
    }
    Ok(())
}
