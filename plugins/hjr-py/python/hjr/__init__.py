"""hjr from Python: Hamilton-Jacobi reachability (safe sets, reachable tubes, safety
controllers) solved by the Rust core, loaded into NumPy, filtered and checked by simulation.

    import hjr
    sol = hjr.solve("examples/configs/quad2d.toml")      # a TOML path, TOML text or a dict
    sol.values                                            # V on the grid (numpy)
    sol.value_at([1.0, 0.0])                              # V at a state (or a batch)
    f = hjr.SafetyFilter(sol, kind="switch", margin=0.1)
    u, overridden, v = f.filter([1.0, 0.0], [0.6])        # the input to apply at x
    hjr.verify(sol, samples=1000)["problems"][0]["violations"]

Every mistake raises `hjr.HjrError` (a `ValueError`) with the same one-line message as the
command line, and `.key` naming the config key or argument.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
import weakref
from typing import Any, Iterable, Mapping, Optional, Sequence, Union

import numpy as np

from . import _hjr
from ._hjr import HjrError

__all__ = ["HjrError", "Solution", "Problem", "SafetyFilter", "GaussianProcessBound", "solve", "load", "verify",
           "gp_fit", "toml_dumps"]
__version__ = _hjr.version()

Config = Union[str, "os.PathLike[str]", Mapping[str, Any]]


def _error(key: str, message: str) -> HjrError:
    e = HjrError(f"`{key}`: {message}")
    e.key, e.message, e.kind = key, message, "input"
    return e


def _toml_value(v: Any, key: str) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        v = float(v)
        if math.isnan(v):
            raise _error(key, "expected a number, got NaN")
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, np.ndarray):
        return _toml_value(v.tolist(), key)
    if isinstance(v, Mapping):
        inner = ", ".join(f"{_toml_key(k)} = {_toml_value(x, f'{key}.{k}')}" for k, x in v.items())
        return "{ " + inner + " }" if inner else "{}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x, f"{key}[{i}]") for i, x in enumerate(v)) + "]"
    raise _error(key, f"cannot write a {type(v).__name__} into a config")


def _toml_key(k: str) -> str:
    k = str(k)
    return k if k and all(c.isalnum() or c in "_-" for c in k) else json.dumps(k)


def toml_dumps(config: Mapping[str, Any]) -> str:
    """A config dict as TOML text: top-level values first, then one table per sub-dict."""

    def table(d: Mapping[str, Any], path: str) -> str:
        plain = [(k, v) for k, v in d.items() if not isinstance(v, Mapping)]
        nested = [(k, v) for k, v in d.items() if isinstance(v, Mapping)]
        out = ""
        if path and (plain or not nested):
            out += f"[{path}]\n"
        for k, v in plain:
            out += f"{_toml_key(k)} = {_toml_value(v, f'{path}.{k}' if path else k)}\n"
        for k, v in nested:
            out += table(v, f"{path}.{_toml_key(k)}" if path else _toml_key(k))
        return out

    return table(config, "")


def _overrides(overrides: Mapping[str, Any]) -> list:
    """`grid__shape=[51, 51]` or `{"grid.shape": [51, 51]}` as `--set` strings (a fitted
    `GaussianProcessBound` as its `[disturbance]` table)."""
    def value(v):
        return v.table if isinstance(v, GaussianProcessBound) else v

    return [f"{k.replace('__', '.')}={_toml_value(value(v), k)}" for k, v in overrides.items()]


class Problem:
    """One solved problem: its value function on the grid and what its report says."""

    def __init__(self, inner: "_hjr.Problem"):
        self._inner = inner
        self.report: dict = json.loads(inner.report_json)

    @property
    def name(self) -> str:
        return self._inner.name

    @property
    def mode(self) -> str:
        """`viability`, `avoid`, `reach`, `reach_set`, `reach_avoid`, `forward_set` or `forward_tube`."""
        return self._inner.mode

    @property
    def values(self) -> np.ndarray:
        """V on the grid (float64, or float32 for an f32 solve), shaped like the grid; shared, not copied."""
        return self._inner.values

    @property
    def axes(self) -> list:
        """Each axis's node coordinates."""
        return self._inner.axes

    @property
    def states(self) -> list:
        """The indices of the full model's states this problem reads (a subsystem's, or all)."""
        return self._inner.states

    def value_at(self, x) -> Union[float, np.ndarray]:
        """V at a state `(d,)` (a float) or a batch `(n, d)` (an array), interpolated multilinearly."""
        return self._inner.value_at(np.ascontiguousarray(x, dtype=np.float64))

    def gradient_at(self, x) -> np.ndarray:
        """The gradient of V at a state `(d,)` or a batch `(n, d)` (the safety controller's)."""
        return self._inner.gradient_at(np.ascontiguousarray(x, dtype=np.float64))

    def __repr__(self) -> str:
        return f"Problem({self.name!r}, mode={self.mode!r}, shape={tuple(self.values.shape)})"


class Solution:
    """A solve's outputs (an output folder of `hjr solve`, or of `hjr.solve`)."""

    def __init__(self, inner: "_hjr.Solution"):
        self._inner = inner
        self.problems = [Problem(p) for p in inner.problems]
        self.report: dict = json.loads(inner.report_json)

    @property
    def dir(self) -> str:
        """The folder holding the outputs (a temporary one unless `out` was given)."""
        return os.fspath(self._inner.dir)

    @property
    def state_names(self) -> list:
        return list(self._inner.state_names)

    def _only(self) -> Problem:
        if len(self.problems) != 1:
            names = ", ".join(p.name for p in self.problems)
            raise _error("problem", f"this solve holds several problems ({names}): pick one with solution[name]")
        return self.problems[0]

    def __getitem__(self, name: str) -> Problem:
        for p in self.problems:
            if p.name == name:
                return p
        names = ", ".join(p.name for p in self.problems)
        raise KeyError(f"no problem {name!r}; this solve has {names}")

    @property
    def name(self) -> str:
        return self._only().name

    @property
    def mode(self) -> str:
        return self.problems[0].mode

    @property
    def values(self) -> np.ndarray:
        return self._only().values

    @property
    def axes(self) -> list:
        return self._only().axes

    def value_at(self, x) -> Union[float, np.ndarray]:
        """V at full states: for a decomposed solve the largest subsystem value, max_i V_i(x_i)."""
        x = np.ascontiguousarray(x, dtype=np.float64)
        d = len(self.state_names)
        if x.ndim not in (1, 2) or x.shape[-1] != d:
            raise _error("x", f"expected a state of {d} coordinates or an (n, {d}) batch, got shape {x.shape}")
        parts = [p.value_at(np.ascontiguousarray(x[..., p.states])) for p in self.problems]
        return parts[0] if len(parts) == 1 else np.maximum.reduce(parts) if x.ndim == 2 else max(parts)

    def gradient_at(self, x) -> np.ndarray:
        return self._only().gradient_at(x)

    def save(self, dir: Union[str, "os.PathLike[str]"]) -> str:
        """Copies the outputs (report, values, axes, config) into `dir`; returns its path."""
        dir = os.fspath(dir)
        os.makedirs(dir, exist_ok=True)
        for f in os.listdir(self.dir):
            src = os.path.join(self.dir, f)
            if os.path.isfile(src):
                shutil.copy2(src, os.path.join(dir, f))
        return dir

    def __repr__(self) -> str:
        return f"Solution({', '.join(p.name for p in self.problems)}; {self.dir})"


def _config_text(config: Config) -> tuple:
    if isinstance(config, Mapping):
        return toml_dumps(config), "config"
    text = os.fspath(config)
    if os.path.isfile(text):
        with open(text, encoding="utf-8") as f:
            return f.read(), text
    if "=" in text or "\n" in text or "[" in text:
        return text, "config"
    raise _error("config", f"no such file {text!r} (expected a TOML path, TOML text or a dict)")


def solve(config: Config, out: Optional[Union[str, "os.PathLike[str]"]] = None,
          set: Optional[Mapping[str, Any]] = None, **overrides: Any) -> Solution:
    """Solves a config: a TOML file's path, TOML text, or a dict of the same tables.

    Keys are overridden as with `hjr solve --set`: `set={"grid.shape": [51, 51]}`, or as keyword
    arguments with `__` for the dots (`grid__shape=[51, 51]`). The outputs are written to `out`
    (default: a temporary folder removed with the solution). Relative paths in the config are
    read from the current directory, as the command line does.
    """
    text, source = _config_text(config)
    strings = _overrides(dict(set or {})) + _overrides(overrides)
    temporary = out is None
    target = tempfile.mkdtemp(prefix="hjr-") if temporary else os.fspath(out)
    try:
        _hjr.solve_to(text, source, strings, target)
        solution = load(target)
    except BaseException:
        if temporary:
            shutil.rmtree(target, ignore_errors=True)
        raise
    if temporary:
        weakref.finalize(solution, shutil.rmtree, target, True)
    return solution


def load(dir: Union[str, "os.PathLike[str]"]) -> Solution:
    """Reads an output folder that `hjr solve` (or `hjr.solve`) wrote."""
    return Solution(_hjr.load(os.fspath(dir)))


class SafetyFilter:
    """The least-restrictive safety filter of a viability solution (per subsystem when decomposed).

    `kind="switch"`: the nominal input while V(x) < level - margin, else the optimal safety input.
    `kind="qp"`: the nominal input while V(x) < level - margin, else the nearest input (Clarabel)
    that does not let V rise against the worst disturbance.
    """

    def __init__(self, solution: Solution, kind: str = "switch", margin: float = 0.0):
        self.solution = solution
        self.kind = kind
        self.margin = float(margin)
        self._inner = _hjr.SafetyFilter(solution.dir, kind, self.margin)

    @property
    def state_dim(self) -> int:
        return self._inner.state_dim

    @property
    def control_dim(self) -> int:
        return self._inner.control_dim

    def filter(self, x, u_nominal, level: float = 0.0):
        """`(u, overridden, value)` at a state `(d,)` with `(m,)`, or a batch `(n, d)` with `(n, m)`.

        `level` (<= 0) is the contracted level: the filter keeps {V <= level}.
        """
        x = np.ascontiguousarray(x, dtype=np.float64)
        u = np.ascontiguousarray(u_nominal, dtype=np.float64)
        return self._inner.filter(x, u, float(level))


def verify(solution: Union[Solution, str, "os.PathLike[str]"], samples: int = 1000, disturbance: str = "worst",
           horizon: Optional[float] = None, margin: float = 0.0, seed: int = 0, control_period: float = 0.01,
           name: Optional[str] = None) -> dict:
    """`hjr verify`: rolls the value's controller out from sampled states; returns verify.json as a dict."""
    dir = solution.dir if isinstance(solution, Solution) else os.fspath(solution)
    return json.loads(_hjr.verify(dir, name, int(samples), horizon, disturbance, float(margin), int(seed),
                                  float(control_period)))


class GaussianProcessBound:
    """A Gaussian process fitted to measured disturbances, and the `[disturbance]` table that
    makes a later solve learn the same bound: `hjr.solve(config, disturbance=bound)`.

    The samples live in `data_file` (a CSV a solve reads again, with the same seed: the same
    fit); a temporary one is removed with this object, so keep the object (or pass
    `data_file=`) while solutions of it are loaded or filtered.
    """

    def __init__(self, inner, table: dict, data_file: str):
        self._inner = inner
        self.table = table
        self.data_file = data_file
        self.report: dict = json.loads(inner.report_json)

    @property
    def hyper(self) -> dict:
        """Signal variance, length scales, noise variance and mean, as fitted."""
        return self.report["hyper"]

    @property
    def log_marginal(self) -> float:
        return self.report["log_marginal"]

    def predict(self, x) -> dict:
        """`mean`, `std`, `lo`, `hi` at points `(k,)` or `(n, k)` of the GP's inputs."""
        x = np.ascontiguousarray(x, dtype=np.float64)
        mean, std, lo, hi = self._inner.predict(x)
        return {"mean": mean, "std": std, "lo": lo, "hi": hi}


def gp_fit(x, d, inputs: Optional[Sequence[int]] = None, prior: Optional[Sequence[Sequence[float]]] = None,
           confidence: float = 3.0, min_width: float = 0.0, covariance: str = "squared_exponential",
           mean: str = "zero", restarts: int = 4, seed: int = 0, max_samples: int = 2000, d_var=None,
           data_file: Optional[str] = None, **options: Any) -> GaussianProcessBound:
    """Fits a GP to disturbances `d` (n,) measured at states `x` (n, k), as `hjr gp fit` does.

    `inputs` are the model's state indices the columns of `x` are (default 0..k-1); `prior` is
    `(lo, hi)`, the bound where the data do not reach (required by a solve); further
    `[disturbance]` keys (`support_margin`, `support`, ...) pass through `options`.
    """
    x = np.asarray(x, dtype=np.float64)
    d = np.asarray(d, dtype=np.float64).reshape(-1)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.shape[0] != d.shape[0] or x.shape[0] == 0:
        raise _error("x", f"expected one row of states per disturbance, got x {x.shape} and d {d.shape}")
    inputs = list(range(x.shape[1])) if inputs is None else [int(k) for k in inputs]
    if len(inputs) != x.shape[1] or len(set(inputs)) != len(inputs) or min(inputs) < 0:
        raise _error("inputs", f"expected {x.shape[1]} different state indices, got {inputs}")
    width = max(inputs) + 1
    columns = np.zeros((x.shape[0], width))
    columns[:, inputs] = x
    keep = None
    if data_file is None:
        keep = tempfile.mkdtemp(prefix="hjr-gp-")
        data_file = os.path.join(keep, "samples.csv")
    header = [f"x{k}" for k in range(width)] + ["d"] + (["d_var"] if d_var is not None else [])
    body = [columns, d[:, None]] + ([np.asarray(d_var, dtype=np.float64).reshape(-1, 1)] if d_var is not None else [])
    np.savetxt(data_file, np.hstack(body), delimiter=",", header=",".join(header), comments="", fmt="%.17g")
    inner = _hjr.gp_fit(data_file, inputs, float(confidence), covariance, mean, int(restarts), int(seed),
                        int(max_samples))
    table = {"type": "GaussianProcess", "data": os.path.abspath(data_file), "inputs": inputs,
             "confidence": float(confidence), "min_width": float(min_width), "covariance": covariance,
             "mean": mean, "restarts": int(restarts), "seed": int(seed), "max_samples": int(max_samples)}
    if prior is not None:
        lo, hi = prior
        table["prior"] = {"lo": list(np.atleast_1d(lo).astype(float)), "hi": list(np.atleast_1d(hi).astype(float))}
    table.update(options)
    bound = GaussianProcessBound(inner, table, data_file)
    if keep is not None:
        weakref.finalize(bound, shutil.rmtree, keep, True)
    return bound
