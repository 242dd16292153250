"""Times the peer library hj_reachability on Air3D, for the peer table in docs/numerics.md.

The same problem as examples/configs/air3d.toml: the avoid tube of |(x, y)| <= 5 over
2.8 s on Box([-6, -10, 0], [20, 10, 2 pi]), periodic in the heading, at the grid shapes
given on the command line (default 51x40x50 and 101x80x100). Each shape is solved once to
compile (JIT) and then `--repeats` times with the same objects (no new compilation); the
wall time of each timed solve and the share of nodes inside the tube are printed. Run from the repository root, with a Python that has
hj_reachability 0.7.0 and jax (CPU):

    python tests/peer/air3d_timing.py [--repeats 3] [--shapes 51,40,50 101,80,100]

Compare with `hjr solve examples/configs/air3d.toml --set 'grid.shape=[...]'` in the same
session (the machine's speed drifts). This is our own driver script; it only calls
hj_reachability's public API.
"""
import argparse
import platform
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np
import hj_reachability as hj

HORIZON = 2.8


def problem(shape):
    """Grid, dynamics, settings and initial values, built once per shape: `hj.step` treats the
    dynamics as a static argument hashed by identity, so a new instance compiles again."""
    grid = hj.Grid.from_lattice_parameters_and_boundary_conditions(
        hj.sets.Box(np.array([-6.0, -10.0, 0.0]), np.array([20.0, 10.0, 2 * np.pi])),
        shape,
        periodic_dims=2,
    )
    dynamics = hj.systems.Air3d()  # speeds 5 and 5, turn rates 1 and 1: as air3d.toml
    settings = hj.SolverSettings.with_accuracy(
        "very_high", hamiltonian_postprocessor=hj.solver.backwards_reachable_tube
    )
    values = jnp.linalg.norm(grid.states[..., :2], axis=-1) - 5.0
    return settings, dynamics, grid, values


def solve(settings, dynamics, grid, values):
    start = time.perf_counter()
    out = hj.step(settings, dynamics, grid, 0.0, values, -HORIZON, progress_bar=False)
    out = np.asarray(out.block_until_ready())
    return time.perf_counter() - start, float((out <= 0).mean())


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--shapes", nargs="+", default=["51,40,50", "101,80,100"])
    args = parser.parse_args()
    print(f"hj_reachability {hj.__version__}, jax {jax.__version__}, {platform.processor() or platform.machine()}, "
          f"{jnp.zeros(1).dtype}")
    for text in args.shapes:
        case = problem(tuple(int(n) for n in text.split(",")))
        first, _ = solve(*case)  # compiles
        times, inside = [], None
        for _ in range(args.repeats):
            seconds, inside = solve(*case)
            times.append(seconds)
        print(f"{text}: first (with JIT) {first:.2f} s; after JIT median {statistics.median(times):.2f} s "
              f"({', '.join(f'{t:.2f}' for t in times)}); inside the tube {inside:.4f}")


if __name__ == "__main__":
    main()
