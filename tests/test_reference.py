"""The compiled loop equals the reference Python path (issue 5: to 1e-10), for every feature it has."""

import dataclasses

import numpy as np
import pytest
from conftest import shipped_experiment_params
from numba import njit

from pendulab import experiment
from pendulab.analysis.linearize import linearize
from pendulab.control import lqr, pfl
from pendulab.estimation import luenberger
from pendulab.io.matrices import parse_matrix
from pendulab.sim import Encoder, simulate
from pendulab.sim.blocks import REGISTRY
from pendulab.sim.blocks.user import UserObserver
from pendulab.sim.loop import prepare
from pendulab.sim.reference import simulate_reference
from pendulab.systems import resolve


def compare(plant, x0, **kw):
    r = simulate(plant, x0, seed=11, **kw)
    ref = simulate_reference(plant, x0, seed=11, **kw)
    np.testing.assert_allclose(r.x, ref.x, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(r.u, ref.u, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(r.y, ref.y, rtol=1e-10, atol=1e-10)
    if r.xhat is not None:
        np.testing.assert_allclose(r.xhat, ref.xhat, rtol=1e-10, atol=1e-10)
    return r


@pytest.fixture(scope="module")
def furuta_design():
    plant = resolve("furuta", "unam2020")
    lin = linearize(plant, "upright")
    return plant, lin, lqr(lin, 100 * np.diag([25.0, 25, 1, 1]), 1.0), luenberger(lin, [-40, -45, -50, -55])


def test_full_furuta_loop_rk4(furuta_design):
    plant, lin, K, obs = furuta_design
    compare(plant, lin.x_eq + [0, -0.17, 0, 0], duration=0.5, controller=K, observer=obs, u_limits=(-24, 24),
            encoder=Encoder(), noise_std=[1e-3, 2e-3], substeps=2)


@pytest.mark.slow  # the adaptive loop compiles for long
def test_adaptive_dopri5_lands_on_samples(furuta_design):
    plant, lin, K, _ = furuta_design
    r = compare(plant, lin.x_eq + [0, -0.17, 0, 0], duration=0.3, controller=K, u_limits=(-24, 24),
                integrator="dopri5", rtol=1e-9, atol=1e-11)
    tight = simulate(plant, lin.x_eq + [0, -0.17, 0, 0], duration=0.3, controller=K, u_limits=(-24, 24), substeps=64)
    np.testing.assert_allclose(r.x, tight.x, atol=1e-7)  # both converge to the same ZOH solution


@pytest.mark.slow
def test_pfl_with_disturbance_on_closed_chain():
    plant = resolve("fivebar-compound", "cicese2020-lowfriction")
    lin = linearize(plant, "upright")
    K = lqr(lin, parse_matrix("blockdiag(8 I, 0.2 I)", 6, "Q"), np.eye(2))
    W = np.zeros((201, 3))
    W[50, 1] = 1.0
    compare(plant, [0, 0.05, 0, 0, 0, 0], duration=0.2, controller=pfl(plant, lin, K, gamma=[0.01, 0, 0]),
            u_limits=(-0.7, 0.7), disturbance=W)


@pytest.mark.parametrize("name", shipped_experiment_params())
def test_every_shipped_block_combination_agrees_with_the_reference(name):
    """The compiled loop equals the NumPy reference to 1e-10 for the blocks of each shipped experiment
    (its first 0.15 s: the reference runs Python per step)."""
    cfg = experiment.load(name)
    if "swing_up" in cfg:  # the same blocks with a given hand-over level: no region-of-attraction estimate
        cfg["swing_up"].setdefault("rho", 80.0)
    setup = experiment.build(cfg)
    loop = {**setup.loop, "duration": 0.15}
    if loop.get("u_ff") is not None:
        loop["u_ff"] = loop["u_ff"][: int(round(0.15 / loop["dt"])) + 1]
    if loop.get("disturbance") is not None:
        loop["disturbance"] = loop["disturbance"][: int(round(0.15 / loop["dt"])) + 1]
    r = simulate(setup.sim_plant, setup.x0, seed=3, **loop)
    ref = simulate_reference(setup.sim_plant, setup.x0, seed=3, **loop)
    assert r.meta["blocks"] == ref.meta["blocks"]
    for field in ("x", "xhat", "u", "y", "gamma_hat", "mode"):
        a, b = getattr(r, field), getattr(ref, field)
        assert (a is None) == (b is None), field
        if a is not None:
            np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-10, err_msg=f"{name}: {field}")


def _extra_loops(furuta_design):
    """Loops of the blocks no shipped experiment uses, on the Furuta pendulum."""

    plant, lin, K, obs = furuta_design
    gain, x_eq = np.ascontiguousarray(K.K), lin.x_eq.copy()
    Ao, Bu, By = (np.ascontiguousarray(m) for m in obs.sampled(1e-3))
    y_eq = lin.C @ lin.x_eq

    @njit
    def law(t, x, y, z, u):
        u[:] = -(gain @ (x - x_eq))

    @njit
    def estimator(t, y, u, xhat):
        xhat[:] = x_eq + Ao @ (xhat - x_eq) + Bu @ u + By @ (y - y_eq)

    base = dict(duration=0.3, u_limits=(-24, 24))
    return [dict(base, controller=K, observer=dataclasses.replace(obs, predict=True), measurement_delay=2,
                 noise_std=[1e-3, 2e-3], lowpass_hz=[60.0, 0.0]),
            dict(base, controller=law, observer=UserObserver(estimator), xhat0=lin.x_eq)]


def test_every_registered_block_is_compared_with_the_reference(furuta_design):
    """Each block of the registry runs, compiled and as its NumPy reference, in a shipped experiment (the test
    above) or in one of the loops here (compared to 1e-10); the exported C in the loop (foreign) is compared
    with the compiled loop in tests/test_export.py."""
    plant, lin, _, _ = furuta_design
    covered = {"foreign"}
    for name in experiment.shipped_experiments():
        cfg = experiment.load(name)
        if "swing_up" in cfg:
            cfg["swing_up"].setdefault("rho", 80.0)
        setup = experiment.build(cfg)
        covered |= {b.key for b in prepare(setup.sim_plant, **setup.loop).blocks}
    for loop in _extra_loops(furuta_design):
        compare(plant, lin.x_eq + [0, -0.1, 0, 0], **loop)
        covered |= {b.key for b in prepare(plant, **loop).blocks}
    assert {b.key for b in REGISTRY} - covered == set()
