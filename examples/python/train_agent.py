"""Train an agent to track a reference altitude on the vertical quadrotor, every action passed
through hjr's safety filter, and plot what happened.

    python examples/python/train_agent.py                     # cross-entropy search (numpy only)
    python examples/python/train_agent.py --agent sac         # Stable-Baselines3 SAC, if installed
    python examples/python/train_agent.py --plot out/agent.png    # needs matplotlib

Run from the repository root (the safe set is `examples/configs/quad2d.toml`, solved for the
environment's wind bound). It prints the training's violation count, which must be 0, and
how often the filter overrode the agent.
"""

import argparse
import sys

import gymnasium as gym
import numpy as np

import hjr
import hjr.gym


def make_env(safety: hjr.SafetyFilter, steps: int) -> gym.Env:
    return hjr.gym.SafetyFilterWrapper(gym.make("hjr/VerticalQuad-v0", max_steps=steps), safety)


def linear_action(theta: np.ndarray, obs: np.ndarray) -> np.ndarray:
    z, vz, ref = obs
    return np.clip([theta[0] + theta[1] * (ref - z) - theta[2] * vz], 0.0, 1.0).astype(np.float32)


def episode(env: gym.Env, act, seed: int, log=None):
    obs, _ = env.reset(seed=seed)
    total, violations, overrides = 0.0, 0, 0
    while True:
        obs_next, reward, terminated, truncated, info = env.step(act(obs))
        total += reward
        violations += info["violation"]
        overrides += info["hjr_overridden"]
        if log is not None:
            log.append((obs[0], obs[1], obs[2], info["hjr_overridden"]))
        obs = obs_next
        if terminated or truncated:
            return total, violations, overrides


def cross_entropy(env: gym.Env, iterations: int, population: int, rng: np.random.Generator):
    """A linear tracking policy u = a + b (z_ref - z) - c vz, searched by the cross-entropy method."""
    mean, std = np.array([0.5, 0.5, 0.2]), np.array([0.3, 0.5, 0.3])
    violations = overrides = steps = 0
    for it in range(iterations):
        candidates = mean + std * rng.standard_normal((population, 3))
        scores = []
        for k, theta in enumerate(candidates):
            r, v, o = episode(env, lambda obs: linear_action(theta, obs), seed=1000 * it + k)
            scores.append(r)
            violations, overrides, steps = violations + v, overrides + o, steps + env.unwrapped.steps
        elite = candidates[np.argsort(scores)[-max(2, population // 4):]]
        mean, std = elite.mean(axis=0), elite.std(axis=0) + 0.02
        print(f"iteration {it + 1}: best return {max(scores):.1f}, violations so far {violations}")
    return (lambda obs: linear_action(mean, obs)), violations, overrides, steps


def sac(env: gym.Env, timesteps: int):
    from stable_baselines3 import SAC

    model = SAC("MlpPolicy", env, verbose=0, seed=0)
    counter = {"violations": 0, "overrides": 0, "steps": 0}

    class Count(gym.Wrapper):
        def step(self, action):
            out = self.env.step(action)
            counter["violations"] += out[4]["violation"]
            counter["overrides"] += out[4]["hjr_overridden"]
            counter["steps"] += 1
            return out

    model.set_env(Count(env))
    model.learn(total_timesteps=timesteps)
    return (lambda obs: model.predict(obs, deterministic=True)[0]), counter["violations"], counter["overrides"], counter["steps"]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--agent", choices=["cem", "sac"], default="cem")
    p.add_argument("--iterations", type=int, default=15, help="cross-entropy iterations")
    p.add_argument("--population", type=int, default=8)
    p.add_argument("--timesteps", type=int, default=30_000, help="SAC steps")
    p.add_argument("--episode", type=int, default=1000, help="steps per episode (10 s)")
    p.add_argument("--margin", type=float, default=0.1)
    p.add_argument("--plot", help="PNG of the last episode and the safe set (needs matplotlib)")
    args = p.parse_args(argv)
    solution = hjr.solve("examples/configs/quad2d.toml")
    safety = hjr.SafetyFilter(solution, kind="switch", margin=args.margin)
    env = make_env(safety, args.episode)
    if args.agent == "sac":
        policy, violations, overrides, steps = sac(env, args.timesteps)
    else:
        policy, violations, overrides, steps = cross_entropy(env, args.iterations, args.population,
                                                              np.random.default_rng(0))
    log = []
    r, v, o = episode(env, policy, seed=7, log=log)
    violations, overrides, steps = violations + v, overrides + o, steps + len(log)
    rmse = float(np.sqrt(np.mean([(z - ref) ** 2 for z, _, ref, _ in log])))
    print(f"{args.agent}: {violations} violations in {steps} steps under the filter; "
          f"overrides {100 * overrides / max(steps, 1):.1f}%; last episode's tracking RMSE {rmse:.3f} m")
    if args.plot:
        plot(solution, log, args.plot)
        print(f"-> {args.plot}")
    return 1 if violations else 0


def plot(solution: hjr.Solution, log, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    z, vz, ref, over = (np.array(c) for c in zip(*log))
    t = 0.01 * np.arange(len(z))
    fig, (a, b) = plt.subplots(1, 2, figsize=(13, 4.5), gridspec_kw={"width_ratios": [2, 1]})
    a.plot(t, ref, color="grey", label="reference")
    a.plot(t, z, color="tab:blue", label="altitude")
    a.scatter(t[over], z[over], s=6, color="tab:red", label="filter overrode", zorder=3)
    for limit in (0.35, 2.8):
        a.axhline(limit, color="black", lw=0.8)
    a.plot([], [], color="black", lw=0.8, label="constraint limits")
    a.set(xlabel="t (s)", ylabel="z (m)", title="last episode")
    a.legend(loc="upper right", fontsize=8)
    zs, vs = solution.axes
    b.contourf(zs, vs, solution.values.T, levels=[-10, 0], colors=["#cfe3cf"])
    b.contour(zs, vs, solution.values.T, levels=[0], colors="black")
    b.plot(z, vz, color="tab:blue", lw=1)
    b.plot([], [], color="black", label="safe set's edge (V = 0)")
    b.plot([], [], color="tab:blue", label="the episode")
    b.set(xlabel="z (m)", ylabel="vz (m/s)", title="the safe set")
    b.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    sys.exit(main())
