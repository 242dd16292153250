//! The safety controller: closed-form optimal inputs equal Clarabel's, and rollouts from
//! the computed safe set stay in the constraint set under the worst-case disturbance.

mod common;
use common::{example, Lcg};
use hjr::app::config::Config;
use hjr::safety::control::{DisturbancePolicy, SafetyController};
use hjr::{Problem, Silent, System};

/// The double-integrator example solved on an `n × n` grid.
fn solved(n: usize) -> (System, Problem, Vec<f64>) {
    let config = Config::from_toml(&example("double_integrator.toml"), &[format!("grid.shape=[{n},{n}]")]).unwrap();
    let (system, problem) = config.resolve().unwrap();
    let values = system.solve(&problem, None, &mut Silent).unwrap().values.to_f64();
    (system, problem, values)
}

/// Over a hundred times the draws the rollout test takes (76).
const MAX_DRAWS: usize = 10_000;

#[test]
fn closed_form_control_equals_clarabel_and_rollouts_stay_safe() {
    let (system, problem, values) = solved(101);
    let c = SafetyController::new(&system, &problem, &values);
    let mut rng = Lcg(7);
    // A bounded draw: a set that came out too small fails here instead of drawing forever.
    let (mut checked, mut rolled, mut draws) = (0, 0, 0);
    while rolled < 40 {
        draws += 1;
        assert!(draws <= MAX_DRAWS, "{MAX_DRAWS} draws found only {rolled} of 40 states a cell inside the safe set");
        let x = [rng.uniform(-1.0, 1.0), rng.uniform(-2.0, 2.0)];
        let (u, _) = c.optimal_inputs(&x).unwrap();
        let mut grad = [0.0; 2];
        problem.grid.gradient_at(&values, &x, &mut grad);
        if grad[1].abs() > 1e-3 {
            // Bang-bang: Clarabel's minimizer of (Gᵀ∇V)·u agrees with the closed form.
            let oracle = c.optimal_control_by_conic_program(&x).unwrap();
            assert!((u[0] - oracle[0]).abs() < 1e-6, "x = {x:?}: {u:?} vs {oracle:?}");
            checked += 1;
        }
        // States at least a cell inside the safe set stay inside K for 5 s.
        if c.value(&x) < -0.05 {
            let path = c.rollout(&x, 5.0, 0.01, 2, DisturbancePolicy::WorstCase).unwrap();
            let worst = path.iter().map(|s| s[0].abs()).fold(0.0, f64::max);
            assert!(worst <= 1.0 + 1e-3, "x0 = {x:?} reached |x1| = {worst}");
            rolled += 1;
        }
    }
    assert!(checked > 20);
}

#[test]
fn random_disturbance_rollouts_are_reproducible() {
    let (system, problem, values) = solved(41);
    let c = SafetyController::new(&system, &problem, &values);
    let a = c.rollout(&[0.0, 0.5], 1.0, 0.05, 2, DisturbancePolicy::Random { seed: 3 }).unwrap();
    let b = c.rollout(&[0.0, 0.5], 1.0, 0.05, 2, DisturbancePolicy::Random { seed: 3 }).unwrap();
    assert_eq!(a, b);
    assert_eq!(a.len(), 21);
}

#[test]
fn a_polytope_control_set_gives_the_box_result() {
    let shape = ["grid.shape=[61,61]".to_string()];
    let boxed = Config::from_toml(&example("double_integrator.toml"), &shape).unwrap();
    let mut overrides = shape.to_vec();
    overrides.push("dynamics.control={ type = \"Polytope\", vertices = [[-1.0], [1.0]] }".into());
    let poly = Config::from_toml(&example("double_integrator.toml"), &overrides).unwrap();
    let solve = |c: &Config| {
        let (s, p) = c.resolve().unwrap();
        s.solve(&p, None, &mut Silent).unwrap().values.to_f64()
    };
    let (a, b) = (solve(&boxed), solve(&poly));
    assert!(a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-12));
}
