"""hjr from Python against the command line and the Rust filter: run with pytest from the
repository root after `maturin develop` (see `.ci/run`). `HJR_BIN` names the command-line
binary to compare with (default: target/release/hjr, else target/debug/hjr)."""

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

import hjr

ROOT = Path(__file__).resolve().parents[3]
CONFIGS = ROOT / "examples" / "configs"


def cli() -> str:
    for candidate in [os.environ.get("HJR_BIN"), ROOT / "target/release/hjr", ROOT / "target/debug/hjr"]:
        if candidate and Path(candidate).is_file():
            return str(candidate)
    pytest.skip("no hjr binary built (cargo build -p hjr-cli)")


@pytest.fixture(autouse=True)
def at_root(monkeypatch):
    # Configs name data files relative to the repository root, as the command line reads them.
    monkeypatch.chdir(ROOT)


def test_solve_equals_the_command_line_bit_for_bit(tmp_path):
    overrides = {"grid.shape": [101, 101]}
    sol = hjr.solve(CONFIGS / "double_integrator.toml", set=overrides)
    out = tmp_path / "cli"
    subprocess.run([cli(), "solve", str(CONFIGS / "double_integrator.toml"), "--set", "grid.shape=[101, 101]",
                    "--out", str(out), "--quiet"], check=True)
    theirs = np.load(out / "double_integrator.npy")
    assert sol.values.dtype == np.float64 and sol.values.shape == (101, 101)
    assert np.array_equal(sol.values, theirs)
    report = json.load(open(out / "report.json"))["problems"][0]
    assert sol.problems[0].report["steps"] == report["steps"]
    assert np.array_equal(sol.axes[0], np.load(out / "double_integrator.axis0.npy"))
    # The same config as a dict, as TOML text and with a keyword override: the same values.
    text = (CONFIGS / "double_integrator.toml").read_text()
    assert np.array_equal(hjr.solve(text, grid__shape=[101, 101]).values, theirs)


def test_a_dict_config_and_value_queries():
    config = {
        "name": "line",
        "dynamics": {"type": "Linear", "a": [[0.0]], "b": [[1.0]],
                     "control": {"type": "Box", "lo": [-1.0], "hi": [1.0]}},
        "target": {"type": "Box", "lo": [-0.5], "hi": [0.5]},
        "grid": {"lo": [-3.0], "hi": [3.0], "shape": [121]},
        "solve": {"mode": "reach", "horizon": 1.0, "tolerance": 0},
    }
    sol = hjr.solve(config)
    assert sol.mode == "reach" and sol.report["problems"][0]["set"] == "reach tube"
    # x' = u, |u| <= 1: the 1-s reach tube of [-0.5, 0.5] is [-1.5, 1.5]; outside it V is
    # the distance still to go after 1 s, |x| - 1.5.
    x = np.array([[-2.0], [0.0], [1.0], [2.5]])
    v = sol.value_at(x)
    assert v.shape == (4,) and np.allclose(v[[0, 3]], [0.5, 1.0], atol=0.06) and (v[[1, 2]] < 0).all()
    assert isinstance(sol.value_at([1.0]), float)
    g = sol.gradient_at(x)
    assert g.shape == (4, 1) and np.allclose(g[[0, 3], 0], [-1.0, 1.0], atol=0.05)
    saved = sol.save(Path(sol.dir).parent / (Path(sol.dir).name + "-copy"))
    assert np.array_equal(hjr.load(saved).values, sol.values)


def test_mistakes_raise_the_core_message_with_its_key():
    with pytest.raises(hjr.HjrError) as e:
        hjr.solve(CONFIGS / "double_integrator.toml", set={"constraint.type": "Cube"})
    assert e.value.key == "constraint.type" and "unknown variant `Cube`" in str(e.value)
    assert isinstance(e.value, ValueError)
    with pytest.raises(hjr.HjrError) as e:
        hjr.solve(CONFIGS / "double_integrator.toml", grid__shape=[101])
    assert e.value.key.startswith("grid")
    with pytest.raises(hjr.HjrError) as e:
        hjr.solve("no/such/config.toml")
    assert e.value.key == "config"
    sol = hjr.solve(CONFIGS / "double_integrator.toml", grid__shape=[41, 41])
    with pytest.raises(hjr.HjrError) as e:
        sol.value_at([0.0, 0.0, 0.0])
    assert e.value.key == "x"
    with pytest.raises(hjr.HjrError) as e:
        sol.value_at([float("nan"), 0.0])
    assert "finite" in str(e.value)
    with pytest.raises(hjr.HjrError) as e:
        hjr.SafetyFilter(sol, kind="cbf")
    assert e.value.key == "kind"


def test_the_filter_decides_as_the_switch_rule_on_random_states():
    # quad2d: z' = vz, vz' = 7.47 u - 3.69 + d, u in [0, 1]. The switch filter passes the
    # nominal input exactly where V < -margin and applies u* (bang-bang, from the sign of
    # dV/dvz) elsewhere: checked on 10^4 random states against the value and gradient.
    sol = hjr.solve(CONFIGS / "quad2d.toml")
    f = hjr.SafetyFilter(sol, kind="switch", margin=0.1)
    rng = np.random.default_rng(0)
    x = np.column_stack([rng.uniform(0.0, 3.2, 10_000), rng.uniform(-4.0, 4.0, 10_000)])
    u0 = rng.uniform(0.0, 1.0, (10_000, 1))
    u, overridden, v = f.filter(x, u0)
    assert u.shape == (10_000, 1) and overridden.shape == (10_000,) and v.dtype == np.float64
    assert np.array_equal(v, sol.value_at(x))
    inside = v < -0.1
    assert np.array_equal(u[inside], u0[inside]) and not overridden[inside].any()
    g = sol.gradient_at(x)
    bang = np.where(g[:, 1] > 0, 0.0, 1.0)
    clear = ~inside & (np.abs(g[:, 1]) > 1e-9)
    assert np.array_equal(u[clear, 0], bang[clear])
    # One state at a time gives the same decisions.
    for i in range(0, 10_000, 997):
        ui, oi, vi = f.filter(x[i], u0[i])
        assert np.array_equal(ui, u[i]) and oi == overridden[i] and vi == v[i]
    # The minimally invasive filter moves the input no further than the switch does.
    q, qo, _ = hjr.SafetyFilter(sol, kind="qp", margin=0.1).filter(x[:500], u0[:500])
    assert (np.abs(q - u0[:500]) <= np.abs(u[:500] - u0[:500]) + 1e-6).all()


def test_a_decomposed_solution_filters_per_subsystem_and_verifies():
    sol = hjr.solve(CONFIGS / "quad10d_small.toml")
    assert len(sol.problems) == 3 and len(sol.state_names) == 10
    f = hjr.SafetyFilter(sol, margin=0.05)
    assert (f.state_dim, f.control_dim) == (10, 3)
    x = np.zeros((4, 10))
    x[:, 8] = 1.5
    u, overridden, v = f.filter(x, np.zeros((4, 3)))
    assert np.allclose(v, sol.value_at(x)) and u.shape == (4, 3)
    checked = hjr.verify(sol, samples=100, horizon=2.0, margin=0.0625)
    assert all(p["violations"] == 0 for p in checked["problems"]), checked


def test_verify_returns_what_the_command_line_writes():
    sol = hjr.solve(CONFIGS / "double_integrator.toml", grid__shape=[101, 101])
    checked = hjr.verify(sol, samples=300, horizon=5.0, margin=0.03)
    p = checked["problems"][0]
    assert p["samples"] == 300 and p["violations"] == 0
    assert json.load(open(Path(sol.dir) / "verify.json")) == checked
    with pytest.raises(hjr.HjrError) as e:
        hjr.verify(sol, disturbance="storm")
    assert e.value.key == "disturbance"


def test_the_wrapper_keeps_a_random_agent_inside_the_constraint():
    gym = pytest.importorskip("gymnasium")
    import hjr.gym  # noqa: F401  (registers hjr/VerticalQuad-v0)

    sol = hjr.solve(CONFIGS / "quad2d.toml")
    env = hjr.gym.SafetyFilterWrapper(gym.make("hjr/VerticalQuad-v0", max_steps=10_000),
                                      hjr.SafetyFilter(sol, margin=0.1))
    obs, _ = env.reset(seed=1)
    violations = overrides = 0
    for _ in range(10_000):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        violations += info["violation"]
        overrides += info["hjr_overridden"]
        if terminated or truncated:
            break
    assert violations == 0 and not terminated
    assert overrides > 100  # random thrust leaves the set's interior often: the filter acts
    # Unfiltered, the same agent leaves the constraint set.
    raw = gym.make("hjr/VerticalQuad-v0", max_steps=10_000)
    raw.reset(seed=1)
    raw.action_space.seed(0)
    left = False
    for _ in range(10_000):
        _, _, terminated, truncated, info = raw.step(raw.action_space.sample())
        if terminated:
            left = info["violation"]
            break
    assert left


def test_the_readme_quick_start_runs_as_written(capsys):
    # The README's Python block, executed from the repository root.
    text = (ROOT / "README.md").read_text()
    section = text.split("## From Python", 1)[1]
    block = section.split("```python", 1)[1].split("```", 1)[0]
    exec(compile(block, "README.md (From Python)", "exec"), {})
    printed = capsys.readouterr().out.splitlines()
    assert printed[0].startswith("(101, 101) -")
    assert printed[1] == "[1.] True"
    assert printed[2] == "0"


def test_the_example_agent_trains_under_the_filter_without_a_violation(capsys):
    # A short run of examples/python/train_agent.py (cross-entropy search; SB3 is not needed).
    import importlib.util

    spec = importlib.util.spec_from_file_location("train_agent", ROOT / "examples/python/train_agent.py")
    agent = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(agent)
    assert agent.main(["--iterations", "2", "--population", "4", "--episode", "500"]) == 0
    assert "cem: 0 violations in 4500 steps" in capsys.readouterr().out


def test_a_fitted_bound_is_what_a_later_solve_learns():
    # The downdraft data of quad2d_gp.toml, fitted from Python, then solved with that bound:
    # the same values as the shipped config that names the file directly.
    import csv

    rows = list(csv.DictReader(open(ROOT / "examples/data/wind_altitude.csv")))
    z = np.array([float(r["z"]) for r in rows])
    d = np.array([float(r["d"]) for r in rows])
    shipped = hjr.solve(CONFIGS / "quad2d_gp.toml")
    table = shipped.report["problems"][0]
    bound = hjr.gp_fit(z, d, inputs=[0], prior=([-0.3], [0.3]), min_width=0.1)
    assert bound.log_marginal == pytest.approx(bound.report["log_marginal"]) and len(bound.hyper["lengths"]) == 1
    p = bound.predict(np.array([[1.5], [0.4]]))
    assert p["lo"][0] < -1.0 and p["lo"][0] < p["mean"][0] < p["hi"][0]  # the downdraft at 1.5 m
    assert p["lo"][1] < 0.0 < p["hi"][1]  # calm near the floor
    again = hjr.solve(CONFIGS / "quad2d_gp.toml", disturbance=bound)
    assert np.array_equal(again.values, shipped.values), table
    with pytest.raises(hjr.HjrError) as e:
        hjr.gp_fit(z, d[:-1])
    assert e.value.key == "x"
    with pytest.raises(hjr.HjrError) as e:
        hjr.gp_fit(z, d, covariance="rbf")
    assert e.value.key == "covariance"
