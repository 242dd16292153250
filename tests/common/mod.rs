//! Helpers shared by the integration tests.
#![allow(dead_code)]

use hjr::app::config::Config;
use hjr::{Outcome, Problem, Silent};
use hjr_plugins as _;

/// Parses, validates and solves a TOML config.
pub fn solve(text: &str, overrides: &[&str]) -> (Problem, Outcome) {
    let overrides: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    let config = Config::from_toml(text, &overrides).expect("config parses");
    let (system, problem) = config.resolve().expect("config is valid");
    let outcome = system.solve(&problem, None, &mut Silent).expect("solve succeeds");
    (problem, outcome)
}

/// Reads a shipped example config.
pub fn example(name: &str) -> String {
    std::fs::read_to_string(format!("{}/examples/configs/{name}", env!("CARGO_MANIFEST_DIR"))).expect("example exists")
}

/// The zero crossings of a 1-D value function, by linear interpolation between nodes.
pub fn zero_crossings(xs: &[f64], v: &[f64]) -> Vec<f64> {
    (0..v.len() - 1)
        .filter(|&i| (v[i] <= 0.0) != (v[i + 1] <= 0.0))
        .map(|i| xs[i] + (xs[i + 1] - xs[i]) * v[i] / (v[i] - v[i + 1]))
        .collect()
}

/// A tiny seeded generator for reproducible random test data.
pub struct Lcg(pub u64);
impl Lcg {
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        lo + (hi - lo) * ((self.0 >> 11) as f64 / (1u64 << 53) as f64)
    }
    /// A standard normal draw (Box–Muller).
    #[allow(dead_code)]
    pub fn normal(&mut self) -> f64 {
        let (a, b) = (self.uniform(f64::MIN_POSITIVE, 1.0), self.uniform(0.0, 1.0));
        (-2.0 * a.ln()).sqrt() * (2.0 * std::f64::consts::PI * b).cos()
    }
}
