"""Model-copy observers (issue 4): sliding-mode with uncertainty estimate, nonlinear Luenberger,
observer-based control, offline identification; kernel against the reference path."""

import numpy as np
import pytest

from pendulab import experiment
from pendulab.analysis.linearize import linearize
from pendulab.errors import ConfigError, DesignError
from pendulab.estimation.model_observer import nonlinear_luenberger, sliding_mode_observer
from pendulab.mechanics.friction import Coulomb, Dahl, JointFriction
from pendulab.sim import Encoder, observe, simulate
from pendulab.sim.reference import simulate_reference
from pendulab.systems import resolve


@pytest.fixture(scope="module")
def fivebar():
    return resolve("fivebar", "cicese2020")


def _gamma(t):
    return np.column_stack([0.15 * np.sin(2 * np.pi * t), 0 * t])


@pytest.mark.slow  # the main suite compares fivebar-friction-id's loop (tests/test_reference.py)
@pytest.mark.parametrize("continuous, model_at, order", [(False, "estimate", "multiply-then-filter"),
                                                        (False, "measured", "filter-then-multiply"),
                                                        (True, "plant", "multiply-then-filter")])
def test_kernel_equals_reference_with_observer_and_friction(fivebar, continuous, model_at, order):
    obs = sliding_mode_observer(fivebar, [100, 100], [2500, 2500], [150, 60], wc=80.0, model_at=model_at,
                                continuous=continuous, uncertainty_order=order)
    fr = JointFriction({"q1": (Coulomb(0.01),), "q5": (Dahl(2.0, 0.02),)})
    kw = dict(duration=0.3, dt=1e-3, substeps=2, observer=obs, xhat0=[0.01, -0.01, 0, 0], friction=fr,
              encoder=Encoder(), u_ff=lambda t: [0.05 * np.sin(6 * t), 0.1 * np.cos(4 * t)],
              disturbance=lambda t: -_gamma(np.array([t]))[0])
    r = simulate(fivebar, np.zeros(4), seed=3, **kw)
    ref = simulate_reference(fivebar, np.zeros(4), seed=3, **kw)
    for a, b in ((r.x, ref.x), (r.xhat, ref.xhat), (r.y, ref.y), (r.gamma_hat, ref.gamma_hat)):
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-10)


@pytest.mark.slow  # the main suite replays an observer through `pendulab identify friction` (tests/test_cli.py)
def test_offline_observer_is_the_loops_observer(fivebar):
    obs = sliding_mode_observer(fivebar, [100, 100], [2500, 2500], [300, 40], wc=50.0, substeps=4)
    r = simulate(fivebar, np.zeros(4), duration=1.0, substeps=4, observer=obs, xhat0=[0.02, 0, 0, 0],
                 disturbance=lambda t: -_gamma(np.array([t]))[0], encoder=Encoder())
    rec = observe(obs, r.t, r.y, r.u, xhat0=[0.02, 0, 0, 0])
    np.testing.assert_allclose(rec.xhat, r.xhat, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rec.gamma_hat, r.gamma_hat, rtol=0, atol=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("order", ["multiply-then-filter", "filter-then-multiply"])
def test_uncertainty_orders_filter_the_named_factor(fivebar, order):
    """γ̂ at sample k + 1 is the low-pass of the period-k force (pendulab's order) or −M̂(x̂ at k + 1) times the
    low-pass of the period-k injection C3 sign(e1) (B eq. 50's), rebuilt here from the recorded injection."""
    from pendulab.estimation.filters import Butterworth

    obs = sliding_mode_observer(fivebar, [100, 100], [2500, 2500], [300, 40], wc=50.0, uncertainty_order=order)
    r = simulate(fivebar, np.zeros(4), duration=1.0, substeps=2, observer=obs, xhat0=[0.02, 0, 0, 0],
                 disturbance=lambda t: -_gamma(np.array([t]))[0], u_ff=lambda t: [0.1 * np.sin(5 * t), 0.0])
    M = np.array([fivebar.compiled.mass(x, fivebar.p) for x in r.xhat])
    if order == "multiply-then-filter":
        low = Butterworth(50.0).filter(r.t, r.injection)
    else:
        acc = -np.linalg.solve(M[1:], r.injection[:-1, :, None])[..., 0]  # period k's force is −M̂(x̂ at k + 1) a
        low = -np.einsum("kij,kj->ki", M[1:], Butterworth(50.0).filter(r.t[:-1], acc))
        low = np.vstack([low, np.zeros((1, 2))])
    np.testing.assert_allclose(r.gamma_hat[1:], low[:-1], rtol=1e-9, atol=1e-12)
    other = "filter-then-multiply" if order == "multiply-then-filter" else "multiply-then-filter"
    r2 = simulate(fivebar, np.zeros(4), duration=1.0, substeps=2, xhat0=[0.02, 0, 0, 0],
                  observer=sliding_mode_observer(fivebar, [100, 100], [2500, 2500], [300, 40], wc=50.0,
                                                 uncertainty_order=other),
                  disturbance=lambda t: -_gamma(np.array([t]))[0], u_ff=lambda t: [0.1 * np.sin(5 * t), 0.0])
    np.testing.assert_array_equal(r2.xhat, r.xhat)  # the order changes the estimate γ̂ only
    assert np.abs(r2.gamma_hat - r.gamma_hat).max() > 1e-4


@pytest.mark.slow
@pytest.mark.parametrize("name", ["fivebar-observer", "fivebar-observer-fast"])
def test_induced_uncertainty_experiments(name):
    """B §3.4: error below 1e-3 rad within 0.5 s for λ = −50, γ̂ NRMSE below 10 % after the transient."""
    run = experiment.run(name)
    assert run.passed, [(c.name, c.value) for c in run.checks]
    if name == "fivebar-observer-fast":
        r = run.result
        late = r.t >= 0.5
        assert np.abs(r.x - r.xhat)[late, :2].max() < 1e-3
        assert any("NRMSE" in c.name and c.value < 0.10 for c in run.checks)


@pytest.mark.slow
@pytest.mark.parametrize("name, tol", [("fivebar-friction-id", 0.05), ("fivebar-friction-id-dahl", 0.10)])
def test_friction_identification_recovers_the_truth(name, tol):
    """B §4.3 on a simulated five-bar whose friction is known, with encoder quantization."""
    run = experiment.run(name)
    assert run.result.meta["encoder_resolution"] > 0
    rel = [c.value for c in run.checks if c.name.startswith("relative error")]
    assert len(rel) == 4 and max(rel) < tol


@pytest.mark.slow
def test_nonlinear_luenberger_converges_far_from_the_design_point():
    plant = resolve("furuta", "unam2020")
    lin = linearize(plant, "upright")
    for continuous, tol in ((True, 1e-6), (False, 1e-3)):  # analog; digital at 1 kHz (intersample error)
        obs = nonlinear_luenberger(plant, lin, [-20, -25, -30, -35], continuous=continuous)
        r = simulate(plant, [0.0, 2.5, 0.0, 0.0], duration=1.5, observer=obs, xhat0=[0.1, 2.3, 0.0, 0.0])
        assert np.abs(r.x - r.xhat)[-1].max() < tol
        assert np.abs(r.x[:, 1] - np.pi).max() > 0.5  # the motion is far from the linearization point


@pytest.mark.slow
def test_gamma_compensation_cancels_a_constant_torque():
    """B §5.4: the PFL controller fed the observer's γ̂ rejects an unknown constant load on q1."""
    cfg = experiment.load("fivebar-compound-pfl")
    cfg["model"].pop("perturbation")
    cfg.pop("disturbance")
    cfg["observer"] = {"type": "sliding-mode", "C1": 100, "C2": 2500, "C3": "diag(170, 20, 80)", "wc": 50.0}
    setup = experiment.build(cfg)
    load = np.zeros((int(round(setup.loop["duration"] / setup.loop["dt"])) + 1, 3))
    load[:, 0] = -0.08  # unknown constant torque on q1 (N m)
    finals = {}
    for comp in (False, True):
        loop = {**setup.loop, "disturbance": load, "compensate": comp}
        r = simulate(setup.sim_plant, setup.x0, seed=1, **loop)
        finals[comp] = np.abs(r.deviation()[-1, 0])
    assert finals[True] < 0.2 * finals[False]


def test_bad_observer_input():
    plant = resolve("fivebar", "cicese2020")
    with pytest.raises(DesignError, match="must be diagonal"):
        sliding_mode_observer(plant, [[10, 1], [0, 10]], [25, 25], [1, 1])
    with pytest.raises(DesignError, match="every gain must be > 0"):
        sliding_mode_observer(plant, [10, 10], [25, -25], [1, 1])
    with pytest.raises(DesignError, match="measures 2 positions"):
        sliding_mode_observer(plant, [10, 10, 10], [25, 25, 25], [1, 1, 1])
    with pytest.raises(DesignError, match="model_at"):
        sliding_mode_observer(plant, [10, 10], [25, 25], [1, 1], model_at="nowhere")
    obs = sliding_mode_observer(plant, [10, 10], [25, 25], [1, 1], wc=4000.0)
    with pytest.raises(DesignError, match="Nyquist rate"):
        simulate(plant, np.zeros(4), duration=0.1, dt=1e-3, observer=obs)
    with pytest.raises(ConfigError, match="row 3.*unsorted"):
        observe(obs, [0, 1e-3, 2e-3, 1e-3], np.zeros((4, 2)), np.zeros((4, 2)))
    with pytest.raises(ConfigError, match="u has 3 rows"):
        observe(obs, [0, 1e-3, 2e-3, 3e-3], np.zeros((4, 2)), np.zeros((3, 2)))
