"""A model against a recorded run: `pendulab validate` (the replay's fit per channel) and `pendulab identify
furuta` (the parameters thesis F assumed, fitted back from a log of a plant that has other values)."""

import json

import numpy as np
import pytest

from pendulab.errors import ConfigError
from pendulab.identification.logs import Record, identify, read_record, step_log, validate
from pendulab.systems import get_system
from test_cli import cli

TRUE = {"Jm": 3e-5, "d1": 2e-3, "d2": 2.5e-4, "ke": 0.09}  # each 1.9-3× the unam2020 set's


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    """8 s of the Furuta pendulum hanging, driven by ±3 V random steps, from a plant with the TRUE values; angles
    with 1e-4 rad and the current with 5 mA of noise."""
    model = get_system("furuta").model("thesis")
    true = model.plant(model.parameters("unam2020").with_values(**TRUE))
    return step_log(true, tmp_path_factory.mktemp("log") / "log.csv"), true


@pytest.mark.slow  # a statistical check
def test_identify_finds_the_plants_values_within_their_intervals(log):
    path, _ = log
    plant = get_system("furuta").model("thesis").plant("unam2020")
    res = identify(plant, read_record(path, plant, current="i"), names=tuple(TRUE))
    for name, value, ci in zip(res.names, res.values, res.ci95):
        assert abs(value - TRUE[name]) < 2 * ci, name  # 2 × the 95 % interval: 4 standard errors
        assert ci < 0.02 * TRUE[name], name  # and the interval is tight: the record determines each
    assert np.all(res.fit_after.fit > 98) and res.fit_before.fit.min() < 50
    assert res.correlation.shape == (4, 4) and np.allclose(np.diag(res.correlation), 1)


@pytest.mark.slow  # identifications that fail slowly
def test_identify_refuses_what_the_log_cannot_tell_apart(log):
    path, _ = log
    plant = get_system("furuta").model("thesis").plant("unam2020")
    with pytest.raises(ConfigError, match=r"does not determine (bm|d1|ke) .*act only as their sum"):
        identify(plant, read_record(path, plant, current="i"), names=("Jm", "bm", "d1", "d2", "ke"))
    with pytest.raises(ConfigError, match="does not determine"):  # without the current, ke hides in the damping
        identify(plant, read_record(path, plant), names=("Jm", "d1", "d2", "ke"))
    rec = read_record(path, plant)
    still = Record(rec.t, rec.y, np.zeros_like(rec.u), rec.outputs)
    with pytest.raises(ConfigError, match="never changes"):
        identify(plant, still)


def test_validate_passes_the_right_model_and_fails_another_with_its_fit(log, tmp_path):
    path, true = log
    good = validate(true, read_record(path, true, current="i"))
    assert np.all(good.fit > 90)  # the free replay drifts only by the initial rates estimated from noisy angles
    out = cli("validate", str(path), "--model", "furuta", "--current", "i", "--out", str(tmp_path / "v"), check=False)
    assert out.returncode == 1 and out.stderr.strip().splitlines()[-1].startswith("validation failed: q2 fit")
    d = json.loads((tmp_path / "v" / "validation.json").read_text())
    assert d["passed"] is False and set(d["channels"]) == {"q1", "q2", "i"}
    assert d["channels"]["q2"]["fit_percent"] < 70 and (tmp_path / "v" / "validate.png").exists()
    by = d["fit_by_horizon_s"]  # the fit per channel, per horizon, and of the free replay
    assert list(by) == ["0.05", "0.1", "0.2", "0.5", "free"] and set(by["0.1"]) == {"q1", "q2", "i"}
    assert by["free"]["q2"] == pytest.approx(d["channels"]["q2"]["fit_percent"])  # the free replay is the default
    assert by["0.05"]["q2"] > by["free"]["q2"]  # the unset set predicts 50 ms better than 8 s
    bad = path.parent / "uneven.csv"
    lines = path.read_text().splitlines()
    lines[10] = lines[10].replace(lines[10].split(",")[0], str(float(lines[10].split(",")[0]) + 2e-4), 1)
    bad.write_text("\n".join(lines) + "\n")
    with pytest.raises(ConfigError, match="uniformly sampled"):
        read_record(bad, true)


def test_identify_cli_contract(log):
    path, _ = log
    d = json.loads(cli("identify", "furuta", str(path), "--current", "i", "--json").stdout)
    assert set(d["parameters"]) == set(TRUE) and {"value", "ci95", "nominal"} <= set(d["parameters"]["ke"])
    assert "km/ke" in d["notes"][0] and d["warnings"] == []  # a log that determines them: nothing to doubt
    out = cli("identify", "furuta", str(path), "--fit", "Jm,bm,d1,d2,ke", check=False)
    last = out.stderr.strip().splitlines()[-1]  # after the status lines: one line naming the parameter
    assert out.returncode == 2 and last.startswith("error: --fit") and "does not determine" in last


def test_a_fit_that_predicts_worse_or_a_log_with_losses_is_a_warning():
    """What identify warns about (and --strict makes exit 1): a replay that does not follow the log, a fit worse
    than the set it started from, on the channel it says; the samples the log lost."""
    from pendulab.identification.logs import Validation, _doubts

    t = np.arange(100) * 1e-3
    record = Record(t, np.zeros((100, 2)), np.zeros((100, 1)), ("q1", "q2"), missing=np.arange(100) % 20 == 0)

    def fits(q1, q2):
        return Validation(("q1", "q2"), np.array([q1, q2]), np.zeros(2), np.zeros(2), t, record.y, record.y, "m")

    track, worse, lost = _doubts(record, fits(45.0, 30.0), fits(50.0, -30690.0))
    assert track.startswith("the fitted model's replay does not follow the log (q2 -30690.0 %: worse than its mean")
    assert worse.startswith("the fitted values predict the log worse than the set they started from (q2 30.0 % → "
                            "-30690.0 %)") and "q1" not in worse
    assert lost.startswith("the log lost 5 of 100 measurements (5.0 %)")
    assert _doubts(Record(t, record.y, record.u, ("q1", "q2")), fits(45.0, 30.0), fits(50.0, 31.0)) == []


def test_strict_identification_exits_1_on_a_warning(log, tmp_path):
    path, _ = log
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    q2 = header.index(next(h for h in header if h.startswith("q2_meas")))
    for k in range(50, len(lines), 100):  # every 100th measurement of q2 lost: an empty cell
        cells = lines[k].split(",")
        cells[q2] = ""
        lines[k] = ",".join(cells)
    lossy = tmp_path / "lossy.csv"
    lossy.write_text("\n".join(lines) + "\n")
    out = cli("identify", "furuta", str(lossy), "--strict", "--json", check=False)
    assert out.returncode == 1 and "warning: the log lost 80 of 8001 measurements" in out.stderr
    assert json.loads(out.stdout)["warnings"][0].startswith("the log lost 80")


def test_intervals_widen_only_for_residuals_correlated_over_time():
    """The Newey–West covariance identify widens its intervals by: the least-squares one for white residuals,
    several times wider for residuals that drift (an AR(1) of 0.95 per sample, over 8 s at 1 kHz)."""
    from pendulab.identification.logs import CORRELATED, _correlated

    rng = np.random.default_rng(0)
    n, t = 8000, np.arange(8000) * 1e-3
    record = Record(t, np.zeros((n, 1)), np.zeros((n, 1)), ("q1",))
    jac = np.column_stack([np.sin(2 * np.pi * 0.5 * t), np.ones(n)])
    bread = np.linalg.inv(jac.T @ jac)
    white = rng.normal(0, 1, n)
    drift = np.zeros(n)
    for k in range(1, n):
        drift[k] = 0.95 * drift[k - 1] + white[k]

    def ratio(r):
        plain = np.diag(np.mean(r ** 2) * bread)
        return np.sqrt(np.diag(_correlated(jac, r, bread, record)) / plain)

    assert np.all(np.abs(ratio(white) - 1) < 0.1)
    assert np.all(ratio(drift) > 3 * CORRELATED)
