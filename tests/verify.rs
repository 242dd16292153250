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

/// Adds `shift` to a solve's value file and to its saved times (when kept).
fn shift_values(dir: &std::path::Path, shift: f64) {
    let (entry, grid, values) = hjr::app::output::Report::load(dir, None).unwrap();
    let moved: Vec<f64> = values.to_f64().iter().map(|v| v + shift).collect();
    hjr::app::output::write_npy(&dir.join(&entry.value_file), grid.shape(), &hjr::Values::F64(moved)).unwrap();
    if let Some(file) = &entry.times_file {
        let (shape, frames) = hjr::app::output::read_npy(&dir.join(file)).unwrap();
        let moved: Vec<f64> = frames.to_f64().iter().map(|v| v + shift).collect();
        hjr::app::output::write_npy(&dir.join(file), &shape, &hjr::Values::F64(moved)).unwrap();
    }
}

/// `solve.save_times` every 0.1 s from 0 to `horizon`.
fn every_tenth(horizon: f64) -> String {
    let n = (horizon * 10.0).round() as usize;
    let times: Vec<String> = (0..=n).map(|i| format!("{:.1}", 0.1 * i as f64)).collect();
    format!("solve.save_times=[{}]", times.join(", "))
}

#[test]
fn forward_sets_and_tubes_hold_every_rollout_and_a_set_too_small_is_caught() {
    // The forward example: from the disc of radius 0.5 at (−2, −1), x' = (1, 0.5) + u with
    // |u| ≤ 0.5, within 3 s; its tube, and its set at exactly 3 s (also kept every 0.1 s: the
    // outward inputs then follow the set of each time, and each time is checked).
    let tube = solved("forward.toml", &[], "verify_forward_tube");
    let set = solved("forward.toml", &["solve.mode=\"forward_set\"", &every_tenth(3.0)], "verify_forward_set");
    for (dir, mode) in [(&tube, "forward_tube"), (&set, "forward_set")] {
        let mut reached = Vec::new();
        for policy in [DisturbancePolicy::WorstCase, DisturbancePolicy::Random { seed: 3 }] {
            let s = Settings { samples: 300, horizon: 3.0, policy, ..Settings::default() };
            let p = &verify_dir(dir, None, &s).unwrap().problems[0];
            eprintln!("{mode} ({policy:?}): {} of {}, largest V {:.4}", p.violations, p.samples, p.worst_constraint);
            assert_eq!((p.mode.as_str(), p.samples), (mode, 300));
            assert_eq!(p.violations, 0, "{mode} ({policy:?}): first at {:?}", p.first_violation_times);
            assert_eq!(p.time_indexed, mode == "forward_set");
            reached.push(p.worst_constraint);
        }
        // Driven outward, the rollouts run along the set's edge (the set is an outer bound
        // dilated by a cell, 0.05): measured −0.055 (tube, whose trailing edge is the initial
        // disc's) and −0.045 (set). Random inputs come that close only in the first tenth of
        // a second (measured −0.091) and end deep inside the set (−0.47 at 3 s alone).
        assert!(reached[0] > -0.15, "{mode}: outward rollouts stayed {} inside", reached[0]);
        if mode == "forward_set" {
            assert!(reached[0] > reached[1] + 0.03, "{mode}: outward {} vs random {}", reached[0], reached[1]);
        }
    }
    // A forward set holds the states at its horizon exactly.
    let early = Settings { samples: 10, horizon: 2.0, ..Settings::default() };
    assert_eq!(verify_dir(&set, None, &early).unwrap_err().key, "--horizon");
    let zero = Settings { samples: 10, horizon: 3.0, policy: DisturbancePolicy::Zero, ..Settings::default() };
    assert_eq!(verify_dir(&set, None, &zero).unwrap_err().key, "--disturbance");
    // Too small by two cells: the rollouts driven outward leave it.
    for (dir, mode) in [(&tube, "forward_tube"), (&set, "forward_set")] {
        shift_values(dir, 0.1);
        let left = |policy| {
            let s = Settings { samples: 300, horizon: 3.0, policy, ..Settings::default() };
            verify_dir(dir, None, &s).unwrap().problems[0].violations
        };
        let (outward, random) = (left(DisturbancePolicy::WorstCase), left(DisturbancePolicy::Random { seed: 3 }));
        eprintln!("{mode}, too small: {outward} (outward) and {random} (random) of 300 left it");
        assert!(outward > 10 && outward > random, "{mode}: {outward} (outward) and {random} (random) of 300 left it");
    }
}

#[test]
fn sets_that_change_with_time_are_checked_with_the_value_for_the_time_left() {
    let s = |samples, horizon, policy| Settings { samples, horizon, policy, ..Settings::default() };
    // A moving target (reach): the controller follows the saved values.
    let moving = solved("moving_target.toml", &[], "verify_tv_moving");
    for policy in [DisturbancePolicy::WorstCase, DisturbancePolicy::Random { seed: 3 }] {
        let p = &verify_dir(&moving, None, &s(1000, 2.5, policy)).unwrap().problems[0];
        let failed = p.missed_target.unwrap() + p.first_violation_times.len();
        assert!(p.time_indexed && failed <= 10, "{failed} of 1000 failed ({policy:?})");
    }
    // Longer than the horizon, and without saved times, it is refused.
    let e = verify_dir(&moving, None, &s(10, 3.0, DisturbancePolicy::WorstCase)).unwrap_err();
    assert_eq!(e.key, "--horizon", "{e}");
    let unsaved = solved("moving_target.toml", &["solve.save_times=[]"], "verify_tv_unsaved");
    let e = verify_dir(&unsaved, None, &s(10, 2.5, DisturbancePolicy::WorstCase)).unwrap_err();
    assert!(e.key == "solve.save_times" && e.exit_code() == 2, "{e}");
    // Too large: V − 0.3 at every time.
    shift_values(&moving, -0.3);
    let p = &verify_dir(&moving, None, &s(1000, 2.5, DisturbancePolicy::WorstCase)).unwrap().problems[0];
    assert!(p.missed_target.unwrap() > 100, "{} of 1000 missed", p.missed_target.unwrap());

    // A model that reads the time: the forcing that starts after 1 s is in the rollouts. The
    // values solved without it (the same set's share of nodes, a different value) steer
    // states that miss the target once the forcing pushes.
    let forced = solved("time_varying.toml", &[], "verify_tv_forced");
    let p = &verify_dir(&forced, None, &s(1000, 2.0, DisturbancePolicy::WorstCase)).unwrap().problems[0];
    assert_eq!(p.missed_target, Some(0));
    let unforced = solved(
        "time_varying.toml",
        &[&every_tenth(2.0), "dynamics.forcing.values=[[0.0, 0.0], [0.0, 0.0], [0.0, 0.0]]"],
        "verify_tv_unforced",
    );
    for file in ["time_varying.npy", "time_varying.times.npy"] {
        std::fs::copy(unforced.join(file), forced.join(file)).unwrap();
    }
    let p = &verify_dir(&forced, None, &s(1000, 2.0, DisturbancePolicy::WorstCase)).unwrap().problems[0];
    assert!(p.missed_target.unwrap() > 80, "{} of 1000 missed", p.missed_target.unwrap());

    // 1-D, x' = u (+ d), |u| ≤ 1: a window moving right at 1.5 (viability: safe from [0, 1]
    // for 2 s), and a target moving right at 0.25 that the pursuer (|d| ≤ 1 against the
    // evader's 0.5) closes on from [−1, 2] within 2 s (avoid).
    let line = |mode: &str, extra: &str, tables: &str| {
        format!(
            "name = \"line\"\n[dynamics]\ntype = \"Linear\"\na = [[0.0]]\nb = [[1.0]]\n{extra}\n{tables}\n\
             [grid]\nlo = [-3.0]\nhi = [5.0]\nshape = [401]\n[solve]\nmode = \"{mode}\"\nhorizon = 2.0\n\
             check_every = 0.1\ntolerance = 0\n"
        )
    };
    let window = line(
        "viability",
        "control = { type = \"Box\", lo = [-1.0], hi = [1.0] }",
        "[constraint]\ntype = \"Moving\"\nshape = { type = \"Box\", lo = [-1.0], hi = [1.0] }\nvelocity = [1.5]",
    );
    let chase = line(
        "avoid",
        "control = { type = \"Box\", lo = [-0.5], hi = [0.5] }\ne = [[1.0]]\n[disturbance]\ntype = \"Box\"\n\
         lo = [-1.0]\nhi = [1.0]",
        "[target]\ntype = \"Moving\"\nshape = { type = \"Box\", lo = [-0.5], hi = [0.5] }\nvelocity = [0.25]",
    );
    for (text, mode, wrong) in [(window, "viability", -0.5), (chase, "avoid", 0.5)] {
        let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("verify_tv_{mode}"));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.with_extension("toml");
        std::fs::write(&path, text).unwrap();
        hjr::app::run::solve_file(&path, &[every_tenth(2.0)], &dir, None, &mut hjr::Silent).unwrap();
        // A cell's margin (0.02).
        for policy in [DisturbancePolicy::WorstCase, DisturbancePolicy::Random { seed: 3 }] {
            let checked = Settings { margin: 0.02, ..s(300, 2.0, policy) };
            let p = &verify_dir(&dir, None, &checked).unwrap().problems[0];
            assert!(p.time_indexed && p.mode == mode);
            assert_eq!(p.violations, 0, "{mode} ({policy:?}): first at {:?}", p.first_violation_times);
        }
        // Optimistic: a safe set (viability) too large, a capture tube (avoid) too small.
        shift_values(&dir, wrong);
        let p = &verify_dir(&dir, None, &s(300, 2.0, DisturbancePolicy::WorstCase)).unwrap().problems[0];
        assert!(p.violations > 30, "{mode}: {} of 300 violations", p.violations);
    }
}
