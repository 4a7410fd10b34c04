"""Parameter sets: shipped values, identified motor constants, and physical validation."""

import numpy as np
import pytest

from pendulab.errors import ModelError, ParameterError
from pendulab.identification.motor import characterize
from pendulab.io.matrices import parse_matrix
from pendulab.errors import ConfigError
from pendulab.systems import get_system, resolve


def test_shipped_set_uses_pendulab_motor_regression(furuta):
    c = characterize()
    v = furuta.params.values
    assert v["R"] == pytest.approx(c.R) and v["km"] == pytest.approx(c.km) and v["ke"] == pytest.approx(c.ke)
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
    with pytest.raises(ModelError, match="parameter set of furuta: unknown key 'unam202'"):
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
