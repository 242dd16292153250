//! The double integrator's safe set against its closed form: with braking authority
//! `a = u_max − d_max`, the state is safe iff it can stop before a wall:
//! `x1 + x2²/(2a) ≤ 1` for `x2 > 0`, mirrored `x1 − x2²/(2a) ≥ −1` for `x2 < 0`.

mod common;
use common::{example, solve};

fn closed_form_safe(x1: f64, x2: f64, a: f64) -> bool {
    x1.abs() <= 1.0 && x1 + x2.max(0.0).powi(2) / (2.0 * a) <= 1.0 && x1 - x2.min(0.0).powi(2) / (2.0 * a) >= -1.0
}

/// Nodes whose label differs from the closed form, and of them the optimistic ones (labelled
/// safe, truly unsafe).
fn misclassified(overrides: &[&str], a: f64) -> (usize, usize) {
    let (problem, outcome) = solve(&example("double_integrator.toml"), overrides);
    let v = outcome.values.to_f64();
    let grid = &problem.grid;
    let mut x = [0.0; 2];
    let (mut wrong, mut optimistic) = (0, 0);
    for (n, &value) in v.iter().enumerate() {
        grid.node(n, &mut x);
        let truth = closed_form_safe(x[0], x[1], a);
        if (value <= 0.0) != truth {
            wrong += 1;
            optimistic += !truth as usize;
        }
    }
    eprintln!("{overrides:?}: {wrong} of {} nodes misclassified, {optimistic} optimistic", grid.len());
    (wrong, optimistic)
}

#[test]
fn weno5_safe_set_matches_the_closed_form() {
    // Measured: 7 of 40,401 (0.017 %), none optimistic; a small margin for rounding.
    let (wrong, optimistic) = misclassified(&[], 0.8);
    assert!(wrong <= 10 && optimistic == 0, "{wrong} of 40,401 misclassified, {optimistic} optimistic");
}

#[test]
fn a_larger_disturbance_shrinks_the_set_as_the_closed_form_says() {
    // Measured: 15, none optimistic.
    let (wrong, optimistic) = misclassified(&["disturbance.lo=[-0.5]", "disturbance.hi=[0.5]"], 0.5);
    assert!(wrong <= 20 && optimistic == 0, "{wrong} of 40,401 misclassified, {optimistic} optimistic");
}

#[test]
fn local_dissipation_and_f32_agree_with_the_closed_form() {
    let (wrong, optimistic) =
        misclassified(&["scheme.dissipation=local", "precision=f32", "grid.shape=[101,101]"], 0.8);
    // Measured: 3 of 10,201, none optimistic.
    assert!(wrong <= 5 && optimistic == 0, "{wrong} of 10,201 misclassified, {optimistic} optimistic");
}

#[test]
fn local_time_steps_reach_the_same_set_in_fewer_steps() {
    let local = ["scheme.dissipation=local", "solve.time_steps=local", "grid.shape=[101,101]"];
    let (wrong, optimistic) = misclassified(&local, 0.8);
    // Measured: 3 of 10,201, none optimistic.
    assert!(wrong <= 5 && optimistic == 0, "{wrong} of 10,201 misclassified, {optimistic} optimistic");
    // The rate |x2|/Δx1 + (u_max + d_max)/Δx2 varies across the grid: nodes with small |x2|
    // take larger steps, so the march converges in fewer (uniform-clock) steps.
    let (_, uniform) =
        solve(&example("double_integrator.toml"), &local[..1].iter().chain(&local[2..]).copied().collect::<Vec<_>>());
    let (_, pseudo) = solve(&example("double_integrator.toml"), &local);
    assert!(uniform.converged && pseudo.converged);
    assert!(pseudo.steps < uniform.steps, "local {} steps, uniform {}", pseudo.steps, uniform.steps);
}

#[test]
fn gauss_seidel_sweeps_match_the_closed_form_in_fewer_kernel_evaluations() {
    let local = ["scheme.dissipation=local", "solve.time_steps=local"];
    let swept: Vec<&str> = local.iter().copied().chain(["scheme.time=\"gauss_seidel\""]).collect();
    let (wrong, optimistic) = misclassified(&swept, 0.8);
    // Measured: 29 of 40,401, none optimistic (TVD-RK3 with local steps: 7).
    assert!(wrong <= 35 && optimistic == 0, "{wrong} of 40,401 misclassified, {optimistic} optimistic");
    // One stage per step instead of three: measured 506 node-stages per node against 840.
    let (_, rk3) = solve(&example("double_integrator.toml"), &local);
    let (_, gs) = solve(&example("double_integrator.toml"), &swept);
    assert!(rk3.converged && gs.converged);
    assert!(
        gs.node_updates * 3 < rk3.node_updates * 2,
        "gauss_seidel {} node updates, rk3 {}",
        gs.node_updates,
        rk3.node_updates
    );
}

#[test]
fn the_solve_converges_and_reports_it() {
    let (_, outcome) = solve(&example("double_integrator.toml"), &["grid.shape=[61,61]"]);
    assert!(outcome.converged);
    assert!(outcome.max_delta_band < 1e-4);
    assert_eq!(outcome.membership_changes, 0);
    assert!(outcome.horizon < 20.0);
}

#[test]
fn a_horizon_too_short_to_converge_is_reported_not_converged() {
    let (_, outcome) = solve(&example("double_integrator.toml"), &["grid.shape=[61,61]", "solve.horizon=0.3"]);
    assert!(!outcome.converged);
    assert!((outcome.horizon - 0.3).abs() < 1e-12);
}

#[test]
fn every_time_integrator_and_plain_extrapolation_match_the_closed_form() {
    // Each of these was never run in a solve before: rk2 (WENO5) and plain linear ghost
    // extrapolation (the default extrapolates away from zero; this set stays off the faces, so
    // it checks the path, not the faces). Measured: 7 each, none optimistic (rk2: 11 since the
    // monotone finish settles its march). rk1 with WENO5 is refused for a converging solve
    // (`tests/config_errors.rs`): here it was 7 too, but on quad2d it labels unsafe nodes safe.
    for (overrides, limit) in [(&["scheme.time=rk2"][..], 14), (&["scheme.boundary=extrapolate"][..], 10)] {
        let (wrong, optimistic) = misclassified(overrides, 0.8);
        assert!(wrong <= limit && optimistic == 0, "{overrides:?}: {wrong} misclassified, {optimistic} optimistic");
    }
}
