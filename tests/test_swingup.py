"""Swing-up and catch (issue 7): energy swing-up, supervisor, region of attraction, robustness."""

import numpy as np
import pytest

from pendulab import experiment
from pendulab.analysis.roa import ellipsoid_samples, estimate_roa
from pendulab.control.swingup import energy_swing_up, supervisor
from pendulab.errors import ConfigError, DesignError
from pendulab.experiment.montecarlo import MonteCarloSpec, drawn_plants
from pendulab.sim import simulate
from pendulab.sim.batch import BatchMetric, converges, simulate_batch
from pendulab.sim.reference import simulate_reference


@pytest.fixture(scope="module")
def swingup():
    return experiment.build("furuta-swingup")  # estimates the region of attraction: once per module


@pytest.fixture(scope="module")
def nominal(swingup):
    return experiment.run_setup(swingup)


@pytest.mark.slow  # the swing-up loop compiles for long
def test_nominal_swing_up_reaches_and_keeps_upright(nominal):
    run = nominal
    assert run.passed, [(c.name, c.value) for c in run.checks]
    r = run.result
    dev = r.deviation()[:, 1]
    settled = [c.value for c in run.checks if c.name.startswith("time q2")][0]
    assert settled < 10.0 and np.abs(dev[r.t >= settled]).max() < np.deg2rad(2.0)
    assert np.abs(r.u).max() <= 24.0 + 1e-12 and np.abs(r.x[:, 0]).max() < np.pi
    assert r.mode[0] == 0 and r.mode[-1] == 1  # swing-up first, balancing at the end


@pytest.mark.slow  # the swing-up loop compiles for long
def test_swing_up_pumps_energy_to_the_upright_level(swingup, nominal):
    """Before the hand-over the pendulum energy (model energy less the arm's own kinetic energy)
    rises from the hanging level to within 10 % of E0."""
    r = nominal.result
    sup = swingup.controller
    plant = swingup.plant
    E = np.array([sup.swing.energy(plant, x) for x in r.x])
    assert E[5] == pytest.approx(plant.energy(r.x[5]) - 0.5 * sup.swing.Ja * r.x[5, 2] ** 2)
    k = np.argmax(r.mode > 0.5)
    assert E[0] == pytest.approx(-sup.swing.E0)
    assert abs(E[k] - sup.swing.E0) < 0.1 * sup.swing.E0


@pytest.mark.slow
def test_at_least_90_percent_of_200_perturbed_plants_swing_up(swingup):
    """±20 % masses, inertias and friction (lengths kept), nominal controller and observer."""
    spec = MonteCarloSpec(n=200, seed=7, spread=0.2)
    plant = swingup.plant
    P, _, _ = drawn_plants(swingup, spec, range(spec.n))
    loop = dict(swingup.loop)
    metric = BatchMetric("q2", threshold=np.deg2rad(2.0), settle_from=10.0, bound_channel="q1", bound=np.pi)
    res = simulate_batch(plant, np.zeros((spec.n, 4)), metric=metric, params=P, **loop)
    rate = res.success.mean()
    print(f"swing-up success over {spec.n} draws: {100 * rate:.1f} %")
    assert rate >= 0.9
    assert res.column("peak_input").max() <= 24.0 + 1e-12


@pytest.mark.slow  # a statistical check
def test_region_of_attraction_is_conservative_on_fresh_samples(swingup):
    """No start sampled inside the estimate (new seed, interior) fails to converge."""
    sup = swingup.controller
    roa = sup.roa
    assert roa is not None and roa.rho == pytest.approx(sup.rho_in)
    rng = np.random.default_rng(12345)
    X0 = sup.x_eq + ellipsoid_samples(roa.P, roa.rho, 200, rng, surface=False, cyclic=roa.cyclic)
    metric = BatchMetric("q2", threshold=np.deg2rad(2.0), settle_from=3.0)
    res = simulate_batch(swingup.plant, X0, metric=metric, duration=4.0, controller=sup.balance, u_limits=(-24, 24))
    assert res.success.all()
    # and the level just above the tested one does fail somewhere: the estimate is not vacuous
    assert (roa.success < 1).any()


@pytest.mark.slow  # the swing-up loop compiles for long
def test_kernel_equals_reference_with_supervisor(swingup):
    """To 1e-10 through the hand-over (at 3.0 s); the swing is chaotic enough that rounding
    differences grow beyond that later, so the comparison stops at 3.2 s."""
    loop = {**swingup.loop, "duration": 3.2}
    r = simulate(swingup.plant, np.zeros(4), seed=1, **loop)
    ref = simulate_reference(swingup.plant, np.zeros(4), seed=1, **loop)
    np.testing.assert_allclose(r.x, ref.x, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(r.u, ref.u, rtol=1e-10, atol=1e-10)
    np.testing.assert_array_equal(r.mode, ref.mode)
    assert (ref.mode == 1).any()  # the run includes the hand-over


@pytest.mark.slow
def test_hysteresis_falls_back_to_swing_up(swingup):
    """A hard knock during balancing drops the state out of rho_out: swing-up resumes, then catches again."""
    loop = dict(swingup.loop)
    dt = loop["dt"]

    def knock(t):  # 0.05 N m s on the pendulum over the sample at t = 6 s
        return [0.0, 0.05 / dt if abs(t - 6.0) < dt / 2 else 0.0]

    r = simulate(swingup.plant, np.zeros(4), seed=1, **{**loop, "duration": 16.0, "disturbance": knock})
    switches = r.t[np.flatnonzero(np.diff(r.mode)) + 1]
    assert len(switches) >= 3 and switches[0] < 6.0 < switches[1]
    assert r.mode[-1] == 1 and abs(r.deviation()[-1, 1]) < np.deg2rad(2.0)


def test_bad_swing_up_input(swingup):
    with pytest.raises(DesignError, match="kE = -1"):
        energy_swing_up(swingup.plant, kE=-1, limit=12)
    with pytest.raises(DesignError, match="hysteresis"):
        supervisor(swingup.controller.swing, swingup.controller.balance, 10.0, hysteresis=0.5)
    cfg = experiment.load("furuta-swingup")
    cfg["swing_up"].pop("kE")
    with pytest.raises(ConfigError, match="swing_up needs kE"):
        experiment.build(cfg)
    with pytest.raises(DesignError, match="no tested level"):
        balance = swingup.controller.balance
        estimate_roa(balance.S, balance.x_eq, converges(swingup.plant, balance, u_limits=(-0.01, 0.01)),
                     levels=[1e3, 1e4], samples=8, cyclic=swingup.controller.cyclic)


def test_region_of_attraction_sees_the_saturation_however_the_file_gives_it():
    """[actuator] limit = 24 and u_min, u_max = -24, 24 are one saturation: the hand-over level is estimated
    with it either way (it was estimated without saturation when the file gave u_min and u_max)."""
    def rho(actuator):
        cfg = experiment.load("furuta-swingup")
        cfg["actuator"] = actuator
        return experiment.build(cfg).controller.rho_in

    symmetric = rho({"limit": 24.0})
    assert rho({"u_min": -24.0, "u_max": 24.0}) == symmetric
    assert rho({}) != symmetric  # the saturation does move the estimate: the check above can fail


def test_the_pendulums_own_energy_is_the_textbook_one():
    """swing_up.energy = 'pendulum' regulates ½ (Ip + mp l²) θ̇² + mp g l cos θ on the cart-pole (θ = 0 upright):
    the pole's energy with the cart held still, whatever the cart does."""
    run = experiment.build("cartpole-swingup")
    swing, plant = run.controller.swing, run.sim_plant
    v = plant.params.values
    rng = np.random.default_rng(3)
    for x in rng.normal(0, 2, (20, 4)):
        textbook = 0.5 * (v["Ip"] + v["mp"] * v["l"] ** 2) * x[3] ** 2 + v["mp"] * v["g"] * v["l"] * np.cos(x[1])
        assert swing.energy(plant, x) == pytest.approx(textbook, rel=1e-12, abs=1e-14)
    assert swing.E0 == pytest.approx(v["mp"] * v["g"] * v["l"], rel=1e-14)
    cfg = experiment.load("reaction-wheel-swingup")
    cfg["swing_up"]["actuated"] = "psi"
    with pytest.raises(DesignError, match=r"swing-up joint 'psi': must be one of \['theta', 'phi'\]"):
        experiment.build(cfg)
    cfg["swing_up"].pop("actuated")
    cfg["swing_up"]["energy"] = "unactuated"
    with pytest.raises(DesignError, match="defines no arm inertia to leave out of its energy"):
        experiment.build(cfg)


def test_leaving_the_state_limit_fails_a_monte_carlo_rollout():
    """The ensemble's success test takes [expect]'s state limit: a cart that leaves a 0.5 m rail has failed,
    however well it catches."""
    from pendulab.experiment import montecarlo as mc

    cfg = experiment.load("cartpole-swingup")
    ok = mc.run(cfg, mc.spec_from_config(cfg, n=4))
    cfg["expect"]["bound_below"] = 0.5
    tight = mc.run(cfg, mc.spec_from_config(cfg, n=4))
    assert ok.summary()["success_rate"] == 1.0 and tight.summary()["success_rate"] == 0.0
    assert np.all(tight.column("peak_bound") > 0.5) and np.array_equal(ok.column("itae"), tight.column("itae"))


@pytest.mark.slow  # 100 plants of 10 s each, twice
@pytest.mark.parametrize("name", ["cartpole-swingup", "reaction-wheel-swingup"])
def test_a_shipped_swing_up_catches_in_nine_of_ten_perturbed_plants(name):
    """Issue 32: from hanging at rest, caught inside the region of attraction, within the input and state
    limits, in >= 90 % of 100 plants drawn ±20 % (masses, inertias, friction), on the file's [montecarlo]
    seed; the gains were chosen (or tuned) on another seed."""
    from pendulab.experiment import montecarlo as mc

    cfg = experiment.load(name)
    spec = mc.spec_from_config(cfg)
    assert (spec.n, spec.spread, spec.seed) == (100, 0.2, 11) and "N m s/rad" in spec.vary
    assert "seed 0" in cfg["description"] or "not tuned on the Monte Carlo seed" in cfg["description"]
    res = mc.run(cfg, spec)
    assert res.summary()["success_rate"] >= 0.9
    assert np.all(res.column("peak_input") <= cfg["actuator"]["limit"] + 1e-9)


def test_the_supervisor_re_anchors_only_what_the_dynamics_ignore():
    """The hand-over leaves out, and the balance re-anchors, the actuated positions the dynamics do not depend
    on: the Furuta arm, the cart, the wheel; never the acrobot's elbow, which gravity and inertia feel. With
    energy = 'total' the law regulates the model's energy (Spong's, for two swinging links)."""
    for name, cyclic in (("furuta-swingup", [1, 0, 0, 0]), ("cartpole-swingup", [1, 0, 0, 0]),
                         ("reaction-wheel-swingup", [0, 1, 0, 0])):
        assert experiment.build(name).controller.cyclic.tolist() == cyclic
    from pendulab.systems import resolve

    acrobot = resolve("acrobot", "spong1995")
    swing = energy_swing_up(acrobot, kE=1.0, limit=10.0, actuated="q2", pendulum="q1", energy="total", pfl=True)
    assert swing.cyclic(4).tolist() == [0, 0, 0, 0] and swing.Ja == 0.0
    x = np.array([0.3, -0.2, 1.0, 2.0])
    assert swing.energy(acrobot, x) == acrobot.energy(x)
    with pytest.raises(DesignError, match="swing_up.energy = 'kinetic': must be one of 'unactuated', 'pendulum'"):
        energy_swing_up(acrobot, kE=1.0, limit=10.0, actuated="q2", energy="kinetic")
    pendubot = resolve("pendubot", "spong1995")
    held = energy_swing_up(pendubot, kE=1.0, limit=10.0, energy="total", target=np.pi)  # the shoulder upright
    assert held.actuated.tolist() == [0] and held.target.tolist() == [np.pi]
    with pytest.raises(DesignError, match=r"swing_up.target = \[1.0, 2.0\]: needs one finite value per actuated"):
        energy_swing_up(pendubot, kE=1.0, limit=10.0, energy="total", target=[1.0, 2.0])
