//! Loads any config file through the library API, solves it and prints a summary.
//!
//! `cargo run --release --example solve_config -- examples/configs/air3d.toml`

use hjr::app::config::Config;
use hjr::app::run::solve_config;
use hjr::Silent;
use hjr_plugins as _;
use std::path::Path;

/// Solves the config at `path` and returns a one-paragraph summary.
pub fn summarize(path: &Path, overrides: &[String]) -> hjr::Result<String> {
    let config = Config::from_file(path, overrides)?;
    let mut lines = Vec::new();
    for solved in solve_config(&config, &mut Silent)? {
        let o = &solved.outcome;
        let v = o.values.to_f64();
        let (lo, hi) = v.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| (a.min(x), b.max(x)));
        lines.push(format!(
            "{}: mode {}, grid {:?}, converged {}, horizon {:.2} s, {} steps, {} {:.4} of the nodes, V in [{:.3}, {:.3}]",
            solved.problem.name,
            solved.problem.mode.name(),
            solved.problem.grid.shape(),
            o.converged,
            o.horizon,
            o.steps,
            solved.problem.mode.set_words(),
            o.safe_fraction,
            lo,
            hi
        ));
    }
    Ok(lines.join("\n"))
}

#[allow(dead_code)]
fn main() {
    let path = std::env::args().nth(1).unwrap_or_else(|| "examples/configs/double_integrator.toml".into());
    match summarize(Path::new(&path), &[]) {
        Ok(s) => println!("{s}"),
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(e.exit_code());
        }
    }
}
