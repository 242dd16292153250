//! The quadrotor reference plugins: snapshots of the example configs before and after a
//! disturbance-bound update, and the 10-D decomposition.

mod common;
use common::{example, Lcg};
use hjr::app::config::Config;
use hjr::app::run::{solve_job, Solved};
use hjr::solve::decomposition::combined_value;
use hjr::solve::warm_start::{OnTighter, WarmStart};
use hjr::Silent;

fn solve_all(name: &str, overrides: &[String], warm: Option<&[Solved]>) -> Vec<Solved> {
    let config = Config::from_toml(&example(name), overrides).unwrap();
    config
        .jobs()
        .unwrap()
        .iter()
        .enumerate()
        .map(|(i, job)| {
            let w = warm.map(|prev| {
                let p = &prev[i];
                WarmStart::of(&p.problem, &p.outcome, "initial")
            });
            solve_job(job, w.as_ref(), OnTighter::Cold, &mut Silent).unwrap()
        })
        .collect()
}

fn summary(solved: &[Solved]) -> String {
    solved
        .iter()
        .map(|s| {
            let v = s.outcome.values.to_f64();
            let (lo, hi) = v.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| (a.min(x), b.max(x)));
            let warm = s.warm_start.as_ref().map_or("cold".to_string(), |w| format!("warm ({:?})", w.bound_change));
            format!(
                "{}: {warm}, grid {:?}, converged {}, horizon {:.2}, steps {}, safe fraction {:.4}, V in [{:.3}, {:.3}]",
                s.problem.name,
                s.problem.grid.shape(),
                s.outcome.converged,
                s.outcome.horizon,
                s.outcome.steps,
                s.outcome.safe_fraction,
                lo,
                hi
            )
        })
        .collect::<Vec<_>>()
        .join("\n")
}

fn wider() -> Vec<String> {
    vec!["disturbance.lo=[-0.5]".into(), "disturbance.hi=[0.5]".into()]
}

#[test]
fn quad2d_initial_and_updated() {
    let initial = solve_all("quad2d.toml", &[], None);
    let updated = solve_all("quad2d.toml", &wider(), Some(&initial));
    insta::assert_snapshot!(format!("initial\n{}\n\nupdate to ±0.5\n{}", summary(&initial), summary(&updated)));
}

#[test]
fn quad10d_small_initial_and_updated() {
    let initial = solve_all("quad10d_small.toml", &[], None);
    assert_eq!(initial.len(), 3);
    let update: Vec<String> = vec!["disturbance.lo=[-0.5, -0.5, -0.5]".into(), "disturbance.hi=[0.5, 0.5, 0.5]".into()];
    let updated = solve_all("quad10d_small.toml", &update, Some(&initial));
    // More disturbance never enlarges a safe set.
    for (a, b) in initial.iter().zip(&updated) {
        assert!(b.outcome.safe_fraction <= a.outcome.safe_fraction + 1e-12);
    }
    insta::assert_snapshot!(format!("initial\n{}\n\nupdate to ±0.5\n{}", summary(&initial), summary(&updated)));
}

#[test]
fn the_10d_model_splits_into_consistent_subsystems_whose_max_is_the_full_value() {
    let config = Config::from_toml(
        &example("quad10d_small.toml"),
        &["grid.shape=[9,9,9,9,9,9,9,9,11,11]".into(), "solve.horizon=0.2".into()],
    )
    .unwrap();
    // jobs() checks each dedicated subsystem model against the 10-D model at probe states.
    let jobs = config.jobs().unwrap();
    let names: Vec<&str> = jobs.iter().map(|j| j.subsystem.as_ref().unwrap().name.as_str()).collect();
    assert_eq!(names, ["x", "y", "z"]);
    let solved: Vec<Solved> = jobs.iter().map(|j| solve_job(j, None, OnTighter::Cold, &mut Silent).unwrap()).collect();
    let subsystems: Vec<_> = jobs.iter().map(|j| j.subsystem.clone().unwrap()).collect();
    let values: Vec<Vec<f64>> = solved.iter().map(|s| s.outcome.values.to_f64()).collect();
    let mut rng = Lcg(5);
    for _ in 0..200 {
        let x: Vec<f64> = (0..10).map(|k| rng.uniform(config.grid.lo[k], config.grid.hi[k])).collect();
        let v = combined_value(&subsystems, &x, |i, xi| solved[i].problem.grid.interpolate(&values[i], xi));
        let parts = [
            solved[0].problem.grid.interpolate(&values[0], &x[0..4]),
            solved[1].problem.grid.interpolate(&values[1], &x[4..8]),
            solved[2].problem.grid.interpolate(&values[2], &x[8..10]),
        ];
        assert_eq!(v, parts.iter().cloned().fold(f64::NEG_INFINITY, f64::max));
    }
}

#[test]
fn a_control_set_that_is_not_a_product_cannot_be_decomposed() {
    // A ball couples Sx, Sy and Tz: the subsystems would not be self-contained.
    let bad = Config::from_toml(
        &example("quad10d_small.toml"),
        &["dynamics.control={ type = \"Ball\", center = [0.0, 0.0, 2.0], radius = 0.2 }".into()],
    )
    .unwrap();
    let e = bad.jobs().unwrap_err();
    assert_eq!(e.key, "dynamics.control", "{e}");
}

#[test]
fn quad2d_safe_set_matches_its_braking_closed_form() {
    // Going down, the most upward acceleration is k_t + g + k_0 − d_max = 3.48; going up, the
    // most downward one is −(g + k_0) − d_max = 3.39. Safe iff the quadrotor can stop in time.
    let solved = solve_all("quad2d.toml", &[], None);
    let (grid, v) = (&solved[0].problem.grid, solved[0].outcome.values.to_f64());
    let (up, down) = (7.47 - 9.8 + 6.11 - 0.3, 9.8 - 6.11 - 0.3);
    let mut x = [0.0; 2];
    let (mut wrong, mut optimistic) = (0, 0);
    for (n, &value) in v.iter().enumerate() {
        grid.node(n, &mut x);
        let (z, vz) = (x[0], x[1]);
        let safe = (0.35..=2.8).contains(&z)
            && z - vz.min(0.0).powi(2) / (2.0 * up) >= 0.35
            && z + vz.max(0.0).powi(2) / (2.0 * down) <= 2.8;
        if (value <= 0.0) != safe {
            wrong += 1;
            optimistic += !safe as usize;
        }
    }
    eprintln!("quad2d: {wrong} of {} nodes misclassified, {optimistic} optimistic", grid.len());
    assert!(wrong == 0 && optimistic == 0, "{wrong} of {} nodes misclassified, {optimistic} optimistic", grid.len());
}

#[test]
fn identical_subsystems_are_solved_once() {
    let overrides = ["grid.shape=[9,9,9,9,9,9,9,9,11,11]".to_string(), "solve.horizon=0.3".to_string()];
    let config = Config::from_toml(&example("quad10d_small.toml"), &overrides).unwrap();
    let solved = hjr::app::run::solve_config(&config, &mut Silent).unwrap();
    assert_eq!(solved[0].same_as, None);
    assert_eq!(solved[1].same_as.as_deref(), Some("quad10d_small_x"));
    assert_eq!(solved[1].problem.name, "quad10d_small_y");
    assert_eq!(solved[2].same_as, None);
    // It is the solution a separate solve gives.
    let jobs = config.jobs().unwrap();
    let y = solve_job(&jobs[1], None, OnTighter::Cold, &mut Silent).unwrap();
    assert_eq!(y.outcome.values, solved[1].outcome.values);
    // A y axis with another bound is not a twin.
    let mut other = overrides.to_vec();
    other.push("disturbance.hi=[0.3, 0.4, 0.3]".into());
    let config = Config::from_toml(&example("quad10d_small.toml"), &other).unwrap();
    let solved = hjr::app::run::solve_config(&config, &mut Silent).unwrap();
    assert_eq!(solved[1].same_as, None);
}

#[test]
fn gauss_seidel_sweeps_reach_the_lateral_set_in_fewer_node_updates() {
    // The x subsystem of quad10d_small.toml at 17⁴ (the others at 7 nodes per axis), with
    // TVD-RK3 and with Gauss–Seidel sweeps. Measured: 59 labels differ (25 safe only with the
    // sweeps, 34 only with RK3), and 244 against 585 node updates per node; against the 33⁴
    // solve on its shared nodes both have no node safe that it calls unsafe.
    let shape = "grid.shape=[17, 17, 17, 17, 7, 7, 7, 7, 7, 7]".to_string();
    let rk3 = solve_all("quad10d_small.toml", std::slice::from_ref(&shape), None);
    let gs = solve_all("quad10d_small.toml", &[shape, "scheme.time=\"gauss_seidel\"".into()], None);
    let (a, b) = (&rk3[0].outcome, &gs[0].outcome);
    assert!(a.converged && b.converged);
    let (va, vb) = (a.values.to_f64(), b.values.to_f64());
    let differ = va.iter().zip(&vb).filter(|(x, y)| (**x <= 0.0) != (**y <= 0.0)).count();
    let only_swept = va.iter().zip(&vb).filter(|(x, y)| **x > 0.0 && **y <= 0.0).count();
    eprintln!("{differ} labels differ, {only_swept} safe only with the sweeps");
    assert!(differ <= 70 && only_swept <= 30, "{differ} labels differ, {only_swept} safe only with the sweeps");
    assert!(
        b.node_updates * 2 < a.node_updates,
        "gauss_seidel {} node updates, rk3 {}",
        b.node_updates,
        a.node_updates
    );
}
