"""A block on the board's side (issue 33): the first-order low-pass filter of the measurement, in the compiled and
the reference loop, in the exported C and on the host, from one module and one registry line."""

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.signal import lfilter
from test_draws import reference_gaussian
from test_export import (
    _board_code_reproduces_the_inputs,
    _compiles_cleanly,
    _in_the_loop_gives_the_same_run,
    _made,
    needs_gcc,
)
from test_rig import host_variant

import pendulab as pl
from pendulab import experiment
from pendulab.errors import ConfigError
from pendulab.rig.host import HostLoop
from pendulab.sim.blocks.lowpass import Lowpass, LowpassParams
from pendulab.sim.interpreted import Hooks
from pendulab.sim.reference import simulate_reference
from pendulab.sim.rollout import simulate

SHIPPED = Path(experiment.__file__).parents[1] / "experiments"


@pytest.fixture(scope="module")
def balance():
    furuta = pl.resolve("furuta", "unam2020")
    lin = pl.linearize(furuta, "upright")
    kw = dict(duration=1.0, controller=pl.lqr(lin, 100 * np.diag([25.0, 25, 1, 1]), 1.0),
              observer=pl.luenberger(lin, [-40, -45, -50, -55]), u_limits=(-24, 24), noise_std=2e-3)
    return furuta, lin.x_eq + [0, -0.1, 0, 0], kw


def test_the_filter_is_the_sampled_rc_filter():
    """ŷ_k = a y_k + b ŷ_{k−1} from ŷ_0 = y_0 with b = exp(−2π f ts), a = 1 − b: SciPy's lfilter of the same."""
    f, ts = np.array([20.0, 0.0]), 1e-3
    b = np.where(f > 0, np.exp(-2 * np.pi * f * ts), 0.0)
    block = Lowpass(LowpassParams(a=1 - b, b=b), state=np.zeros(2))
    y = np.random.default_rng(1).normal(size=(200, 2))
    hooks = Hooks(pl.resolve("furuta", "unam2020"), 2, [block])  # its kernel, run as Python
    z, got = hooks.start(block), []
    for k, row in enumerate(y):
        s = SimpleNamespace(k=k, y=row.copy())
        hooks.run(block, "sample", z, s)
        got.append(s.y)
    want = lfilter([1 - b[0]], [1.0, -b[0]], y[:, 0], zi=[b[0] * y[0, 0]])[0]
    assert np.max(np.abs(np.array(got)[:, 0] - want)) < 1e-14
    assert np.array_equal(np.array(got)[:, 1], y[:, 1])  # f = 0: that channel passes as it is


def test_the_compiled_loop_runs_it_as_the_reference_does(balance):
    """In the loop, after the rig's noise and before the observer: the compiled loop agrees with the reference to
    1e-10, the filter changes the run, and the recorded y is the rig's reading (C x plus its noise), before it."""
    furuta, x0, kw = balance
    a = simulate(furuta, x0, seed=4, lowpass_hz=[30.0, 0.0], **kw)
    b = simulate_reference(furuta, x0, seed=4, lowpass_hz=[30.0, 0.0], **kw)
    for name in ("x", "u", "y", "xhat"):
        assert np.max(np.abs(getattr(a, name) - getattr(b, name))) <= 1e-10, name
    plain = simulate(furuta, x0, seed=4, **kw)
    assert np.max(np.abs(a.u - plain.u)) > 1e-3
    noise = [[2e-3 * reference_gaussian(4, k, i) for i in range(2)] for k in range(a.t.size)]
    assert np.max(np.abs(a.y - a.x[:, :2] - noise)) < 1e-15


@pytest.mark.parametrize("value, rule", [(float("nan"), "in \\(0, 500\\) Hz"), (-1.0, "in \\(0, 500\\) Hz"),
                                         (500.0, "below the Nyquist"), ([10.0], "needs 2 values")])
def test_a_bad_cutoff_is_named(balance, value, rule):
    furuta, x0, kw = balance
    with pytest.raises(ConfigError, match=f"lowpass_hz = .*{rule}"):
        simulate(furuta, x0, lowpass_hz=value, **kw)


def filtered(name, tmp_path, hz=80.0, text=None):
    """Shipped experiment ``name`` (or the experiment ``text``) with the board's filter at ``hz`` on every channel."""
    text = text or (SHIPPED / f"{name}.toml").read_text()
    path = tmp_path / f"{name}-lowpass.toml"
    path.write_text(text.replace("[sensors]\n", f"[sensors]\nlowpass_hz = {hz}\n"))
    return path


@needs_gcc
def test_the_export_runs_it_on_the_board(tmp_path):
    """Exported with the controller: the C computes the run's inputs from the rig's readings, and in the loop in
    place of the simulated board it gives the same run (the loop then leaves the filter to it)."""
    path = filtered("furuta-lqr", tmp_path)
    run, dbl, flt = _made(str(path), tmp_path)
    name = experiment.load(path)["name"]
    _compiles_cleanly(name, dbl, flt, tmp_path)
    _board_code_reproduces_the_inputs(str(path), run, dbl)
    _in_the_loop_gives_the_same_run(str(path), run, dbl, flt, tmp_path)
    assert "lowpass" in (dbl / "controller.h").read_text()


def test_the_host_runs_it(tmp_path):
    """The host filters the readings it receives, as the compiled loop does, to the bit."""
    setup = experiment.build(filtered("furuta-rig", tmp_path, text=host_variant("furuta-rig", tmp_path).read_text()))
    run = simulate(setup.plant, setup.x0, seed=setup.seed, **setup.loop)
    host = HostLoop(setup)
    commands = np.array([host.step(y) for y in run.y])
    applied = commands if host.bridge is None else host.bridge.applied(commands)
    assert np.array_equal(applied[: -host.delay], run.u[host.delay:])
    assert np.array_equal(host.estimate, run.xhat[-1])
