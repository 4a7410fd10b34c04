"""Friction library (issue 4): component laws, stick-slip that integrates correctly, energy balance, config errors."""

import numpy as np
import pytest

from pendulab.errors import ConfigError
from pendulab.mechanics.friction import Coulomb, Dahl, JointFriction, LuGre, Stiction, Stribeck, Viscous
from pendulab.mechanics.templates import friction as kernel
from pendulab.sim import simulate
from pendulab.systems import resolve


@pytest.fixture(scope="module")
def fivebar():
    plant = resolve("fivebar", "cicese2020")
    # no parameter-set friction: the library's is the only one
    return plant.model.plant(plant.params.with_values(fv1=0.0, fv5=0.0))


def test_component_laws():
    vis = JointFriction({"q1": (Viscous(0.3),)})
    assert vis.force(["q1"], [2.0])[0] == pytest.approx(0.6)
    smooth = JointFriction({"q1": (Coulomb(0.1, smooth=0.01),)})
    assert smooth.force(["q1"], [1.0])[0] == pytest.approx(0.1 * np.tanh(100.0))
    st = Stribeck(fc=0.1, fs=0.3, vs=0.5, delta=2.0)
    f = JointFriction({"q1": (st,)}).force(["q1"], [-0.5])[0]
    assert f == pytest.approx(-(0.1 + 0.2 * np.exp(-1.0)))
    # inside the stick band a Karnopp component reports its breakaway level instead of a force
    kind, P = st.row()
    assert kernel.component_force(kind, np.array(P), 1e-5, 0.0) == (0.0, 0.0, 0.3)


def test_dahl_and_lugre_reach_their_steady_states():
    """Integrating ż at constant rate v: Dahl F → fc sign v; LuGre F → g(v) sign v + σ2 v."""
    for comp, expected in ((Dahl(sigma0=50.0, fc=0.2), 0.2),
                           (LuGre(sigma0=100.0, sigma1=1.0, sigma2=0.05, fc=0.1, fs=0.2, vs=0.1),
                            0.1 + 0.1 * np.exp(-(0.3 / 0.1) ** 2) + 0.05 * 0.3)):
        kind, P = comp.row()
        P = np.array(P + [0.0] * (6 - len(P)))
        z, v, h = 0.0, 0.3, 1e-4
        for _ in range(20000):
            _, zd, _ = kernel.component_force(kind, P, v, z)
            z += h * zd
        assert kernel.component_force(kind, P, v, z)[0] == pytest.approx(expected, rel=1e-6)


def test_coulomb_stick_slip_comes_to_rest_without_chattering(fivebar):
    """A linkage thrown with Coulomb friction on both joints stops and stays stopped: no drift, no
    chatter across v = 0 (exact sign alone would chatter at the step size)."""
    fr = JointFriction({"q1": (Coulomb(0.01),), "q5": (Coulomb(0.02),)})
    r = simulate(fivebar, [0.0, 0.0, 3.0, 0.0], duration=3.0, dt=1e-3, friction=fr)
    last = r.t > 2.0
    assert np.abs(r.x[last, 2:]).max() < 1e-9
    assert np.ptp(r.x[last, :2], axis=0).max() < 1e-9


def test_stuck_below_breakaway_and_sliding_above(fivebar):
    fr = JointFriction({"q1": (Stiction(fs=0.05, fc=0.03),), "q5": (Stiction(fs=0.05, fc=0.03),)})
    held = simulate(fivebar, np.zeros(4), duration=1.0, u_ff=[0.02, 0.0], friction=fr)
    assert np.abs(held.x[:, :2]).max() < 1e-9
    moved = simulate(fivebar, np.zeros(4), duration=1.0, u_ff=[0.2, 0.0], friction=fr)
    assert np.abs(moved.x[-1, 0]) > 0.1


def test_energy_lost_equals_friction_work(fivebar):
    """E(0) − E(T) = ∫ Σ F_j q̇_j dt for viscous + smooth Coulomb on q1 and Stribeck on q5 (no input)."""
    fr = JointFriction({"q1": (Viscous(0.002), Coulomb(0.005, smooth=0.05)),
                        "q5": (Stribeck(fc=0.01, fs=0.02, vs=0.3),)})
    r = simulate(fivebar, [0.1, -0.1, 2.0, -1.0], duration=1.0, dt=2e-4, friction=fr)
    E = np.array([fivebar.energy(x) for x in r.x])
    F = np.array([fr.force(["q1", "q5"], x[2:]) for x in r.x])
    moving = np.abs(r.x[:, 3]).min() > 1e-3  # the Stribeck joint must not have stuck in this window
    assert moving
    power = (F * r.x[:, 2:]).sum(axis=1)
    work = np.sum(0.5 * (power[1:] + power[:-1]) * np.diff(r.t))
    assert E[0] - E[-1] == pytest.approx(work, rel=1e-4)


@pytest.mark.parametrize("table, match", [
    ({"q1": {"model": "dhal", "sigma0": 1, "fc": 1}}, "did you mean 'dahl'"),
    ({"q1": {"model": "dahl", "sigma0": 1}}, "needs fc"),
    ({"q1": {"model": "coulomb", "fc": 0.1, "fcc": 2}}, "fcc"),
    ({"q1": {"model": "stiction", "fs": 0.1, "fc": 0.2}}, "breakaway level must be >= the kinetic"),
    ({"q1": {"model": "viscous", "fv": -1.0}}, "must be >= 0"),
    ({"q1": {"model": "dahl", "sigma0": "a", "fc": 1}}, "must be a number"),
])
def test_config_errors_name_field_and_rule(table, match):
    with pytest.raises(ConfigError, match=match):
        JointFriction.from_config(table).table(["q1", "q5"])


def test_unknown_joint_is_refused(fivebar):
    fr = JointFriction.from_config({"q3": {"model": "viscous", "fv": 0.1}})
    with pytest.raises(ConfigError, match="friction joint.*'q3'"):
        simulate(fivebar, np.zeros(4), duration=0.1, friction=fr)

