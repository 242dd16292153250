//! The safe-learning loop, run short and deterministic: what it must never do (leave the
//! constraint set, even under a policy that would at once), what it must do (contract on the
//! wind shift and release after an update that learned it), and that a seed fixes the run.

use hjr_learn::experiment::run;
use hjr_learn::LearnConfig;
use hjr_plugins as _;
use std::path::Path;

fn config(overrides: &[&str]) -> LearnConfig {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let path = root.join("examples/configs/learn_quad2d.toml");
    let mut set: Vec<String> = vec![
        format!("safety=\"{}\"", root.join("examples/configs/quad2d.toml").display()),
        "safety_set=[\"grid.shape=[61,61]\"]".into(),
        "run.duration=24.0".into(),
        "wind.shift_time=14.0".into(),
        "learning.refit_every=5.0".into(),
    ];
    set.extend(overrides.iter().map(|s| s.to_string()));
    LearnConfig::from_file(&path, &set).unwrap()
}

#[test]
fn an_aggressive_policy_never_leaves_the_constraint_set_under_either_filter() {
    for rule in ["switch", "qp"] {
        for thrust in ["0.0", "1.0"] {
            let c = config(&[
                &format!("filter.rule=\"{rule}\""),
                &format!("controller={{ type = \"Constant\", thrust = {thrust} }}"),
                "run.duration=12.0",
                "wind.shift_time=6.0",
            ]);
            let out = run(&c, &mut |_, _| {}).unwrap();
            let s = &out.summary;
            assert_eq!(s.violations, 0, "{rule}, thrust {thrust}: {s:?}");
            assert!(s.override_fraction_first_tenth > 0.0, "{rule}, thrust {thrust}: the filter had to act");
        }
    }
}

#[test]
fn the_wind_shift_contracts_the_level_and_an_update_releases_it() {
    // The PD baseline flies down to the fan's floor right after the shift.
    let out = run(&config(&[PD]), &mut |_, _| {}).unwrap();
    let after: Vec<_> = out.steps.iter().filter(|s| s.t >= 14.0).collect();
    let first = after.iter().position(|s| s.level < 0.0).expect("a contraction after the shift");
    let released = after[first..].iter().position(|s| s.level == 0.0).expect("released later");
    assert!(out.updates.iter().any(|u| u.trigger == "contraction" && u.method == "warm" && u.t_start >= 14.0));
    eprintln!("contracted at {:.2} s, released {:.2} s later", after[first].t, released as f64 * 0.01);
    assert_eq!(out.summary.violations, 0);
    // The learned bound after the shift holds the fan's push near the floor.
    let late = out.steps.last().unwrap();
    assert!(late.d_hi > 0.3 || out.steps.iter().filter(|s| s.t > 20.0 && s.z < 0.8).all(|s| s.d_hi > 0.3));
}

/// The PD baseline: its arithmetic is plain f64, so the snapshot holds on any machine.
/// (SAC's matrix products go through `gemm`, whose kernels differ between CPUs.)
const PD: &str = "controller={ type = \"PD\", kp = 1.5, kd = 1.0 }";

#[test]
fn a_seed_fixes_the_run() {
    let (a, b) = (run(&config(&[PD]), &mut |_, _| {}).unwrap(), run(&config(&[PD]), &mut |_, _| {}).unwrap());
    assert_eq!(a.steps, b.steps, "bit-identical logs");
    let s = &a.summary;
    let summary = format!(
        "violations {}, overrides {:.4} -> {:.4}, rmse {:.4} -> {:.4}, updates {}, failed {}, contractions {}, steps {}",
        s.violations,
        s.override_fraction_first_tenth,
        s.override_fraction_last_tenth,
        s.rmse_early,
        s.rmse_late,
        s.updates,
        s.failed_updates,
        s.contractions,
        s.steps
    );
    insta::assert_snapshot!(summary);
    let other = run(&config(&[PD, "run.seed=1"]), &mut |_, _| {}).unwrap();
    assert_ne!(a.steps, other.steps);
}

#[test]
fn sac_learns_under_the_filter_and_a_seed_fixes_its_run() {
    // 4 s of random thrust (the warm-up), then 12 s of training.
    let sac = ["controller={ type = \"SAC\", warmup = 80 }", "run.duration=16.0", "wind.shift_time=12.0"];
    let (a, b) = (run(&config(&sac), &mut |_, _| {}).unwrap(), run(&config(&sac), &mut |_, _| {}).unwrap());
    assert_eq!(a.steps, b.steps, "bit-identical logs on one machine");
    assert_eq!(a.summary.violations, 0, "{:?}", a.summary);
    let proposals: Vec<f64> = a.steps.iter().filter(|s| s.t > 4.0).map(|s| s.u_perf).collect();
    let distinct = proposals.windows(2).filter(|w| w[0] != w[1]).count();
    assert!(distinct > 100, "the policy acts on what it sees ({distinct} changes)");
    assert!(proposals.iter().all(|u| (0.0..=1.0).contains(u)));
}

#[test]
fn bad_configs_name_their_key() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let path = root.join("examples/configs/learn_quad2d.toml");
    for (set, key) in [
        ("controller={ kp = 1.0 }", "controller"),
        ("run.control_period=-0.01", "run.control_period"),
        ("wind.shift_time=500.0", "wind.shift_time"),
        ("learning.window=0", "learning.window"),
        ("controller={ type = \"SAC\", discount = 1.5 }", "controller.discount"),
        ("reward.tracking=-1.0", "reward.tracking"),
    ] {
        let e = LearnConfig::from_file(&path, &[set.to_string()]).unwrap_err();
        assert_eq!(e.exit_code(), 2, "{set}");
        assert!(e.key.starts_with(key), "{set}: key {} ({e})", e.key);
    }
    let c = LearnConfig::from_file(&path, &["safety=\"/nonexistent.toml\"".into()]).unwrap();
    let e = match run(&c, &mut |_, _| {}) {
        Err(e) => e,
        Ok(_) => panic!("ran without its safety config"),
    };
    assert_eq!(e.exit_code(), 2, "{e}");
}

/// The 10-D demo before its wind (the first 12 s on the demo's 17^4, 17^4, 41^2 grids): the
/// LQR per subsystem flies the figure-eight inside the room, every subsystem's first update
/// keeps a safe set, and a run is fixed by its seed.
/// The 10-D demo on its default (small) grid, with `set` overrides.
fn quad10d(set: &[&str]) -> hjr_learn::quad10d::Outcome {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let text = std::fs::read_to_string(root.join("examples/configs/learn_quad10d.toml")).unwrap();
    let mut table = hjr::app::config::parse_table(&text).unwrap();
    table
        .insert("safety".into(), toml::Value::String(root.join("examples/configs/quad10d.toml").display().to_string()));
    let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    let config = hjr_learn::quad10d::Quad10DConfig::from_table(table, &set).unwrap();
    hjr_learn::quad10d::run(&config, &mut |_, _| {}).unwrap()
}

#[test]
fn the_10d_demo_tracks_its_figure_eight_inside_the_room_before_the_wind() {
    let out = quad10d(&["run.duration=12.0", "wind.start_time=11.5"]);
    let s = &out.summary;
    eprintln!("{s:?}");
    assert_eq!(s.violations, 0);
    assert!(s.rmse_before_wind < 0.35, "tracking RMSE {:.3} m", s.rmse_before_wind);
    // One scheduled update at 10 s, of every subsystem, each leaving a safe set.
    assert_eq!(out.updates.len(), 3, "{:?}", out.updates);
    for u in &out.updates {
        assert!(!u.failed && u.safe_fraction > 0.1, "{u:?}");
    }
    // The figure-eight reaches its extremes: the vehicle follows it across the room.
    let reach = |k: usize| out.steps.iter().map(|st| st.x[k]).fold(f64::NEG_INFINITY, f64::max);
    assert!(reach(0) > 1.2 && reach(4) > 1.0, "px up to {:.2}, py up to {:.2}", reach(0), reach(4));
    // Before the wind, the lateral bounds are the prior at every node (x's worst case over
    // py and pz reaches cells no sample is near): nothing to solve, and all three land.
    let lateral: Vec<_> = out.updates.iter().filter(|u| u.subsystem != "z").collect();
    assert!(lateral.iter().all(|u| u.steps == 0 && u.seconds == 0.0), "{lateral:?}");
    assert!(s.unmoved_updates >= 2 && s.landed_per_subsystem == [1, 1, 1], "{s:?}");
    // The measured clock lands each update its own latency (GP work and solve) after its
    // request.
    let measured = quad10d(&["run.duration=12.0", "wind.start_time=11.5", "run.clock=\"measured\""]);
    assert_eq!(measured.summary.clock, hjr_learn::config::Clock::Measured);
    for u in &measured.updates {
        let delay = u.t_end - u.t_start;
        let work = u.bound_seconds + u.seconds;
        assert!(delay >= work - 1e-9 && delay < work + 0.5, "{u:?}");
    }
}

/// With the wind on from 10 s, the vehicle passes the corner's lobe at about 14 s: the wind
/// is felt (contractions), learned (updates after it), and no step leaves the room.
#[test]
fn under_the_corner_wind_the_10d_demo_stays_in_the_room_and_a_seed_fixes_its_summary() {
    let out = quad10d(&["run.duration=20.0", "wind.start_time=10.0"]);
    let s = &out.summary;
    assert_eq!(s.violations, 0, "{s:?}");
    assert!(s.contractions > 0, "the wind must be felt: {s:?}");
    assert!(out.updates.iter().any(|u| u.t_start > 10.0 && !u.failed), "{:?}", out.updates);
    let mut text = format!(
        "violations {}, contractions {:?}, overrides {:.3?}, updates {}, failed {}, rmse {:.3} -> {:.3}, steps {}",
        s.violations,
        s.contractions_per_subsystem,
        s.override_fraction,
        s.updates,
        s.failed_updates,
        s.rmse_before_wind,
        s.rmse_after_wind,
        s.steps
    );
    for u in &out.updates {
        text += &format!(
            "\n{} {} at {:.2} s: {} steps, safe fraction {:.3}{}",
            u.subsystem,
            u.trigger,
            u.t_start,
            u.steps,
            u.safe_fraction,
            if u.failed { ", failed" } else { "" }
        );
    }
    insta::assert_snapshot!(text);
}

/// A wind along x only (no extra spread on the other components) contracts x alone: y's and
/// z's levels stay at 0, and their filters never act on x's contracted level.
#[test]
fn the_contraction_of_one_subsystem_does_not_override_the_others() {
    let margin = 0.1;
    let out = quad10d(&[
        "run.duration=20.0",
        "wind.start_time=10.0",
        "wind.direction=[1.0, 0.0, 0.0]",
        "wind.spread=0.0",
        &format!("filter.margin={margin}"),
    ]);
    let s = &out.summary;
    assert_eq!(s.violations, 0, "{s:?}");
    assert!(s.contractions_per_subsystem[0] > 0, "x must contract: {s:?}");
    assert_eq!(s.contractions_per_subsystem[1..], [0, 0], "{s:?}");
    let contracted: Vec<_> = out.steps.iter().filter(|st| st.level[0] < 0.0).collect();
    assert!(!contracted.is_empty());
    for st in &out.steps {
        assert_eq!(st.level[1..], [0.0, 0.0], "t = {:.2}", st.t);
        // The switch acts at V >= level - margin: with y's and z's own level 0, never below
        // -margin, whatever x's level is.
        for i in 1..3 {
            assert!(!st.overridden[i] || st.value[i] >= -margin - 1e-12, "t = {:.2}: subsystem {i} {st:?}", st.t);
        }
    }
    // x's filter does act on its contracted level.
    assert!(contracted.iter().any(|st| st.overridden[0] && st.value[0] < -margin), "x never held to its level");
}

/// The `[gp]` table is checked by the engine's own rules when the config is read.
#[test]
fn bad_gp_options_of_the_10d_demo_name_their_key() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let text = std::fs::read_to_string(root.join("examples/configs/learn_quad10d.toml")).unwrap();
    for (set, key) in [
        ("gp.max_signal=0.0", "gp.max_signal"),
        ("gp.max_length=0.0", "gp.max_length"),
        ("gp.support_margin=-1.0", "gp.support_margin"),
        ("gp.projection_resolution=0.5", "gp.projection_resolution"),
    ] {
        let table = hjr::app::config::parse_table(&text).unwrap();
        let e = hjr_learn::quad10d::Quad10DConfig::from_table(table, &[set.to_string()]).unwrap_err();
        assert_eq!(e.key, key, "{set}: {e}");
    }
}
