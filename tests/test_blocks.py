"""The loop as blocks (issue 13): delays added through the block mechanism alone, user blocks,
the block contract, the generated drivers."""

import sys
import typing

import numpy as np
import pytest
from numba import njit

import pendulab as pl
from pendulab import experiment
from pendulab.errors import ConfigError
from pendulab.sim.blocks import REGISTRY
from pendulab.sim.blocks.base import PHASES, PLACEMENTS, ROLES, SIGNALS, LoopParams
from pendulab.sim.loop import prepare


@pytest.fixture(scope="module")
def design(furuta):
    lin = pl.linearize(furuta, "upright")
    return lin, pl.lqr(lin, 100 * np.diag([25.0, 25, 1, 1]), 1.0), pl.luenberger(lin, [-40, -45, -50, -55])


def test_every_block_keeps_the_contract():
    keys = [b.key for b in REGISTRY]
    assert len(keys) == len(set(keys))
    names = {}
    for b in REGISTRY:
        assert b.role in ROLES and sys.modules[b.__module__].__doc__, b.key
        assert b.placement in PLACEMENTS and b.title, f"{b.key}: declare where it runs on a rig and what it is"
        assert not b.feeds_observer or (b.placement, b.role) == ("plant", "actuator"), b.key
        assert set(b.hooks) <= set(PHASES), b.key
        for f in (*b.hooks.values(), *b.helpers):
            assert f.pendulab_kernel and f.__doc__, f"{b.key}: {f.__name__} needs the kernel marker and a docstring"
            assert names.setdefault(f.__name__, f) is f, f"two kernels are named {f.__name__}"
        unknown = b.signals() - set(SIGNALS) - set(b.records)
        assert not unknown, f"{b.key}: its hooks take {unknown}"
        assert set(b.ports.values()) <= set(SIGNALS), f"{b.key}: a port bound to no loop signal"


def test_zero_delays_are_todays_loop_bit_for_bit(furuta, design):
    lin, ctrl, obs = design
    kw = dict(duration=1.0, controller=ctrl, observer=obs, u_limits=(-24, 24), encoder=pl.Encoder(), noise_std=1e-3)
    x0 = lin.x_eq + [0, -0.1, 0, 0]
    a = pl.simulate(furuta, x0, seed=4, **kw)
    b = pl.simulate(furuta, x0, seed=4, input_delay=0, measurement_delay=0, **kw)
    for name in ("x", "xhat", "u", "y"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert "input_delay" not in b.meta["blocks"]


@pytest.mark.parametrize("d", [1, 3])
def test_delays_shift_the_open_loop_sequences(furuta, d):
    def u_ff(t):
        return 2.0 * np.sin(7.0 * t)

    kw = dict(duration=0.2, u_ff=u_ff, u_limits=(-1.5, 1.5), encoder=pl.Encoder(), noise_std=[1e-3, 2e-3])
    x0 = [0.0, 0.3, 0.0, 0.0]
    today = pl.simulate(furuta, x0, seed=2, **kw)
    late = pl.simulate(furuta, x0, seed=2, input_delay=d, **kw)
    np.testing.assert_array_equal(late.u[d:], today.u[:-d])
    np.testing.assert_array_equal(late.u[:d], 0.0)  # the operating-point input before the first command lands
    seen = pl.simulate(furuta, x0, seed=2, measurement_delay=d, **kw)
    np.testing.assert_array_equal(seen.x, today.x)
    np.testing.assert_array_equal(seen.y[d:], today.y[:-d])
    np.testing.assert_array_equal(seen.y[:d], np.tile(today.y[0], (d, 1)))


def test_reference_loop_agrees_with_delays(furuta, design):
    lin, ctrl, obs = design
    kw = dict(duration=0.4, controller=ctrl, observer=obs, u_limits=(-24, 24), encoder=pl.Encoder(), noise_std=1e-3,
              input_delay=2, measurement_delay=1)
    x0 = lin.x_eq + [0, -0.1, 0, 0]
    r, ref = pl.simulate(furuta, x0, seed=5, **kw), pl.simulate_reference(furuta, x0, seed=5, **kw)
    for name in ("x", "xhat", "u", "y"):
        np.testing.assert_allclose(getattr(r, name), getattr(ref, name), rtol=1e-10, atol=1e-10)


def test_delays_come_from_experiment_files_and_are_checked():
    cfg = experiment.load("furuta-lqr")
    cfg["actuator"]["delay_samples"] = 2
    cfg.setdefault("sensors", {})["delay_samples"] = 1
    setup = experiment.build(cfg)
    assert setup.loop["input_delay"] == 2 and setup.loop["measurement_delay"] == 1
    assert prepare(setup.sim_plant, **setup.loop).meta["blocks"][-2:] == ["saturation", "input_delay"]
    for bad in (-1, 1.5, True):
        cfg["actuator"]["delay_samples"] = bad
        with pytest.raises(ConfigError, match="delay"):
            experiment.run(cfg)


@pytest.mark.slow
def test_batch_lanes_run_delays_like_single_rollouts(furuta, design):
    lin, ctrl, _ = design
    X0 = lin.x_eq + np.array([[0, -0.1, 0, 0], [0, 0.05, 0, 0], [0, 0.12, 0, 0]])
    kw = dict(duration=2.0, controller=ctrl, u_limits=(-24, 24), input_delay=3, measurement_delay=2)
    assert prepare(furuta, **kw).config.lock_step
    metric = pl.BatchMetric("q2", settle_from=1.0)
    lanes = pl.simulate_batch(furuta, X0, metric=metric, lock_step=True, **kw)
    single = pl.simulate_batch(furuta, X0, metric=metric, lock_step=False, **kw)
    np.testing.assert_array_equal(lanes.values, single.values)
    r = pl.simulate(furuta, X0[1], seed=1, **kw)
    assert lanes.column("itae")[1] == pytest.approx(r.metrics()["states"]["q2"]["itae"], rel=1e-12)


@njit
def pd_energy(t, x, y, z, u):
    """A hand-written balance law: PD on the pendulum and the arm, with a memory of the last command."""
    u[0] = 50.0 * (x[1] - np.pi) + 4.0 * x[3] + 1.0 * x[0] + 1.5 * x[2]
    z[0] = u[0]


def pd_energy_python(t, x, y, z, u):
    u[0] = 50.0 * (x[1] - np.pi) + 4.0 * x[3] + 1.0 * x[0] + 1.5 * x[2]
    z[0] = u[0]


def test_user_controller_compiled_and_in_python_agree(furuta):
    x0 = [0.0, np.pi - 0.05, 0.0, 0.0]
    kw = dict(duration=0.5, u_limits=(-24, 24))
    fast = pl.simulate(furuta, x0, controller=pl.UserController(pd_energy, memory=1), seed=0, **kw)
    with pytest.warns(UserWarning, match="reference loop"):
        slow = pl.simulate(furuta, x0, controller=pl.UserController(pd_energy_python, memory=1), seed=0, **kw)
    np.testing.assert_allclose(fast.x, slow.x, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(fast.u, slow.u, rtol=1e-10, atol=1e-10)
    assert fast.meta["controller"]["function"] == "pd_energy"
    with pytest.raises(ConfigError, match="plain Python function"):
        pl.simulate_batch(furuta, np.array([x0]), metric=pl.BatchMetric("q2"), controller=pd_energy_python, **kw)


@pytest.mark.filterwarnings("ignore::numba.NumbaPerformanceWarning")
def test_user_observer_runs_in_the_loop(furuta, design):
    lin, ctrl, obs = design
    Ao, Bu, By = obs.sampled(1e-3)
    x_eq = lin.x_eq

    @njit
    def predictor(t, y, u, xhat):  # the shipped Luenberger predictor, written by hand on absolute states
        dev = xhat - x_eq
        xhat[:] = x_eq + Ao @ dev + Bu @ u + By @ (y - x_eq[:2])

    x0 = lin.x_eq + [0, -0.1, 0, 0]
    kw = dict(duration=0.5, controller=ctrl, u_limits=(-24, 24), encoder=pl.Encoder())
    mine = pl.simulate(furuta, x0, observer=pl.UserObserver(predictor), seed=0, **kw)
    assert mine.xhat is not None and abs(mine.deviation()[-1, 1]) < 0.02


def test_unknown_keyword_and_unknown_design_are_named(furuta):
    with pytest.raises(ConfigError, match="unknown keyword 'encodr'.*did you mean 'encoder'"):
        pl.simulate(furuta, np.zeros(4), duration=0.1, encodr=pl.Encoder())
    with pytest.raises(ConfigError, match="controller = int: not something the loop can run"):
        pl.simulate(furuta, np.zeros(4), duration=0.1, controller=3)


def test_loop_params_are_named_and_typed(furuta, design):
    lin, ctrl, obs = design
    lp = prepare(furuta, duration=0.1, controller=ctrl, observer=obs, u_limits=(-24, 24), encoder=pl.Encoder())
    assert isinstance(lp.L, LoopParams) and lp.L.Cm.shape == (2, 4)
    sat = next(b for b in lp.blocks if b.key == "saturation")
    assert sat.params.u_max.tolist() == [24.0] and sat.params._fields == ("u_min", "u_max")
    assert [b.key for b in lp.blocks] == ["quantizer", "luenberger", "state_feedback", "saturation"]


def test_simulate_documents_every_keyword_it_takes():
    """simulate's signature and docstring are LoopSpec's fields: the loop's own keywords (prepare's) and every
    block's, which each block declares (Block.keyword_doc, its type a Python type expression): a new block's
    keyword cannot be missing from them (issue 33)."""
    import dataclasses
    import inspect
    import re

    from pendulab.sim.loop import BLOCK_KEYWORDS, LoopSpec, prepare

    fields = [f.name for f in dataclasses.fields(LoopSpec)]
    own = [p for p in inspect.signature(prepare).parameters if p not in ("plant", "block_keywords")]
    assert fields == own + list(BLOCK_KEYWORDS)
    for fn in (pl.simulate, pl.simulate_reference, pl.simulate_batch):
        assert set(fields) <= set(inspect.signature(fn).parameters), fn.__name__
    assert inspect.signature(pl.simulate).parameters["duration"].default is inspect.Parameter.empty
    documented = set()
    for line in pl.simulate.__doc__.splitlines():
        if m := re.match(r"    (\w+)(?: :|$)", line):
            documented.add(m.group(1))
    assert set(fields) | {"seed"} <= documented
    assert all(b.keyword_doc for b in REGISTRY if b.keyword in BLOCK_KEYWORDS)
    hints = typing.get_type_hints(LoopSpec)  # every declared type is a type
    assert hints["link"] == pl.Link | None and hints["encoder"] == pl.Encoder | None


def test_a_loop_spec_checks_its_keywords():
    spec = pl.LoopSpec.of({"duration": 1.0, "u_limits": (-24, 24)})
    assert spec.dt == 1e-3 and spec.keywords() == {"duration": 1.0, "u_limits": (-24, 24)}
    with pytest.raises(ConfigError, match="unknown keyword 'u_limit'; did you mean 'u_limits'"):
        pl.LoopSpec.of({"duration": 1.0, "u_limit": 24})
    with pytest.raises(ConfigError, match="duration .* is required"):
        pl.LoopSpec.of({"dt": 1e-3})
    with pytest.raises(ConfigError, match="needs a dict"):
        pl.LoopSpec.of([("duration", 1.0)])


def test_a_keyword_type_that_names_no_type_is_named():
    from pendulab.sim.loop import BLOCK_TYPES, _type

    assert _type("Encoder | None", BLOCK_TYPES, "x") == pl.Encoder | None
    with pytest.raises(TypeError, match="block 'x': keyword_doc = 'float or array': not a type expression"):
        _type("float or array", BLOCK_TYPES, "block 'x': keyword_doc")
