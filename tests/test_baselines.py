"""The benchmark baselines simulate the same system as the engine (else their ratios mean nothing)."""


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
    xm = bl.mujoco_rollout(bl.mujoco_model(plant.params.values), X0[:, :2], X0[:, 2:], duration=1.0, threads=2, chunk=2)
    np.testing.assert_allclose(xm, [simulate(plant, x, duration=1.0).x[-1] for x in X0], atol=1e-6)


def test_performance_record_plots_every_release(tmp_path):
    """pendulab/benchmarks/record holds `pendulab bench --json` per release; .history plots their ratios."""
    from pendulab.benchmarks import history

    data = history.records()
    assert data and all({"machine", "workloads"} <= set(d) for _, d in data)
    assert any(k in data[-1][1]["workloads"]["ratios"] for k in history.RATIOS)
    assert history.plot(tmp_path / "h.png").stat().st_size > 0


@pytest.mark.mujoco
@pytest.mark.slow
def test_mujoco_fivebar_reproduces_the_open_loop_fall():
    """The MuJoCo five-bar (soft equality constraint) follows pendulab's exactly closed one: its ends
    stay within a micrometre of each other while the pendulum falls 0.8 rad in 10 s."""
    pytest.importorskip("mujoco", reason="MuJoCo is an optional benchmark dependency (make bench installs it)")
    fb = resolve("fivebar-spherical", "cicese2020")
    h0 = 0.01 * np.array([0, 0.1, 0.01, -0.1, 0, 0, 0, 0])
    engine = simulate(fb, h0, duration=10.0).x[-1]
    assert engine[1] > 0.5  # q3: it falls
    xm, gap = bl.mujoco_fivebar_open_loop(bl.mujoco_fivebar(fb.params.values), fb, h0)
    np.testing.assert_allclose(xm, engine, atol=1e-5)
    assert 0 < gap < 1e-6


@pytest.mark.drake
def test_drake_reproduces_the_gain_and_the_balance(setup):
    """Drake's LQR gives pendulab's gain; its W2 loop pendulab's balance: the continuous plant by RK3 at
    1 ms closely (RK4 in pendulab), to the integrator's accuracy when error-controlled, and the
    discrete-time plant to first order in the step."""
    pytest.importorskip("pydrake", reason="Drake is an optional benchmark dependency (make bench installs it)")
    plant, lin, K = setup
    v = plant.params.values
    Kd = bl.drake_lqr(v, lin.x_eq, 100 * np.diag([25.0, 25, 1, 1]), np.eye(1))
    np.testing.assert_allclose(Kd, K.K, rtol=1e-8)
    x0 = lin.x_eq + np.array([0, -np.deg2rad(10), 0, 0])
    engine = simulate(plant, x0, duration=1.0, controller=K, u_limits=(-24, 24)).x[-1]
    loop = bl.drake_loop(v, Kd, lin.x_eq, 24.0)
    np.testing.assert_allclose(bl.drake_w2(loop, x0, 1.0), engine, atol=1e-6)
    np.testing.assert_allclose(bl.drake_w2(loop, x0, 1.0, accuracy=1e-11), engine, atol=1e-9)
    discrete = bl.drake_w2(bl.drake_loop(v, Kd, lin.x_eq, 24.0, discrete=True), x0, 1.0)
    np.testing.assert_allclose(discrete, engine, atol=2e-3)
    assert np.abs(discrete - engine).max() > 1e-5  # a different integrator indeed: not pendulab's trajectory


@pytest.mark.slow
def test_bench_suite_measures_every_workload_and_peer():
    """`pendulab bench`'s suite, in miniature: every workload and (when installed) every peer gives a time,
    every ratio is finite, and a peer that is missing says so instead."""
    import importlib.util

    from pendulab.benchmarks import suite

    out = suite.run(repeat=1, w3_rollouts=8, w4_batch=2, w1_batch=8)
    sec, ratios = out["seconds"], out["ratios"]
    assert {"W1_engine", "W2_engine_bare", "W2_engine_full_loop", "W3_engine", "W3_cli", "W4_engine",
            "W4_batch", "W2_student", "W2_python_control"} <= set(sec)
    assert all(v > 0 for v in sec.values()) and all(np.isfinite(v) and v > 0 for v in ratios.values())
    for peer, module, keys in (("mujoco", "mujoco", ("W2_mujoco", "W4_open_loop_mujoco_rollout")),
                               ("drake", "pydrake", ("W2_drake", "W2_drake_discrete"))):
        if importlib.util.find_spec(module) is None:
            assert peer in out["skipped"]
        else:
            assert set(keys) <= set(sec) and peer not in out["skipped"]
    if "W2_drake" in sec:
        assert out["W2_drake_lqr_gain_relative_difference"] < 1e-8
        assert out["W2_drake_deviation_at_1s"] < 1e-6 < out["W2_drake_discrete_deviation_at_1s"] < 2e-3
    if "W2_mujoco" in sec:
        assert out["W2_mujoco_deviation_at_1s"] < 1e-6
    if "W4_open_loop_mujoco_rollout" in sec:
        assert out["W4_open_loop_mujoco_deviation"] < 1e-5 and 0 < out["W4_open_loop_mujoco_constraint_gap_m"] < 1e-6
