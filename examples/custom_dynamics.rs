//! A system hjr does not ship, defined in user code: an inverted pendulum with bounded
//! torque. It registers with typetag, loads from a TOML config, solves, and checks its
//! safety controller with a rollout.
//!
//! `cargo run --release --example custom_dynamics`

use hjr::app::config::Config;
use hjr::model::dynamics::RowTerms;
use hjr::model::sets::InputSet;
use hjr::safety::control::{DisturbancePolicy, SafetyController};
use hjr::{AffineTerms, Dims, Dynamics, DynamicsSpec, Error, Result, Silent, System};
use serde::{Deserialize, Serialize};

/// θ'' = (g/l) sin θ + u/(m l²) + d, state (θ, ω).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pendulum {
    pub gravity: f64,
    pub length: f64,
    pub mass: f64,
    pub control: Box<dyn InputSet>,
}

impl Dynamics for Pendulum {
    fn dims(&self) -> Dims {
        Dims { state: 2, control: 1, disturbance: 1 }
    }
    fn control_set(&self) -> &dyn InputSet {
        &*self.control
    }
    fn state_names(&self) -> Vec<String> {
        vec!["theta".into(), "omega".into()]
    }
    // f0 = (ω, (g/l) sin θ), G = (0, 1/(m l²)), H = (0, 1). Only the non-zeros are written.
    fn affine(&self, x: &[f64], t: &mut AffineTerms) -> bool {
        t.f0[0] = x[1];
        t.f0[1] = self.gravity / self.length * x[0].sin();
        t.set_g(1, 0, 1.0 / (self.mass * self.length * self.length));
        t.set_h(1, 0, 1.0);
        true
    }
    // Optional: the same terms for a whole grid row (ω varies along it), as elementwise
    // loops the compiler vectorizes. Without it, hjr calls `affine` per node.
    fn affine_row(&self, x: &mut [f64], omega: &[f64], rows: &mut RowTerms) -> bool {
        rows.f0_mut(0).copy_from_slice(omega);
        rows.f0_mut(1).fill(self.gravity / self.length * x[0].sin());
        rows.g_mut(1, 0).fill(1.0 / (self.mass * self.length * self.length));
        rows.h_mut(1, 0).fill(1.0);
        true
    }
}

// The one line that makes `type = "Pendulum"` loadable from any config.
#[typetag::serde]
impl DynamicsSpec for Pendulum {
    fn build(&self) -> Result<System> {
        for (key, v) in [("gravity", self.gravity), ("length", self.length), ("mass", self.mass)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::input(key, format!("expected a finite number > 0, got {v}")));
            }
        }
        System::new(self.clone())
    }
}

/// Solves `examples/configs/pendulum.toml` and summarizes the result.
pub fn run() -> Result<String> {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/configs/pendulum.toml");
    let config = Config::from_file(std::path::Path::new(path), &[])?;
    let (system, problem) = config.resolve()?;
    let outcome = system.solve(&problem, None, &mut Silent)?;
    let values = outcome.values.to_f64();
    let controller = SafetyController::new(&system, &problem, &values);
    // From a state near the edge of the safe set, the safety controller keeps |θ| ≤ 0.5 for
    // 5 s against the worst-case disturbance.
    let start = [-0.4, 1.5];
    let path = controller.rollout(&start, 5.0, 0.01, 4, DisturbancePolicy::WorstCase)?;
    let max_theta = path.iter().map(|x| x[0].abs()).fold(0.0, f64::max);
    Ok(format!(
        "pendulum: converged {}, horizon {:.2} s, safe fraction {:.4}, V(-0.4, 1.5) = {:.4}, \
         worst-case rollout max |theta| = {:.4} (limit 0.5)",
        outcome.converged,
        outcome.horizon,
        outcome.safe_fraction,
        controller.value(&start),
        max_theta
    ))
}

#[allow(dead_code)]
fn main() {
    match run() {
        Ok(summary) => println!("{summary}"),
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(e.exit_code());
        }
    }
}
