//! The message corpus: every mistake a user can make on the command line or in a config
//! gives exit status 2 and one line on stderr, in the user's words, naming the key or flag
//! they would fix — and nonsense is refused before anything runs or is overwritten.

mod common;
use common::{example, hjr, scratch};

/// Words of the code, not of the config: a message holding one leaked from a library.
const CODE_WORDS: [&str; 11] = [
    "expected f64",
    "expected usize",
    "expected u64",
    "struct ",
    "sequence",
    "Os {",
    "Error(",
    "IoError",
    "floating point",
    "a map",
    "\n\n",
];

/// Runs `args` and checks the refusal: status 2, stdout empty, one line on stderr that
/// starts with `error: `, names `key` and holds `words`, and no word of the code.
fn refused(args: &[&str], key: &str, words: &str) -> String {
    let o = hjr(args);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    assert!(o.stdout.is_empty(), "{args:?} printed before refusing: {}", String::from_utf8_lossy(&o.stdout));
    assert_eq!(err.lines().count(), 1, "{args:?}: one line, got {err:?}");
    assert!(err.starts_with("error: "), "{args:?}: {err}");
    assert!(err.contains(key), "{args:?}: expected the key {key}: {err}");
    assert!(err.contains(words), "{args:?}: expected `{words}`: {err}");
    for word in CODE_WORDS {
        assert!(!err.contains(word), "{args:?}: `{word}` is the code's word: {err}");
    }
    err
}

#[test]
fn config_mistakes_name_the_key_in_one_line() {
    let out = scratch("messages_config");
    let dir = out.to_str().unwrap();
    let quad2d = example("quad2d.toml");
    let solve =
        |set: &str| vec!["solve".to_string(), quad2d.clone(), "--out".into(), dir.into(), "--set".into(), set.into()];
    for (set, key, words) in [
        ("scheme.spatial=weno7", "`scheme.spatial`", "expected one of `first`"),
        ("scheme.time=rk9", "`scheme.time`", "unknown variant `rk9`"),
        ("disturbance.hi=[0.5", "`disturbance.hi`", "is not a TOML value"),
        ("disturbance.hi=0.5", "`disturbance.hi`", "expected an array"),
        ("solve=1", "`solve`", "expected a table"),
        ("grid.shape=[1.5, 3]", "`grid.shape[0]`", "expected a whole number"),
        ("grid.lo=[0.0, \"a\"]", "`grid.lo[1]`", "expected a number"),
    ] {
        let args = solve(set);
        refused(&args.iter().map(String::as_str).collect::<Vec<_>>(), key, words);
    }
    // The single-component GP form: `inputs` sits beside `data`, not under it.
    let gp = example("quad2d_gp.toml");
    for (set, words) in [("disturbance.inputs=[]", "at least one"), ("disturbance.inputs=[5]", "out of range")] {
        let err = refused(&["solve", &gp, "--out", dir, "--set", set], "`disturbance.inputs`", words);
        assert!(!err.contains("data.inputs"), "{err}");
    }
    assert!(!out.exists(), "a refused solve writes nothing");
}

#[test]
fn command_line_mistakes_name_the_flag_in_one_line() {
    refused(&["bench", "--spatial", "weno7"], "`--spatial`", "weno7");
    refused(&["bench", "--precision", "f16"], "`--precision`", "f16");
    // Negative numbers are values, not flags.
    let data = scratch("messages_gp").join("d.csv");
    std::fs::create_dir_all(data.parent().unwrap()).unwrap();
    std::fs::write(&data, "z,d\n0.0,0.1\n1.0,0.2\n").unwrap();
    let gp_out = data.with_file_name("fit");
    refused(
        &[
            "gp",
            "fit",
            "--data",
            data.to_str().unwrap(),
            "--inputs",
            "0",
            "--out",
            gp_out.to_str().unwrap(),
            "--confidence",
            "-1",
        ],
        "`--confidence`",
        "expected a number > 0",
    );
}

/// One small solve, then every refusal of `verify` and `plot` against it.
#[test]
fn verify_and_plot_refuse_nonsense_and_leave_what_is_there() {
    let out = scratch("messages_solved");
    let dir = out.to_str().unwrap();
    let o = hjr(&["solve", &example("quad2d.toml"), "--out", dir, "--quiet", "--set", "grid.shape=[41, 41]"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::write(out.join("verify.json"), "an earlier verification").unwrap();
    for (args, key, words) in [
        (vec!["--samples", "0"], "`--samples`", "at least 1"),
        (vec!["--horizon", "-1"], "`--horizon`", "expected seconds > 0"),
        (vec!["--horizon", "0"], "`--horizon`", "expected seconds > 0"),
        (vec!["--margin", "-0.5"], "`--margin`", ">= 0"),
        (vec!["--horizon", "0.5", "--control-period", "1"], "`--control-period`", "at most the rollout's --horizon"),
    ] {
        let mut all = vec!["verify", dir];
        all.extend(args);
        refused(&all, key, words);
    }
    assert_eq!(std::fs::read_to_string(out.join("verify.json")).unwrap(), "an earlier verification");
    // Margin 0 samples {V <= 0}, not {V <= -0}; a viability report calls its set the safe set.
    let o = hjr(&["verify", dir, "--samples", "20", "--horizon", "1"]);
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success() && said.contains("from {V <= 0}") && !said.contains("-0}"), "{said}");
    assert!(!said.contains("% of 0 "), "{said}");
    let report = std::fs::read_to_string(out.join("report.json")).unwrap();
    assert!(report.contains("\"set\": \"safe set\""), "{report}");

    let png = out.join("v.png");
    let png = png.to_str().unwrap();
    refused(&["plot", dir, "--axes", "z,vz", "--at", "z=1", "--out", png], "`--at`", "one of --axes");
    refused(&["plot", dir, "--out", out.join("v.jpg").to_str().unwrap()], "`--out`", "expected a .png file");
    // A folder that cannot be made (its parent is a file): the path, in words.
    let blocked = out.join("verify.json").join("v.png");
    let err = refused(&["plot", dir, "--out", blocked.to_str().unwrap()], "verify.json", "error: ");
    assert!(!err.contains("Os"), "{err}");
    // A missing folder is made.
    let nested = out.join("figures/slices/v.png");
    let o = hjr(&["plot", dir, "--out", nested.to_str().unwrap()]);
    assert!(o.status.success() && nested.is_file(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn a_periodic_slice_outside_its_range_is_refused_with_the_same_point() {
    let out = scratch("messages_periodic");
    let dir = out.to_str().unwrap();
    let o = hjr(&[
        "solve",
        &example("air3d.toml"),
        "--out",
        dir,
        "--quiet",
        "--set",
        "grid.shape=[21,21,12]",
        "--set",
        "solve.horizon=0.2",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // An avoid solve's {V <= 0} is the capture tube, in the report and in what it prints.
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.is_empty(), "--quiet: {stdout}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let p = &report["problems"][0];
    assert_eq!((p["mode"].as_str(), p["set"].as_str()), (Some("avoid"), Some("capture tube")), "{p}");
    assert_eq!(p["set_fraction"], p["safe_fraction"], "the old name is an alias");
    let loud = hjr(&[
        "solve",
        &example("air3d.toml"),
        "--out",
        dir,
        "--set",
        "grid.shape=[21,21,12]",
        "--set",
        "solve.horizon=0.2",
    ]);
    let said = String::from_utf8_lossy(&loud.stdout);
    assert!(said.contains("capture tube") && !said.contains("safe"), "{said}");
    let png = out.join("p.png");
    let err = refused(&["plot", dir, "--at", "psi=99", "--out", png.to_str().unwrap()], "`--at`", "periodic");
    // 99 − 15·2π = 4.7522...
    assert!(err.contains("4.752"), "{err}");
    assert!(!png.exists());
}
