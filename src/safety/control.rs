//! The optimal safety control `u*(x)` from the interpolated value gradient, the worst-case
//! disturbance, and RK4 rollouts under a disturbance policy.

use crate::error::{Error, Result};
use crate::model::dynamics::AffineTerms;
use crate::model::sets::{conic_support, SetShape};
use crate::numerics::grid::Grid;
use crate::numerics::hamiltonian::{optimal_inputs, Goal, Players};
use crate::numerics::rng::SplitMix;
use crate::solve::system::System;

/// How the disturbance behaves in a rollout.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DisturbancePolicy {
    /// The Hamiltonian's optimal disturbance from the value gradient (`argmax_d ∇V·H(x)d`
    /// in viability mode).
    WorstCase,
    Zero,
    /// Uniform within a box bound (balls: rejection; polytopes: random convex weights),
    /// redrawn every control period, from a seeded generator.
    Random {
        seed: u64,
    },
    /// Gaussian within the bound: centred, with a standard deviation of a third of each
    /// half-width (a ball: of the radius), truncated to the bound by rejection (polytopes:
    /// as `Random`); redrawn every control period.
    Gaussian {
        seed: u64,
    },
}

impl DisturbancePolicy {
    /// The policy a user names (`worst`, `random`, `gaussian`, `zero`); `key` names the option
    /// in the refusal.
    pub fn named(name: &str, seed: u64, key: &str) -> Result<Self> {
        Ok(match name {
            "worst" => DisturbancePolicy::WorstCase,
            "random" => DisturbancePolicy::Random { seed },
            "gaussian" => DisturbancePolicy::Gaussian { seed },
            "zero" => DisturbancePolicy::Zero,
            other => return Err(Error::input(key, format!("expected worst, random, gaussian or zero, got `{other}`"))),
        })
    }

    /// The same policy with its random stream (if any) reseeded.
    pub fn reseeded(self, seed: u64) -> Self {
        match self {
            DisturbancePolicy::Random { .. } => DisturbancePolicy::Random { seed },
            DisturbancePolicy::Gaussian { .. } => DisturbancePolicy::Gaussian { seed },
            p => p,
        }
    }

    /// The disturbance this policy applies, given the worst case and the bound there.
    pub(crate) fn pick(self, worst: Vec<f64>, bound: impl FnOnce() -> SetShape, rng: &mut SplitMix) -> Vec<f64> {
        match self {
            DisturbancePolicy::WorstCase => worst,
            DisturbancePolicy::Zero => vec![0.0; worst.len()],
            DisturbancePolicy::Random { .. } => rng.sample(&bound()),
            DisturbancePolicy::Gaussian { .. } => rng.gaussian(&bound()),
        }
    }

    pub(crate) fn seed(self) -> u64 {
        match self {
            DisturbancePolicy::Random { seed } | DisturbancePolicy::Gaussian { seed } => seed,
            _ => 0,
        }
    }
}

/// A value function with the model and sets that make it a controller.
pub struct SafetyController<'a> {
    pub system: &'a System,
    pub grid: &'a Grid,
    pub values: &'a [f64],
    pub disturbance: &'a crate::numerics::field::DisturbanceBounds,
    pub players: Players,
    /// The problem's mode, and whether it changes with time (a safety filter needs a
    /// time-invariant viability value).
    pub mode: crate::solve::problem::Mode,
    pub time_varying: bool,
    /// `V` at chosen times (`solve.save_times`): a rollout at time `s` then follows the value
    /// for the time left, interpolated linearly between the saved times, instead of `values`.
    pub schedule: Option<Schedule<'a>>,
}

/// Value functions at increasing times `t` (seconds from the instant the set refers to).
#[derive(Debug, Clone)]
pub struct Schedule<'a> {
    pub times: &'a [f64],
    pub frames: Vec<&'a [f64]>,
}

impl Schedule<'_> {
    /// The frames around time `s` and the weight of the later one (held at the ends).
    fn bracket(&self, s: f64) -> (usize, usize, f64) {
        let last = self.times.len() - 1;
        if s <= self.times[0] {
            return (0, 0, 0.0);
        }
        if s >= self.times[last] {
            return (last, last, 0.0);
        }
        let j = self.times.partition_point(|&t| t <= s);
        let (a, b) = (self.times[j - 1], self.times[j]);
        (j - 1, j, (s - a) / (b - a))
    }
}

impl<'a> SafetyController<'a> {
    /// The controller of a solved problem: its model, grid, disturbance bound and players.
    pub fn new(system: &'a System, problem: &'a crate::solve::problem::Problem, values: &'a [f64]) -> Self {
        SafetyController {
            system,
            grid: &problem.grid,
            values,
            disturbance: &problem.disturbance,
            players: problem.mode.players(),
            mode: problem.mode,
            time_varying: problem.time_varying.is_some(),
            schedule: None,
        }
    }

    /// The controller of a solved problem following `schedule` through a rollout, if given.
    pub fn following(
        system: &'a System,
        problem: &'a crate::solve::problem::Problem,
        values: &'a [f64],
        schedule: Option<Schedule<'a>>,
    ) -> Result<Self> {
        let controller = SafetyController::new(system, problem, values);
        match schedule {
            Some(s) => controller.with_schedule(s.times, s.frames),
            None => Ok(controller),
        }
    }

    /// This controller following `frames` (`V` at `times`, increasing) through a rollout.
    pub fn with_schedule(mut self, times: &'a [f64], frames: Vec<&'a [f64]>) -> Result<Self> {
        if times.is_empty() || times.len() != frames.len() || (1..times.len()).any(|i| times[i] <= times[i - 1]) {
            return Err(Error::input("save_times", "expected increasing times, one value function each"));
        }
        if let Some(f) = frames.iter().find(|f| f.len() != self.grid.len()) {
            return Err(Error::input(
                "save_times",
                format!("expected {} values per time, got {}", self.grid.len(), f.len()),
            ));
        }
        self.schedule = Some(Schedule { times, frames });
        Ok(self)
    }

    /// The control-affine terms at `x` and the value gradient `∇V(x)` there (interpolated).
    pub fn terms(&self, x: &[f64]) -> Result<(AffineTerms, Vec<f64>)> {
        self.terms_at(x, None)
    }

    /// [`terms`](Self::terms) with the gradient of the value at time `s` when the controller
    /// has a [`Schedule`] (`None`, or no schedule: `values`).
    fn terms_at(&self, x: &[f64], s: Option<f64>) -> Result<(AffineTerms, Vec<f64>)> {
        let dims = self.system.dims();
        if x.len() != dims.state {
            return Err(Error::input("state", format!("expected {} components, got {}", dims.state, x.len())));
        }
        let mut t = AffineTerms::new(dims);
        // A model that reads the time gives its terms at the rollout's time.
        if !self.system.affine_at(s.unwrap_or(0.0), x, &mut t) {
            return Err(Error::input("dynamics", "optimal inputs need the control-affine form"));
        }
        let mut p = vec![0.0; dims.state];
        match (&self.schedule, s) {
            (Some(schedule), Some(s)) => {
                let (a, b, w) = schedule.bracket(s);
                self.grid.gradient_at(schedule.frames[a], x, &mut p);
                if w > 0.0 {
                    let mut q = vec![0.0; dims.state];
                    self.grid.gradient_at(schedule.frames[b], x, &mut q);
                    p.iter_mut().zip(&q).for_each(|(p, q)| *p += w * (q - *p));
                }
            }
            _ => self.grid.gradient_at(self.values, x, &mut p),
        }
        Ok((t, p))
    }

    /// How fast `V` can change at `x` along any input pair: `max |∇V(x)·f(x, u, d)|` over the
    /// control set and the bound at `x` (support functions of `Gᵀ∇V` and `Hᵀ∇V`). Times a
    /// control period, it is how far one held step can move `V`: a switch margin below it
    /// can let the state cross the level between two checks.
    pub fn value_rate_bound(&self, x: &[f64]) -> Result<f64> {
        let (t, p) = self.terms(x)?;
        let dims = t.dims;
        let drift: f64 = (0..dims.state).map(|i| t.f0[i] * p[i]).sum();
        let gp: Vec<f64> = (0..dims.control).map(|j| (0..dims.state).map(|i| t.g[i][j] * p[i]).sum()).collect();
        let hp: Vec<f64> = (0..dims.disturbance).map(|j| (0..dims.state).map(|i| t.h[i][j] * p[i]).sum()).collect();
        let neg = |v: &[f64]| v.iter().map(|c| -c).collect::<Vec<f64>>();
        let (control, bound) = (self.system.control(), self.disturbance.at_point(self.grid, x));
        let up = drift + control.support_value(&gp) + bound.support_value(&hp);
        let down = -drift + control.support_value(&neg(&gp)) + bound.support_value(&neg(&hp));
        Ok(up.max(down).max(0.0))
    }

    /// `V(x)` by multilinear interpolation.
    pub fn value(&self, x: &[f64]) -> f64 {
        self.grid.interpolate(self.values, x)
    }

    /// The optimal control and disturbance at `x` (closed form).
    pub fn optimal_inputs(&self, x: &[f64]) -> Result<(Vec<f64>, Vec<f64>)> {
        self.optimal_inputs_at(x, None)
    }

    /// The same at time `s` of a rollout, from the value for the time left when the controller
    /// has a [`Schedule`].
    pub fn optimal_inputs_at(&self, x: &[f64], s: Option<f64>) -> Result<(Vec<f64>, Vec<f64>)> {
        let (t, p) = self.terms_at(x, s)?;
        let dims = t.dims;
        let (mut u, mut d) = (vec![0.0; dims.control], vec![0.0; dims.disturbance]);
        let bound = self.disturbance.at_point(self.grid, x);
        optimal_inputs(&t, &p, self.system.control(), &bound, self.players, &mut u, &mut d);
        Ok((u, d))
    }

    /// The optimal control at `x` by Clarabel on the control set's conic form: the general
    /// path for sets without a closed form, and an oracle for the closed form.
    pub fn optimal_control_by_conic_program(&self, x: &[f64]) -> Result<Vec<f64>> {
        let (t, p) = self.terms(x)?;
        let m = t.dims.control;
        let mut c: Vec<f64> = (0..m).map(|j| (0..t.dims.state).map(|i| t.g[i][j] * p[i]).sum()).collect();
        if self.players.control == Goal::Minimize {
            c.iter_mut().for_each(|v| *v = -*v);
        }
        Ok(conic_support(self.system.control_conic(), &c)?.1)
    }

    /// Rolls out `x' = f(t, x, u*(x), d)` with RK4 for `duration` seconds; the control (and a
    /// random disturbance) is held for each `control_period`, integrated in `substeps`
    /// RK4 steps. Returns the visited states, one per control period, starting at `x0`.
    pub fn rollout(
        &self,
        x0: &[f64],
        duration: f64,
        control_period: f64,
        substeps: usize,
        policy: DisturbancePolicy,
    ) -> Result<Vec<Vec<f64>>> {
        let mut rng = SplitMix(policy.seed());
        let mut choose = |s: f64, x: &[f64]| -> Result<(Vec<f64>, Vec<f64>)> {
            let (u, worst) = self.optimal_inputs_at(x, Some(s))?;
            let d = policy.pick(worst, || self.disturbance.at_point(self.grid, x), &mut rng);
            Ok((u, d))
        };
        rollout_with(self.system, x0, duration, control_period, substeps, &mut choose)
    }
}

/// Chooses the inputs `(u, d)` held from time `t` at state `x`.
pub type InputChoice<'a> = dyn FnMut(f64, &[f64]) -> Result<(Vec<f64>, Vec<f64>)> + 'a;
/// A rate `x' = rate(t, x)` written into its last argument.
pub(crate) type TimedRate<'a> = dyn FnMut(f64, &[f64], &mut [f64]) + 'a;

/// Rolls out `x' = f(t, x, u, d)` with RK4 from `t = 0` for `duration` seconds, the inputs
/// `choose(t, x)` held for each `control_period` and integrated in `substeps` RK4 steps.
/// Returns the visited states, one per control period, starting at `x0`.
pub fn rollout_with(
    system: &System,
    x0: &[f64],
    duration: f64,
    control_period: f64,
    substeps: usize,
    choose: &mut InputChoice,
) -> Result<Vec<Vec<f64>>> {
    if !(control_period > 0.0 && duration >= 0.0 && substeps > 0) {
        return Err(Error::input("rollout", "expected control_period > 0, duration >= 0 and substeps > 0"));
    }
    let n = x0.len();
    let mut x = x0.to_vec();
    let mut path = vec![x.clone()];
    let periods = (duration / control_period).round() as usize;
    let h = control_period / substeps as f64;
    let mut scratch = Rk4::new(n);
    for k in 0..periods {
        let s = k as f64 * control_period;
        let (u, d) = choose(s, &x)?;
        for j in 0..substeps {
            let mut affine = true;
            let mut rate = |t: f64, y: &[f64], out: &mut [f64]| affine &= system.rate_at(t, y, &u, &d, out);
            scratch.step(&mut rate, s + j as f64 * h, &mut x, h);
            if !affine {
                return Err(Error::input("dynamics", "a model that reads the time needs the control-affine form"));
            }
        }
        path.push(x.clone());
    }
    Ok(path)
}

/// Classic fourth-order Runge–Kutta with its stage buffers.
pub(crate) struct Rk4 {
    k: [Vec<f64>; 4],
    tmp: Vec<f64>,
}

impl Rk4 {
    pub(crate) fn new(n: usize) -> Self {
        Rk4 { k: std::array::from_fn(|_| vec![0.0; n]), tmp: vec![0.0; n] }
    }

    /// Advances `x` by `h` from time `t` under `x' = rate(t, x)`.
    pub(crate) fn step(&mut self, rate: &mut TimedRate, t: f64, x: &mut [f64], h: f64) {
        let n = x.len();
        let [k1, k2, k3, k4] = &mut self.k;
        rate(t, x, k1);
        (0..n).for_each(|i| self.tmp[i] = x[i] + 0.5 * h * k1[i]);
        rate(t + 0.5 * h, &self.tmp, k2);
        (0..n).for_each(|i| self.tmp[i] = x[i] + 0.5 * h * k2[i]);
        rate(t + 0.5 * h, &self.tmp, k3);
        (0..n).for_each(|i| self.tmp[i] = x[i] + h * k3[i]);
        rate(t + h, &self.tmp, k4);
        (0..n).for_each(|i| x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
    }
}

impl SplitMix {
    /// A centred Gaussian draw with std a third of the half-widths, truncated to `set`.
    pub(crate) fn gaussian(&mut self, set: &SetShape) -> Vec<f64> {
        match set {
            SetShape::Box { lo, hi } => lo
                .iter()
                .zip(hi)
                .map(|(&l, &h)| loop {
                    let v = 0.5 * (l + h) + (h - l) / 6.0 * self.normal();
                    if (l..=h).contains(&v) {
                        break v;
                    }
                })
                .collect(),
            SetShape::Ball { center, radius } => loop {
                let v: Vec<f64> = center.iter().map(|c| c + radius / 3.0 * self.normal()).collect();
                if v.iter().zip(center).map(|(a, c)| (a - c) * (a - c)).sum::<f64>() <= radius * radius {
                    break v;
                }
            },
            SetShape::Polytope { .. } => self.sample(set),
        }
    }

    pub(crate) fn sample(&mut self, set: &SetShape) -> Vec<f64> {
        match set {
            SetShape::Box { lo, hi } => lo.iter().zip(hi).map(|(l, h)| l + (h - l) * self.uniform()).collect(),
            SetShape::Ball { center, radius } => loop {
                let v: Vec<f64> = center.iter().map(|_| 2.0 * self.uniform() - 1.0).collect();
                if v.iter().map(|a| a * a).sum::<f64>() <= 1.0 {
                    break center.iter().zip(&v).map(|(c, a)| c + radius * a).collect();
                }
            },
            SetShape::Polytope { dim, vertices } => {
                let w: Vec<f64> = (0..vertices.len() / dim).map(|_| -self.uniform().max(1e-300).ln()).collect();
                let total: f64 = w.iter().sum();
                (0..*dim)
                    .map(|j| w.iter().enumerate().map(|(i, wi)| wi / total * vertices[i * dim + j]).sum())
                    .collect()
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaussian_draws_are_centred_truncated_and_a_third_of_the_half_width_wide() {
        let mut rng = SplitMix(9);
        let set = SetShape::Box { lo: vec![-0.3, 1.0], hi: vec![0.3, 2.0] };
        let draws: Vec<Vec<f64>> = (0..20000).map(|_| rng.gaussian(&set)).collect();
        for (j, (lo, hi, centre, sd)) in [(-0.3, 0.3, 0.0, 0.1), (1.0, 2.0, 1.5, 1.0 / 6.0)].into_iter().enumerate() {
            let v: Vec<f64> = draws.iter().map(|d| d[j]).collect();
            assert!(v.iter().all(|x| (lo..=hi).contains(x)));
            let mean = v.iter().sum::<f64>() / v.len() as f64;
            let std = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64).sqrt();
            // Truncation at ±3σ narrows the std by about 1.4 %.
            assert!((mean - centre).abs() < 0.01 * sd * 3.0 && (std / sd - 0.986).abs() < 0.02, "{mean} {std}");
        }
    }
}
