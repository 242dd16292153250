//! The `hjr` binary as a user drives it: outputs, exit statuses, messages, and files that
//! a failed run must leave alone.

mod common;
use common::{example, hjr, scratch};
use std::path::Path;
use std::process::{Command, Output};

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A JSON file the binary wrote.
fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// The header dict of a `.npy` file.
fn npy_header(path: &Path) -> String {
    let bytes = std::fs::read(path).unwrap();
    assert_eq!(&bytes[..6], b"\x93NUMPY");
    let len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    String::from_utf8_lossy(&bytes[10..10 + len]).into_owned()
}

#[test]
fn solve_writes_a_report_and_a_numpy_value_file() {
    let out = scratch("solve_ok");
    let o = hjr(&[
        "solve",
        &example("double_integrator.toml"),
        "--out",
        out.to_str().unwrap(),
        "--set",
        "grid.shape=[61,41]",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let report: serde_json::Value = json(&out.join("report.json"));
    let p = &report["problems"][0];
    for key in [
        "name",
        "value_file",
        "grid",
        "mode",
        "converged",
        "horizon",
        "steps",
        "stages_per_step",
        "seconds",
        "stage_seconds",
        "safe_fraction",
        "max_delta_band",
    ] {
        assert!(!p[key].is_null(), "report lacks `{key}`: {p}");
    }
    for key in ["lo", "hi", "shape", "periodic"] {
        assert!(!p["grid"][key].is_null(), "report grid lacks `{key}`");
    }
    assert!(report["seconds"].is_number());
    assert_eq!(p["grid"]["shape"], serde_json::json!([61, 41]));
    assert_eq!(p["converged"], serde_json::json!(true));
    let header = npy_header(&out.join("double_integrator.npy"));
    assert!(header.contains("'descr': '<f8'") && header.contains("'fortran_order': False"), "{header}");
    assert!(header.contains("(61, 41)"), "{header}");
    // Nothing temporary is left behind.
    let names: Vec<String> =
        std::fs::read_dir(&out).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into()).collect();
    assert!(names.iter().all(|n| !n.starts_with('.')), "{names:?}");
}

#[test]
fn f32_configs_write_float32() {
    let out = scratch("solve_f32");
    let o = hjr(&[
        "solve",
        &example("double_integrator.toml"),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
        "--set",
        "grid.shape=[31,31]",
        "--set",
        "precision=\"f32\"",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(o.stdout.is_empty(), "--quiet prints nothing");
    assert!(npy_header(&out.join("double_integrator.npy")).contains("'descr': '<f4'"));
}

#[test]
fn a_run_that_fails_validation_exits_2_and_overwrites_nothing() {
    let out = scratch("solve_bad");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("report.json"), "previous results").unwrap();
    let o =
        hjr(&["solve", &example("double_integrator.toml"), "--out", out.to_str().unwrap(), "--set", "grid.lo=[0.0]"]);
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert_eq!(err.trim().lines().count(), 1, "one message: {err}");
    assert!(err.contains("`grid.lo`") && err.contains("expected 2"), "{err}");
    assert_eq!(std::fs::read_to_string(out.join("report.json")).unwrap(), "previous results");
}

#[test]
fn user_mistakes_on_the_command_line_exit_2() {
    let out = scratch("cli_bad");
    let dir = out.to_str().unwrap();
    for args in [
        vec!["solve", "no/such/config.toml", "--out", dir],
        vec!["solve", &example("air3d.toml"), "--out", dir, "--set", "novalue"],
        vec!["solve"],
        vec!["frobnicate"],
        vec!["plot", "no/such/dir", "--out", "x.png"],
        vec!["bench", "--shape", "8,8"],
    ] {
        let o = hjr(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(!stderr(&o).contains("panicked"), "{args:?}");
    }
}

#[test]
fn plot_draws_a_png_and_rejects_bad_slices() {
    let out = scratch("plot");
    let o = hjr(&[
        "solve",
        &example("air3d.toml"),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
        "--set",
        "grid.shape=[21,21,12]",
        "--set",
        "solve.horizon=0.5",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let png = out.join("slice.png");
    let o = hjr(&["plot", out.to_str().unwrap(), "--axes", "x,y", "--at", "psi=3.14", "--out", png.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(&std::fs::read(&png).unwrap()[..8], b"\x89PNG\r\n\x1a\n");
    let o = hjr(&["plot", out.to_str().unwrap(), "--at", "theta=1", "--out", png.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("`--at`") && stderr(&o).contains("psi"), "{}", stderr(&o));
    let o = hjr(&["plot", out.to_str().unwrap(), "--axes", "x,psi", "--at", "y=100", "--out", png.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("outside the grid"), "{}", stderr(&o));
}

#[test]
fn bench_reports_ns_per_node_stage() {
    let o = hjr(&["bench", "--shape", "8,8,8,8", "--steps", "1", "--repeats", "1", "--spatial", "weno5,first"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("| weno5 | rk3 | global | f64 |") && text.contains("| first | rk3 | global | f64 |"),
        "{text}"
    );
}

#[test]
fn bench_measures_several_shapes_in_turn_with_their_ratio_to_the_first_row() {
    let o = hjr(&["bench", "--shape", "8,8,8,8;4,4,4,32", "--steps", "1", "--repeats", "3", "--spatial", "first"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    let rows: Vec<&str> = text.lines().filter(|l| l.starts_with("| 8x8x8x8") || l.starts_with("| 4x4x4x32")).collect();
    assert_eq!(rows.len(), 2, "{text}");
    // The first row is its own reference; the other's ratio is a positive number.
    assert!(rows[0].trim_end().ends_with("| 1.000 |"), "{text}");
    let ratio: f64 = rows[1].trim_end().trim_end_matches('|').rsplit('|').next().unwrap().trim().parse().unwrap();
    assert!(ratio > 0.0 && ratio.is_finite(), "{text}");
    // A bad shape anywhere in the list names the flag.
    let o = hjr(&["bench", "--shape", "8,8,8,8;8,8,8"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--shape") && stderr(&o).contains("4 axes"), "{}", stderr(&o));
}

#[test]
fn warm_start_reads_an_earlier_output_directory() {
    let first = scratch("warm_first");
    let second = scratch("warm_second");
    let di = example("double_integrator.toml");
    let o = hjr(&["solve", &di, "--out", first.to_str().unwrap(), "--quiet", "--set", "grid.shape=[41,41]"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = hjr(&[
        "solve",
        &di,
        "--out",
        second.to_str().unwrap(),
        "--warm-start",
        first.to_str().unwrap(),
        "--set",
        "grid.shape=[61,61]",
        "--set",
        "disturbance.lo=[-0.3]",
        "--set",
        "disturbance.hi=[0.3]",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("warm start from"));
    let report: serde_json::Value = json(&second.join("report.json"));
    let w = &report["problems"][0]["warm_start"];
    assert_eq!(w["bound_change"], "wider");
    assert_eq!(w["used"], true);
    assert_eq!(w["resampled"], true);
    // A directory without the problem is a user error.
    let o = hjr(&[
        "solve",
        &example("air3d.toml"),
        "--out",
        second.to_str().unwrap(),
        "--warm-start",
        first.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--warm-start"), "{}", stderr(&o));
}

#[test]
fn table_prints_markdown_and_writes_every_row_once_per_identical_subsystem() {
    let out = scratch("table_quad10d");
    // From the repository root, as the README runs it: the local update's data paths are
    // relative to the working directory.
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let o = Command::new(env!("CARGO_BIN_EXE_hjr"))
        .current_dir(&root)
        .args([
            "table",
            "examples/configs/quad10d_small.toml",
            "--out",
            out.to_str().unwrap(),
            "--set",
            "grid.shape=[11,11,11,11,11,11,11,11,21,21]",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("| subsystem | phase |") && text.contains("| **total** | update |"), "{text}");
    assert!(text.contains("| **total** | local_update |"), "the config declares a local update: {text}");
    assert!(text.contains("disturbance.hi=[0.5, 0.5, 0.5]"), "the default update widens ±0.3 to ±0.5: {text}");
    assert!(text.contains("local_update: disturbance={"), "{text}");
    let table: serde_json::Value = json(&out.join("table.json"));
    assert!(table["local_update"][0].as_str().unwrap().contains("corner_wind_dx.csv"), "{table}");
    let rows = table["rows"].as_array().unwrap();
    // x, y, z × (initial prior/new, update prior/warm/new, local_update prior/warm/new).
    assert_eq!(rows.len(), 24);
    for r in rows {
        let d = r["label_difference"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&d), "{r}");
        assert!(["initial", "update", "local_update"].contains(&r["phase"].as_str().unwrap()));
        assert!(["prior", "warm", "new"].contains(&r["method"].as_str().unwrap()));
        assert!(r["same_as"].is_string() || r["node_updates"].as_u64().unwrap() > 0, "{r}");
        // The stages are part of the solve's time, and a solve that marched spent some in them.
        let (seconds, stages) = (r["seconds"].as_f64().unwrap(), r["stage_seconds"].as_f64().unwrap());
        assert!(stages <= seconds && (r["same_as"].is_string() || stages > 0.0), "{r}");
    }
    // y poses exactly x's initial and global-update problems: reported as x's, solved once;
    // its wind (dy) differs from x's (dx), so its local update is solved.
    let y: Vec<&serde_json::Value> = rows.iter().filter(|r| r["subsystem"] == "y").collect();
    assert_eq!(y.len(), 8);
    for r in &y {
        let twin = r["phase"] != "local_update";
        assert_eq!(r["same_as"] == "x", twin, "{r}");
        assert_eq!(r["seconds"] == 0.0, twin, "{r}");
    }
    assert!(text.contains("= x"), "{text}");
    let bad = hjr(&["table", &example("quad10d_small.toml"), "--out", out.to_str().unwrap(), "--update-set", "nope"]);
    assert_eq!(bad.status.code(), Some(2), "{}", stderr(&bad));
    let small = ["table", &example("quad10d_small.toml"), "--out", out.to_str().unwrap()];
    let bad = hjr(&[&small[..], &["--local-update-set", "solve.horizon=1", "--subsystem", "w"]].concat());
    assert_eq!(bad.status.code(), Some(2), "{}", stderr(&bad));
    assert!(stderr(&bad).contains("--subsystem") && stderr(&bad).contains("x, y, z"), "{}", stderr(&bad));
}

#[test]
fn gp_fit_writes_hyper_parameters_and_predictions() {
    let dir = scratch("gp_fit");
    std::fs::create_dir_all(&dir).unwrap();
    // A wind that depends on altitude (column 1) only, with a little deterministic noise.
    let mut csv = String::from("px,pz,d\n");
    for j in 0..80 {
        let (px, pz) = ((j * 7 % 13) as f64 * 0.2, j as f64 * 0.035);
        csv.push_str(&format!("{px},{pz},{}\n", (2.0 * pz).sin() * 0.4 + 0.02 * ((j * 37 % 11) as f64 - 5.0) / 5.0));
    }
    let data = dir.join("data.csv");
    std::fs::write(&data, &csv).unwrap();
    std::fs::write(dir.join("q.csv"), "px,pz\n0.5,0.5\n0.5,1.5\n9,40\n").unwrap();
    let out = dir.join("fit");
    let args = ["gp", "fit", "--data", data.to_str().unwrap(), "--inputs", "1"];
    let o =
        hjr(&[&args[..], &["--query", dir.join("q.csv").to_str().unwrap(), "--out", out.to_str().unwrap()]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    let fit: serde_json::Value = json(&out.join("gp.json"));
    for key in ["hyper", "log_marginal", "samples", "input_columns", "confidence"] {
        assert!(!fit[key].is_null(), "gp.json lacks {key}: {fit}");
    }
    assert_eq!(fit["input_columns"][0], "pz");
    let predict = std::fs::read_to_string(out.join("predict.csv")).unwrap();
    let rows: Vec<Vec<f64>> =
        predict.lines().skip(1).map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect();
    assert!(predict.starts_with("mean,std,lo,hi\n") && rows.len() == 3, "{predict}");
    for r in &rows {
        assert!((r[2] - (r[0] - 3.0 * r[1])).abs() < 1e-9 && (r[3] - (r[0] + 3.0 * r[1])).abs() < 1e-9, "{r:?}");
    }
    assert!((rows[0][0] - 0.4 * 1f64.sin()).abs() < 0.05, "{rows:?}");
    assert!(rows[2][1] > 5.0 * rows[0][1], "far from the data the band must widen: {rows:?}");
    // Mistakes exit 2 with one line naming the flag or the file line.
    for (extra, words) in [
        (vec!["--inputs", "2"], "out of range"),
        (vec!["--inputs", "a"], "--inputs"),
        (vec!["--inputs", "1", "--covariance", "cubic"], "matern52"),
        (vec!["--inputs", "1", "--confidence", "0"], "--confidence"),
    ] {
        let mut a = vec!["gp", "fit", "--data", data.to_str().unwrap(), "--out", out.to_str().unwrap()];
        a.extend(extra);
        let o = hjr(&a);
        assert_eq!(o.status.code(), Some(2), "{a:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(words), "{a:?}: {}", stderr(&o));
    }
    std::fs::write(&data, "px,pz,d\n0,1,0.3\n0,nan,0.1\n").unwrap();
    let o = hjr(&["gp", "fit", "--data", data.to_str().unwrap(), "--inputs", "1", "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("data.csv:3") && stderr(&o).contains("`pz`"), "{}", stderr(&o));
    let o = hjr(&["gp", "fit", "--data", "/nonexistent.csv", "--inputs", "0", "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn a_learned_bound_is_saved_and_compared_node_by_node_by_a_warm_start() {
    let (first, second) = (scratch("gp_solve_a"), scratch("gp_solve_b"));
    let config = example("quad2d_gp.toml");
    // The config's data path is relative to the repository root.
    let root = format!("{}/../..", env!("CARGO_MANIFEST_DIR"));
    let run = |args: &[&str]| Command::new(env!("CARGO_BIN_EXE_hjr")).current_dir(&root).args(args).output().unwrap();
    let o = run(&["solve", &config, "--out", first.to_str().unwrap(), "--quiet"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(npy_header(&first.join("quad2d_gp.bounds.npy")).contains("(2, 1, 101, 101)"));
    let o = run(&["solve", &config, "--out", second.to_str().unwrap(), "--warm-start", first.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let report: serde_json::Value = json(&second.join("report.json"));
    let p = &report["problems"][0];
    assert_eq!(p["warm_start"]["bound_change"], "same", "the same bound at every node: exact: {p}");
    assert!(p["warm_start"]["continued_from"].as_f64().is_some(), "the same problem and bound continue: {p}");
    assert_eq!(p["warm_start"]["conservative"], false);
    assert_eq!(p["bounds_file"], "quad2d_gp.bounds.npy");
}

#[test]
fn verify_checks_a_solve_and_writes_verify_json() {
    let out = scratch("verify_cli");
    let o = hjr(&[
        "solve",
        &example("double_integrator.toml"),
        "--out",
        out.to_str().unwrap(),
        "--set",
        "grid.shape=[61,61]",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(out.join("config.toml").exists(), "solve saves the effective config");
    let png = out.join("rollouts.png");
    let o = hjr(&[
        "verify",
        out.to_str().unwrap(),
        "--samples",
        "100",
        "--horizon",
        "3",
        "--margin",
        "0.05",
        "--plot",
        png.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(std::fs::read(&png).unwrap().starts_with(b"\x89PNG"));
    assert!(String::from_utf8_lossy(&o.stdout).contains("0 of 100 rollouts"), "{}", String::from_utf8_lossy(&o.stdout));
    let v: serde_json::Value = json(&out.join("verify.json"));
    let p = &v["problems"][0];
    for key in [
        "name",
        "samples",
        "horizon",
        "policy",
        "violations",
        "first_violation_times",
        "worst_state",
        "kept_safe_outside",
        "seconds",
    ] {
        assert!(!p[key].is_null(), "verify.json lacks {key}: {p}");
    }
    for (args, words) in [
        (vec!["--disturbance", "gusty"], "worst, random, gaussian or zero"),
        (vec!["--name", "nope"], "double_integrator"),
        (vec!["--horizon=-1"], "--horizon"),
    ] {
        let mut a = vec!["verify", out.to_str().unwrap()];
        a.extend(args);
        let o = hjr(&a);
        assert_eq!(o.status.code(), Some(2), "{a:?}");
        assert!(stderr(&o).contains(words), "{a:?}: {}", stderr(&o));
    }
}

/// `verify.json` names the solve it checked, and a new solve into the folder removes it;
/// a subsystem identical to another (the quadrotor's y and x) shares its rollouts.
#[test]
fn a_verification_belongs_to_one_solve_and_identical_subsystems_share_it() {
    let out = scratch("verify_twins");
    let dir = out.to_str().unwrap();
    let solve = || {
        let o = hjr(&["solve", &example("quad10d.toml"), "--out", dir, "--set", "grid.shape=[9,9,9,9,9,9,9,9,21,21]"]);
        assert!(o.status.success(), "{}", stderr(&o));
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    // The twin's line names the march it shares instead of a cost of its own.
    let printed = solve();
    let y_line = printed.lines().find(|l| l.starts_with("quad10d_y: viability")).unwrap_or_default();
    assert!(y_line.contains("the march of quad10d_x") && !y_line.contains("% of the node updates"), "{printed}");
    let o = hjr(&["verify", dir, "--samples", "20", "--horizon", "1"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(stdout.contains("quad10d_y: identical to quad10d_x"), "{stdout}");
    let v = json(&out.join("verify.json"));
    let names: Vec<&str> = v["problems"].as_array().unwrap().iter().map(|p| p["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["quad10d_x", "quad10d_y", "quad10d_z", "quad10d (joint)"], "{v}");
    let (x, y) = (&v["problems"][0], &v["problems"][1]);
    assert_eq!((y["same_as"].as_str(), x["same_as"].is_null()), (Some("quad10d_x"), true), "{v}");
    assert_eq!((&x["violations"], &x["worst_state"]), (&y["violations"], &y["worst_state"]));
    // The digest names report.json's bytes.
    let digest = v["solve"].as_str().unwrap().to_string();
    assert_eq!(digest.len(), 16, "{v}");
    let report = std::fs::read(out.join("report.json")).unwrap();
    let fnv = report.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| (h ^ b as u64).wrapping_mul(0x0100_0000_01b3));
    assert_eq!(digest, format!("{fnv:016x}"));
    solve();
    assert!(!out.join("verify.json").exists(), "a new solve leaves no verification of the old one");
}

#[test]
fn learn_writes_its_log_updates_summary_and_figures() {
    let out = scratch("learn_short");
    let root = format!("{}/../..", env!("CARGO_MANIFEST_DIR"));
    let run = |args: &[&str]| Command::new(env!("CARGO_BIN_EXE_hjr")).current_dir(&root).args(args).output().unwrap();
    let o = run(&[
        "learn",
        "examples/configs/learn_quad2d.toml",
        "--out",
        out.to_str().unwrap(),
        "--seed",
        "3",
        "--set",
        "safety_set=[\"grid.shape=[41,41]\"]",
        "--set",
        "run.duration=8.0",
        "--set",
        "wind.shift_time=5.0",
        "--set",
        "controller.warmup=40",
        "--set",
        "learning.refit_every=3.0",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let log = std::fs::read_to_string(out.join("log.csv")).unwrap();
    assert!(log.starts_with("t,z,vz,ref,u_perf,u,override,value,level,d_meas,d_lo,d_hi,wind"), "{}", &log[..80]);
    assert_eq!(log.lines().count(), 801, "a header and a row per control step");
    let updates = std::fs::read_to_string(out.join("updates.csv")).unwrap();
    assert!(updates.starts_with("t_start,t_end,seconds,method,steps,safe_fraction,trigger"));
    let summary = json(&out.join("summary.json"));
    for key in [
        "violations",
        "override_fraction_first_tenth",
        "override_fraction_last_tenth",
        "rmse_early",
        "rmse_late",
        "update_seconds_warm",
        "update_seconds_cold",
        "update_latency_median",
        "contractions",
        "wall_seconds",
    ] {
        assert!(summary[key].is_number(), "summary.json lacks {key}: {summary}");
    }
    assert_eq!(summary["violations"], 0);
    for png in ["training_closeup.png", "training.png", "wind_shift.png", "disturbance_over_altitude.png"] {
        let bytes = std::fs::read(out.join(png)).unwrap();
        assert_eq!(&bytes[1..4], b"PNG", "{png}");
    }
    let leftovers: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
}

#[test]
fn learn_refuses_a_bad_config_naming_the_key() {
    let root = format!("{}/../..", env!("CARGO_MANIFEST_DIR"));
    for (set, key) in [
        ("controller={ kp = 1.0 }", "controller"),
        ("run.control_period=-0.01", "run.control_period"),
        ("wind.shift_time=500.0", "wind.shift_time"),
        ("safety=\"no/such/file.toml\"", "no/such/file.toml"),
    ] {
        let out = scratch("learn_bad");
        let o = Command::new(env!("CARGO_BIN_EXE_hjr"))
            .current_dir(&root)
            .args(["learn", "examples/configs/learn_quad2d.toml", "--out", out.to_str().unwrap(), "--set", set])
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{set}: {}", stderr(&o));
        let message = stderr(&o);
        assert_eq!(message.trim().lines().count(), 1, "{set}: one line: {message}");
        assert!(message.contains(key), "{set}: {message}");
        assert!(!out.exists(), "{set}: nothing written");
    }
}

#[test]
fn verify_checks_a_reach_avoid_set_and_refuses_sets_without_a_simulation_check() {
    let out = scratch("verify_reach_avoid");
    let dir = out.to_str().unwrap();
    let o = hjr(&["solve", &example("reach_avoid.toml"), "--out", dir, "--quiet"]);
    assert!(o.status.success(), "{}", stderr(&o));
    // The example keeps V every 0.1 s: one file with a leading time axis, listed in the report,
    // and each axis's coordinates beside the values.
    let report = &json(&out.join("report.json"))["problems"][0];
    assert_eq!(report["save_times"].as_array().unwrap().len(), 21, "{report}");
    assert_eq!(report["times_file"], "reach_avoid.times.npy");
    let (shape, _) = hjr::app::output::read_npy(&out.join("reach_avoid.times.npy")).unwrap();
    assert_eq!(shape, [21, 151, 101]);
    for (k, n) in [(0, 151), (1, 101)] {
        let (shape, x) = hjr::app::output::read_npy(&out.join(format!("reach_avoid.axis{k}.npy"))).unwrap();
        assert_eq!(shape, [n]);
        assert_eq!(
            x.to_f64(),
            report["grid"]["coordinates"][k]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect::<Vec<_>>()
        );
    }
    let o = hjr(&["verify", dir, "--samples", "1000", "--horizon", "2", "--plot", &format!("{dir}/rollouts.png")]);
    assert!(o.status.success(), "{}", stderr(&o));
    let p = &json(&out.join("verify.json"))["problems"][0];
    // No rollout from the set entered the obstacle; the misses are counted, not hidden. The
    // controller follows the value for the time left, so within the solve's own horizon of
    // 2 s at most 1 % miss (measured: 7 of 1000).
    assert_eq!(p["first_violation_times"].as_array().unwrap().len(), 0, "{p}");
    assert_eq!(p["time_indexed"], true);
    let missed = p["missed_target"].as_u64().expect("a reach-avoid check counts the misses");
    assert_eq!(p["violations"].as_u64().unwrap(), missed);
    assert!(missed <= 10, "{missed} of 1000 missed the target within 2 s");
    assert!(out.join("rollouts.png").is_file());
    // Greedy on the value at t = 0 alone, the same check misses far more (measured: 116).
    let plain = scratch("verify_reach_avoid_plain");
    let o = hjr(&[
        "solve",
        &example("reach_avoid.toml"),
        "--set",
        "solve.save_times=[]",
        "--out",
        plain.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = hjr(&["verify", plain.to_str().unwrap(), "--samples", "1000", "--horizon", "2"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let p = &json(&plain.join("verify.json"))["problems"][0];
    assert_eq!(p["time_indexed"], false);
    assert!(p["missed_target"].as_u64().unwrap() > 50, "{p}");
    // A set that changes with time needs the values at the saved times, and a reach set (at
    // exactly the horizon) has no simulation check: exit 2, naming what to do.
    for (config, set, words) in [
        ("time_varying.toml", "solve.save_times=[]", "solve.save_times"),
        ("time_varying.toml", "solve.mode=\"reach_set\"", "reach set"),
    ] {
        let out = scratch(&format!("verify_refused_{}", words.replace(['.', ' '], "_")));
        let dir = out.to_str().unwrap();
        let o = hjr(&["solve", &example(config), "--set", set, "--out", dir, "--quiet"]);
        assert!(o.status.success(), "{}", stderr(&o));
        let o = hjr(&["verify", dir, "--samples", "10"]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).contains(words), "{}", stderr(&o));
    }
    // A forward tube: its rollouts from the initial set, driven outward, stay in it for the
    // solve's horizon (the default).
    let out = scratch("verify_forward");
    let dir = out.to_str().unwrap();
    assert!(hjr(&["solve", &example("forward.toml"), "--out", dir, "--quiet"]).status.success());
    let o = hjr(&["verify", dir, "--samples", "100"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("0 of 100 rollouts from the initial set left the forward tube within 3 s"), "{text}");
    let p = &json(&out.join("verify.json"))["problems"][0];
    assert_eq!((p["mode"].as_str(), p["policy"].as_str()), (Some("forward_tube"), Some("outward")));
}

#[test]
fn a_time_varying_solve_says_so_in_its_report() {
    let out = scratch("time_varying_report");
    let o = hjr(&["solve", &example("moving_target.toml"), "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("time-varying (target; set at t = 0)"));
    let p = &json(&out.join("report.json"))["problems"][0];
    assert_eq!(p["time_varying"], serde_json::json!(["target"]));
    assert_eq!(p["converged"], false);
    assert_eq!(p["set"], "reach tube");
}

#[test]
fn verify_checks_a_time_varying_safe_set_with_its_saved_values() {
    // A safe set inside a moving window: rollouts need the value for the time left and the
    // window where it is at their time. Without saved values the check is refused (exit 2).
    let out = scratch("verify_moving_constraint");
    let dir = out.to_str().unwrap();
    let moving = "constraint={ type = \"Moving\", shape = { type = \"Box\", lo = [-1.0, -inf], hi = [1.0, inf] }, velocity = [0.1, 0.0] }";
    let config = example("double_integrator.toml");
    let solve = |extra: &[&str]| {
        let mut args = vec!["solve", &config, "--out", dir, "--quiet", "--set", moving];
        args.extend(["--set", "grid.shape=[61, 41]", "--set", "solve.horizon=1.0"]);
        args.extend(extra);
        let o = hjr(&args);
        assert!(o.status.success(), "{}", stderr(&o));
    };
    solve(&[]);
    let o = hjr(&["verify", dir, "--samples", "10"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("solve.save_times"), "{}", stderr(&o));
    // Saved every 0.1 s (the example's tolerance stays: a time-varying march runs its horizon).
    solve(&["--set", "solve.save_times=[0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0]"]);
    let o = hjr(&["verify", dir, "--samples", "300"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("0 of 300 rollouts from {V <= 0} left the constraint set (worst disturbance, 1 s, the value for the time left)"), "{text}");
}

/// The double integrator inside a window moving at 0.1 m/s, on 41² for 1 s.
const MOVING_WINDOW: [&str; 6] = [
    "--set",
    "constraint={ type = \"Moving\", shape = { type = \"Box\", lo = [-1.0, -inf], hi = [1.0, inf] }, velocity = [0.1, 0.0] }",
    "--set",
    "grid.shape=[41, 41]",
    "--set",
    "solve.horizon=1.0",
];

#[test]
fn a_time_varying_solve_refuses_coarse_levels_and_warm_starts_with_exit_2() {
    let (first, second) = (scratch("moving_first"), scratch("moving_second"));
    let di = example("double_integrator.toml");
    let solve = |out: &Path, extra: &[&str]| {
        hjr(&[&["solve", di.as_str(), "--out", out.to_str().unwrap(), "--quiet"][..], &MOVING_WINDOW, extra].concat())
    };
    let o = solve(&first, &["--set", "solve.refine=[[21, 21]]"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("`solve.refine`") && stderr(&o).contains("time-varying"), "{}", stderr(&o));
    assert!(!first.exists(), "nothing written");
    let o = solve(&first, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    // Its own solve is no start for it either.
    let o = solve(&second, &["--warm-start", first.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert_eq!(stderr(&o).trim().lines().count(), 1, "one message: {}", stderr(&o));
    assert!(stderr(&o).contains("--warm-start") && stderr(&o).contains("time-varying"), "{}", stderr(&o));
    assert!(!second.exists(), "nothing written");
}

#[test]
fn a_moving_target_whose_speed_cannot_be_bounded_exits_2() {
    // Offsets 1 m apart over the smallest positive time: a speed beyond any float.
    let out = scratch("moving_jump");
    let jump = "target={ type = \"Moving\", shape = { type = \"Ball\", center = [0.0, 0.0], radius = 0.5 }, times = \
                [0.0, 5e-324], offsets = [[0.0, 0.0], [1.0, 0.0]] }";
    let o = hjr(&["solve", &example("moving_target.toml"), "--out", out.to_str().unwrap(), "--set", jump]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("`target`") && stderr(&o).contains("cannot be bounded"), "{}", stderr(&o));
    assert!(!out.exists(), "nothing written");
}

/// `x' = u`, `|u| ≤ 1`, on the `altitude` axis [-2, 2]: reach `x ≤ 0` within 0.5 s, a tube
/// `x ≤ 0.5` that runs into the grid's lower face.
const FALL: &str = r#"
name = "fall"
[dynamics]
type = "Linear"
a = [[0.0]]
b = [[1.0]]
control = { type = "Box", lo = [-1.0], hi = [1.0] }
names = ["altitude"]
[target]
type = "Box"
lo = [-inf]
hi = [0.0]
[grid]
lo = [-2.0]
hi = [2.0]
shape = [81]
[solve]
mode = "reach"
horizon = 0.5
tolerance = 0
"#;

#[test]
fn solve_warns_on_stderr_when_the_set_reaches_a_face_of_the_grid() {
    let dir = scratch("face_warning");
    std::fs::create_dir_all(&dir).unwrap();
    let config = dir.join("fall.toml");
    std::fs::write(&config, FALL).unwrap();
    let out = dir.join("out");
    let run = |extra: &[&str]| {
        hjr(&[&["solve", config.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"][..], extra].concat())
    };
    // --quiet or not: the set there is the extrapolation's, not the dynamics'.
    let o = run(&[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let err = stderr(&o).to_lowercase();
    assert!(err.contains("warning") && err.contains("altitude"), "{err}");
    assert!(err.contains("face") || err.contains("boundary"), "{err}");
    assert_eq!(json(&out.join("report.json"))["problems"][0]["touches_boundary"], serde_json::json!(["altitude"]));
    // The target [-0.5, 0]: its tube [-1, 0.5] stays inside, and nothing is said of faces.
    let o = run(&["--set", "target.lo=[-0.5]"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let err = stderr(&o).to_lowercase();
    assert!(!err.lines().any(|l| l.contains("warning") && (l.contains("face") || l.contains("boundary"))), "{err}");
}

#[test]
fn solve_warns_on_stderr_when_an_active_set_march_did_not_converge() {
    // 0.2 s is far too short for the double integrator's safe set to settle.
    let out = scratch("active_warning");
    let run = |extra: &[&str]| {
        let base = ["solve", &example("double_integrator.toml"), "--out", out.to_str().unwrap(), "--quiet"];
        hjr(&[&base[..], &["--set", "grid.shape=[41, 41]"], extra].concat())
    };
    let warned = |o: &Output| {
        let err = stderr(o);
        err.lines().any(|l| l.contains("warning") && l.contains("not converged") && l.contains("active_set"))
    };
    let o = run(&["--set", "solve.horizon=0.2"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(warned(&o), "{}", stderr(&o));
    assert_eq!(json(&out.join("report.json"))["problems"][0]["converged"], false);
    // The full march to the same horizon, and the active-set march that converges, say nothing.
    let o = run(&["--set", "solve.horizon=0.2", "--set", "solve.active_set=false"]);
    assert!(o.status.success() && !warned(&o), "{}", stderr(&o));
    let o = run(&[]);
    assert!(o.status.success() && !warned(&o), "{}", stderr(&o));
    assert_eq!(json(&out.join("report.json"))["problems"][0]["converged"], true);
}

/// Splits a shell command line into words: whitespace apart, `'...'` and `"..."` quoted.
fn shell_words(line: &str) -> Vec<String> {
    let (mut words, mut word, mut quote, mut any) = (Vec::new(), String::new(), None, false);
    for ch in line.chars() {
        match (quote, ch) {
            (Some(q), c) if c == q => quote = None,
            (Some(_), c) => word.push(c),
            (None, '\'' | '"') => {
                quote = Some(ch);
                any = true;
            }
            (None, c) if c.is_whitespace() => {
                if any || !word.is_empty() {
                    words.push(std::mem::take(&mut word));
                }
                any = false;
            }
            (None, c) => word.push(c),
        }
    }
    if any || !word.is_empty() {
        words.push(word);
    }
    words
}

/// The commands of a Markdown file's ```sh blocks (comments dropped, `&&` chains split), and
/// its transcripts: `$ hjr ...` lines of plain blocks with the `error:` line printed after.
fn documented_commands(text: &str) -> (Vec<String>, Vec<(String, String)>) {
    let (mut commands, mut transcripts) = (Vec::new(), Vec::new());
    let mut block: Option<String> = None;
    let lines: Vec<&str> = text.lines().collect();
    for (i, line) in lines.iter().enumerate() {
        if let Some(fence) = line.trim_start().strip_prefix("```") {
            block = if block.is_some() { None } else { Some(fence.trim().to_string()) };
            continue;
        }
        match block.as_deref() {
            Some("sh") => {
                let command = line.split(" #").next().unwrap_or("").trim();
                if !command.is_empty() && !command.starts_with('#') {
                    commands.extend(command.split("&&").map(|c| c.trim().to_string()));
                }
            }
            Some("") => {
                if let Some(command) = line.strip_prefix("$ ").filter(|c| c.starts_with("hjr ")) {
                    let printed = lines.get(i + 1).copied().unwrap_or("").to_string();
                    transcripts.push((command.to_string(), printed));
                }
            }
            _ => {}
        }
    }
    (commands, transcripts)
}

#[test]
fn every_command_of_the_readme_and_the_guide_runs() {
    // Each `hjr` command of README.md and docs/*.md, in order, from a folder where `examples`
    // is the repository's and `out/` is fresh: it must exit 0. The learning runs (minutes
    // each) are the figure script's instead, which must run them as written; `cargo test
    // --workspace` is this suite (`.ci/run`), and `--example NAME` runs in tests/examples.rs.
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let work = scratch("documented_commands");
    std::fs::create_dir_all(&work).unwrap();
    std::os::unix::fs::symlink(root.join("examples").canonicalize().unwrap(), work.join("examples")).unwrap();
    let figures = std::fs::read_to_string(root.join("examples/images/regenerate.sh")).unwrap();
    let ci = std::fs::read_to_string(root.join(".ci/run")).unwrap();
    let example_tests = std::fs::read_to_string(root.join("tests/examples.rs")).unwrap();
    let mut files = vec![root.join("README.md")];
    let mut docs: Vec<_> = std::fs::read_dir(root.join("docs")).unwrap().map(|e| e.unwrap().path()).collect();
    docs.sort();
    files.extend(docs);
    let (mut ran, mut by_script) = (0, 0);
    for file in &files {
        let (commands, transcripts) = documented_commands(&std::fs::read_to_string(file).unwrap());
        for command in commands {
            let words = shell_words(&command);
            let args: Vec<&str> = match words.iter().map(String::as_str).collect::<Vec<_>>()[..] {
                ["cargo", "test", "--workspace"] | [".ci/run"] => {
                    assert!(ci.lines().any(|l| l.trim() == "cargo test --workspace"), ".ci/run");
                    continue;
                }
                ["python3", "-m", "venv", ..] | [".venv/bin/pip", "install", ..] => {
                    // The Python install (minutes: it builds the core). `.ci/run` builds the
                    // same package with `maturin develop` and runs its tests, the README's
                    // quick start among them.
                    assert!(root.join("plugins/hjr-py/pyproject.toml").exists(), "{command}");
                    continue;
                }
                ["cargo", "run", "--release", "--example", name, ..] => {
                    assert!(root.join(format!("examples/{name}.rs")).exists(), "{}: {command}", file.display());
                    assert!(example_tests.contains(&format!("{name}::")), "{}: no test runs {name}", file.display());
                    continue;
                }
                ["cargo", "run", "--release", "--", ref rest @ ..] => rest.to_vec(),
                ["hjr", ref rest @ ..] => rest.to_vec(),
                _ => panic!("{}: `{command}` is neither hjr nor a cargo command this test knows", file.display()),
            };
            if args.first() == Some(&"learn") {
                // The figure script runs it: the same subcommand and config.
                assert!(
                    figures.lines().any(|l| l.contains(&format!("learn {}", args[1]))),
                    "{}: `{command}` is not in examples/images/regenerate.sh",
                    file.display()
                );
                by_script += 1;
                continue;
            }
            let o = Command::new(env!("CARGO_BIN_EXE_hjr")).args(&args).current_dir(&work).output().unwrap();
            assert!(o.status.success(), "{}: `{command}` failed: {}", file.display(), stderr(&o));
            ran += 1;
        }
        for (command, printed) in transcripts {
            let args = shell_words(&command);
            let o = Command::new(env!("CARGO_BIN_EXE_hjr")).args(&args[1..]).current_dir(&work).output().unwrap();
            assert_eq!(o.status.code(), Some(2), "{}: `{command}`", file.display());
            assert_eq!(stderr(&o).trim(), printed.trim(), "{}: `{command}` prints otherwise", file.display());
            ran += 1;
        }
    }
    eprintln!("{ran} documented commands ran, {by_script} are the figure script's");
    assert!(ran >= 20 && by_script >= 2, "{ran} ran, {by_script} by the figure script");
}

#[test]
fn a_dubins_car_written_from_the_docs_alone_solves_plots_and_verifies() {
    // tests/data/dubins_from_docs.toml was written by someone who read README.md and docs/
    // only (not examples/ or the code): the tour's commands on it, and the closed form. On
    // the ray y = 0 heading at the disc (θ = π), turning hard from (x, 0) passes the origin at
    // √(x² + 1) − 1, so the car is captured from x ≤ √1.25 = 1.118 (and from the disc's far
    // edge, x ≥ −0.5, behind it).
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let config = root.join("tests/data/dubins_from_docs.toml");
    let out = scratch("dubins_from_docs");
    let dir = out.to_str().unwrap();
    let run = |args: &[&str]| {
        let o = hjr(args);
        assert!(o.status.success(), "{args:?}: {}", stderr(&o));
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    run(&["solve", config.to_str().unwrap(), "--out", dir, "--quiet"]);
    let png = out.join("dubins.png");
    run(&["plot", dir, "--axes", "x,y", "--at", "theta=3.14159", "--out", png.to_str().unwrap()]);
    assert!(std::fs::metadata(&png).unwrap().len() > 10_000);
    let rollouts = out.join("rollouts.png");
    let (rollouts, at) = (rollouts.to_str().unwrap(), "theta=3.14159");
    let text = run(&["verify", dir, "--samples", "300", "--disturbance", "random", "--plot", rollouts, "--at", at]);
    assert!(text.contains("0 of 300 rollouts from outside the tube"), "{text}");
    // A slice mistake is named before the rollouts run.
    std::fs::remove_file(out.join("verify.json")).unwrap();
    let o = hjr(&["verify", dir, "--plot", rollouts, "--at", "theta=9"]);
    assert!(o.status.code() == Some(2) && stderr(&o).contains("`--at`"), "{}", stderr(&o));
    assert!(!out.join("verify.json").exists());
    let ray = out.join("ray.npy");
    run(&["slice", dir, "--axes", "x", "--at", "y=0,theta=3.14159", "--shape", "601", "--out", ray.to_str().unwrap()]);
    let (_, v) = hjr::app::output::read_npy(&ray).unwrap();
    let v = v.to_f64();
    let x = |i: usize| -3.0 + 0.01 * i as f64;
    let captured: Vec<f64> = (0..601).filter(|&i| v[i] <= 0.0).map(x).collect();
    let (near, far) = (captured[0], captured[captured.len() - 1]);
    // Measured: −0.50 and 1.10 on the 0.06 cells (the tube is 0.3 of a cell short ahead).
    assert!((near + 0.5).abs() < 0.06 && (far - 1.118).abs() < 0.06, "captured on [{near}, {far}]");
}
