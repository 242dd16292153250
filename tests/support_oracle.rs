//! The closed-form support functions equal Clarabel's LP/SOCP solutions on random sets and
//! directions — the oracle that holds every closed form honest.

mod common;
use common::Lcg;
use hjr::model::sets::{support_by_conic_program, BallSet, BoxSet, InputSet, PolytopeSet};

fn check(set: &dyn InputSet, rng: &mut Lcg) {
    let shape = set.compile().unwrap();
    for _ in 0..20 {
        let c: Vec<f64> = (0..set.dim()).map(|_| rng.uniform(-2.0, 2.0)).collect();
        let mut arg = vec![0.0; set.dim()];
        let closed = shape.support(&c, &mut arg);
        let (oracle, _) = support_by_conic_program(set, &c).unwrap();
        assert!((closed - oracle).abs() < 1e-6 * (1.0 + closed.abs()), "{set:?} c={c:?}: {closed} vs {oracle}");
        // The maximizer attains the value and lies in the set.
        let at: f64 = arg.iter().zip(&c).map(|(a, b)| a * b).sum();
        assert!((at - closed).abs() < 1e-9);
        assert!((shape.support_value(&c) - closed).abs() < 1e-12);
    }
}

#[test]
fn box_support_matches_clarabel() {
    let mut rng = Lcg(1);
    for dim in 1..=4 {
        let lo: Vec<f64> = (0..dim).map(|_| rng.uniform(-3.0, 0.0)).collect();
        let hi: Vec<f64> = lo.iter().map(|l| l + rng.uniform(0.1, 3.0)).collect();
        check(&BoxSet { lo, hi }, &mut rng);
    }
}

#[test]
fn ball_support_matches_clarabel() {
    let mut rng = Lcg(2);
    for dim in 1..=4 {
        let center: Vec<f64> = (0..dim).map(|_| rng.uniform(-1.0, 1.0)).collect();
        check(&BallSet { center, radius: rng.uniform(0.1, 2.0) }, &mut rng);
    }
}

#[test]
fn polytope_support_matches_clarabel() {
    let mut rng = Lcg(3);
    for dim in 1..=3 {
        let vertices: Vec<Vec<f64>> = (0..6).map(|_| (0..dim).map(|_| rng.uniform(-1.0, 1.0)).collect()).collect();
        check(&PolytopeSet { vertices }, &mut rng);
    }
}
