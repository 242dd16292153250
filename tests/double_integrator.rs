//! The double integrator's safe set against its closed form: with braking authority
//! `a = u_max − d_max`, the state is safe iff it can stop before a wall:
//! `x1 + x2²/(2a) ≤ 1` for `x2 > 0`, mirrored `x1 − x2²/(2a) ≥ −1` for `x2 < 0`.

mod common;
use common::{example, solve};

fn closed_form_safe(x1: f64, x2: f64, a: f64) -> bool {
    x1.abs() <= 1.0 && x1 + x2.max(0.0).powi(2) / (2.0 * a) <= 1.0 && x1 - x2.min(0.0).powi(2) / (2.0 * a) >= -1.0
}

fn misclassified_share(overrides: &[&str], a: f64) -> f64 {
    let (problem, outcome) = solve(&example("double_integrator.toml"), overrides);
    let v = outcome.values.to_f64();
    let grid = &problem.grid;
    let mut x = [0.0; 2];
    let wrong = (0..grid.len())
        .filter(|&n| {
            grid.node(n, &mut x);
            (v[n] <= 0.0) != closed_form_safe(x[0], x[1], a)
        })
        .count();
    let share = wrong as f64 / grid.len() as f64;
    eprintln!("{overrides:?}: {wrong} of {} nodes misclassified ({:.3}%)", grid.len(), 100.0 * share);
    share
}

#[test]
fn weno5_safe_set_matches_the_closed_form() {
    let share = misclassified_share(&[], 0.8);
    assert!(share <= 0.005, "misclassified {:.3}% of nodes", 100.0 * share);
}

#[test]
fn a_larger_disturbance_shrinks_the_set_as_the_closed_form_says() {
    let share = misclassified_share(&["disturbance.lo=[-0.5]", "disturbance.hi=[0.5]"], 0.5);
    assert!(share <= 0.005, "misclassified {:.3}% of nodes", 100.0 * share);
}

#[test]
fn local_dissipation_and_f32_agree_with_the_closed_form() {
    let share = misclassified_share(&["scheme.dissipation=local", "precision=f32", "grid.shape=[101,101]"], 0.8);
    assert!(share <= 0.01, "misclassified {:.3}% of nodes", 100.0 * share);
}

#[test]
fn local_time_steps_reach_the_same_set_in_fewer_steps() {
    let local = ["scheme.dissipation=local", "solve.time_steps=local", "grid.shape=[101,101]"];
    let share = misclassified_share(&local, 0.8);
    assert!(share <= 0.01, "misclassified {:.3}% of nodes", 100.0 * share);
    // The rate |x2|/Δx1 + (u_max + d_max)/Δx2 varies across the grid: nodes with small |x2|
    // take larger steps, so the march converges in fewer (uniform-clock) steps.
    let (_, uniform) =
        solve(&example("double_integrator.toml"), &local[..1].iter().chain(&local[2..]).copied().collect::<Vec<_>>());
    let (_, pseudo) = solve(&example("double_integrator.toml"), &local);
    assert!(uniform.converged && pseudo.converged);
    assert!(pseudo.steps < uniform.steps, "local {} steps, uniform {}", pseudo.steps, uniform.steps);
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
