//! `hjr bench`: nanoseconds per grid node per Runge–Kutta stage of the fused kernel, on a
//! 4-D linearized near-hover quadrotor subsystem (px, vx, θx, ωx) in viability mode.

use hjr::app::config::Config;
use hjr::numerics::{set_kernel, KernelBuild};
use hjr::{Error, Result, Silent};

#[derive(clap::Args)]
pub struct BenchArgs {
    /// Grid shape (4 axes).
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

const SUBSYSTEM: &str = r#"
name = "bench"
[dynamics]
type = "Linear"
a = [[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 9.81, 0.0], [0.0, 0.0, -8.0, 1.0], [0.0, 0.0, -10.0, 0.0]]
b = [[0.0], [0.0], [0.0], [10.0]]
e = [[0.0], [1.0], [0.0], [0.0]]
control = { type = "Box", lo = [-0.2443], hi = [0.2443] }
names = ["px", "vx", "theta", "omega"]
[disturbance]
type = "Box"
lo = [-0.3]
hi = [0.3]
[constraint]
type = "Box"
lo = [-2.5, -3.5, -0.3927, -inf]
hi = [2.5, 3.5, 0.3927, inf]
[grid]
lo = [-3.0, -4.0, -0.5, -4.0]
hi = [3.0, 4.0, 0.5, 4.0]
shape = [32, 32, 32, 32]
[solve]
mode = "viability"
horizon = 1.0
tolerance = 0.0
"#;

fn list(text: &str) -> Vec<String> {
    text.split(',').map(|s| s.trim().to_string()).filter(|s| !s.is_empty()).collect()
}

pub fn run(args: &BenchArgs) -> Result<()> {
    let shape: Vec<usize> = list(&args.shape)
        .iter()
        .map(|s| s.parse().map_err(|_| Error::input("--shape", format!("expected integers, got `{s}`"))))
        .collect::<Result<_>>()?;
    if shape.len() != 4 {
        return Err(Error::input("--shape", format!("expected 4 axes, got {}", shape.len())));
    }
    if args.steps == 0 || args.repeats == 0 {
        return Err(Error::input("--steps", "expected --steps and --repeats >= 1"));
    }
    let nodes: usize = shape.iter().product();
    let builds: Vec<KernelBuild> = match args.kernel.trim() {
        "" => vec![KernelBuild::widest()],
        "all" => KernelBuild::ALL.into_iter().filter(|b| b.supported()).collect(),
        text => list(text).iter().map(|name| KernelBuild::parse(name, "--kernel")).collect::<Result<_>>()?,
    };
    if builds.is_empty() {
        return Err(Error::input("--kernel", "expected at least one build"));
    }
    let settings = |spatial: &str, precision: &str| {
        vec![
            format!("grid.shape={shape:?}"),
            format!("scheme.spatial={spatial}"),
            format!("precision={precision}"),
            format!("scheme.dissipation={}", args.dissipation),
        ]
    };
    // Every combination is checked before the table starts, each mistake named by its flag.
    for precision in list(&args.precision) {
        for spatial in list(&args.spatial) {
            Config::from_toml(SUBSYSTEM, &settings(&spatial, &precision)).map_err(|e| {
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
    }
    println!(
        "kernel benchmark: {shape:?} grid ({nodes} nodes), {} threads, {} steps x {} repeats",
        rayon::current_num_threads(),
        args.steps,
        args.repeats
    );
    println!("| spatial | time | dissipation | precision | kernel | ns / node-stage (median) | min | max |");
    println!("|---|---|---|---|---|---|---|---|");
    for precision in list(&args.precision) {
        for spatial in list(&args.spatial) {
            for &build in &builds {
                set_kernel(Some(build))?;
                let base = settings(&spatial, &precision);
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
                let mut samples: Vec<f64> = (0..args.repeats)
                    .map(|_| {
                        system
                            .solve(&problem, None, &mut Silent)
                            .map(|o| o.stage_seconds * 1e9 / (o.steps * o.stages_per_step * nodes) as f64)
                    })
                    .collect::<Result<_>>()?;
                samples.sort_by(f64::total_cmp);
                let median = samples[samples.len() / 2];
                println!(
                    "| {spatial} | {} | {} | {precision} | {} | {median:.2} | {:.2} | {:.2} |",
                    problem.scheme.time.name(),
                    args.dissipation,
                    build.name(),
                    samples[0],
                    samples[samples.len() - 1]
                );
            }
        }
    }
    set_kernel(None)?;
    Ok(())
}
