"""Thesis F experiments as shipped files: each runs and passes its own checks, plus physics checks."""

import numpy as np
import pytest
from conftest import shipped_experiment_params

from pendulab import experiment
from pendulab.errors import ConfigError


@pytest.mark.parametrize("name", shipped_experiment_params())
def test_shipped_experiment_passes_its_checks(name):
    run = experiment.run(name)
    assert run.passed, [(c.name, c.value, c.limit) for c in run.checks]
    assert run.result.metrics()["finite"]


@pytest.mark.parametrize("name", shipped_experiment_params(lambda name: name.startswith("fivebar")))
def test_closed_chain_residual_along_trajectories(name):
    from pendulab.systems import resolve

    result = experiment.run(name).result
    plant = resolve(result.meta["model"], "cicese2020")  # the residual depends on the lengths, never perturbed
    worst = max(np.abs(plant.compiled.constraint_residual(x, plant.p)).max() for x in result.x)
    assert worst < 1e-10


def test_drop_from_175_degrees_falls_and_swings():
    r = experiment.run("furuta-drop").result
    q2 = r["q2"]
    assert q2[0] == pytest.approx(np.deg2rad(175.0))
    assert q2.min() < np.deg2rad(-150.0)  # swings through hanging to the other side (little friction)
    assert np.abs(r["q1"]).max() > 0.1  # the arm reacts to the falling pendulum
    assert np.all(r["V"] == 0.0)


def test_observer_on_printed_model_converges_fast():
    r = experiment.run("furuta-observer").result
    err = np.abs(r.x - r.xhat).max(axis=1)
    assert err[0] > 0.9
    assert err[int(0.1 / 1e-3):].max() < 1e-3


def test_lqr_nonlinear_experiment_settles():
    run = experiment.run("furuta-lqr")
    m = run.result.metrics()
    assert m["states"]["q2"]["settling_time"] < 2.0
    assert m["peak_input"]["V"] <= 24.0


def test_unknown_config_key_gets_a_suggestion(tmp_path):
    cfg = tmp_path / "bad.toml"
    cfg.write_text('[model]\nname = "furuta"\n[simulation]\ndurration = 2.0\n')
    with pytest.raises(ConfigError, match="simulation: unknown key 'durration'; did you mean 'duration'"):
        experiment.load(cfg)
    cfg.write_text('[model]\nname = "furuta"\n[simulation]\nduration = "long"\n')
    with pytest.raises(ConfigError, match="simulation.duration = 'long': must be int or float"):
        experiment.load(cfg)
