"""Parameter sets: shipped values, identified motor constants, and physical validation."""

import numpy as np
import pytest

from pendulab.errors import ModelError, ParameterError
from pendulab.identification.motor import characterize
from pendulab.io.matrices import parse_matrix
from pendulab.errors import ConfigError
from pendulab.systems import get_system, resolve


def test_shipped_set_uses_the_thesis_motor_and_the_rated_point_ke(furuta):
    """R and km as F §3.2.1 gives them (the thesis's regression of its tables, to the printed digits, is
    tests/test_printed.py); ke from the rated point with the thesis's regression of R."""
    c = characterize()
    v = furuta.params.values
    assert v["R"] == 9.6172 and v["km"] == 0.09501 and v["ke"] == pytest.approx(c.parameters("thesis")["ke"])
    assert abs(c.estimates("thesis")["R"] / v["R"] - 1) < 5e-5
    assert c.resistance.slope_ci95[0] < c.R < c.resistance.slope_ci95[1]
    assert 0 < c.resistance.r_squared <= 1
    assert v["m1"] == 0.107 and v["Iyy2"] == 2.06864e-4
    assert furuta.params.units["Iyy1"] == "kg m^2"
    assert "Table 3.5" in furuta.params.sources["m1"]


@pytest.mark.parametrize("name, value, match", [
    ("m2", -0.3, r"m2 = -0.3: pendulum mass must be > 0 \(kg\)"),
    ("m1", 0.0, r"m1 = 0.0: arm mass must be > 0"),
    ("d1", -1e-3, r"d1 = -0.001: .* must be >= 0"),
])
def test_nonphysical_values_are_rejected(furuta, name, value, match):
    with pytest.raises(ParameterError, match=match):
        furuta.model.plant(furuta.params.with_values(**{name: value}))


def test_inertia_triangle_inequality(furuta_full):
    bad = furuta_full.params.with_values(Ixx2=1e-3, Iyy2=1e-4, Izz2=1e-4)
    with pytest.raises(ParameterError, match="inertia of pendulum: .* triangle inequality"):
        furuta_full.model.plant(bad)


def test_unknown_names_get_suggestions(furuta):
    with pytest.raises(ParameterError, match="unknown key 'mm1'; did you mean 'm1'"):
        furuta.params.with_values(mm1=1.0)
    with pytest.raises(ModelError, match="unknown key 'furutta'; did you mean 'furuta'"):
        resolve("furutta")
    with pytest.raises(ModelError, match=r"parameter set of furuta \(.*\): unknown key 'unam202'"):
        get_system("furuta").model().parameters("unam202")


@pytest.mark.parametrize("text, expected", [
    ("diag(1, 2)", np.diag([1.0, 2.0])),
    ("100*diag(25,25)", np.diag([2500.0, 2500.0])),
    ("3", 3 * np.eye(2)),
    (2.0, 2 * np.eye(2)),
    ([[1, 0], [0, 4]], np.diag([1.0, 4.0])),
])
def test_matrix_syntax(text, expected):
    np.testing.assert_allclose(parse_matrix(text, 2, "Q"), expected)


def test_matrix_from_file_and_errors(tmp_path):
    f = tmp_path / "Q.csv"
    f.write_text("1,0\n0,5\n")
    np.testing.assert_allclose(parse_matrix(str(f), 2, "Q"), np.diag([1.0, 5.0]))
    with pytest.raises(ConfigError, match="--Q = 'diag\\(1,2,3\\)': gives a 3×3 matrix, need 2×2"):
        parse_matrix("diag(1,2,3)", 2, "--Q")
    with pytest.raises(ConfigError, match="expected diag"):
        parse_matrix("eye(2)", 2, "--Q")


# --- your own parameter file (issue 15) ------------------------------------------------------

def _file(tmp_path, furuta, **changes):
    """The shipped set as a user's file, with entries changed (None: left out)."""
    from pendulab.params import as_toml

    text = as_toml(furuta.params, get_system("furuta"))
    lines, seen = [], set()
    for ln in text.splitlines():
        key = ln.split(" = ", 1)[0]
        if ln == "[parameters]" and "variant" in changes and "variant" not in seen:
            lines.append(f"variant = {changes['variant']}")
            seen.add("variant")
        if key in changes:
            seen.add(key)
            if changes[key] is None:
                continue
            ln = f"{key} = {changes[key]}"
        lines.append(ln)
    lines += [f"{k} = {v}" for k, v in changes.items() if k not in seen]
    path = tmp_path / "mine.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_params_toml_round_trips_to_the_last_bit(tmp_path):
    from test_cli import cli

    path = tmp_path / "mine.toml"
    path.write_text(cli("params", "furuta", "--set", "unam2020", "--toml").stdout)
    a, b = cli("linearize", "furuta", "--set", "unam2020", "--json").stdout, cli(
        "linearize", "furuta", "--set", str(path), "--json").stdout
    assert a == b
    mine = resolve("furuta", str(path))
    assert mine.params.values == resolve("furuta", "unam2020").params.values and mine.model.variant == "thesis"


def test_a_user_rig_file_linearizes_to_the_closed_form(tmp_path, furuta):
    """Other masses and lengths, from a file: the linearization of an independent closed-form Furuta model."""
    from test_analysis import furuta_upright_closed_form

    from pendulab.analysis.linearize import linearize

    mine = {"m1": 0.21, "l1": 0.31, "lc1": 0.0, "Iyy1": 4.1e-3, "m2": 0.127, "l2": 0.337, "lc2": 0.156, "Iyy2": 1.2e-3,
            "Jm": 0.0, "d1": 0.0}
    path = _file(tmp_path, furuta, **{k: f'{{ value = {v!r}, unit = "{furuta.params.units[k]}", source = "my rig" }}'
                                      for k, v in mine.items()})
    plant = resolve("furuta", str(path))
    assert all(plant.params.values[k] == v for k, v in mine.items())
    A, B = furuta_upright_closed_form(plant.params.values)
    lin = linearize(plant, "upright")
    np.testing.assert_allclose(lin.A, A, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(lin.B, B, rtol=1e-12, atol=1e-12)


def test_a_user_file_is_accepted_where_a_set_is(tmp_path, furuta):
    from pendulab import experiment

    path = _file(tmp_path, furuta, m2='{ value = 0.25, unit = "kg", source = "my scale" }')
    plant = resolve("furuta", str(path))
    assert plant.params.values["m2"] == 0.25 and plant.params.sources["m2"] == "my scale"
    cfg = experiment.load("furuta-lqr")
    cfg["model"]["parameter_set"] = str(path)
    cfg["simulation"]["duration"] = 0.05
    assert experiment.build(cfg).plant.params.values["m2"] == 0.25


@pytest.mark.parametrize("changes, error, match", [
    ({"m22": '{ value = 0.3, unit = "kg" }'}, ConfigError, r"mine.toml: parameters: unknown key 'm22'; did you mean 'm2'"),
    ({"m2": '{ value = 0.3 }'}, ParameterError, r"mine.toml: parameters.m2.unit is required: must be 'kg', the unit furuta declares for m2"),
    ({"m2": '{ value = 0.3, unit = "g" }'}, ParameterError, r"mine.toml: parameters.m2.unit = 'g': must be 'kg'"),
    ({"m2": '{ value = "heavy", unit = "kg" }'}, ConfigError, r"mine.toml: parameters.m2.value = 'heavy': must be int or float"),
    ({"m2": '{ value = nan, unit = "kg" }'}, ConfigError, r"mine.toml: parameters.m2.value = nan: must be a finite number"),
    ({"m2": '{ unit = "kg" }'}, ParameterError, r"mine.toml: parameters.m2.value is required"),
    ({"m2": '{ value = 0.3, unit = "kg", sorce = "x" }'}, ConfigError, r"unknown key 'sorce'; did you mean 'source'"),
    ({"m2": None}, ParameterError, r"mine.toml: parameters.m2 is required: furuta \(thesis\) uses m2"),
    ({"variant": '"thesys"'}, ConfigError, r"mine.toml: variant: unknown key 'thesys'; did you mean 'thesis'"),
])
def test_bad_parameter_files_name_the_entry(tmp_path, furuta, changes, error, match):
    path = _file(tmp_path, furuta, **changes)
    with pytest.raises(error, match=match):
        resolve("furuta", str(path))


def test_an_override_the_variant_does_not_use_is_an_error():
    from pendulab import experiment

    cfg = experiment.load("furuta-lqr")
    cfg["model"]["parameters"] = {"L": 1e-3}  # armature inductance: only the inductance option uses it
    with pytest.raises(ConfigError, match=r"model.parameters of furuta \(thesis variant.*unknown key 'L'"):
        experiment.build(cfg)


@pytest.mark.parametrize("values", [{"lc1": 0.0}, {"Jm": 0.0}, {"bm": 0.0}, {"d1": 0.0, "d2": 0.0},
                                    {"lc1": 0.0, "Jm": 0.0, "bm": 0.0, "d1": 0.0, "d2": 0.0}])
def test_what_physics_allows_is_accepted(furuta, values):
    from pendulab.analysis.linearize import linearize

    plant = furuta.model.plant(furuta.params.with_values(**values))
    assert np.all(np.isfinite(linearize(plant, "upright").A))


@pytest.mark.parametrize("name, value, match", [
    ("l1", 0.0, r"l1 = 0.0: arm length .* must be > 0"),
    ("lc2", -0.01, r"lc2 = -0.01: .* must be >= 0"),
    ("Jm", -1e-6, r"Jm = -1e-06: motor rotor inertia .* must be >= 0"),
    ("g", 0.0, r"g = 0.0: .* must be > 0"),
])
def test_what_physics_forbids_is_refused(furuta, name, value, match):
    with pytest.raises(ParameterError, match=match):
        furuta.model.plant(furuta.params.with_values(**{name: value}))


def test_a_suspicious_value_warns(furuta):
    with pytest.warns(UserWarning, match=r"lc1 = 0.2 m > l1 = 0.1729 m .*beyond the link's far end"):
        furuta.model.plant(furuta.params.with_values(lc1=0.2))
