//! Every example runs as users run it, and its summary is held by a snapshot.

#[path = "../examples/custom_dynamics.rs"]
mod custom_dynamics;
#[path = "../examples/solve_config.rs"]
mod solve_config;

use std::path::Path;

#[test]
fn custom_dynamics_example_solves_a_user_defined_pendulum() {
    let summary = custom_dynamics::run().expect("the example runs");
    insta::assert_snapshot!(summary);
}

#[test]
fn solve_config_example_loads_any_config() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/configs/double_integrator.toml");
    let summary = solve_config::summarize(&path, &["grid.shape=[101,101]".to_string()]).expect("the example runs");
    insta::assert_snapshot!(summary);
}
