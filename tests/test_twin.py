"""The rig's digital twin (PWM, dead zone, current limit, missed counts, link and watchdog) and the
discrete design at the rig's rate (Van Loan's sampled cost, the delay-aware LQR)."""

from types import SimpleNamespace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pendulab import experiment
from pendulab.analysis.linearize import linearize
from pendulab.control.statefeedback import delayed_model, dlqr, lqr, sampled_cost
from pendulab.errors import ConfigError, DesignError
from pendulab.experiment.sweep import parse_vary
from pendulab.sim import Link, simulate, simulate_reference
from pendulab.sim.blocks.base import Context
from pendulab.sim.blocks.current_limit import CurrentLimit
from pendulab.sim.blocks.deadband import Deadband
from pendulab.sim.blocks.link import LinkBlock
from pendulab.sim.blocks.missed_counts import MissedCounts
from pendulab.sim.blocks.pwm import Pwm
from pendulab.sim.blocks.quantizer import Encoder, Quantizer
from pendulab.sim.interpreted import Hooks

Q_THESIS = 100 * np.diag([25.0, 25.0, 1.0, 1.0])


def context(plant, nu=1):
    return Context(plant=plant, dt=1e-3, t=np.zeros(1), nx=plant.nx, nu=nu, nq=plant.nx // 2, x_ref=np.zeros(plant.nx),
                   u_ref=np.zeros(nu), ny=2, C=np.eye(2, plant.nx))


def command(plant, block, u, k=0, seed=0, z=None, x=None, p=None):
    """The block's command hook on ``plant``, its kernel run as Python, on ``u``; returns (u, its state, the
    signals)."""
    hooks = Hooks(plant, 2, [block])
    z = hooks.start(block) if z is None else z
    s = SimpleNamespace(u=np.array(u, float), k=k, r=k, seed=seed, x=x, p=p, rec={"LINK": np.zeros((k + 1, 2))})
    hooks.run(block, "command", z, s)
    return s.u, z, s



def test_pwm_clips_to_the_supply_exactly_and_rounds_within_half_an_lsb(furuta):
    block = Pwm.build((24.0, 10), context(furuta))
    lsb = 24.0 / 2 ** 10
    for v in np.linspace(-40, 40, 4001):
        u, _, _ = command(furuta, block, [v])
        target = np.clip(v, -24, 24)
        assert abs(u[0] - target) <= lsb / 2 + 1e-12
        assert abs(u[0] / lsb - round(u[0] / lsb)) < 1e-9  # a whole number of counts
    assert command(furuta, block, [30.0])[0][0] == 24.0 and command(furuta, block, [-1e9])[0][0] == -24.0
    with pytest.raises(ConfigError, match="supply_voltage = -1"):
        Pwm.build((-1.0, 10), context(furuta))
    with pytest.raises(ConfigError, match="pwm_bits = 0"):
        Pwm.build((24.0, 0), context(furuta))
    with pytest.raises(ConfigError, match="pwm_bits needs actuator.supply_voltage"):
        Pwm.from_config({"actuator": {"pwm_bits": 10}})


def test_pwm_refuses_an_input_that_is_not_a_voltage(furuta):
    torque = SimpleNamespace(name="arm", input_units=("N m",))
    with pytest.raises(ConfigError, match=r"supply_voltage: .*\['N m'\]"):
        Pwm.build((24.0, 10), SimpleNamespace(plant=torque))


def test_dead_zone_swallows_the_band_and_is_continuous(furuta):
    block = Deadband.build(0.2, context(furuta))
    assert [command(furuta, block, [v])[0][0] for v in (0.0, 0.1999, -0.2, 0.5, -0.5, 24.0)] == pytest.approx(
        [0.0, 0.0, 0.0, 0.3, -0.3, 23.8], abs=1e-15)
    assert Deadband.build(0.0, context(furuta)) is None
    with pytest.raises(ConfigError, match="deadband = -0.1"):
        Deadband.build(-0.1, context(furuta))


def test_current_limit_holds_the_motor_current_at_the_limit(furuta):
    block = CurrentLimit.build(5.0, context(furuta))
    names = furuta.compiled.param_names
    R, ke = furuta.p[names.index("R")], furuta.p[names.index("ke")]
    for speed in (0.0, 30.0, -50.0):
        x = np.array([0.0, np.pi, speed, 0.0])
        for v in (-24.0, 0.0, 24.0):
            u, _, _ = command(furuta, block, [v], x=x, p=furuta.p)
            current = (u[0] - ke * speed) / R
            assert abs(current) <= 5.0 + 1e-12
            assert u[0] == v or abs(abs(current) - 5.0) < 1e-12  # untouched, or exactly at the limit
    with pytest.raises(ConfigError, match="current_limit = 0"):
        CurrentLimit.build(0, context(furuta))


def test_missed_counts_drift_by_whole_counts_against_the_motion_reproducibly(furuta):
    ctx = context(furuta)
    Quantizer.build(Encoder(500, 4), ctx)
    q = 2 * np.pi / 2000
    with pytest.raises(ConfigError, match="needs an encoder"):
        MissedCounts.build(0.1, context(furuta))

    def readings(rate, seed):
        block = MissedCounts.build(rate, ctx)
        hooks = Hooks(furuta, 2, [block])
        z, out = hooks.start(block), []
        for k in range(2000):
            s = SimpleNamespace(y=np.array([q * np.floor(k * 0.3 + 0.5), 0.0]), k=k, seed=seed)
            truth = s.y.copy()
            hooks.run(block, "sample", z, s)
            out.append(s.y - truth)
        return np.array(out)

    drift = readings(0.05, 7)
    counts = np.round(drift / q)
    assert np.allclose(drift / q, counts, atol=1e-6) and np.all(np.diff(counts[:, 0]) <= 0)  # counts lost, never won
    assert np.all(drift[:, 1] == 0)  # a channel that does not move loses nothing
    assert 0 < -drift[-1, 0] / q < 2000 * 0.3 * 0.05 * 2
    assert np.array_equal(drift, readings(0.05, 7)) and not np.array_equal(drift, readings(0.05, 8))


def test_link_drops_in_bursts_reproducibly_and_holds_or_zeros(furuta):
    link = Link(drop_rate=0.05, burst_length=4, on_drop="hold")
    block = LinkBlock.build(link, context(furuta))
    z, lost, applied = Hooks.start(block), [], []
    for k in range(40000):
        u, z, s = command(furuta, block, [float(k)], k=k, seed=3, z=z)
        lost.append(s.rec["LINK"][k, 0] == 0)
        applied.append(u[0])
    lost, applied = np.array(lost), np.array(applied)
    assert abs(lost.mean() - 0.05) < 0.01
    starts = np.flatnonzero(np.diff(lost.astype(int)) == 1) + 1
    ends = np.flatnonzero(np.diff(lost.astype(int)) == -1) + 1
    runs = ends[: len(starts)] - starts[: len(ends)] if starts[0] < ends[0] else None
    assert runs is not None and set(runs.tolist()) <= {4, 8, 12}  # bursts of 4 (back to back at most)
    held = np.flatnonzero(lost)
    assert np.all(applied[held] < held)  # a lost command holds an earlier one
    again = LinkBlock.build(link, context(furuta))
    z2 = Hooks.start(again)
    assert [command(furuta, again, [1.0], k=k, seed=3, z=z2)[2].rec["LINK"][k, 0] == 0 for k in range(200)] == lost[:200].tolist()
    zero = LinkBlock.build(Link(drop_rate=0.05, burst_length=4, on_drop="zero"), context(furuta))
    z3 = Hooks.start(zero)
    out = np.array([command(furuta, zero, [5.0], k=k, seed=3, z=z3)[0][0] for k in range(2000)])
    assert np.all(out[lost[:2000]] == 0.0) and np.all(out[~lost[:2000]] == 5.0)
    for bad, field in ((dict(drop_rate=1.0), "drop_rate"), (dict(burst_length=0), "burst_length"),
                       (dict(on_drop="last"), "on_drop"), (dict(watchdog_samples=-1), "watchdog_samples")):
        with pytest.raises(ConfigError, match=f"link.{field}"):
            Link(**bad)


def test_watchdog_sets_zero_volts_within_its_samples_and_latches(furuta):
    block = LinkBlock.build(Link(drop_rate=0.02, burst_length=30, watchdog_samples=10), context(furuta))
    z, rows = Hooks.start(block), []
    for k in range(3000):
        u, z, s = command(furuta, block, [7.0], k=k, seed=11, z=z)
        rows.append((s.rec["LINK"][k, 0], s.rec["LINK"][k, 1], u[0]))
    rows = np.array(rows)
    first_loss = int(np.flatnonzero(rows[:, 0] == 0)[0])
    trip = int(np.flatnonzero(rows[:, 1] == 1)[0])
    assert trip == first_loss + 9  # the 10th sample without a command
    assert np.all(rows[trip:, 2] == 0.0) and np.all(rows[trip:, 1] == 1.0)  # latched, though commands come back
    assert np.any(rows[trip:, 0] == 1)


def test_the_compiled_twin_equals_the_reference_loop():
    setup = experiment.build("furuta-delay")
    run = simulate(setup.sim_plant, setup.x0, seed=setup.seed, **setup.loop)
    ref = simulate_reference(setup.sim_plant, setup.x0, seed=setup.seed, **setup.loop)
    for name in ("x", "u", "y", "link"):
        assert np.array_equal(getattr(run, name), getattr(ref, name)), name
    assert np.allclose(run.xhat, ref.xhat, rtol=1e-12, atol=1e-12)  # NumPy's matrix products round differently
    assert 0 < (run.link[:, 0] == 0).sum() < 0.03 * run.t.size and run.link[:, 1].max() == 0


def test_van_loan_sampled_cost_is_the_continuous_integral(furuta):
    lin = linearize(furuta, "upright")
    Q, R, dt = Q_THESIS, np.eye(1), 0.01
    Ad, Bd, Qd, Rd, Nd = sampled_cost(lin.A, lin.B, Q, R, dt)
    x0, u0 = np.array([0.1, -0.2, 0.3, 0.5]), np.array([1.3])
    sol = solve_ivp(lambda t, z: np.r_[lin.A @ z[:4] + lin.B @ u0, z[:4] @ Q @ z[:4] + u0 @ R @ u0], (0, dt),
                    np.r_[x0, 0.0], rtol=1e-12, atol=1e-14)
    assert x0 @ Qd @ x0 + 2 * x0 @ Nd @ u0 + u0 @ Rd @ u0 == pytest.approx(sol.y[4, -1], rel=1e-9)
    assert np.allclose(sol.y[:4, -1], Ad @ x0 + Bd @ u0, atol=1e-10)
    Kc = lqr(lin, Q, R).K
    gap = [np.abs(dlqr(lin, Q, R, 1 / rate).K - Kc).max() / np.abs(Kc).max() for rate in (100, 1000, 10000)]
    assert gap[0] > gap[1] > gap[2] and 5 < gap[1] / gap[2] < 20 and gap[2] < 0.01  # the same Q, R at any rate


def test_delay_aware_design_is_optimal_and_stable_where_the_plain_one_is_not(furuta):
    lin = linearize(furuta, "upright")
    dt, d = 1 / 200, 3
    plain, aware = dlqr(lin, Q_THESIS, 1.0, dt), dlqr(lin, Q_THESIS, 1.0, dt, d)
    Ad, Bd, Qd, Rd, Nd = sampled_cost(lin.A, lin.B, Q_THESIS, np.eye(1), dt)
    A, B = delayed_model(Ad, Bd, d)
    K = np.hstack([aware.K, aware.K_history])
    assert np.abs(np.linalg.eigvals(A - B @ K)).max() < 1
    assert np.abs(np.linalg.eigvals(A - B @ np.hstack([plain.K, np.zeros((1, d))]))).max() > 1
    # the cost the design minimizes: the continuous one, with the input that acts over each period (z's last slot)
    E = np.zeros((5, A.shape[0]))
    E[:4, :4], E[4, -1] = np.eye(4), 1.0
    G = E.T @ np.block([[Qd, Nd], [Nd.T, Rd]]) @ E

    def cost(gain):
        from scipy.linalg import solve_discrete_lyapunov

        Acl = A - B @ gain
        return np.trace(solve_discrete_lyapunov(Acl.T, G))

    rng = np.random.default_rng(0)
    best = cost(K)
    for _ in range(20):
        nearby = K * (1 + 1e-3 * rng.standard_normal(K.shape))
        assert np.abs(np.linalg.eigvals(A - B @ nearby)).max() < 1 and cost(nearby) > best
    with pytest.raises(DesignError, match="delay_samples = -1"):
        dlqr(lin, Q_THESIS, 1.0, dt, -1)


def test_vary_names_a_key_of_the_experiment():
    v = parse_vary("actuator.delay_samples=0:5")
    assert (v.table, v.key, v.values) == ("actuator", "delay_samples", (0, 1, 2, 3, 4, 5))
    assert parse_vary("controller.delay_aware=false,true").values == (False, True)
    assert parse_vary("drop_rate=0,0.01").values == (0.0, 0.01)
    for text, match in (("delay_samples=0:3", r"tables \['actuator', 'sensors'\]"),
                        ("actuator.delay_sample=0:3", "did you mean 'delay_samples'"),
                        ("actuator.delay_samples=3:1", "empty"), ("actuator.delay_samples", "KEY=VALUES"),
                        ("controller.delay_aware=yes", "true or false"), ("linkk.drop_rate=0", "did you mean 'link'")):
        with pytest.raises(ConfigError, match=match):
            parse_vary(text)


def test_params_notes_that_the_motor_constants_disagree():
    from pendulab.params import load_parameter_set
    from pendulab.systems import get_system

    system = get_system("furuta")
    (note,) = load_parameter_set(system, "unam2020").notes()
    assert "km/ke = 1.96" in note and "1.96× more" in note
    assert load_parameter_set(system, "unam2020").values["i_peak"] == 5.0
    consistent = load_parameter_set(system, "unam2020").with_values(ke=0.09501)
    assert consistent.notes() == []


@pytest.mark.slow
def test_the_sweep_shows_the_delay_aware_design_holding_where_the_plain_one_fails(tmp_path):
    import json

    from test_cli import cli

    out = json.loads(cli("montecarlo", "furuta-delay", "--n", "16", "--vary", "actuator.delay_samples=4", "--vary",
                         "controller.delay_aware=false,true",
                         "--out", str(tmp_path / "sweep"), "--no-plots", "--json").stdout)
    cells = {c["controller.delay_aware"]: c for c in out["sweep"]["cells"]}
    assert cells[False]["success_rate"] < 0.5 and cells[True]["success_rate"] == 1.0
    assert (tmp_path / "sweep" / "sweep.csv").read_text().startswith("actuator.delay_samples,controller.delay_aware,")
    assert (tmp_path / "sweep" / "cells" / "02" / "samples.csv").exists()


def test_the_predictor_estimates_the_state_now_across_a_measurement_delay(tmp_path):
    text = """name = "predict"
[model]
name = "furuta"
parameter_set = "unam2020"
[simulation]
duration = 4.0
sample_rate = 200.0
initial_state = [0.0, 175.0, 0.0, 0.0]
angle_unit = "deg"
seed = 1
[controller]
type = "dlqr"
Q = "100*diag(25, 25, 1, 1)"
R = 1
[observer]
type = "luenberger"
poles = [-40.0, -45.0, -50.0, -55.0]
discrete = true
predict = true
[actuator]
limit = 24.0
[sensors]
delay_samples = 3
"""
    path = tmp_path / "predict.toml"
    path.write_text(text)
    errors = {}
    for predict in (True, False):
        path.write_text(text.replace("predict = true", f"predict = {str(predict).lower()}"))
        setup = experiment.build(path)
        run = simulate(setup.sim_plant, setup.x0, seed=1, **setup.loop)
        errors[predict] = np.abs(run.x - run.xhat)[100:].max()
        if predict:
            ref = simulate_reference(setup.sim_plant, setup.x0, seed=1, **setup.loop)
            assert np.allclose(run.xhat, ref.xhat, rtol=0, atol=1e-12) and np.allclose(run.x, ref.x, rtol=0, atol=1e-12)
            assert run.meta["observer"].get("predict") and np.abs(run.deviation()[-1]).max() < 0.01
    assert errors[True] < errors[False] / 10  # the plain observer estimates the state 3 samples ago
    path.write_text(text.replace("delay_samples = 3", "delay_samples = 0"))
    with pytest.raises(ConfigError, match="observer.predict = true predicts across a measurement delay"):
        setup = experiment.build(path)
        simulate(setup.sim_plant, setup.x0, seed=1, **setup.loop)
