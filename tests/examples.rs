//! Every example runs as users run it, and its summary is held by a snapshot.

#[path = "../examples/corner_wind_data.rs"]
mod corner_wind_data;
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

/// The shipped corner-wind data are what `examples/corner_wind_data.rs` writes, and they
/// measure the wind it describes.
#[test]
fn corner_wind_data_are_the_generators_output() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/data");
    for (text, axis) in corner_wind_data::files().iter().zip(["dx", "dy", "dz"]) {
        let shipped = std::fs::read_to_string(dir.join(format!("corner_wind_{axis}.csv"))).unwrap();
        assert!(shipped == *text, "examples/data/corner_wind_{axis}.csv: rerun `cargo run --example corner_wind_data`");
    }
    // The strongest measured lateral wind is near the peak, and every sample inside the corner.
    let table = hjr::gp::Table::parse(&corner_wind_data::files()[0], "dx").unwrap();
    let strongest = table.d.iter().cloned().fold(f64::INFINITY, f64::min);
    assert!(strongest < -0.6 * corner_wind_data::PEAK, "{strongest}");
    assert!(table.states.iter().all(|s| s[0] <= -0.7 && s[4] <= -0.7 && s[8] <= 1.6));
    let at_corner = corner_wind_data::mean_wind([-1.9, -1.9, 0.9]);
    assert_eq!(at_corner, [-corner_wind_data::PEAK, -corner_wind_data::PEAK, -0.5 * corner_wind_data::PEAK]);
}
