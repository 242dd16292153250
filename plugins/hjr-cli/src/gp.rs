//! `hjr gp fit`: fit a Gaussian process to measured disturbances, write its
//! hyper-parameters, and predict bounds at query points.

use clap::{Args, Subcommand};
use hjr::app::output::write_atomically;
use hjr::gp::{data::read_points, Covariance, GaussianProcess, Hyper, PriorMean, Settings, Table};
use hjr::{Error, Result};
use serde::Serialize;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Subcommand)]
pub enum GpCommand {
    /// Fit a GP to DATA.csv (state columns, then `d`, optionally `d_var`); writes DIR/gp.json
    /// and, with --query, DIR/predict.csv (mean,std,lo,hi per query row).
    Fit(FitArgs),
}

#[derive(Args)]
pub struct FitArgs {
    #[arg(long)]
    data: PathBuf,
    /// The state columns the GP reads, by index: 0 or 0,1,2.
    #[arg(long)]
    inputs: String,
    /// The bound is mean ± confidence·std.
    #[arg(long, default_value_t = 3.0, allow_negative_numbers = true)]
    confidence: f64,
    /// Query points (a header and the state columns, like the data; `d` columns are ignored).
    #[arg(long)]
    query: Option<PathBuf>,
    #[arg(long)]
    out: PathBuf,
    /// squared_exponential or matern52.
    #[arg(long, default_value = "squared_exponential")]
    covariance: String,
    /// zero or constant (fitted).
    #[arg(long, default_value = "zero")]
    mean: String,
    #[arg(long, default_value_t = 4, allow_negative_numbers = true)]
    restarts: usize,
    #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
    seed: u64,
    /// The posterior conditions on at most this many of the newest samples.
    #[arg(long, default_value_t = 2000, allow_negative_numbers = true)]
    max_samples: usize,
}

#[derive(Serialize)]
struct FitReport<'a> {
    inputs: &'a [usize],
    input_columns: Vec<String>,
    covariance: Covariance,
    mean: PriorMean,
    confidence: f64,
    hyper: &'a Hyper,
    log_marginal: f64,
    /// Samples in the file / samples the posterior conditions on.
    samples_total: usize,
    samples: usize,
    fit_seconds: f64,
}

fn parse_inputs(text: &str) -> Result<Vec<usize>> {
    text.split(',')
        .map(|s| {
            s.trim()
                .parse::<usize>()
                .map_err(|_| Error::input("--inputs", format!("expected column indices like 0 or 0,1, got `{text}`")))
        })
        .collect()
}

fn named<T: serde::de::DeserializeOwned>(flag: &str, value: &str, choices: &str) -> Result<T> {
    serde_json::from_value(serde_json::Value::String(value.to_string()))
        .map_err(|_| Error::input(flag, format!("expected one of {choices}, got `{value}`")))
}

pub fn run(command: &GpCommand) -> Result<()> {
    let GpCommand::Fit(args) = command;
    let inputs = parse_inputs(&args.inputs)?;
    let settings = Settings {
        covariance: named("--covariance", &args.covariance, "squared_exponential, matern52")?,
        mean: named("--mean", &args.mean, "zero, constant")?,
        confidence: args.confidence,
        restarts: args.restarts,
        max_samples: args.max_samples,
        seed: args.seed,
        ..Settings::default()
    };
    settings.validate().map_err(|e| Error::input(format!("--{}", e.key.replace('_', "-")), e.message))?;
    if args.out.exists() && !args.out.is_dir() {
        return Err(Error::input("--out", format!("{} exists and is not a directory", args.out.display())));
    }
    let table = Table::read(&args.data)?;
    let samples = table.samples(&inputs, "--inputs")?;
    // Read the queries before the (slow) fit, so a bad file fails at once.
    let queries = args.query.as_deref().map(|q| query_points(q, &table, &inputs)).transpose()?;
    let clock = Instant::now();
    let gp = GaussianProcess::fit(&samples, settings.clone())?;
    let fit_seconds = clock.elapsed().as_secs_f64();
    std::fs::create_dir_all(&args.out).map_err(|e| Error::io(&args.out, e))?;
    let report = FitReport {
        inputs: &inputs,
        input_columns: inputs.iter().map(|&k| table.state_columns[k].clone()).collect(),
        covariance: settings.covariance,
        mean: settings.mean,
        confidence: settings.confidence,
        hyper: &gp.hyper,
        log_marginal: gp.log_marginal,
        samples_total: samples.len(),
        samples: gp.samples().len(),
        fit_seconds,
    };
    let json = serde_json::to_string_pretty(&report).map_err(|e| Error::io(&args.out, e))?;
    write_atomically(&args.out.join("gp.json"), |w| w.write_all(json.as_bytes()))?;
    if let Some(points) = queries {
        let predictions = gp.predict_batch(&points);
        write_atomically(&args.out.join("predict.csv"), |w| {
            writeln!(w, "mean,std,lo,hi")?;
            for p in &predictions {
                let (lo, hi) = p.bounds(settings.confidence);
                writeln!(w, "{},{},{},{}", p.mean, p.std, lo, hi)?;
            }
            Ok(())
        })?;
    }
    println!(
        "fitted {} samples ({} in the posterior) in {:.3} s: log marginal likelihood {:.3}, noise std {:.4}, length scales {:?} -> {}",
        samples.len(),
        gp.samples().len(),
        fit_seconds,
        gp.log_marginal,
        gp.hyper.noise.sqrt(),
        gp.hyper.lengths,
        args.out.join("gp.json").display()
    );
    Ok(())
}

/// The query rows' input coordinates, row-major; the query must have the data's state columns.
fn query_points(path: &Path, table: &Table, inputs: &[usize]) -> Result<Vec<f64>> {
    let (columns, rows) = read_points(path)?;
    if columns.len() != table.state_columns.len() {
        return Err(Error::input(
            "--query",
            format!(
                "expected the data's {} state columns ({}), got {} ({})",
                table.state_columns.len(),
                table.state_columns.join(", "),
                columns.len(),
                columns.join(", ")
            ),
        ));
    }
    Ok(rows.iter().flat_map(|r| inputs.iter().map(move |&k| r[k])).collect())
}
