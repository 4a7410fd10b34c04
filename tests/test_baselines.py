"""The benchmark baselines simulate the same system as the engine (else their ratios mean nothing)."""

from pathlib import Path

import numpy as np
import pytest

from pendulab.benchmarks import baselines as bl
from pendulab.benchmarks.limit import thetas, w2
from pendulab.analysis.linearize import linearize
from pendulab.control import lqr
from pendulab.sim import simulate
from pendulab.systems import resolve


@pytest.fixture(scope="module")
def setup():
    plant = resolve("furuta", "unam2020")
    lin = linearize(plant, "upright")
    return plant, lin, lqr(lin, 100 * np.diag([25.0, 25, 1, 1]), 1.0)


def test_student_dynamics_and_limit_kernel_match_the_engine(setup, rng):
    plant, lin, K = setup
    f = bl.lambdified_rhs(plant)
    for _ in range(5):
        x, u = rng.normal(size=4), rng.normal()
        np.testing.assert_allclose(f(x, u), plant.rhs(x, [u]), rtol=1e-10, atol=1e-12)
    x0 = lin.x_eq + np.array([0, -np.deg2rad(10), 0, 0])
    engine = simulate(plant, x0, duration=2.0, controller=K, u_limits=(-24, 24))
    limit = w2(x0, thetas(plant.params.values), K.K[0], lin.x_eq, 24.0, 1e-3, 2000)
    np.testing.assert_allclose(limit, engine.x[-1], atol=1e-9)


@pytest.mark.mujoco
def test_mujoco_model_reproduces_the_drop(setup):
    pytest.importorskip("mujoco", reason="MuJoCo is an optional benchmark dependency (make bench installs it)")
    plant, lin, K = setup
    drop = np.array([0.0, np.deg2rad(175.0), 0.0, 0.0])
    xm = bl.mujoco_w2(bl.mujoco_model(plant.params.values), drop, K.K, lin.x_eq, 24.0, duration=1.0, control=False)
    np.testing.assert_allclose(xm, simulate(plant, drop, duration=1.0).x[-1], atol=1e-6)


@pytest.mark.mujoco
def test_mujoco_rollout_reproduces_the_drops(setup):
    """MuJoCo's C-level rollout, on two threads, gives pendulab's drops (the bench's batch peer)."""
    pytest.importorskip("mujoco", reason="MuJoCo is an optional benchmark dependency (make bench installs it)")
    plant, _, _ = setup
    X0 = np.column_stack([np.zeros(5), np.deg2rad(np.linspace(170.0, 179.0, 5)), np.zeros(5), np.zeros(5)])
    xm = bl.mujoco_rollout_w1(bl.mujoco_model(plant.params.values), X0, duration=1.0, threads=2, chunk=2)
    np.testing.assert_allclose(xm, [simulate(plant, x, duration=1.0).x[-1] for x in X0], atol=1e-6)


def test_performance_record_plots_every_release(tmp_path):
    """benchmarks/results holds `pendulab bench --json` per release; history.py plots their ratios."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("history", Path(__file__).parents[1] / "benchmarks" / "history.py")
    history = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(history)
    data = history.records()
    assert data and all({"machine", "workloads"} <= set(d) for _, d in data)
    assert any(k in data[-1][1]["workloads"]["ratios"] for k in history.RATIOS)
    assert history.plot(tmp_path / "h.png").stat().st_size > 0
