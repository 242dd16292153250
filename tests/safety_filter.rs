//! The online safety pieces on the vertical quadrotor's solved safe set: least-restrictive
//! filters (a switch and a Clarabel QP), contraction of the level set when a measurement
//! leaves the bound, and disturbances measured from the state history.

mod common;
use common::Lcg;
use hjr::app::config::Config;
use hjr::model::sets::SetShape;
use hjr::safety::contraction::Contraction;
use hjr::safety::control::SafetyController;
use hjr::safety::filter::SafetyFilter;
use hjr::safety::measure::{measure, DisturbanceMeter};
use hjr::{Problem, Silent, System};

/// Twenty times what the thinnest band below (`-0.03 ≤ V ≤ 0`) takes: about 50 draws a state.
const MAX_DRAWS_PER_STATE: usize = 1000;

fn quad2d() -> (System, Problem, Vec<f64>) {
    let (system, problem) = Config::from_toml(&common::example("quad2d.toml"), &[]).unwrap().resolve().unwrap();
    let values = system.solve(&problem, None, &mut Silent).unwrap().values.to_f64();
    (system, problem, values)
}

/// States drawn uniformly from `{lo ≤ V ≤ hi}` of the grid's box, from at most
/// `MAX_DRAWS_PER_STATE · n` draws: a band that came out empty (or nearly) fails here instead
/// of drawing forever.
fn states(safety: &SafetyController, lo: f64, hi: f64, n: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = Lcg(seed);
    let (mut out, mut draws) = (Vec::new(), 0);
    while out.len() < n {
        draws += 1;
        let most = MAX_DRAWS_PER_STATE * n;
        assert!(draws <= most, "{most} draws found only {} of {n} states with {lo} <= V <= {hi}", out.len());
        let x = vec![rng.uniform(0.0, 3.2), rng.uniform(-4.0, 4.0)];
        let v = safety.value(&x);
        if (lo..=hi).contains(&v) {
            out.push(x);
        }
    }
    out
}

#[test]
fn both_filters_pass_the_performance_input_inside_and_correct_it_at_the_edge() {
    let (system, problem, values) = quad2d();
    let safety = SafetyController::new(&system, &problem, &values);
    let (switch, qp) = (SafetyFilter::switch(0.05), SafetyFilter::minimally_invasive(0.05));
    for x in states(&safety, -1.0, -0.2, 200, 1) {
        for filter in [switch, qp] {
            let f = filter.apply(&safety, 0.0, &x, &[0.3]).unwrap();
            assert!(!f.overridden && f.u == [0.3], "{filter:?} at {x:?}: {f:?}");
        }
    }
    // Near the edge, falling fast: free fall (u = 0) is overridden by both.
    let x = states(&safety, -0.03, 0.0, 400, 2).into_iter().find(|x| x[1] < -2.0 && x[0] < 1.5).unwrap();
    for filter in [switch, qp] {
        let f = filter.apply(&safety, 0.0, &x, &[0.0]).unwrap();
        assert!(f.overridden && f.u[0] > 0.0, "{filter:?} at {x:?}: {f:?}");
    }
}

#[test]
fn the_qp_equals_the_closed_form_projection_and_keeps_v_from_rising() {
    // One bounded input: the feasible inputs are an interval, and the nearest is a clamp.
    let (system, problem, values) = quad2d();
    let safety = SafetyController::new(&system, &problem, &values);
    let qp = SafetyFilter::minimally_invasive(0.05);
    let mut rng = Lcg(3);
    let mut corrected = 0;
    for x in states(&safety, -0.05, 0.0, 300, 4) {
        let u_perf = rng.uniform(0.0, 1.0);
        let f = qp.apply(&safety, 0.0, &x, &[u_perf]).unwrap();
        let (t, p) = safety.terms(&x).unwrap();
        let a = t.g[1][0] * p[1];
        let rest = t.f0[0] * p[0] + t.f0[1] * p[1] + 0.3 * (t.h[1][0] * p[1]).abs();
        // {u ∈ [0, 1] : a u + rest ≤ 0}
        let (lo, hi) = if a.abs() < 1e-12 {
            if rest <= 0.0 {
                (0.0, 1.0)
            } else {
                (1.0, 0.0)
            }
        } else if a > 0.0 {
            (0.0, (-rest / a).min(1.0))
        } else {
            ((-rest / a).max(0.0), 1.0)
        };
        if lo <= hi {
            let want = u_perf.clamp(lo, hi);
            assert!((f.u[0] - want).abs() < 1e-6, "at {x:?}: QP {} vs closed form {want} (u_perf {u_perf})", f.u[0]);
            assert!(a * f.u[0] + rest <= 1e-6, "V rises at {x:?}");
        } else {
            // Nothing keeps V from rising there: the best input, u*.
            assert_eq!(f.u, safety.optimal_inputs(&x).unwrap().0);
        }
        corrected += f.overridden as usize;
    }
    assert!(corrected > 30, "only {corrected} of 300 edge states corrected");
}

#[test]
fn aggressive_inputs_never_leave_the_constraint_set_under_either_filter() {
    // Free fall and full thrust, 10 s at 100 Hz from states inside the set, against the worst
    // and random disturbances of the bound, RK4. The filters engage 0.1 below the level: at
    // 5 m/s, V moves ~0.05 per 10 ms period, and the set itself is good to about a cell
    // (0.032 in z).
    let (system, problem, values) = quad2d();
    let safety = SafetyController::new(&system, &problem, &values);
    let starts = states(&safety, -1.0, -0.1, 40, 5);
    // Unfiltered, free fall hits the floor from every start (so the filters are what holds).
    for x0 in &starts {
        let mut x = x0.clone();
        let fell = (0..1000).any(|_| {
            (0..4).for_each(|_| rk4(&system, &mut x, &[0.0], &[0.0], 0.0025));
            x[0] < 0.35
        });
        assert!(fell, "free fall from {x0:?} stays up");
    }
    let mut rng = Lcg(6);
    for filter in [SafetyFilter::switch(0.1), SafetyFilter::minimally_invasive(0.1)] {
        for u_perf in [0.0, 1.0] {
            for (i, x0) in starts.iter().enumerate() {
                let mut x = x0.clone();
                let mut overrides = 0;
                for _ in 0..1000 {
                    let f = filter.apply(&safety, 0.0, &x, &[u_perf]).unwrap();
                    overrides += f.overridden as usize;
                    let worst = safety.optimal_inputs(&x).unwrap().1;
                    let d = if i % 2 == 0 { worst } else { vec![rng.uniform(-0.3, 0.3)] };
                    for _ in 0..4 {
                        rk4(&system, &mut x, &f.u, &d, 0.0025);
                    }
                    assert!((0.35..=2.8).contains(&x[0]), "{filter:?}, u_perf {u_perf}, from {x0:?}: z = {}", x[0]);
                }
                assert!(overrides > 0, "an aggressive input is corrected at some point");
            }
        }
    }
}

fn rk4(system: &System, x: &mut [f64], u: &[f64], d: &[f64], h: f64) {
    let f = |y: &[f64]| {
        let mut out = vec![0.0; y.len()];
        system.rate(y, u, d, &mut out);
        out
    };
    let k1 = f(x);
    let y: Vec<f64> = x.iter().zip(&k1).map(|(a, k)| a + 0.5 * h * k).collect();
    let k2 = f(&y);
    let y: Vec<f64> = x.iter().zip(&k2).map(|(a, k)| a + 0.5 * h * k).collect();
    let k3 = f(&y);
    let y: Vec<f64> = x.iter().zip(&k3).map(|(a, k)| a + h * k).collect();
    let k4 = f(&y);
    for i in 0..x.len() {
        x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
}

#[test]
fn the_value_rate_bound_is_the_largest_change_over_every_input_pair() {
    // Oracle: |∇V·f(x, u, d)| from the model's own rate, over a dense sample of the control
    // interval [0, 1] and the bound [-0.3, 0.3] (the maximum of a linear function sits at a
    // vertex, so the sample's endpoints reach it).
    let (system, problem, values) = quad2d();
    let safety = SafetyController::new(&system, &problem, &values);
    for x in states(&safety, -0.5, 0.0, 60, 5) {
        let (_, p) = safety.terms(&x).unwrap();
        let mut most: f64 = 0.0;
        for i in 0..=10 {
            for j in 0..=10 {
                let (u, d) = (i as f64 / 10.0, -0.3 + 0.06 * j as f64);
                let mut f = vec![0.0; 2];
                system.rate(&x, &[u], &[d], &mut f);
                most = most.max((p[0] * f[0] + p[1] * f[1]).abs());
            }
        }
        let bound = safety.value_rate_bound(&x).unwrap();
        assert!((bound - most).abs() <= 1e-9 * most.max(1.0), "at {x:?}: {bound} vs {most}");
    }
}

#[test]
fn an_update_releases_the_level_by_its_rule() {
    use hjr::safety::contraction::{Landing, Release};
    let bound = SetShape::Box { lo: vec![-0.3], hi: vec![0.3] };
    let widened_near = |x: &[f64], d: &[f64]| d[0].abs() <= if x[0] < 1.0 { 1.5 } else { 0.3 };
    let widened_both = |_: &[f64], d: &[f64]| d[0].abs() <= 1.5;
    let contracted = || {
        let mut c = Contraction::default();
        assert_eq!(c.land(Release::Covered, 0..0, |_, _| true), Landing::default(), "nothing to release");
        c.observe(-0.1, &[0.0], &[0.1], &bound, 1e-9); // inside: index 0
        c.observe(-0.4, &[0.5], &[1.2], &bound, 1e-9); // outside: index 1
        c.observe(-0.2, &[2.0], &[-0.5], &bound, 1e-9); // outside: index 2
        assert_eq!(c.observed(), 3);
        c
    };
    // Covered: only a bound that holds both outside measurements, where they were taken.
    let mut c = contracted();
    assert_eq!(c.land(Release::Covered, 0..3, widened_near), Landing { released: false, uncovered: 0 });
    assert_eq!((c.level(), c.contracted()), (-0.4, true));
    assert_eq!(c.land(Release::Covered, 0..3, widened_both), Landing { released: true, uncovered: 0 });
    assert_eq!((c.level(), c.contracted()), (0.0, false));
    // Learned: an update that had not seen the last measurement keeps the level; one that
    // had releases it and says how many its bound still leaves outside.
    let mut c = contracted();
    assert!(!c.land(Release::Learned, 0..2, widened_both).released);
    assert_eq!(c.land(Release::Learned, 0..3, widened_near), Landing { released: true, uncovered: 1 });
    assert_eq!((c.level(), c.contracted(), c.observed()), (0.0, false, 3));
}

#[test]
fn a_measurement_outside_the_bound_contracts_the_level_until_released() {
    let bound = SetShape::Box { lo: vec![-0.3], hi: vec![0.3] };
    let mut c = Contraction::default();
    assert!(!c.observe(-0.4, &[0.0], &[0.25], &bound, 1e-9));
    assert_eq!((c.level(), c.contracted()), (0.0, false));
    assert!(c.observe(-0.4, &[0.0], &[1.2], &bound, 1e-9));
    assert_eq!((c.level(), c.contracted()), (-0.4, true));
    // Later, deeper or shallower: the level only goes down.
    assert!(c.observe(-0.1, &[0.0], &[-0.9], &bound, 1e-9));
    assert!(c.observe(-0.6, &[0.0], &[-0.9], &bound, 1e-9));
    assert_eq!(c.level(), -0.6);
    // Outside the set already (V > 0): the level stays at most 0.
    let mut outside = Contraction::default();
    outside.observe(0.2, &[0.0], &[1.0], &bound, 1e-9);
    assert_eq!(outside.level(), 0.0);
    c.release();
    assert_eq!((c.level(), c.contracted()), (0.0, false));
    let ball = SetShape::Ball { center: vec![0.0, 0.0], radius: 1.0 };
    let square = SetShape::Polytope { dim: 2, vertices: vec![-1.0, -1.0, 1.0, -1.0, 1.0, 1.0, -1.0, 1.0] };
    assert!(ball.contains(&[0.6, 0.6], 1e-9) && !ball.contains(&[0.8, 0.8], 1e-9));
    assert!(square.contains(&[0.9, -0.9], 1e-9) && !square.contains(&[1.1, 0.0], 1e-9));
}

#[test]
fn disturbances_measured_from_the_state_history_equal_the_ones_applied() {
    // Held inputs and a disturbance held per period: the finite difference over the period,
    // minus the nominal model, is that disturbance (vz' does not depend on the state).
    let (system, _, _) = quad2d();
    let mut rng = Lcg(8);
    let mut x = vec![1.5, 0.0];
    let mut meter = DisturbanceMeter::new(5).unwrap();
    let mut applied = Vec::new();
    for _ in 0..200 {
        let (u, d) = (vec![rng.uniform(0.0, 1.0)], vec![rng.uniform(-1.0, 1.0)]);
        let before = x.clone();
        for _ in 0..4 {
            rk4(&system, &mut x, &u, &d, 0.0025);
        }
        let m = measure(&system, &before, &u, &x, 0.01).unwrap();
        assert!((m[0] - d[0]).abs() < 1e-9, "measured {} for {}", m[0], d[0]);
        applied.push(d[0]);
        let average = meter.push(&system, &before, &u, &x, 0.01).unwrap();
        let tail = &applied[applied.len().saturating_sub(5)..];
        let want = tail.iter().sum::<f64>() / tail.len() as f64;
        assert!((average[0] - want).abs() < 1e-9);
    }
    assert!(DisturbanceMeter::new(0).is_err());
    assert!(measure(&system, &[0.0], &[0.5], &[0.0, 0.0], 0.01).is_err());
}
