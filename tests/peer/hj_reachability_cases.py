"""Reference value functions from the peer library hj_reachability (Python/JAX).

Computes two 2-D double-integrator cases on a 101x101 grid over [-3, 3]^2 and
writes float64 .npy files (C order, axis 0 = x1, axis 1 = x2) plus a README to
tests/data/peer/. Run from the repository root:

    /work/peer-venv/bin/python tests/peer/hj_reachability_cases.py

This is our own driver script; it only calls hj_reachability's public API.
"""
import pathlib
import platform
import time

import jax

jax.config.update("jax_enable_x64", True)  # float64 throughout

import jax.numpy as jnp
import numpy as np
import hj_reachability as hj

OUT = pathlib.Path(__file__).resolve().parents[1] / "data" / "peer"
HORIZON = 2.0


class DoubleIntegrator(hj.ControlAndDisturbanceAffineDynamics):
    """x1' = x2, x2' = u + w(s), u in [-1, 1] minimizing; no real disturbance.

    `forcing` maps forward time s in [0, HORIZON] to w(s). hj_reachability's
    time runs from 0 back to -HORIZON, so at hj time t we use s = t + HORIZON.
    The disturbance is the degenerate Box([0], [0]) (mode "max", no effect).
    """

    def __init__(self, forcing=None):
        super().__init__("min", "max", hj.sets.Box(jnp.array([-1.0]), jnp.array([1.0])),
                         hj.sets.Box(jnp.array([0.0]), jnp.array([0.0])))
        self.forcing = forcing

    def open_loop_dynamics(self, state, time):
        w = 0.0 if self.forcing is None else self.forcing(time + HORIZON)
        return jnp.array([state[1], w])

    def control_jacobian(self, state, time):
        return jnp.array([[0.0], [1.0]])

    def disturbance_jacobian(self, state, time):
        return jnp.array([[0.0], [1.0]])


def solve(settings, dynamics, grid, initial_values):
    """Solves from t = 0 to t = -HORIZON; returns (V(-HORIZON), wall seconds incl. JIT)."""
    times = jnp.array([0.0, -HORIZON])
    start = time.perf_counter()
    values = hj.solve(settings, dynamics, grid, times, initial_values, progress_bar=False)[-1]
    values = np.asarray(values.block_until_ready(), dtype=np.float64)
    return values, time.perf_counter() - start


def main():
    # Grid: non-periodic axes use linspace(lo, hi, n, endpoint=True), so both ends are nodes.
    grid = hj.Grid.from_lattice_parameters_and_boundary_conditions(
        hj.sets.Box(jnp.array([-3.0, -3.0]), jnp.array([3.0, 3.0])), (101, 101))
    expected = np.linspace(-3.0, 3.0, 101)
    for axis in range(2):
        cv = np.asarray(grid.coordinate_vectors[axis])
        print(f"axis {axis}: first {cv[:3]}, last {cv[-3:]}, spacing {float(grid.spacings[axis])}")
        assert np.allclose(cv, expected, rtol=0, atol=1e-12), "grid nodes differ from linspace(-3, 3, 101)"
    x1, x2 = grid.states[..., 0], grid.states[..., 1]

    # Case A: reach-avoid, w = 0. Target box [-0.5, 0.5]^2, obstacle band 1.0 <= x1 <= 1.5.
    target = jnp.maximum(jnp.maximum(-0.5 - x1, x1 - 0.5), jnp.maximum(-0.5 - x2, x2 - 0.5))
    obstacle = jnp.maximum(1.0 - x1, x1 - 1.5)
    settings_a = hj.SolverSettings.with_accuracy(
        "very_high",
        # value_postprocessor(t, v) is applied after each full RK3 step.
        value_postprocessor=lambda t, v: jnp.maximum(jnp.minimum(v, target), -obstacle))
    v_a, secs_a = solve(settings_a, DoubleIntegrator(), grid, jnp.maximum(target, -obstacle))

    # Case B: reach tube for a disc target with the forcing w(s) = 0.8 max(s - 1, 0).
    # With time-varying dynamics the tube is V <- min(V, l) after each step of the plain
    # equation: min(0, H) (backwards_reachable_tube) would let the state wait for the
    # forcing, which only a time-invariant model may do. Both are computed; the first is saved.
    disc = jnp.sqrt(x1**2 + x2**2) - 0.5
    settings_b = hj.SolverSettings.with_accuracy("very_high", value_postprocessor=lambda t, v: jnp.minimum(v, disc))
    settings_clip = hj.SolverSettings.with_accuracy(
        "very_high", hamiltonian_postprocessor=hj.solver.backwards_reachable_tube)
    forcing = lambda s: 0.8 * jnp.maximum(s - 1.0, 0.0)
    v_b, secs_b = solve(settings_b, DoubleIntegrator(forcing), grid, disc)
    v_clip, _ = solve(settings_clip, DoubleIntegrator(forcing), grid, disc)
    v_b0, secs_b0 = solve(settings_b, DoubleIntegrator(), grid, disc)  # sanity check, w = 0

    frac = lambda v: float(np.mean(v <= 0.0))
    fa, fb, fb0, fclip = frac(v_a), frac(v_b), frac(v_b0), frac(v_clip)
    print(f"case A reach-avoid:     frac(V<=0) = {fa:.6f}  ({secs_a:.2f} s incl. JIT)")
    print(f"case B time-varying:    frac(V<=0) = {fb:.6f}  ({secs_b:.2f} s incl. JIT)")
    print(f"case B with w = 0:      frac(V<=0) = {fb0:.6f}  ({secs_b0:.2f} s incl. JIT)")
    print(f"case B with min(0, H):  frac(V<=0) = {fclip:.6f}")
    assert fb != fb0, "forcing had no effect"

    OUT.mkdir(parents=True, exist_ok=True)
    np.save(OUT / "reach_avoid_double_integrator.npy", np.ascontiguousarray(v_a))
    np.save(OUT / "time_varying_double_integrator.npy", np.ascontiguousarray(v_b))
    (OUT / "README.md").write_text(README.format(
        hj=hj.__version__, jax=jax.__version__, np=np.__version__, py=platform.python_version(),
        cpu=jax.devices()[0].platform, fa=fa, fb=fb, fb0=fb0, fclip=fclip, ta=secs_a, tb=secs_b, tb0=secs_b0))
    print(f"wrote {OUT}")


README = """# Peer reference values from hj_reachability

Generated by `tests/peer/hj_reachability_cases.py` (our own driver script; no
hj_reachability code is vendored). Regenerate from the repository root with:

    python3 -m venv /work/peer-venv
    /work/peer-venv/bin/pip install hj-reachability jax jaxlib numpy
    /work/peer-venv/bin/python tests/peer/hj_reachability_cases.py

Versions: hj_reachability {hj}, jax {jax} (backend: {cpu}), numpy {np}, Python {py}.

## Files

Both are float64 `.npy`, C order, shape (101, 101), axis 0 = x1, axis 1 = x2,
value at hj time -2 (horizon 2 s).

| file | case | fraction of nodes with V <= 0 | wall time (incl. JIT) |
|---|---|---|---|
| `reach_avoid_double_integrator.npy` | A, reach-avoid | {fa:.6f} | {ta:.2f} s |
| `time_varying_double_integrator.npy` | B, time-varying reach tube | {fb:.6f} | {tb:.2f} s |
| (not saved) | B with w = 0, sanity check | {fb0:.6f} | {tb0:.2f} s |
| (not saved) | B with `min(0, H)` instead (lets the state wait: too large) | {fclip:.6f} | |

## Common settings

- Grid: `hj.Grid.from_lattice_parameters_and_boundary_conditions(Box((-3,-3),(3,3)), (101,101))`,
  no periodic axes. For non-periodic axes hj_reachability uses
  `linspace(lo, hi, n, endpoint=True)`, so the nodes are exactly
  `linspace(-3, 3, 101)` including both ends (spacing 0.06); the script asserts this.
- Boundary condition: default `extrapolate_away_from_zero` on both axes.
- `SolverSettings.with_accuracy("very_high", ...)`: WENO5 upwinding, TVD-RK3,
  global Lax-Friedrichs dissipation, CFL 0.75 (default); `jax_enable_x64` on.
- Dynamics (a `ControlAndDisturbanceAffineDynamics` subclass): x1' = x2,
  x2' = u + w(s), u in Box([-1],[1]) with control_mode "min"; disturbance
  Box([0],[0]) with mode "max" (i.e. none). The forcing w enters through
  `open_loop_dynamics(state, t)` with forward time s = t + 2.
- Solved with `hj.solve` over times [0, -2]; the last slice is saved.

## Case A: reach-avoid (w = 0)

- Target l = max(-0.5 - x1, x1 - 0.5, -0.5 - x2, x2 - 0.5) (box [-0.5, 0.5]^2).
- Obstacle o = max(1.0 - x1, x1 - 1.5) (band 1.0 <= x1 <= 1.5; o <= 0 inside).
- Initial values max(l, -o).
- `value_postprocessor=lambda t, v: max(min(v, l), -o)`. In hj_reachability
  0.7.0 the signature is `(t, v)` and it is applied once per full TVD-RK3 step
  (not after each Euler sub-stage).
- Hamiltonian post-processor: default identity (no min(0, H) clipping).

## Case B: time-varying forcing, backward reachable tube

- w(s) = 0 for s in [0, 1], w(s) = 0.8 (s - 1) for s in [1, 2]; coded as
  `0.8 * max(s - 1, 0)` with s = t + 2.
- Target l = sqrt(x1^2 + x2^2) - 0.5; initial values l.
- `value_postprocessor=lambda t, v: min(v, l)`, Hamiltonian post-processor identity:
  with time-varying dynamics the tube must not use `backwards_reachable_tube`
  (min(0, H)), which lets the state wait for better dynamics (a set too large; its
  share is in the table for comparison).
"""

if __name__ == "__main__":
    main()
