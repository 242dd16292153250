//! Every class of config mistake is an error value naming the key path and what was
//! expected — never a panic.

mod common;
use common::example;
use hjr::app::config::Config;
use hjr::ErrorKind;
use hjr_plugins as _;

/// The error for the double-integrator example with `overrides` (or a text edit).
fn error(text: &str, overrides: &[&str]) -> hjr::Error {
    let overrides: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    let result = Config::from_toml(text, &overrides).and_then(|c| c.resolve().map(|_| ()));
    let e = result.expect_err("the config must be rejected");
    eprintln!("{:<28} {e}", format!("{overrides:?}"));
    assert_eq!(e.kind, ErrorKind::Input);
    assert_eq!(e.exit_code(), 2);
    e
}

fn di() -> String {
    example("double_integrator.toml")
}

fn assert_error(overrides: &[&str], key: &str, words: &[&str]) {
    let e = error(&di(), overrides);
    assert_eq!(e.key, key, "{e}");
    for w in words {
        assert!(e.message.contains(w), "`{}` should mention `{w}`", e.message);
    }
}

#[test]
fn unknown_keys_are_named() {
    assert_error(&["grid.spacing=0.1"], "grid.spacing", &["unknown field", "shape"]);
    assert_error(&["colour=1"], "colour", &["unknown field"]);
    assert_error(&["solve.tolerence=1e-3"], "solve.tolerence", &["tolerance"]);
    assert_error(&["table.lokal_update.disturbance={}"], "table.lokal_update", &["unknown field", "local_update"]);
}

#[test]
fn unknown_types_list_the_registered_ones() {
    assert_error(&["dynamics.type=\"Quadrotor\""], "dynamics.type", &["Quadrotor", "DoubleIntegrator", "Air3D"]);
    assert_error(&["constraint.type=\"Cube\""], "constraint.type", &["Cube", "Box", "Ball"]);
    assert_error(&["solve.mode=\"safe\""], "solve.mode", &["viability", "avoid"]);
    assert_error(&["scheme.spatial=\"weno7\""], "scheme.spatial", &["weno5"]);
}

#[test]
fn wrong_lengths_and_dimensions_are_named() {
    assert_error(&["grid.lo=[-1.5]"], "grid.lo", &["expected 2"]);
    assert_error(&["grid.shape=[11,11,11]", "grid.lo=[0,0,0]", "grid.hi=[1,1,1]"], "grid.shape", &["2 states"]);
    assert_error(&["constraint.lo=[-1.0, -1.0, 0.0]"], "constraint.lo", &["expected 2"]);
    assert_error(&["disturbance.lo=[-0.2, -0.2]", "disturbance.hi=[0.2, 0.2]"], "disturbance", &["1 component"]);
    assert_error(&["dynamics.control.lo=[-1.0, -1.0]", "dynamics.control.hi=[1.0, 1.0]"], "dynamics.control", &["1"]);
}

#[test]
fn bad_values_are_named() {
    assert_error(&["grid.hi=[-1.5, 2.5]"], "grid.hi[0]", &["hi > lo"]);
    assert_error(&["grid.shape=[2, 201]"], "grid.shape[0]", &["at least 7"]);
    // Shorter than the stencil: the answer would come from the ghost values, not the dynamics.
    assert_error(&["grid.shape=[3, 3]"], "grid.shape[0]", &["at least 7", "weno5", "first"]);
    assert_error(&["grid.shape=[21, 4]", "scheme.spatial=\"eno2\""], "grid.shape[1]", &["at least 5", "eno2"]);
    assert_error(&["grid.shape=[100000, 100000]"], "grid.shape", &["GiB"]);
    assert_error(&["disturbance.lo=[nan]"], "disturbance.lo[0]", &["finite"]);
    assert_error(&["disturbance.lo=[0.3]"], "disturbance.lo[0]", &["lo <= hi"]);
    assert_error(&["solve.horizon=-1"], "solve.horizon", &["> 0"]);
    assert_error(&["scheme.cfl=1.5"], "scheme.cfl", &["(0, 1]"]);
    assert_error(&["grid.periodic=[4]"], "grid.periodic", &["axis 4"]);
    assert_error(&["grid.shape=\"big\""], "grid.shape", &["invalid type"]);
    assert_error(&["name=\"a/b\""], "name", &["letters"]);
    assert_error(&["solve.time_steps=fast"], "solve.time_steps", &["uniform", "local"]);
    assert_error(&["solve.flip_share=1e-4"], "solve.flip_share", &["was removed", "solve.finish"]);
    assert_error(&["solve.finish=\"sometimes\""], "solve.finish", &["monotone"]);
}

#[test]
fn local_time_steps_need_local_dissipation_and_a_converging_mode() {
    assert_error(&["solve.time_steps=local"], "solve.time_steps", &["dissipation", "local"]);
    assert_error(
        &["solve.time_steps=local", "scheme.dissipation=local", "solve.tolerance=0"],
        "solve.time_steps",
        &["tolerance"],
    );
}

#[test]
fn forward_euler_with_a_high_order_stencil_is_refused_for_a_converging_solve() {
    assert_error(&["scheme.time=\"rk1\""], "scheme.time", &["rk1", "weno5", "optimistic", "rk3", "first"]);
    assert_error(&["scheme.time=\"rk1\"", "scheme.spatial=\"eno2\""], "scheme.time", &["eno2"]);
}

#[test]
fn gauss_seidel_sweeps_need_local_time_steps() {
    // Their steps are no time steps: a finite horizon would get a state of no horizon.
    assert_error(&["scheme.time=\"gauss_seidel\""], "scheme.time", &["gauss_seidel", "solve.time_steps", "local"]);
    assert_error(
        &["scheme.time=\"gauss_seidel\"", "solve.time_steps=local"],
        "solve.time_steps",
        &["dissipation", "local"],
    );
}

#[test]
fn the_wrong_set_table_for_the_mode_is_named() {
    assert_error(&["solve.mode=avoid"], "constraint", &["target"]);
    let text = di().replace("[constraint]", "[other]");
    let e = error(&text, &[]);
    assert!(e.key == "other" || e.key == "constraint", "{e}");
}

#[test]
fn invalid_toml_points_at_the_line() {
    let e = error("name = \"x\"\n[grid\nlo = 1\n", &[]);
    assert!(e.message.contains("line 2"), "{e}");
    let e = error(&di(), &["grid.lo=[1,"]);
    assert_eq!(e.key, "grid.lo");
}

/// The error for a shipped example with `overrides`.
fn example_error(name: &str, overrides: &[&str], key: &str, words: &[&str]) {
    let e = error(&example(name), overrides);
    assert_eq!(e.key, key, "{e}");
    for w in words {
        assert!(e.message.contains(w), "`{}` should mention `{w}`", e.message);
    }
}

#[test]
fn reach_avoid_needs_its_obstacle_and_only_it_has_one() {
    let without = example("reach_avoid.toml").replace("[obstacle]", "[unused_obstacle]");
    let text = without.split("[unused_obstacle]").next().unwrap().to_string()
        + &without.split("[grid]").nth(1).map(|rest| format!("[grid]{rest}")).unwrap();
    let e = error(&text, &[]);
    assert_eq!(e.key, "obstacle", "{e}");
    assert!(e.message.contains("missing"), "{e}");
    example_error("reach_avoid.toml", &["solve.mode=\"reach\""], "obstacle", &["only mode `reach_avoid`"]);
    example_error("reach_avoid.toml", &["obstacle.lo=[1.0]"], "obstacle.lo", &["one per state"]);
}

#[test]
fn forward_modes_start_from_an_initial_set_that_stays_put() {
    example_error("forward.toml", &["solve.mode=\"reach\""], "initial", &["uses `[target]`"]);
    example_error("reach_avoid.toml", &["solve.mode=\"forward_set\""], "target", &["uses `[initial]`"]);
    example_error(
        "forward.toml",
        &["initial={ type = \"Moving\", shape = { type = \"Ball\", center = [0.0, 0.0], radius = 0.5 }, velocity = [1.0, 0.0] }"],
        "initial",
        &["cannot move"],
    );
}

#[test]
fn moving_shapes_name_what_is_wrong() {
    let moving = |motion: &str| {
        format!(
            "target={{ type = \"Moving\", shape = {{ type = \"Ball\", center = [0.0, 0.0], radius = 0.5 }}{motion} }}"
        )
    };
    example_error("moving_target.toml", &[&moving("")], "target.velocity", &["missing"]);
    example_error("moving_target.toml", &[&moving(", velocity = [1.0]")], "target.velocity", &["one per state"]);
    example_error(
        "moving_target.toml",
        &[&moving(", times = [0.0, 0.0], offsets = [[0.0, 0.0], [1.0, 0.0]]")],
        "target.times[1]",
        &["increasing"],
    );
    example_error(
        "moving_target.toml",
        &[&moving(", times = [0.0, 1.0], offsets = [[0.0, 0.0]]")],
        "target.offsets",
        &["one per time"],
    );
    example_error(
        "moving_target.toml",
        &[&moving(", velocity = [1.0, 0.0], times = [0.0], offsets = [[0.0, 0.0]]")],
        "target.velocity",
        &["not both"],
    );
}

#[test]
fn time_varying_problems_refuse_what_needs_a_fixed_point() {
    example_error(
        "time_varying.toml",
        &["solve.time_steps=\"local\"", "scheme.dissipation=\"local\"", "solve.tolerance=1e-3"],
        "solve.time_steps",
        &["fixed point"],
    );
    example_error("time_varying.toml", &["solve.decompose=true"], "solve.decompose", &["solved whole"]);
    example_error(
        "time_varying.toml",
        &["dynamics.forcing={ times = [0.0, 0.0], values = [[0.0, 0.0], [0.0, 1.0]] }"],
        "dynamics.forcing.times[1]",
        &["increasing"],
    );
    example_error(
        "time_varying.toml",
        &["dynamics.forcing={ times = [0.0], values = [[0.0]] }"],
        "dynamics.forcing.values[0]",
        &["entries"],
    );
    // A moving constraint in viability mode refuses a value floor.
    let text = di().replace(
        "[constraint]                          # K = {x : c(x) <= 0}\ntype = \"Box\"\nlo = [-1.0, -inf]\nhi = [1.0, inf]",
        "[constraint]\ntype = \"Moving\"\nshape = { type = \"Box\", lo = [-1.0, -inf], hi = [1.0, inf] }\nvelocity = [0.1, 0.0]",
    );
    let e = error(&text, &["solve.value_floor=1.0"]);
    assert_eq!(e.key, "solve.value_floor", "{e}");
}

#[test]
fn save_times_name_what_a_finite_horizon_march_can_keep() {
    let finite = "solve.tolerance=0";
    assert_error(&["solve.save_times=[0.5]"], "solve.save_times", &["solve.tolerance = 0"]);
    assert_error(&[finite, "solve.save_times=[0.5, 0.2]"], "solve.save_times[1]", &["increasing"]);
    assert_error(&[finite, "solve.save_times=[-1.0]"], "solve.save_times[0]", &["[0, solve.horizon"]);
}
