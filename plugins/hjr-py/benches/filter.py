"""The Python filter's cost per state in a batch of 10^4 (switch rule), on a 4-D value (two
double integrators side by side, solved whole on 21^4) and on the decomposed 10-D quadrotor
(4-D + 4-D + 2-D filters per state). Medians of 7; run from the repository root:
`target/py-venv/bin/python plugins/hjr-py/benches/filter.py`."""

import statistics
import time

import numpy as np

import hjr

PAIR = {
    "name": "pair",
    "dynamics": {
        "type": "Linear",
        "a": [[0, 1, 0, 0], [0, 0, 0, 0], [0, 0, 0, 1], [0, 0, 0, 0]],
        "b": [[0, 0], [1, 0], [0, 0], [0, 1]],
        "e": [[0, 0], [1, 0], [0, 0], [0, 1]],
        "control": {"type": "Box", "lo": [-1.0, -1.0], "hi": [1.0, 1.0]},
    },
    "disturbance": {"type": "Box", "lo": [-0.2, -0.3], "hi": [0.2, 0.3]},
    "constraint": {"type": "Box", "lo": [-1.0, float("-inf"), -0.8, float("-inf")],
                   "hi": [1.0, float("inf"), 0.8, float("inf")]},
    "grid": {"lo": [-1.5, -2.5, -1.5, -2.5], "hi": [1.5, 2.5, 1.5, 2.5], "shape": [21, 21, 21, 21]},
    "solve": {"mode": "viability", "horizon": 4.0, "tolerance": 0},
}


def per_state(f: hjr.SafetyFilter, lo, hi, m: int, n: int = 10_000) -> float:
    rng = np.random.default_rng(0)
    x = rng.uniform(lo, hi, (n, len(lo)))
    u = rng.uniform(-1.0, 1.0, (n, m))
    f.filter(x, u)
    times = []
    for _ in range(7):
        t = time.perf_counter()
        f.filter(x, u)
        times.append((time.perf_counter() - t) / n)
    return statistics.median(times)


pair = hjr.solve(PAIR)
g = PAIR["grid"]
print(f"4-D value (21^4), switch: {1e6 * per_state(hjr.SafetyFilter(pair, margin=0.05), g['lo'], g['hi'], 2):.2f} us per state")
quad = hjr.solve("examples/configs/quad10d_small.toml")
lo = [-2.5, -1, -0.3, -1, -2.5, -1, -0.3, -1, 0.5, -1]
hi = [2.5, 1, 0.3, 1, 2.5, 1, 0.3, 1, 2.6, 1]
print(f"10-D decomposed (17^4, 17^4, 41^2), switch: {1e6 * per_state(hjr.SafetyFilter(quad, margin=0.05), lo, hi, 3):.2f} us per state")
