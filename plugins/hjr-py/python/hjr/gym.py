"""gymnasium integration: a wrapper that passes every action through an hjr safety filter,
and the vertical quadrotor of the safe-learning demo as an environment.

    import gymnasium as gym, hjr, hjr.gym
    sol = hjr.solve("examples/configs/quad2d.toml")
    env = hjr.gym.SafetyFilterWrapper(gym.make("hjr/VerticalQuad-v0"), hjr.SafetyFilter(sol, margin=0.1))
"""

from __future__ import annotations

from typing import Any, Callable, Optional

import gymnasium
import numpy as np
from gymnasium import spaces

from . import SafetyFilter

__all__ = ["SafetyFilterWrapper", "VerticalQuadEnv"]


class SafetyFilterWrapper(gymnasium.Wrapper):
    """Filters every action of `env` with `safety` (an `hjr.SafetyFilter`).

    `state_fn(observation)` gives the filter's state (default: the observation's first
    `safety.state_dim` entries); `action_fn(action)` the filter's input (default: the action
    itself) and `inverse_action_fn(u)` maps the filtered input back to the environment's action
    (default: itself). `info` gains `"hjr_overridden"` (whether the filter replaced the action)
    and `"hjr_value"` (V at the state before the step). `level` (<= 0) contracts the kept set
    to {V <= level}.
    """

    def __init__(self, env: gymnasium.Env, safety: SafetyFilter,
                 state_fn: Optional[Callable[[Any], np.ndarray]] = None,
                 action_fn: Optional[Callable[[Any], np.ndarray]] = None,
                 inverse_action_fn: Optional[Callable[[np.ndarray], Any]] = None, level: float = 0.0):
        super().__init__(env)
        self.safety = safety
        d = safety.state_dim
        self.state_fn = state_fn or (lambda obs: np.asarray(obs, dtype=np.float64)[:d])
        self.action_fn = action_fn or (lambda a: np.atleast_1d(np.asarray(a, dtype=np.float64)))
        self.inverse_action_fn = inverse_action_fn or (lambda u: u.astype(np.float32))
        self.level = float(level)
        self._obs = None

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._obs = obs
        return obs, info

    def step(self, action):
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        x = self.state_fn(self._obs)
        u, overridden, value = self.safety.filter(x, self.action_fn(action), level=self.level)
        obs, reward, terminated, truncated, info = self.env.step(self.inverse_action_fn(np.asarray(u)))
        self._obs = obs
        info = dict(info)
        info["hjr_overridden"] = bool(overridden)
        info["hjr_value"] = float(value)
        return obs, reward, terminated, truncated, info


class VerticalQuadEnv(gymnasium.Env):
    """The vertical quadrotor of hjr's safe-learning demo (`QuadVertical2D`):
    z' = vz, vz' = k_t u + g + k_0 + d, u in [0, 1], at 100 Hz (RK4, two substeps).

    The constraint is z in [floor, ceiling] = [0.35, 2.8] m; leaving it ends the episode with
    `info["violation"] = True` and a reward of -100. The reward is minus the squared distance to
    a reference altitude that cycles between `low` and `high` (a smoothed square wave of
    `period` seconds, as the demo flies). The wind `d` is the demo's: Gaussian noise of std
    `noise` (0.1 m/s²), clipped to `wind_bound` (±0.3, the bound `examples/configs/quad2d.toml`
    was solved for, so its safe set holds); `fan=True` adds the demo's ground fan (mean
    `3·exp(−(z − 0.35)/0.4)` up) from `shift_time` on, which exceeds that bound.
    Observations: `[z, vz, z_ref]`.
    """

    metadata = {"render_modes": []}

    def __init__(self, max_steps: int = 1000, noise: float = 0.1, wind_bound: float = 0.3, fan: bool = False,
                 shift_time: float = 0.0, low: float = 0.35, high: float = 2.3, period: float = 8.0):
        self.k_t, self.k_0, self.g = 7.47, 6.11, -9.8
        self.floor, self.ceiling = 0.35, 2.8
        self.dt, self.substeps = 0.01, 2
        self.max_steps, self.noise, self.wind_bound = int(max_steps), float(noise), float(wind_bound)
        self.fan, self.shift_time = bool(fan), float(shift_time)
        self.low, self.high, self.period = float(low), float(high), float(period)
        self.action_space = spaces.Box(0.0, 1.0, shape=(1,), dtype=np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(3,), dtype=np.float64)
        self.state = np.array([1.5, 0.0])
        self.t, self.steps = 0.0, 0

    def reference(self, t: float) -> float:
        phase = (t % self.period) / self.period
        up = 0.5 * (1.0 - np.cos(2.0 * np.pi * phase))
        return self.low + (self.high - self.low) * up

    def _obs(self) -> np.ndarray:
        return np.array([self.state[0], self.state[1], self.reference(self.t)])

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        super().reset(seed=seed)
        z = self.np_random.uniform(1.0, 2.0)
        vz = self.np_random.uniform(-0.3, 0.3)
        self.state = np.array([z, vz])
        self.t, self.steps = 0.0, 0
        return self._obs(), {}

    def wind(self) -> float:
        d = self.noise * self.np_random.normal()
        if self.fan and self.t >= self.shift_time:
            mean = 3.0 * np.exp(-max(self.state[0] - 0.35, 0.0) / 0.4)
            return mean + (self.noise + 0.2 * mean) * self.np_random.normal()
        return float(np.clip(d, -self.wind_bound, self.wind_bound))

    def _rate(self, x: np.ndarray, u: float, d: float) -> np.ndarray:
        return np.array([x[1], self.k_t * u + self.g + self.k_0 + d])

    def step(self, action):
        u = float(np.clip(np.asarray(action, dtype=np.float64).reshape(-1)[0], 0.0, 1.0))
        d = self.wind()
        h = self.dt / self.substeps
        x = self.state
        for _ in range(self.substeps):
            k1 = self._rate(x, u, d)
            k2 = self._rate(x + 0.5 * h * k1, u, d)
            k3 = self._rate(x + 0.5 * h * k2, u, d)
            k4 = self._rate(x + h * k3, u, d)
            x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        self.state = x
        self.t += self.dt
        self.steps += 1
        violation = not (self.floor <= x[0] <= self.ceiling)
        reward = -100.0 if violation else -float((x[0] - self.reference(self.t)) ** 2)
        truncated = self.steps >= self.max_steps
        return self._obs(), reward, violation, truncated, {"violation": violation, "wind": d}


gymnasium.register(id="hjr/VerticalQuad-v0", entry_point="hjr.gym:VerticalQuadEnv")
