//! Soft Actor-Critic (Haarnoja et al., 2018, with automatic entropy tuning) as a
//! performance controller of the vertical vehicle, on `candle` (CPU, f64).
//!
//! - **Actor**: an MLP from the features to a mean and a log-std; the action is
//!   `a = tanh(mean + std·ε)` in `(−1, 1)`, the thrust `u = (a + 1)/2` in `[0, 1]`;
//!   `log π(a) = Σ −ε²/2 − log std − log √(2π) − log(1 − a² + 10⁻⁶)`.
//! - **Twin critics** `Q₁, Q₂(s, a)` with target copies tracked by Polyak averaging
//!   (`θ' ← (1 − τ)θ' + τθ`).
//! - **Losses** on a batch `(s, a, r, s')`, with `a' ~ π(s')` and `ã ~ π(s)`:
//!   critic `Σᵢ mean (Qᵢ(s, a) − y)²`, `y = r + γ (min Q'(s', a') − α log π(a'))`;
//!   actor `mean (α log π(ã) − min Q(s, ã))`; temperature
//!   `−mean log α · (log π(ã) + H̄)` with the target entropy `H̄` (−1 per action dimension).
//! - **Decisions** every `hold` control steps: the action is held in between (the filter may
//!   still correct each step), and the transition stored is the mean applied action and the
//!   mean reward over the hold. At 100 Hz one control step barely changes the state, so a
//!   critic cannot tell actions apart; a hold of a few steps gives it a signal.
//! - **Replay**: a ring buffer; uniform random actions for the first `warmup` decisions, then
//!   `updates_per_decision` gradient steps (Adam) after each decision.
//!
//! Everything random (weights, exploration, batches) draws from the controller's seeded
//! generator, so a run is a function of its seed.

use crate::controller::{Controller, ControllerSpec, Observation};
use candle_core::{Device, Tensor, Var};
use candle_nn::{AdamW, Optimizer, ParamsAdamW};
use hjr::numerics::rng::SplitMix as Rng;
use serde::{Deserialize, Serialize};

type CResult<T> = candle_core::Result<T>;

/// The features the networks see, each of order one: the tracking error, the speed error,
/// the height above the middle of the flight range and the reference's speed.
pub const FEATURES: usize = 4;

pub fn features(obs: &Observation) -> [f64; FEATURES] {
    [obs.z - obs.reference, 0.5 * (obs.vz - obs.reference_rate), obs.z - 1.5, 0.5 * obs.reference_rate]
}

/// The policy's log-std is `tanh` of its output scaled into this range.
pub const LOG_STD_MIN: f64 = -5.0;
pub const LOG_STD_MAX: f64 = 1.0;

/// One layer's weights as plain numbers: `(weight rows (out × in), bias (out))`.
pub type Layer = (Vec<Vec<f64>>, Vec<f64>);

/// A multilayer perceptron with ReLU hidden layers and a linear output.
pub struct Mlp {
    /// `(weight (out × in), bias (out))` per layer.
    layers: Vec<(Var, Var)>,
}

impl Mlp {
    /// Weights and biases uniform in `±1/√fan_in` (PyTorch's default), from `rng`.
    pub fn new(sizes: &[usize], rng: &mut Rng) -> CResult<Mlp> {
        let mut layers = Vec::new();
        for pair in sizes.windows(2) {
            let (n_in, n_out) = (pair[0], pair[1]);
            let bound = 1.0 / (n_in as f64).sqrt();
            let mut draw = |n: usize| (0..n).map(|_| (2.0 * rng.uniform() - 1.0) * bound).collect::<Vec<f64>>();
            let w = Tensor::from_vec(draw(n_in * n_out), (n_out, n_in), &Device::Cpu)?;
            let b = Tensor::from_vec(draw(n_out), n_out, &Device::Cpu)?;
            layers.push((Var::from_tensor(&w)?, Var::from_tensor(&b)?));
        }
        Ok(Mlp { layers })
    }

    pub fn forward(&self, x: &Tensor) -> CResult<Tensor> {
        let mut h = x.clone();
        for (k, (w, b)) in self.layers.iter().enumerate() {
            h = h.matmul(&w.as_tensor().t()?)?.broadcast_add(b.as_tensor())?;
            if k + 1 < self.layers.len() {
                h = h.relu()?;
            }
        }
        Ok(h)
    }

    pub fn vars(&self) -> Vec<Var> {
        self.layers.iter().flat_map(|(w, b)| [w.clone(), b.clone()]).collect()
    }

    /// An independent copy (new storage).
    pub fn duplicate(&self) -> CResult<Mlp> {
        let copy = |v: &Var| Var::from_tensor(&v.as_tensor().copy()?);
        let layers = self.layers.iter().map(|(w, b)| Ok((copy(w)?, copy(b)?))).collect::<CResult<_>>()?;
        Ok(Mlp { layers })
    }

    /// `self ← (1 − tau)·self + tau·source`.
    pub fn track(&self, source: &Mlp, tau: f64) -> CResult<()> {
        for (mine, theirs) in self.vars().iter().zip(source.vars()) {
            let next = (mine.as_tensor().affine(1.0 - tau, 0.0)? + theirs.as_tensor().affine(tau, 0.0)?)?;
            mine.set(&next)?;
        }
        Ok(())
    }

    /// The weights as plain numbers: for independent checks.
    pub fn parameters(&self) -> CResult<Vec<Layer>> {
        self.layers.iter().map(|(w, b)| Ok((w.as_tensor().to_vec2()?, b.as_tensor().to_vec1()?))).collect()
    }
}

/// A batch of transitions, one row each.
pub struct Batch {
    pub obs: Tensor,
    pub action: Tensor,
    pub reward: Tensor,
    pub next: Tensor,
}

impl Batch {
    /// From rows `(features, action in (−1, 1), reward, next features)`.
    pub fn from_rows(rows: &[Transition]) -> CResult<Batch> {
        let n = rows.len();
        let flat = |f: &dyn Fn(&Transition) -> Vec<f64>| rows.iter().flat_map(f).collect::<Vec<f64>>();
        Ok(Batch {
            obs: Tensor::from_vec(flat(&|r| r.obs.to_vec()), (n, FEATURES), &Device::Cpu)?,
            action: Tensor::from_vec(flat(&|r| vec![r.action]), (n, 1), &Device::Cpu)?,
            reward: Tensor::from_vec(flat(&|r| vec![r.reward]), (n, 1), &Device::Cpu)?,
            next: Tensor::from_vec(flat(&|r| r.next.to_vec()), (n, FEATURES), &Device::Cpu)?,
        })
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition {
    pub obs: [f64; FEATURES],
    pub action: f64,
    pub reward: f64,
    pub next: [f64; FEATURES],
}

/// The three losses of one batch (values, before any step).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Losses {
    pub critic: f64,
    pub actor: f64,
    pub temperature: f64,
}

/// The `[controller]` table of `type = "SAC"`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SacSpec {
    /// Hidden layers and their width.
    #[serde(default = "three")]
    pub layers: usize,
    #[serde(default = "thirty_two")]
    pub hidden: usize,
    /// Adam's step, for all three optimizers.
    #[serde(default = "learning_rate")]
    pub learning_rate: f64,
    /// Per decision.
    #[serde(default = "discount")]
    pub discount: f64,
    /// Polyak rate of the target critics.
    #[serde(default = "tau")]
    pub tau: f64,
    #[serde(default = "batch")]
    pub batch: usize,
    #[serde(default = "buffer")]
    pub buffer: usize,
    /// Decisions with uniform random thrust before learning starts.
    #[serde(default = "warmup")]
    pub warmup: usize,
    /// Control steps an action is held.
    #[serde(default = "hold")]
    pub hold: usize,
    #[serde(default = "two")]
    pub updates_per_decision: usize,
    /// α at the start (tuned from then on).
    #[serde(default = "temperature")]
    pub initial_temperature: f64,
    /// `H̄` (default −1: one action dimension).
    #[serde(default = "target_entropy")]
    pub target_entropy: f64,
}

fn three() -> usize {
    3
}
fn thirty_two() -> usize {
    32
}
fn learning_rate() -> f64 {
    1e-3
}
fn discount() -> f64 {
    0.97
}
fn tau() -> f64 {
    0.01
}
fn batch() -> usize {
    128
}
fn buffer() -> usize {
    100_000
}
fn warmup() -> usize {
    200
}
fn hold() -> usize {
    5
}
fn two() -> usize {
    2
}
fn temperature() -> f64 {
    0.1
}
fn target_entropy() -> f64 {
    -1.0
}

impl Default for SacSpec {
    fn default() -> Self {
        SacSpec {
            layers: three(),
            hidden: thirty_two(),
            learning_rate: learning_rate(),
            discount: discount(),
            tau: tau(),
            batch: batch(),
            buffer: buffer(),
            warmup: warmup(),
            hold: hold(),
            updates_per_decision: two(),
            initial_temperature: temperature(),
            target_entropy: target_entropy(),
        }
    }
}

impl SacSpec {
    fn validate(&self) -> hjr::Result<()> {
        let bad = |key: &str, expected: &str| Err(hjr::Error::input(format!("controller.{key}"), expected.to_string()));
        if self.layers == 0 || self.hidden == 0 {
            return bad("layers", "expected at least one hidden layer of at least one unit");
        }
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0) {
            return bad("learning_rate", "expected a finite step > 0");
        }
        if !(0.0..1.0).contains(&self.discount) {
            return bad("discount", "expected a discount in [0, 1)");
        }
        if !(self.tau > 0.0 && self.tau <= 1.0) {
            return bad("tau", "expected a Polyak rate in (0, 1]");
        }
        if self.batch == 0 || self.buffer < self.batch {
            return bad("batch", "expected batch >= 1 and buffer >= batch");
        }
        if self.hold == 0 {
            return bad("hold", "expected at least 1 control step per decision");
        }
        if !(self.initial_temperature.is_finite() && self.initial_temperature > 0.0) {
            return bad("initial_temperature", "expected a finite temperature > 0");
        }
        if !self.target_entropy.is_finite() {
            return bad("target_entropy", "expected a finite number");
        }
        Ok(())
    }
}

#[typetag::serde(name = "SAC")]
impl ControllerSpec for SacSpec {
    fn build(&self, seed: u64) -> hjr::Result<Box<dyn Controller>> {
        self.validate()?;
        Ok(Box::new(Sac::new(self.clone(), seed).map_err(candle_error)?))
    }
}

fn candle_error(e: candle_core::Error) -> hjr::Error {
    hjr::Error::numerical(format!("SAC: {e}"))
}

/// A decision being held: where it was taken, what was proposed, what the hold has seen.
struct Held {
    obs: [f64; FEATURES],
    action: f64,
    steps: usize,
    applied: f64,
    reward: f64,
}

pub struct Sac {
    pub spec: SacSpec,
    pub actor: Mlp,
    pub critics: [Mlp; 2],
    pub targets: [Mlp; 2],
    pub log_alpha: Var,
    actor_opt: AdamW,
    critic_opt: AdamW,
    alpha_opt: AdamW,
    replay: Vec<Transition>,
    /// Next slot of the ring buffer once it is full.
    cursor: usize,
    rng: Rng,
    held: Option<Held>,
    decisions: usize,
    /// The last update's losses (NaN before the first).
    pub last_losses: Losses,
}

fn adam(vars: Vec<Var>, lr: f64) -> CResult<AdamW> {
    AdamW::new(vars, ParamsAdamW { lr, weight_decay: 0.0, ..ParamsAdamW::default() })
}

impl Sac {
    pub fn new(spec: SacSpec, seed: u64) -> CResult<Sac> {
        let mut rng = Rng::new(seed ^ 0x5AC0_5AC0);
        let sizes = |n_in: usize, n_out: usize| {
            let mut s = vec![n_in];
            s.extend(std::iter::repeat_n(spec.hidden, spec.layers));
            s.push(n_out);
            s
        };
        let (actor_sizes, critic_sizes) = (sizes(FEATURES, 2), sizes(FEATURES + 1, 1));
        let actor = Mlp::new(&actor_sizes, &mut rng)?;
        let critics = [Mlp::new(&critic_sizes, &mut rng)?, Mlp::new(&critic_sizes, &mut rng)?];
        let targets = [critics[0].duplicate()?, critics[1].duplicate()?];
        let log_alpha = Var::from_tensor(&Tensor::new(&[spec.initial_temperature.ln()], &Device::Cpu)?)?;
        let lr = spec.learning_rate;
        let actor_opt = adam(actor.vars(), lr)?;
        let critic_opt = adam(critics.iter().flat_map(Mlp::vars).collect(), lr)?;
        let alpha_opt = adam(vec![log_alpha.clone()], lr)?;
        let nan = f64::NAN;
        Ok(Sac {
            spec,
            actor,
            critics,
            targets,
            log_alpha,
            actor_opt,
            critic_opt,
            alpha_opt,
            replay: Vec::new(),
            cursor: 0,
            rng,
            held: None,
            decisions: 0,
            last_losses: Losses { critic: nan, actor: nan, temperature: nan },
        })
    }

    pub fn temperature(&self) -> CResult<f64> {
        self.log_alpha.as_tensor().exp()?.to_vec1::<f64>().map(|v| v[0])
    }

    /// Actions `tanh(mean + std·ε)` and their log-densities, both `(n, 1)`.
    pub fn policy(&self, obs: &Tensor, eps: &Tensor) -> CResult<(Tensor, Tensor)> {
        let out = self.actor.forward(obs)?;
        let mean = out.narrow(1, 0, 1)?;
        let log_std = out
            .narrow(1, 1, 1)?
            .tanh()?
            .affine(0.5 * (LOG_STD_MAX - LOG_STD_MIN), 0.5 * (LOG_STD_MAX + LOG_STD_MIN))?;
        let action = (mean + log_std.exp()?.mul(eps)?)?.tanh()?;
        let gaussian = (eps.sqr()?.affine(-0.5, -0.5 * (2.0 * std::f64::consts::PI).ln())? - &log_std)?;
        let squash = action.sqr()?.affine(-1.0, 1.0 + 1e-6)?.log()?;
        Ok((action, (gaussian - squash)?))
    }

    fn q(nets: &[Mlp; 2], obs: &Tensor, action: &Tensor) -> CResult<(Tensor, Tensor)> {
        let input = Tensor::cat(&[obs, action], 1)?;
        Ok((nets[0].forward(&input)?, nets[1].forward(&input)?))
    }

    fn critic_loss(&self, batch: &Batch, eps_next: &Tensor) -> CResult<Tensor> {
        let alpha = self.log_alpha.as_tensor().exp()?.detach();
        let (next_action, next_log_prob) = self.policy(&batch.next, eps_next)?;
        let (t1, t2) = Self::q(&self.targets, &batch.next, &next_action)?;
        let soft = (t1.minimum(&t2)? - next_log_prob.broadcast_mul(&alpha)?)?;
        let y = (&batch.reward + soft.affine(self.spec.discount, 0.0)?)?.detach();
        let (q1, q2) = Self::q(&self.critics, &batch.obs, &batch.action)?;
        q1.sub(&y)?.sqr()?.mean_all()? + q2.sub(&y)?.sqr()?.mean_all()?
    }

    /// The actor's loss and the log-densities it saw.
    fn actor_loss(&self, batch: &Batch, eps: &Tensor) -> CResult<(Tensor, Tensor)> {
        let alpha = self.log_alpha.as_tensor().exp()?.detach();
        let (action, log_prob) = self.policy(&batch.obs, eps)?;
        let (q1, q2) = Self::q(&self.critics, &batch.obs, &action)?;
        let loss = (log_prob.broadcast_mul(&alpha)? - q1.minimum(&q2)?)?.mean_all()?;
        Ok((loss, log_prob))
    }

    fn temperature_loss(&self, log_prob: &Tensor) -> CResult<Tensor> {
        let gap = log_prob.affine(1.0, self.spec.target_entropy)?.detach();
        gap.broadcast_mul(self.log_alpha.as_tensor())?.mean_all()?.neg()
    }

    /// The three losses of `batch` with the given noise, without changing anything.
    pub fn losses(&self, batch: &Batch, eps_next: &Tensor, eps: &Tensor) -> CResult<Losses> {
        let critic = self.critic_loss(batch, eps_next)?.to_scalar::<f64>()?;
        let (actor, log_prob) = self.actor_loss(batch, eps)?;
        let temperature = self.temperature_loss(&log_prob)?.to_scalar::<f64>()?;
        Ok(Losses { critic, actor: actor.to_scalar::<f64>()?, temperature })
    }

    /// One gradient step of each loss in turn (critics, then the actor against the updated
    /// critics, then the temperature), then the targets track the critics. Returns the
    /// losses as they were before their steps.
    pub fn update(&mut self, batch: &Batch, eps_next: &Tensor, eps: &Tensor) -> CResult<Losses> {
        let critic = self.critic_loss(batch, eps_next)?;
        self.critic_opt.backward_step(&critic)?;
        let (actor, log_prob) = self.actor_loss(batch, eps)?;
        self.actor_opt.backward_step(&actor)?;
        let temperature = self.temperature_loss(&log_prob)?;
        self.alpha_opt.backward_step(&temperature)?;
        for (target, critic) in self.targets.iter().zip(&self.critics) {
            target.track(critic, self.spec.tau)?;
        }
        let losses = Losses {
            critic: critic.to_scalar::<f64>()?,
            actor: actor.to_scalar::<f64>()?,
            temperature: temperature.to_scalar::<f64>()?,
        };
        self.last_losses = losses;
        Ok(losses)
    }

    fn normals(&mut self, n: usize) -> CResult<Tensor> {
        let v: Vec<f64> = (0..n).map(|_| self.rng.normal()).collect();
        Tensor::from_vec(v, (n, 1), &Device::Cpu)
    }

    fn remember(&mut self, t: Transition) {
        if self.replay.len() < self.spec.buffer {
            self.replay.push(t);
        } else {
            self.replay[self.cursor] = t;
            self.cursor = (self.cursor + 1) % self.spec.buffer;
        }
    }

    fn train(&mut self) -> CResult<()> {
        if self.decisions < self.spec.warmup || self.replay.len() < self.spec.batch {
            return Ok(());
        }
        for _ in 0..self.spec.updates_per_decision {
            let rows: Vec<Transition> =
                (0..self.spec.batch).map(|_| self.replay[self.rng.below(self.replay.len())]).collect();
            let batch = Batch::from_rows(&rows)?;
            let (eps_next, eps) = (self.normals(rows.len())?, self.normals(rows.len())?);
            self.update(&batch, &eps_next, &eps)?;
        }
        Ok(())
    }

    fn decide(&mut self, obs: &[f64; FEATURES]) -> CResult<f64> {
        if self.decisions < self.spec.warmup {
            return Ok(2.0 * self.rng.uniform() - 1.0);
        }
        let x = Tensor::from_vec(obs.to_vec(), (1, FEATURES), &Device::Cpu)?;
        let eps = self.normals(1)?;
        let (action, _) = self.policy(&x, &eps)?;
        Ok(action.flatten_all()?.to_vec1::<f64>()?[0])
    }
}

impl Controller for Sac {
    fn act(&mut self, obs: &Observation) -> hjr::Result<f64> {
        let action = match &self.held {
            Some(held) => held.action,
            None => {
                let f = features(obs);
                let action = self.decide(&f).map_err(candle_error)?;
                if !action.is_finite() {
                    return Err(hjr::Error::numerical("SAC: the policy's output is not finite (diverged training)"));
                }
                self.held = Some(Held { obs: f, action, steps: 0, applied: 0.0, reward: 0.0 });
                action
            }
        };
        Ok(0.5 * (action + 1.0))
    }

    fn learn(&mut self, _obs: &Observation, applied: f64, reward: f64, next: &Observation) -> hjr::Result<()> {
        let Some(mut held) = self.held.take() else { return Ok(()) };
        held.steps += 1;
        held.applied += applied;
        held.reward += reward;
        if held.steps < self.spec.hold {
            self.held = Some(held);
            return Ok(());
        }
        let n = held.steps as f64;
        let action = (2.0 * held.applied / n - 1.0).clamp(-1.0, 1.0);
        self.remember(Transition { obs: held.obs, action, reward: held.reward / n, next: features(next) });
        self.decisions += 1;
        self.train().map_err(candle_error)
    }
}
