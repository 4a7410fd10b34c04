"""Partial feedback linearization, perturbed plants, disturbances (thesis B §5.3, §5.5)."""

import numpy as np
import pytest

from pendulab.analysis.linearize import linearize
from pendulab.control import lqr, pfl
from pendulab.io.matrices import parse_matrix
from pendulab.sim import simulate
from pendulab.systems import get_system


def shipped(name):
    system = get_system(name)
    return system.model().plant(next(iter(system.parameter_sets)))


@pytest.fixture(scope="module", params=["fivebar-compound", "fivebar-spherical", "furuta"])
def plant(request):
    return shipped(request.param)


def test_inner_loop_makes_actuated_accelerations_exact(plant, rng):
    plant = plant.interpreted  # one-off evaluations: the generated code run as Python
    lin = linearize(plant, "upright")
    ctrl = pfl(plant, lin, lqr(lin, np.eye(plant.nx), np.eye(plant.nu)))
    nq = len(plant.output_names)
    for _ in range(10):
        x = lin.x_eq + np.concatenate([rng.uniform(-0.1, 0.1, nq), rng.uniform(-0.5, 0.5, nq)])
        v, u = rng.normal(size=ctrl.actuated.size), np.empty(plant.nu)
        plant.code.pfl_input(x, v, plant.p, ctrl.actuated, np.zeros(nq), u)
        np.testing.assert_allclose(plant.rhs(x, u)[nq + ctrl.actuated], v, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("name", [pytest.param("fivebar-compound", marks=pytest.mark.slow),
                                  pytest.param("fivebar-spherical", marks=pytest.mark.slow), "furuta"])
def test_pfl_and_lqr_agree_to_first_order(name):  # the closed chains' runs compile loops of their own: slow
    plant = shipped(name)
    lin = linearize(plant, "upright")
    K = lqr(lin, parse_matrix("blockdiag(8 I, 0.2 I)", lin.nx, "Q"), np.eye(lin.nu))
    P = pfl(plant, lin, K)
    dx = np.zeros(lin.nx)
    dx[1] = 1e-5
    a = simulate(plant, lin.x_eq + dx, duration=1.0, controller=K)
    b = simulate(plant, lin.x_eq + dx, duration=1.0, controller=P)
    amp = np.abs(a.x - lin.x_eq).max()
    assert np.abs(a.x - b.x).max() < 1e-3 * amp  # differences are second order in the amplitude


def test_perturbed_parameters_keep_lengths_and_are_seeded():
    ps = get_system("fivebar-spherical").model().parameters("cicese2020")
    a, b, c = ps.perturbed(0.2, 7), ps.perturbed(0.2, 7), ps.perturbed(0.2, 8)
    assert a.values == b.values and a.values != c.values
    for k, v in ps.values.items():
        if ps.units[k] in ("m", "m/s^2"):
            assert a.values[k] == v
        elif v != 0:
            assert 0.8 * v <= a.values[k] <= 1.2 * v


@pytest.mark.slow
def test_impulsive_disturbance_changes_momentum():
    plant = get_system("fivebar-compound").model().plant("cicese2020")
    W = np.zeros((101, 3))
    W[10, 1] = 0.002 / 1e-3  # 0.002 N·m·s on q3 during one sample
    r = simulate(plant, np.zeros(6), duration=0.1, disturbance=W)
    M = plant.compiled.mass(r.x[11], plant.p)
    momentum = M @ r.x[11, 3:]
    assert momentum[1] == pytest.approx(0.002, rel=0.05)
    assert r.meta["disturbance_peak"] == pytest.approx(2.0)


@pytest.mark.slow
def test_uncertainty_estimate_is_compensated():
    """A constant disturbance torque on the actuated joints is cancelled when γ̂ equals it."""
    plant = get_system("fivebar-compound").model().plant("cicese2020-lowfriction")
    lin = linearize(plant, "upright")
    K = lqr(lin, parse_matrix("blockdiag(8 I, 0.2 I)", lin.nx, "Q"), np.eye(2))
    w = np.array([0.05, 0.0, -0.03])
    off = simulate(plant, np.zeros(6), duration=5.0, controller=pfl(plant, lin, K), disturbance=lambda t: w)
    on = simulate(plant, np.zeros(6), duration=5.0, controller=pfl(plant, lin, K, gamma=-w), disturbance=lambda t: w)
    assert np.abs(off.x[-1, :3]).max() > 1e-3  # the unmodelled torque leaves an offset
    assert np.abs(on.x[:, :3]).max() < 1e-9  # compensated exactly: the state never moves
