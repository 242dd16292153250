//! The Gaussian-process disturbance model against what it must get right: the truth it was
//! drawn from (noise level, coverage of its bands), its own closed form, and bad inputs.

mod common;
use common::Lcg;
use hjr::gp::{Covariance, GaussianProcess, Hyper, PriorMean, Samples, Settings};

fn wind(z: f64) -> f64 {
    0.5 * (2.0 * z).sin() + 0.2 * z
}

/// `n` samples of `wind` on [0, 3] with Gaussian noise of standard deviation `sigma`.
fn draw(n: usize, sigma: f64, seed: u64) -> Samples {
    let mut rng = Lcg(seed);
    let mut s = Samples::new(1);
    for _ in 0..n {
        let z = rng.uniform(0.0, 3.0);
        s.push(&[z], wind(z) + sigma * rng.normal(), 0.0).unwrap();
    }
    s
}

/// Share of held-out measurements inside `mean ± k·std`.
fn coverage(gp: &GaussianProcess, test: &Samples, k: f64) -> f64 {
    let p = gp.predict_batch(&test.x);
    p.iter().zip(&test.y).filter(|(p, y)| (p.mean - **y).abs() <= k * p.std).count() as f64 / test.len() as f64
}

#[test]
fn the_fit_recovers_the_noise_and_its_bands_cover_held_out_data() {
    let (train, test) = (draw(300, 0.1, 1), draw(4000, 0.1, 2));
    for covariance in [Covariance::SquaredExponential, Covariance::Matern52] {
        let gp = GaussianProcess::fit(&train, Settings { covariance, ..Settings::default() }).unwrap();
        let noise = gp.hyper.noise.sqrt();
        let (one, three) = (coverage(&gp, &test, 1.0), coverage(&gp, &test, 3.0));
        eprintln!("{covariance:?}: noise std {noise:.4} (true 0.1), 1σ {one:.3}, 3σ {three:.4}, {:?}", gp.hyper);
        assert!((noise - 0.1).abs() < 0.015, "fitted noise std {noise}");
        assert!((one - 0.683).abs() < 0.04, "1σ coverage {one}");
        assert!(three > 0.99, "3σ coverage {three}");
        // The posterior mean tracks the truth to well inside the noise.
        let worst = (0..100)
            .map(|i| 0.3 + 2.4 * i as f64 / 99.0)
            .map(|z| (gp.predict(&[z]).mean - wind(z)).abs())
            .fold(0.0, f64::max);
        assert!(worst < 0.05, "mean error {worst}");
    }
}

#[test]
fn far_from_the_data_the_band_widens_to_the_prior() {
    let gp = GaussianProcess::fit(&draw(100, 0.05, 3), Settings::default()).unwrap();
    let (near, far) = (gp.predict(&[1.5]), gp.predict(&[30.0]));
    assert!(near.latent_std < 0.05, "{near:?}");
    assert!((far.latent_std - gp.hyper.signal.sqrt()).abs() < 1e-9 && far.mean.abs() < 1e-9, "{far:?}");
}

#[test]
fn ard_length_scales_find_the_input_that_does_not_matter() {
    let mut rng = Lcg(4);
    let mut s = Samples::new(2);
    for _ in 0..150 {
        let (a, b) = (rng.uniform(0.0, 3.0), rng.uniform(0.0, 3.0));
        s.push(&[a, b], wind(a) + 0.05 * rng.normal(), 0.0).unwrap();
    }
    let gp = GaussianProcess::fit(&s, Settings::default()).unwrap();
    let l = &gp.hyper.lengths;
    assert!(l[1] > 5.0 * l[0], "length scales {l:?}");
}

#[test]
fn a_constant_mean_is_fitted() {
    let mut s = draw(120, 0.05, 5);
    s.y.iter_mut().for_each(|y| *y += 4.0);
    let gp = GaussianProcess::fit(&s, Settings { mean: PriorMean::Constant, ..Settings::default() }).unwrap();
    // Far away the prediction returns to the fitted mean, near the data's level.
    let far = gp.predict(&[50.0]).mean;
    assert!((far - 4.0).abs() < 0.8, "fitted mean {far}, hyper {:?}", gp.hyper);
}

#[test]
fn per_sample_variances_weight_the_samples() {
    let mut s = Samples::new(1);
    s.push(&[0.0], 1.0, 1e-6).unwrap();
    s.push(&[0.0], -1.0, 100.0).unwrap();
    let hyper = Hyper { signal: 1.0, lengths: vec![1.0], noise: 1e-4, mean: 0.0 };
    let gp = GaussianProcess::with_hyper(&s, Settings::default(), hyper).unwrap();
    let p = gp.predict(&[0.0]);
    assert!((p.mean - 1.0).abs() < 0.02, "{p:?}");
}

#[test]
fn added_samples_equal_conditioning_on_all_of_them() {
    let all = draw(60, 0.1, 6);
    let (mut first, mut rest) = (Samples::new(1), Samples::new(1));
    for j in 0..all.len() {
        let s = if j < 40 { &mut first } else { &mut rest };
        s.push(all.input(j), all.y[j], 0.0).unwrap();
    }
    let hyper = Hyper { signal: 0.3, lengths: vec![0.7], noise: 0.01, mean: 0.0 };
    let mut gp = GaussianProcess::with_hyper(&first, Settings::default(), hyper.clone()).unwrap();
    gp.add_samples(&rest).unwrap();
    let whole = GaussianProcess::with_hyper(&all, Settings::default(), hyper).unwrap();
    for z in [0.1, 1.3, 2.9] {
        let (a, b) = (gp.predict(&[z]), whole.predict(&[z]));
        assert!((a.mean - b.mean).abs() < 1e-10 && (a.std - b.std).abs() < 1e-10);
    }
    // The window keeps the newest samples only.
    let small = Settings { max_samples: 10, ..Settings::default() };
    let gp = GaussianProcess::fit(&all, small).unwrap();
    assert_eq!(gp.samples().len(), 10);
    assert_eq!(gp.samples().y, all.y[50..]);
}

#[test]
fn fits_are_reproducible_and_empty_data_is_an_error() {
    let s = draw(80, 0.1, 7);
    let (a, b) = (
        GaussianProcess::fit(&s, Settings::default()).unwrap(),
        GaussianProcess::fit(&s, Settings::default()).unwrap(),
    );
    assert_eq!(a.hyper, b.hyper);
    let e = GaussianProcess::fit(&Samples::new(1), Settings::default()).unwrap_err();
    assert_eq!(e.exit_code(), 2);
    let e = GaussianProcess::fit(&s, Settings { confidence: -1.0, ..Settings::default() }).unwrap_err();
    assert_eq!(e.key, "confidence");
}

/// The learned bound drives the solver: quad2d under the GP fitted to
/// examples/data/wind_altitude.csv (a downdraft around z = 1.5) against the braking
/// oracle for altitude-dependent bounds. Falling at speed v from z, full thrust and the
/// worst (lowest) disturbance give the upward deceleration 3.78 + lo(s), so the state is
/// safe iff v²/2 ≤ ∫_{0.35}^{z} (3.78 + lo(s)) ds; rising, zero thrust and the highest
/// disturbance give 3.69 − hi(s), safe iff v²/2 ≤ ∫_{z}^{2.8} (3.69 − hi(s)) ds.
#[test]
fn a_gp_bound_moves_the_safe_set_where_the_wind_blows() {
    use hjr::numerics::field::DisturbanceBounds;
    let text = common::example("quad2d_gp.toml");
    let (problem, outcome) = common::solve(&text, &[]);
    let DisturbanceBounds::PerNode(bounds) = &problem.disturbance else { panic!("expected per-node bounds") };
    let grid = &problem.grid;
    let (nz, nv) = (grid.shape()[0], grid.shape()[1]);
    // The bound depends on z only: read it along the first column.
    let z: Vec<f64> = grid.axis_coordinates(0);
    let lo: Vec<f64> = (0..nz).map(|i| bounds.lo[i * nv]).collect();
    let hi: Vec<f64> = (0..nz).map(|i| bounds.hi[i * nv]).collect();
    let at = |v: &[f64], s: f64| {
        let t = ((s - z[0]) / (z[1] - z[0])).clamp(0.0, (nz - 1) as f64 - 1e-9);
        let i = t.floor() as usize;
        v[i] + (v[i + 1] - v[i]) * (t - i as f64)
    };
    let integral = |f: &dyn Fn(f64) -> f64, a: f64, b: f64| {
        let n = 2000;
        (0..n).map(|k| f(a + (b - a) * (k as f64 + 0.5) / n as f64)).sum::<f64>() * (b - a) / n as f64
    };
    // In the downdraft the bound sits well below zero; far from it, near ±3·0.05.
    let (k, far) = ((1.5 - z[0]) / (z[1] - z[0]), (0.8 - z[0]) / (z[1] - z[0]));
    assert!(hi[k.round() as usize] < -0.4, "downdraft bound {:?}", (lo[k.round() as usize], hi[k.round() as usize]));
    assert!(hi[far.round() as usize] - lo[far.round() as usize] < 0.5);
    let v = outcome.values.to_f64();
    let mut x = [0.0; 2];
    let (mut wrong, mut boundary_shift) = (0, 0);
    let (_, boxed) = common::solve(&common::example("quad2d.toml"), &[]);
    let vb = boxed.values.to_f64();
    for n in 0..grid.len() {
        grid.node(n, &mut x);
        let (zz, vz) = (x[0], x[1]);
        let safe = (0.35..=2.8).contains(&zz)
            && (vz >= 0.0 || 0.5 * vz * vz <= integral(&|s| 3.78 + at(&lo, s), 0.35, zz))
            && (vz <= 0.0 || 0.5 * vz * vz <= integral(&|s| 3.69 - at(&hi, s), zz, 2.8));
        wrong += ((v[n] <= 0.0) != safe) as usize;
        boundary_shift += ((v[n] <= 0.0) != (vb[n] <= 0.0)) as usize;
    }
    eprintln!("GP quad2d: {wrong} of {} nodes misclassified; {boundary_shift} differ from the ±0.3 box", grid.len());
    assert!(wrong as f64 <= 0.005 * grid.len() as f64, "{wrong} misclassified");
    assert!(boundary_shift > 50, "the learned bound must move the set: {boundary_shift} nodes");
}

/// `on_tighter = "relax"` with state-dependent bounds resets the warm start to `c` only
/// where the bound got tighter (grown by the stencil reach) and keeps it elsewhere. Shown on
/// quad2d: an old solve under the ±0.3 box, then a GP that has learned the disturbance is
/// small above z = 2.2 (the prior ±0.3 below, outside the data). The relaxed start is `c`
/// up there and the old values below; the solve from it stays inside the cold result.
#[test]
fn relax_resets_only_where_the_bound_tightened_and_stays_conservative() {
    use hjr::app::run::solve_job;
    use hjr::solve::warm_start::{prepare, BoundChange, OnTighter, WarmStart};
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("gp_relax");
    std::fs::create_dir_all(&dir).unwrap();
    let mut rng = Lcg(11);
    let mut csv = String::from("z,vz,d\n");
    for _ in 0..120 {
        let z = rng.uniform(2.2, 3.0);
        csv.push_str(&format!("{z},{},{}\n", rng.uniform(-2.0, 2.0), 0.03 * rng.normal()));
    }
    let data = dir.join("calm_above.csv");
    std::fs::write(&data, csv).unwrap();
    let base = common::example("quad2d.toml");
    let old_config = hjr::app::config::Config::from_toml(&base, &[]).unwrap();
    let old = solve_job(&old_config.jobs().unwrap()[0], None, OnTighter::Cold, &mut hjr::Silent).unwrap();
    let gp: Vec<String> = vec![
        "disturbance.type=\"GaussianProcess\"".into(),
        format!("disturbance.data=\"{}\"", data.display()),
        "disturbance.inputs=[0]".into(),
        "disturbance.prior={lo=[-0.3], hi=[0.3]}".into(),
        "disturbance.min_width=0.1".into(),
    ];
    // Drop the Box's keys: the GP table replaces them.
    let text = base.replace("type = \"Box\"\nlo = [-0.3]\nhi = [0.3]", "");
    let config = hjr::app::config::Config::from_toml(&text, &gp).unwrap();
    let job = &config.jobs().unwrap()[0];
    let problem = job.fine();
    let warm = WarmStart::of(&old.problem, &old.outcome, "old");
    let (start, report) = prepare(&warm, problem, OnTighter::Relax).unwrap();
    assert_eq!(report.bound_change, BoundChange::Tighter);
    assert!(report.used && report.conservative, "{report:?}");
    let (start, old_v) = (start.unwrap().values.to_f64(), old.outcome.values.to_f64());
    let grid = &problem.grid;
    let mut x = [0.0; 2];
    let (mut reset, mut kept) = (0, 0);
    for n in 0..grid.len() {
        grid.node(n, &mut x);
        if (2.25..=2.95).contains(&x[0]) {
            assert_eq!(start[n], problem.set_values[n], "reset where the bound tightened (z = {})", x[0]);
            reset += 1;
        } else if x[0] <= 2.0 {
            assert_eq!(start[n], old_v[n], "kept where it did not (z = {})", x[0]);
            kept += 1;
        }
    }
    assert!(reset > 1000 && kept > 5000, "{reset} reset, {kept} kept");
    let cold = solve_job(job, None, OnTighter::Cold, &mut hjr::Silent).unwrap();
    let relax = solve_job(job, Some(&warm), OnTighter::Relax, &mut hjr::Silent).unwrap();
    let safe = |s: &hjr::app::run::Solved| s.outcome.values.to_f64().iter().map(|v| *v <= 0.0).collect::<Vec<bool>>();
    let (c, r) = (safe(&cold), safe(&relax));
    let outside = (0..c.len()).filter(|&n| r[n] && !c[n]).count();
    let missed = (0..c.len()).filter(|&n| c[n] && !r[n]).count();
    eprintln!("relax: {reset} nodes reset, {kept} kept; {outside} safe outside the cold set, {missed} missed");
    assert!(outside <= 3, "relax must stay inside the cold set: {outside} nodes outside");
    assert!(missed <= c.len() / 100, "{missed} cold-safe nodes missed");
}

/// A decomposed model whose GP reads a coordinate the subsystem lacks: the 10-D quadrotor's
/// `dz` learned over `(px, pz)`. The `z` subsystem's bound at each altitude holds the same
/// GP's bound at every `px` of the full grid's extent (checked on 601 of them), and is not
/// much wider (the curvature widening of a smooth fit is small).
#[test]
fn projection_takes_the_worst_case_over_missing_coordinates() {
    // 150 samples: exact stds at the lattice; 450: stds bounded by the nearest samples.
    for n in [150, 450] {
        projection_holds_with(n);
    }
}

fn projection_holds_with(n: usize) {
    use hjr::numerics::field::DisturbanceBounds;
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("gp_projection_{n}"));
    std::fs::create_dir_all(&dir).unwrap();
    let mut rng = Lcg(21);
    let names = ["px", "vx", "thx", "wx", "py", "vy", "thy", "wy", "pz", "vz"];
    let mut csv = format!("{},d\n", names.join(","));
    let mut samples = Samples::new(2);
    for _ in 0..n {
        let (px, pz) = (rng.uniform(-3.0, 3.0), rng.uniform(0.0, 3.2));
        let d = 0.1 * px + 0.3 * (2.0 * pz).sin() + 0.02 * rng.normal();
        let mut row = [0.0; 10];
        row[0] = px;
        row[8] = pz;
        csv.push_str(&format!("{},{d}\n", row.iter().map(f64::to_string).collect::<Vec<_>>().join(",")));
        samples.push(&[px, pz], d, 0.0).unwrap();
    }
    let data = dir.join("dz.csv");
    std::fs::write(&data, csv).unwrap();
    let text = common::example("quad10d_small.toml").replace(
        "type = \"Box\"\nlo = [-0.3, -0.3, -0.3]\nhi = [0.3, 0.3, 0.3]",
        &format!(
            "type = \"GaussianProcess\"\nprior = {{ lo = [-0.3, -0.3, -0.6], hi = [0.3, 0.3, 0.6] }}\n\
             components = [{{ component = 2, data = \"{}\", inputs = [0, 8] }}]",
            data.display()
        ),
    );
    let config = hjr::app::config::Config::from_toml(&text, &[]).unwrap();
    let jobs = config.jobs().unwrap();
    let z = jobs.iter().find(|j| j.subsystem.as_ref().unwrap().name == "z").unwrap().fine();
    let x = jobs.iter().find(|j| j.subsystem.as_ref().unwrap().name == "x").unwrap().fine();
    // x sees only dx, which has no data: the prior, uniform.
    assert!(matches!(&x.disturbance, DisturbanceBounds::Uniform(_)), "{:?}", x.disturbance);
    let DisturbanceBounds::PerNode(bz) = &z.disturbance else { panic!("per-node bounds expected") };
    let gp = GaussianProcess::fit(&samples, Settings::default()).unwrap();
    let (grid, nv) = (&z.grid, z.grid.shape()[1]);
    // The support: the data's box padded by half a length scale.
    let range = |k: usize| {
        let v: Vec<f64> = (0..samples.len()).map(|j| samples.input(j)[k]).collect();
        let pad = 0.5 * gp.hyper.lengths[k];
        (
            v.iter().cloned().fold(f64::INFINITY, f64::min) - pad,
            v.iter().cloned().fold(f64::NEG_INFINITY, f64::max) + pad,
        )
    };
    let (rx, rz) = (range(0), range(1));
    assert!(rx.0 < -3.0 && rx.1 > 3.0, "the padded data span px: {rx:?}");
    let mut learned = 0;
    for (i, &pz) in grid.axis_coordinates(0).iter().enumerate() {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for px in (0..601).map(|i| -3.0 + 0.01 * i as f64) {
            let (l, h) = if (rz.0..=rz.1).contains(&pz) { gp.predict(&[px, pz]).bounds(3.0) } else { (-0.6, 0.6) };
            lo = lo.min(l);
            hi = hi.max(h);
        }
        learned += (hi - lo < 1.0) as usize;
        let n = i * nv;
        assert!(
            bz.lo[n] <= lo + 1e-9 && bz.hi[n] >= hi - 1e-9 && bz.lo[n] > lo - 0.05 && bz.hi[n] < hi + 0.05,
            "pz {pz}: {:?} vs the dense hull {:?}",
            (bz.lo[n], bz.hi[n]),
            (lo, hi)
        );
    }
    assert!(learned > grid.shape()[0] / 2, "most altitudes carry a learned bound: {learned}");
}

/// The bounds the projection relies on, against the posterior itself: second differences of
/// the mean never exceed `mean_curvature`, the std and the mean never move more than
/// `modulus` (× the mean's norm) allows, and the nearest-sample variance bound is above the
/// exact variance (and equal to it given every sample).
#[test]
fn the_posterior_moves_no_more_than_its_projection_bounds_allow() {
    for covariance in [Covariance::SquaredExponential, Covariance::Matern52] {
        let gp = GaussianProcess::fit(&draw(60, 0.05, 9), Settings { covariance, ..Settings::default() }).unwrap();
        let l = gp.hyper.lengths[0];
        let (mut worst_curvature, mut worst_std, mut worst_mean) = (0.0f64, 0.0f64, 0.0f64);
        let mut rng = Lcg(5);
        for _ in 0..400 {
            let x = rng.uniform(-1.0, 4.0);
            let h = 1e-3;
            let second = (gp.mean(&[x + h]) - 2.0 * gp.mean(&[x]) + gp.mean(&[x - h])) / (h * h);
            worst_curvature = worst_curvature.max(second.abs() / gp.mean_curvature(0));
            let y = x + rng.uniform(-0.5, 0.5) * l;
            let rho = gp.modulus((x - y).abs() / l);
            let (p, q) = (gp.predict(&[x]), gp.predict(&[y]));
            worst_std = worst_std.max((p.std - q.std).abs() / rho);
            worst_mean = worst_mean.max((p.mean - q.mean).abs() / (gp.mean_norm() * rho));
            let bound = gp.variance_bound(&[x], 8);
            assert!(bound >= p.std * p.std - 1e-12, "{covariance:?} at {x}: bound {bound} below {}", p.std * p.std);
            let all = gp.variance_bound(&[x], 1000);
            assert!(
                (all - p.std * p.std).abs() < 1e-9,
                "{covariance:?}: every sample gives {all}, exact {}",
                p.std * p.std
            );
        }
        eprintln!("{covariance:?}: used {worst_curvature:.3} of the curvature bound, {worst_std:.3} of the std's, {worst_mean:.3} of the mean's");
        // Within (a little rounding) the bounds, and not vacuous: each is at least 1 % used.
        for (what, used) in [("curvature", worst_curvature), ("std", worst_std), ("mean", worst_mean)] {
            assert!(used <= 1.0 + 1e-4, "{covariance:?}: {what} bound exceeded ({used})");
            assert!(used > 0.01, "{covariance:?}: {what} bound is vacuous ({used})");
        }
    }
}

/// A gust the data of a circular path pass through, off-centre in (px, pz).
fn gust(px: f64, pz: f64) -> f64 {
    0.8 * (-((px + 1.0).powi(2) + (pz - 1.0).powi(2)) / 0.5).exp()
}

/// Data along a path through two inputs leave most of their box unvisited, where the GP's
/// band is its prior `±3σ_f`. With `support = "neighbourhood"` the learned bound applies
/// only within `support_margin` length scales of a sample (the prior elsewhere); projected
/// onto altitude, the worst case over px must still hold the dense hull of exactly that —
/// computed here from the samples themselves — and not be much looser (a lattice cell that
/// meets a neighbourhood brings the GP's band over the whole cell).
#[test]
fn a_neighbourhood_support_holds_the_dense_hull_and_is_narrower_than_the_box() {
    use hjr::gp::model::{Component, GaussianProcessModel, Prior, Support};
    use hjr::model::disturbance::DisturbanceModel;
    use hjr::numerics::field::DisturbanceBounds;
    use hjr::numerics::grid::Grid;
    use std::sync::Arc;
    let mut rng = Lcg(5);
    let mut samples = Samples::new(2);
    for i in 0..200 {
        let t = std::f64::consts::TAU * i as f64 / 200.0;
        let (px, pz) = (2.0 * t.cos(), 1.6 + 1.0 * t.sin());
        samples.push(&[px, pz], gust(px, pz) + 0.03 * rng.normal(), 0.0).unwrap();
    }
    let gp = Arc::new(GaussianProcess::fit(&samples, Settings::default()).unwrap());
    let model = |support: Support| GaussianProcessModel {
        prior: Prior { lo: vec![-0.3; 3], hi: vec![0.3; 3] },
        data: None,
        inputs: None,
        components: vec![Component::fitted(2, vec![0, 8], gp.clone())],
        min_width: 0.0,
        support_margin: 0.5,
        support,
        projection_resolution: 8.0,
        settings: Settings::default(),
    };
    let mut ranges = vec![(-4.0, 4.0); 10];
    ranges[0] = (-3.0, 3.0);
    ranges[8] = (0.0, 3.2);
    let z_grid = Grid::new(&[0.0, -4.0], &[3.2, 4.0], &[33, 3], &[]).unwrap();
    let on_z = |support: Support| match DisturbanceBounds::of(
        &*model(support).project(&[2], &[8, 9], &ranges).unwrap(),
        &z_grid,
    )
    .unwrap()
    {
        DisturbanceBounds::PerNode(b) => b,
        other => panic!("expected per-node bounds, got {other:?}"),
    };
    let (near, boxed) = (on_z(Support::Neighbourhood), on_z(Support::Box));
    let near_a_sample = |x: &[f64]| {
        (0..samples.len()).any(|i| {
            let s = samples.input(i);
            (0..2).map(|k| ((x[k] - s[k]) / gp.hyper.lengths[k]).powi(2)).sum::<f64>() <= 0.25
        })
    };
    let (mut learned, mut narrower) = (0, 0);
    for (k, &pz) in z_grid.axis_coordinates(0).iter().enumerate() {
        // The dense hull over px (every 5 mm): the learned band near a sample, else the prior.
        let (mut lo, mut hi, mut any) = (f64::INFINITY, f64::NEG_INFINITY, false);
        for px in (0..1201).map(|i| -3.0 + 0.005 * i as f64) {
            let (l, h) = if near_a_sample(&[px, pz]) {
                any = true;
                gp.predict(&[px, pz]).bounds(3.0)
            } else {
                (-0.3, 0.3)
            };
            lo = lo.min(l);
            hi = hi.max(h);
        }
        let n = k * 3;
        let (plo, phi) = (near.lo[n], near.hi[n]);
        assert!(
            plo <= lo + 1e-9 && phi >= hi - 1e-9,
            "pz {pz}: projected {:?} misses the dense hull {:?}",
            (plo, phi),
            (lo, hi)
        );
        assert!(
            plo > lo - 0.15 && phi < hi + 0.15,
            "pz {pz}: projected {:?} far looser than {:?}",
            (plo, phi),
            (lo, hi)
        );
        if !any {
            assert_eq!((plo, phi), (-0.3, 0.3), "pz {pz}: no sample near, the prior");
        }
        learned += any as usize;
        narrower += (boxed.hi[n] - boxed.lo[n] > phi - plo + 0.05) as usize;
    }
    assert!(learned > 20, "the path crosses most altitudes: {learned} of 33");
    assert!(narrower >= 12, "off the path the box's band is the GP's prior: narrower at {narrower} of 33");
}

/// `max_signal` bounds the fitted signal variance by a multiple of the samples' mean square
/// (zero prior mean); a bound that cannot hold a signal is refused.
#[test]
fn the_signal_variance_stays_under_its_cap() {
    let data = draw(60, 0.05, 3);
    let mean_square = data.y.iter().map(|y| y * y).sum::<f64>() / data.len() as f64;
    let free = GaussianProcess::fit(&data, Settings::default()).unwrap();
    let cap = 0.1;
    assert!(free.hyper.signal > 2.0 * cap * mean_square, "the cap must bind: {:?}", free.hyper);
    let capped = GaussianProcess::fit(&data, Settings { max_signal: cap, ..Settings::default() }).unwrap();
    assert!(capped.hyper.signal <= cap * mean_square * (1.0 + 1e-9), "{:?} vs {}", capped.hyper, cap * mean_square);
    let refused = GaussianProcess::fit(&data, Settings { max_signal: 0.0, ..Settings::default() }).unwrap_err();
    assert_eq!(refused.key, "max_signal");
}
