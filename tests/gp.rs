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
