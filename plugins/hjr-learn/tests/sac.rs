//! Soft Actor-Critic: its losses on fixed batches against an independent forward pass in
//! plain f64 (written from the formulas, not from candle), its first Adam step against
//! finite-difference gradients of that oracle, target tracking, and its determinism.

use candle_core::{Device, Tensor};
use hjr_learn::controller::{Controller, Observation};
use hjr_learn::sac::{Batch, Sac, SacSpec, Transition, FEATURES, LOG_STD_MAX, LOG_STD_MIN};
use hjr_plugins as _;

type Layers = Vec<(Vec<Vec<f64>>, Vec<f64>)>;

fn mlp(layers: &Layers, x: &[f64]) -> Vec<f64> {
    let mut h = x.to_vec();
    for (k, (w, b)) in layers.iter().enumerate() {
        h = w.iter().zip(b).map(|(row, bias)| row.iter().zip(&h).map(|(a, b)| a * b).sum::<f64>() + bias).collect();
        if k + 1 < layers.len() {
            h.iter_mut().for_each(|v| *v = v.max(0.0));
        }
    }
    h
}

/// `(action, log π)` of the tanh-squashed Gaussian.
fn policy(actor: &Layers, obs: &[f64], eps: f64) -> (f64, f64) {
    let out = mlp(actor, obs);
    let log_std = 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * out[1].tanh() + 0.5 * (LOG_STD_MAX + LOG_STD_MIN);
    let a = (out[0] + log_std.exp() * eps).tanh();
    let log_prob = -0.5 * eps * eps - 0.5 * (2.0 * std::f64::consts::PI).ln() - log_std - (1.0 - a * a + 1e-6).ln();
    (a, log_prob)
}

fn q(critic: &Layers, obs: &[f64], a: f64) -> f64 {
    let mut input = obs.to_vec();
    input.push(a);
    mlp(critic, &input)[0]
}

struct Nets {
    actor: Layers,
    critics: [Layers; 2],
    targets: [Layers; 2],
    log_alpha: f64,
}

fn nets(sac: &Sac) -> Nets {
    Nets {
        actor: sac.actor.parameters().unwrap(),
        critics: [sac.critics[0].parameters().unwrap(), sac.critics[1].parameters().unwrap()],
        targets: [sac.targets[0].parameters().unwrap(), sac.targets[1].parameters().unwrap()],
        log_alpha: sac.log_alpha.as_tensor().to_vec1::<f64>().unwrap()[0],
    }
}

fn critic_loss(n: &Nets, rows: &[Transition], eps_next: &[f64], discount: f64) -> f64 {
    let alpha = n.log_alpha.exp();
    let (mut l1, mut l2) = (0.0, 0.0);
    for (r, &e) in rows.iter().zip(eps_next) {
        let (a_next, lp_next) = policy(&n.actor, &r.next, e);
        let soft = q(&n.targets[0], &r.next, a_next).min(q(&n.targets[1], &r.next, a_next)) - alpha * lp_next;
        let y = r.reward + discount * soft;
        l1 += (q(&n.critics[0], &r.obs, r.action) - y).powi(2);
        l2 += (q(&n.critics[1], &r.obs, r.action) - y).powi(2);
    }
    (l1 + l2) / rows.len() as f64
}

fn actor_loss(n: &Nets, rows: &[Transition], eps: &[f64]) -> f64 {
    let alpha = n.log_alpha.exp();
    let total: f64 = rows
        .iter()
        .zip(eps)
        .map(|(r, &e)| {
            let (a, lp) = policy(&n.actor, &r.obs, e);
            alpha * lp - q(&n.critics[0], &r.obs, a).min(q(&n.critics[1], &r.obs, a))
        })
        .sum();
    total / rows.len() as f64
}

fn temperature_loss(n: &Nets, rows: &[Transition], eps: &[f64], target_entropy: f64) -> f64 {
    let total: f64 =
        rows.iter().zip(eps).map(|(r, &e)| n.log_alpha * (policy(&n.actor, &r.obs, e).1 + target_entropy)).sum();
    -total / rows.len() as f64
}

fn rows() -> Vec<Transition> {
    let f = |k: f64| [0.3 * (k - 2.0), -0.2 * k + 0.1, 0.05 * k * k - 0.4, (0.7 * k).cos()];
    (0..6)
        .map(|k| {
            let k = k as f64;
            Transition { obs: f(k), action: (0.37 * k).sin(), reward: -0.1 * k - 0.05, next: f(k + 0.5) }
        })
        .collect()
}

fn column(v: &[f64]) -> Tensor {
    Tensor::from_vec(v.to_vec(), (v.len(), 1), &Device::Cpu).unwrap()
}

const EPS_NEXT: [f64; 6] = [0.3, -1.2, 0.8, 0.0, 2.1, -0.4];
const EPS: [f64; 6] = [-0.7, 0.5, 1.4, -2.0, 0.1, 0.9];

fn spec() -> SacSpec {
    SacSpec { initial_temperature: 0.3, discount: 0.9, ..SacSpec::default() }
}

#[test]
fn losses_on_a_fixed_batch_match_a_plain_forward_pass() {
    let sac = Sac::new(spec(), 4).unwrap();
    let batch = Batch::from_rows(&rows()).unwrap();
    let got = sac.losses(&batch, &column(&EPS_NEXT), &column(&EPS)).unwrap();
    let n = nets(&sac);
    let want_critic = critic_loss(&n, &rows(), &EPS_NEXT, 0.9);
    let want_actor = actor_loss(&n, &rows(), &EPS);
    let want_temperature = temperature_loss(&n, &rows(), &EPS, -1.0);
    for (name, got, want) in [
        ("critic", got.critic, want_critic),
        ("actor", got.actor, want_actor),
        ("temperature", got.temperature, want_temperature),
    ] {
        assert!((got - want).abs() <= 1e-12 * want.abs().max(1.0), "{name}: candle {got}, plain {want}");
    }
    // The oracle sees what it claims to: the temperature loss is −log α · mean(log π + H̄),
    // with log α = ln 0.3 as configured.
    assert!((n.log_alpha - 0.3f64.ln()).abs() < 1e-15);
}

/// Adam's first step is `−lr · g / (|g| + 1e-8)`: each parameter moves by the learning rate
/// against the sign of its gradient. The gradients come from central differences of the
/// plain oracle, so this checks candle's autograd and the optimizer wiring together.
#[test]
fn the_first_step_moves_each_weight_against_its_finite_difference_gradient() {
    let lr = 1e-3;
    let mut sac = Sac::new(SacSpec { learning_rate: lr, ..spec() }, 9).unwrap();
    let before = nets(&sac);
    let batch = Batch::from_rows(&rows()).unwrap();
    sac.update(&batch, &column(&EPS_NEXT), &column(&EPS)).unwrap();
    let after = nets(&sac);
    let h = 1e-6;
    let mut checked = 0;
    // Critics: gradient of the critic loss at the weights before the step.
    for c in 0..2 {
        for (l, (w, b)) in before.critics[c].iter().enumerate() {
            for (i, row) in w.iter().enumerate() {
                for j in 0..row.len() {
                    let mut plus = nets_clone(&before);
                    plus.critics[c][l].0[i][j] += h;
                    let mut minus = nets_clone(&before);
                    minus.critics[c][l].0[i][j] -= h;
                    let g = (critic_loss(&plus, &rows(), &EPS_NEXT, 0.9)
                        - critic_loss(&minus, &rows(), &EPS_NEXT, 0.9))
                        / (2.0 * h);
                    let moved = after.critics[c][l].0[i][j] - before.critics[c][l].0[i][j];
                    if g.abs() > 1e-5 {
                        assert!(
                            (moved + lr * g.signum()).abs() < 1e-6,
                            "critic {c} layer {l} w[{i}][{j}]: g {g}, moved {moved}"
                        );
                        checked += 1;
                    }
                }
            }
            for i in 0..b.len() {
                let mut plus = nets_clone(&before);
                plus.critics[c][l].1[i] += h;
                let mut minus = nets_clone(&before);
                minus.critics[c][l].1[i] -= h;
                let g = (critic_loss(&plus, &rows(), &EPS_NEXT, 0.9) - critic_loss(&minus, &rows(), &EPS_NEXT, 0.9))
                    / (2.0 * h);
                let moved = after.critics[c][l].1[i] - before.critics[c][l].1[i];
                if g.abs() > 1e-5 {
                    assert!(
                        (moved + lr * g.signum()).abs() < 1e-6,
                        "critic {c} layer {l} b[{i}]: g {g}, moved {moved}"
                    );
                    checked += 1;
                }
            }
        }
    }
    // Actor: its loss is taken against the critics as updated, at its own weights before.
    let mut actor_view = nets_clone(&before);
    actor_view.critics = [after.critics[0].clone(), after.critics[1].clone()];
    for (l, (w, _)) in before.actor.iter().enumerate() {
        for (i, row) in w.iter().enumerate() {
            for j in 0..row.len() {
                let mut plus = nets_clone(&actor_view);
                plus.actor[l].0[i][j] += h;
                let mut minus = nets_clone(&actor_view);
                minus.actor[l].0[i][j] -= h;
                let g = (actor_loss(&plus, &rows(), &EPS) - actor_loss(&minus, &rows(), &EPS)) / (2.0 * h);
                let moved = after.actor[l].0[i][j] - before.actor[l].0[i][j];
                if g.abs() > 1e-5 {
                    assert!(
                        (moved + lr * g.signum()).abs() < 1e-6,
                        "actor layer {l} w[{i}][{j}]: g {g}, moved {moved}"
                    );
                    checked += 1;
                }
            }
        }
    }
    // Temperature: d/d log α of −log α · mean(log π + H̄) is −mean(log π + H̄).
    let g: f64 = -rows().iter().zip(&EPS).map(|(r, &e)| policy(&before.actor, &r.obs, e).1 - 1.0).sum::<f64>()
        / rows().len() as f64;
    assert!((after.log_alpha - before.log_alpha + lr * g.signum()).abs() < 1e-9, "temperature: g {g}");
    assert!(checked > 1000, "only {checked} weights had a gradient to check");
}

fn nets_clone(n: &Nets) -> Nets {
    Nets { actor: n.actor.clone(), critics: n.critics.clone(), targets: n.targets.clone(), log_alpha: n.log_alpha }
}

#[test]
fn targets_track_the_critics_by_polyak_averaging() {
    let tau = 0.25;
    let mut sac = Sac::new(SacSpec { tau, ..spec() }, 2).unwrap();
    let before = nets(&sac);
    assert_eq!(before.targets, before.critics, "targets start as copies");
    let batch = Batch::from_rows(&rows()).unwrap();
    sac.update(&batch, &column(&EPS_NEXT), &column(&EPS)).unwrap();
    let after = nets(&sac);
    assert_ne!(after.critics, before.critics);
    for c in 0..2 {
        for (l, (w, b)) in after.targets[c].iter().enumerate() {
            for (i, row) in w.iter().enumerate() {
                for (j, &v) in row.iter().enumerate() {
                    let want = (1.0 - tau) * before.targets[c][l].0[i][j] + tau * after.critics[c][l].0[i][j];
                    assert!((v - want).abs() < 1e-15);
                }
            }
            for (i, &v) in b.iter().enumerate() {
                let want = (1.0 - tau) * before.targets[c][l].1[i] + tau * after.critics[c][l].1[i];
                assert!((v - want).abs() < 1e-15);
            }
        }
    }
}

#[test]
fn repeated_steps_on_a_batch_fit_its_rewards() {
    // Discount 0: the critics' targets are the rewards themselves; a fit must drive the
    // critic loss far down.
    let mut sac = Sac::new(SacSpec { discount: 0.0, ..spec() }, 5).unwrap();
    let batch = Batch::from_rows(&rows()).unwrap();
    let first = sac.update(&batch, &column(&EPS_NEXT), &column(&EPS)).unwrap().critic;
    let mut last = first;
    for _ in 0..300 {
        last = sac.update(&batch, &column(&EPS_NEXT), &column(&EPS)).unwrap().critic;
    }
    assert!(last < 1e-2 * first, "critic loss {first} -> {last}");
}

fn fly(seed: u64) -> Vec<f64> {
    let spec = SacSpec { warmup: 4, batch: 8, ..SacSpec::default() };
    let mut sac = Sac::new(spec, seed).unwrap();
    let mut z = 1.0;
    let mut thrusts = Vec::new();
    for k in 0..200 {
        let obs = Observation { z, vz: 0.0, reference: 1.5, reference_rate: 0.0 };
        let u = sac.act(&obs).unwrap();
        assert!((0.0..=1.0).contains(&u), "thrust {u} at step {k}");
        z += 0.01 * (u - 0.5);
        sac.learn(&obs, u, -(z - 1.5f64).powi(2), &Observation { z, vz: 0.0, reference: 1.5, reference_rate: 0.0 })
            .unwrap();
        thrusts.push(u);
    }
    assert!(sac.last_losses.critic.is_finite(), "training ran");
    assert_eq!(FEATURES, 4);
    thrusts
}

#[test]
fn a_seed_fixes_every_action() {
    assert_eq!(fly(1), fly(1));
    assert_ne!(fly(1), fly(2));
}

#[test]
fn a_bad_setting_names_its_key() {
    use hjr_learn::controller::ControllerSpec;
    for (toml, key) in [
        ("type = \"SAC\"\ndiscount = 1.0", "controller.discount"),
        ("type = \"SAC\"\nhold = 0", "controller.hold"),
        ("type = \"SAC\"\nbatch = 512\nbuffer = 100", "controller.batch"),
        ("type = \"SAC\"\nlearning_rate = -1e-3", "controller.learning_rate"),
    ] {
        let spec: Box<dyn ControllerSpec> = toml::from_str(toml).unwrap();
        let err = spec.build(0).err().expect("refused");
        assert_eq!(err.key, key, "{toml}");
    }
}

#[test]
fn defaults_in_code_equal_the_configs_defaults() {
    use hjr_learn::config::{Learning, Reward};
    use hjr_learn::reference::Reference;
    assert_eq!(toml::from_str::<SacSpec>("").unwrap(), SacSpec::default());
    assert_eq!(toml::from_str::<Learning>("").unwrap(), Learning::default());
    assert_eq!(toml::from_str::<Reward>("").unwrap(), Reward::default());
    assert_eq!(toml::from_str::<Reference>("").unwrap(), Reference::default());
}
