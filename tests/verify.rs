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

#[test]
fn avoid_tubes_hold_from_outside_and_a_tube_too_small_is_caught() {
    // Air3D (the pursuer's turn rate is the disturbance) and the Dubins car of the model
    // library (no disturbance): from outside the capture tube the evader's controller stays
    // out of the target for the solve's horizon. Margin 0.05, a tenth of Air3D's cell in x:
    // at 0 one of 2,000 worst-case rollouts from Air3D's tube edge clipped the target.
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    for (config, horizon) in [("examples/configs/air3d.toml", 2.8), ("examples/models/dubins_avoid.toml", 2.0)] {
        let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("verify_avoid_{horizon}"));
        let _ = std::fs::remove_dir_all(&dir);
        hjr::app::run::solve_file(&root.join(config), &[], &dir, None, &mut hjr::Silent).unwrap();
        for policy in [DisturbancePolicy::WorstCase, DisturbancePolicy::Random { seed: 3 }] {
            let s = Settings { samples: 300, horizon, margin: 0.05, policy, ..Settings::default() };
            let p = &verify_dir(&dir, None, &s).unwrap().problems[0];
            eprintln!(
                "{config}: {} of {}, {:.3} of {} escaped",
                p.violations, p.samples, p.kept_safe_outside, p.outside_samples
            );
            assert_eq!((p.mode.as_str(), p.samples), ("avoid", 300));
            assert_eq!(p.violations, 0, "{config} ({policy:?}): first at {:?}", p.first_violation_times);
            // The tube is tight: the disturbance's strategy (or, with none, the dynamics)
            // captures almost every state in it.
            assert!(p.outside_samples > 0 && p.kept_safe_outside < 0.05, "{config}: {}", p.kept_safe_outside);
        }
        // The tube claims nothing beyond its horizon.
        let longer = Settings { horizon: horizon + 1.0, ..Settings::default() };
        assert_eq!(verify_dir(&dir, None, &longer).unwrap_err().key, "--horizon");
    }
    // Too small a tube — the target alone, V = l — takes states the pursuer reaches for escapes.
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("verify_avoid_2.8");
    let grid = hjr::app::output::Report::load(&dir, None).unwrap().1;
    let l: Vec<f64> = grid.map_nodes(|x| x[0].hypot(x[1]) - 5.0);
    hjr::app::output::write_npy(&dir.join("air3d.npy"), grid.shape(), &hjr::Values::F64(l)).unwrap();
    let s = Settings { samples: 300, horizon: 2.8, ..Settings::default() };
    let p = &verify_dir(&dir, None, &s).unwrap().problems[0];
    assert!(p.violations > 30, "{} of 300 entered the target", p.violations);
}

#[test]
fn a_reach_avoid_set_too_large_is_caught() {
    // V = l − 10 labels the whole box as reaching the target: the rollouts from states that
    // cannot reach it within the horizon say so. (Solved without saved times, so the
    // controller reads this wrong value.)
    let dir = solved("reach_avoid.toml", &["solve.save_times=[]"], "verify_reach_too_large");
    let grid = hjr::app::output::Report::load(&dir, None).unwrap().1;
    let too_large: Vec<f64> = grid.map_nodes(|x| (x[0].abs() - 0.5).max(x[1].abs() - 0.5) - 10.0);
    hjr::app::output::write_npy(&dir.join("reach_avoid.npy"), grid.shape(), &hjr::Values::F64(too_large)).unwrap();
    let s = Settings { samples: 300, horizon: 2.0, ..Settings::default() };
    let p = &verify_dir(&dir, None, &s).unwrap().problems[0];
    let failed = p.missed_target.unwrap() + p.first_violation_times.len();
    assert!(failed > 100, "{failed} of 300 failed");
}
