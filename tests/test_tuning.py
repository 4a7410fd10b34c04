"""The general tuner (issue 32, part 2): any numeric experiment parameter searched with Optuna against the
Monte Carlo ensemble; the Q/R tuning is its case without --param."""

import json

import numpy as np
import pytest
import tomli_w
from test_bad_inputs import one_line_error
from test_cli import cli

from pendulab import experiment
from pendulab.errors import ConfigError
from pendulab.experiment import montecarlo as mc
from pendulab.experiment.tuning import FAILURE_PENALTY, Param, objective_of, tune
from pendulab.sim.batch import COLUMNS


def rows(success, itae, settling):
    out = np.zeros((len(success), len(COLUMNS)))
    out[:, COLUMNS.index("success")] = success
    out[:, COLUMNS.index("itae")] = itae
    out[:, COLUMNS.index("settling_time")] = settling
    return out


def test_the_objectives_count_a_failed_rollout_as_their_worst():
    r = rows([1, 1, 1, 0], [1.0, 2.0, 3.0, 50.0], [0.5, 1.0, 2.0, 9.0])
    assert objective_of("success_rate")[0] == "maximize" and objective_of("itae_q90")[0] == "minimize"
    assert objective_of("success_rate")[1](r) == (0.75, 0.75)
    assert objective_of("itae_mean")[1](r) == (14.0 + FAILURE_PENALTY / 4,) * 2  # the Q/R tuning's cost
    assert objective_of("catch_time_q50")[1](r) == (1.0, 1.0)  # a value of the ensemble, not an interpolation
    value, searched = objective_of("itae_q90")[1](r)  # more than 10 % failed: no 90 % quantile
    assert value == np.inf and searched == FAILURE_PENALTY * (2 - 0.75)
    for bad in ("itae_q0", "itae_q101", "catch", "success"):
        with pytest.raises(ConfigError, match=rf"--objective '{bad}': must be one of success_rate, itae_mean"):
            objective_of(bad)


def test_the_q_r_tuning_is_the_tuner_without_params_and_deterministic():
    """Without --param: the LQR's diagonal Q and R on a log scale, objective itae_mean; trial 0 is the file's
    weights, and the same seed gives the same trials."""
    cfg = experiment.load("furuta-montecarlo")
    a, b = tune(cfg, n=8, trials=12), tune(cfg, n=8, trials=12)
    assert [p.name for p in a.params] == [f"controller.Q[{i}]" for i in range(4)] + ["controller.R[0]"]
    assert a.initial.values == {"controller.Q[0]": 2500.0, "controller.Q[1]": 2500.0, "controller.Q[2]": 100.0,
                                "controller.Q[3]": 100.0, "controller.R[0]": 1.0}
    assert a.best.value < 0.99 * a.initial.value  # the thesis weights are not optimal for ITAE
    assert [t.values for t in a.trials] == [t.values for t in b.trials] and a.design["K"] == b.design["K"]
    assert a.best.success_rate == 1.0 and len(a.trials) == 12
    with pytest.raises(ConfigError, match="controller.type = 'lqr'"):
        tune(experiment.load("furuta-drop"), n=2, trials=2)


def test_any_parameter_is_tuned_and_the_best_file_gives_its_objective(tmp_path):
    """Swing-up gains against the success rate: every trial rebuilds the experiment (its region of attraction
    follows the limit), the best experiment file runs the same ensemble to the same objective, and the
    search with CMA-ES or over whole numbers takes the same path."""
    cfg = experiment.load("furuta-swingup")
    params = [Param.parse("swing_up.kE=20:120:log"), Param.parse("swing_up.limit=10:24")]
    res = tune(cfg, params, objective="success_rate", n=10, trials=5)
    assert res.initial.values == {"swing_up.kE": cfg["swing_up"]["kE"], "swing_up.limit": cfg["swing_up"]["limit"]}
    assert len(res.trials) == 5
    assert res.best.value == max(t.value for t in res.trials) and res.best_config["swing_up"]["kE"] == \
        res.best.values["swing_up.kE"] and "Tuned by `pendulab tune`" in res.best_config["description"]
    (tmp_path / "best.toml").write_text(tomli_w.dumps(res.best_config))
    again = mc.run(experiment.load(tmp_path / "best.toml"), mc.spec_from_config(cfg, n=10, seed=res.seed))
    assert again.summary()["success_rate"] == res.best.value
    whole = tune(cfg, [Param.parse("swing_up.roa_samples=16:64")], objective="catch_time_q50", n=4, trials=3,
                 sampler="cmaes")
    assert all(isinstance(t.values["swing_up.roa_samples"], int) for t in whole.trials)


@pytest.mark.parametrize("args, words", [
    (["--param", "swing_up.kEE=1:2"], ("--param 'swing_up.kEE=1:2' in [swing_up]", "did you mean 'kE'")),
    (["--param", "swing_up.kE=10"], ("--param 'swing_up.kE=10'", "TABLE.KEY=LOW:HIGH")),
    (["--param", "swing_up.kE=5:nan"], ("bounds must be finite with low < high",)),
    (["--param", "swing_up.kE=0:10:log"], ("a log scale needs low > 0",)),
    (["--param", "model.name=1:2"], ("[model] name is not a number",)),
    (["--param", "observer.poles[9]=-9:-1"], ("observer.poles[9]", "not a list of more than 9 values")),
    (["--param", "swing_up.kE=1:2", "--param", "swing_up.kE=3:4"], ("swing_up.kE is given twice",)),
    (["--param", "controller.Q[9]=1:2"], ("--param controller.Q[9]: furuta-swingup has a 4 × 4 Q (indices 0 to 3)",)),
    (["--param", "actuator.limit=-5:-1"], ("no trial's values gave an experiment (2 tried)", "need u_min < u_max")),
    (["--objective", "fastest"], ("--objective 'fastest': must be one of",)),
    (["--sampler", "grid"], ("--sampler 'grid': must be one of tpe, cmaes",)),
    (["--trials", "0"], ("tune trials = 0", ">= 1")),
    (["--n", "-3"], ("tune n = -3", ">= 1")),
    (["--quantile", "0.9", "--objective", "itae_mean"], ("--quantile and --objective: give one",)),
    (["--quantile", "nan"], ("--quantile nan: must be in (0, 1]",)),
])
def test_tune_bad_input_is_one_line_and_writes_nothing(tmp_path, args, words):
    out = cli("tune", "furuta-swingup", "--n", "2", "--trials", "2", *args, "--out", str(tmp_path / "t"), check=False)
    one_line_error(out, *words)
    assert not (tmp_path / "t").exists()


def test_tune_writes_its_files_and_an_interrupted_one_keeps_its_trials(tmp_path, monkeypatch):
    out = cli("tune", "furuta-montecarlo", "--n", "2", "--iterations", "3", "--out", str(tmp_path / "t"), "--json")
    d = json.loads(out.stdout)
    assert d["n"] == 2 and d["evaluations"] == 3 and d["objective"] == "itae_mean" and len(d["K"][0]) == 4
    assert {p.name for p in (tmp_path / "t").iterdir()} >= {"tune.json", "trials.csv", "best.toml", "tune.png",
                                                             "history.csv"}
    assert json.loads((tmp_path / "t" / "tune.json").read_text())["n"] == 2
    assert len((tmp_path / "t" / "trials.csv").read_text().splitlines()) == 4
    experiment.build(experiment.load(tmp_path / "t" / "best.toml"))  # a valid experiment file
    calls, real = [], mc.run_chunk

    def stop_at_the_third_trial(*a, **k):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(mc, "run_chunk", stop_at_the_third_trial)
    out = cli("tune", "furuta-montecarlo", "--n", "2", "--trials", "50", "--out", str(tmp_path / "i"), "--json",
              check=False)
    assert out.returncode == 130, out.stderr
    s = json.loads((tmp_path / "i" / "tune.json").read_text())
    assert s["interrupted"] and s["evaluations"] == 2
    assert len((tmp_path / "i" / "trials.csv").read_text().splitlines()) == 3


@pytest.mark.slow  # starts a local Dask cluster
def test_a_tuning_on_dask_is_the_local_one():
    """--dask: every trial's ensemble runs on the workers, with the same draws: the same trials and values."""
    cfg = experiment.load("furuta-montecarlo")
    client = mc.connect("local:2")
    try:
        remote = tune(cfg, n=8, trials=3, client=client)
    finally:
        client.close()
    local = tune(cfg, n=8, trials=3)
    assert [(t.values, t.value) for t in remote.trials] == [(t.values, t.value) for t in local.trials]
