//! `hjr verify` as evidence: rollouts of the safety controller from the computed safe sets of
//! the examples never leave the constraint set (with a margin of one cell's worth of value),
//! and a deliberately wrong value function is caught.

mod common;
use hjr::app::verify_dir::verify_dir;
use hjr::safety::control::DisturbancePolicy;
use hjr::safety::verify::Settings;
use hjr_plugins as _;
use std::path::PathBuf;

fn solved(config: &str, overrides: &[&str], name: &str) -> PathBuf {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    let overrides: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/configs").join(config);
    hjr::app::run::solve_file(&path, &overrides, &dir, None, &mut hjr::Silent).unwrap();
    dir
}

fn settings(margin: f64, policy: DisturbancePolicy) -> Settings {
    Settings { samples: 300, horizon: 5.0, margin, policy, ..Settings::default() }
}

#[test]
fn the_examples_safe_sets_hold_under_worst_case_and_random_disturbances() {
    // A cell's worth of value: c is a distance along the constrained axes, so one cell of the
    // axis the set is tightest along (x1: 0.03; z: 0.032; θ: 0.0625 on 17⁴).
    for (config, overrides, cell) in [
        ("double_integrator.toml", vec!["grid.shape=[101,101]"], 0.03),
        ("quad2d.toml", vec![], 0.032),
        ("quad10d_small.toml", vec![], 0.0625),
    ] {
        let dir = solved(config, &overrides, &format!("verify_{config}"));
        for policy in [
            DisturbancePolicy::WorstCase,
            DisturbancePolicy::Random { seed: 3 },
            DisturbancePolicy::Gaussian { seed: 4 },
        ] {
            let report = verify_dir(&dir, None, &settings(cell, policy)).unwrap();
            assert!(!report.problems.is_empty());
            // Decomposed: the subsystems, then the full 10-D model with all their controllers.
            let joint = report.problems.iter().any(|p| p.name == "quad10d_small (joint)");
            assert_eq!(joint, config == "quad10d_small.toml");
            for p in &report.problems {
                eprintln!(
                    "{}: {} violations of {}, kept {:.3} of {} outside",
                    p.name, p.violations, p.samples, p.kept_safe_outside, p.outside_samples
                );
                assert_eq!(p.samples, 300, "{}", p.name);
                assert_eq!(
                    p.violations, 0,
                    "{} ({policy:?}): first at {:?}, worst {:?}",
                    p.name, p.first_violation_times, p.worst_state
                );
                assert!(p.worst_constraint <= 0.0);
            }
        }
        assert!(dir.join("verify.json").exists());
    }
}

#[test]
fn a_wrong_value_function_is_caught() {
    let dir = solved("double_integrator.toml", &["grid.shape=[61,61]"], "verify_wrong");
    // Replace V by the constraint function itself: every state in K looks safe.
    let grid = hjr::app::output::Report::load(&dir, None).unwrap().1;
    let c: Vec<f64> = grid.map_nodes(|x| (-1.0 - x[0]).max(x[0] - 1.0));
    hjr::app::output::write_npy(&dir.join("double_integrator.npy"), grid.shape(), &hjr::Values::F64(c)).unwrap();
    let report = verify_dir(&dir, None, &settings(0.0, DisturbancePolicy::WorstCase)).unwrap();
    let p = &report.problems[0];
    assert!(p.violations > 30, "{} violations", p.violations);
    assert_eq!(p.first_violation_times.len(), p.violations);
    assert!(p.worst_constraint > 0.0);
}

#[test]
fn mistakes_are_named() {
    let dir = solved("double_integrator.toml", &["grid.shape=[41,41]"], "verify_mistakes");
    let e = verify_dir(&dir, Some("nope"), &Settings::default()).unwrap_err();
    assert!(e.key == "--name" && e.message.contains("double_integrator"), "{e}");
    let e = verify_dir(&dir, None, &Settings { margin: 100.0, ..Settings::default() }).unwrap_err();
    assert!(e.key == "--margin" && e.message.contains("empty"), "{e}");
    std::fs::remove_file(dir.join("config.toml")).unwrap();
    let e = verify_dir(&dir, None, &Settings::default()).unwrap_err();
    assert!(e.message.contains("re-run the solve") && e.exit_code() == 2, "{e}");
}
