"""Sliding-mode observer design pieces, friction least squares, excitation signals, record checks."""

import numpy as np
import pytest

from pendulab.errors import ConfigError, DesignError
from pendulab.estimation.filters import Butterworth
from pendulab.estimation.sliding_mode import check_c3, check_gain, gains_from_pole, theorem1_bound
from pendulab.identification.excitation import chirp, multisine, prbs
from pendulab.identification.friction import fit_coulomb_viscous, fit_dahl


def test_theorem1_bound_against_hand_solved_case():
    # A = [[0, 1], [-1, -2]]: P = [[3/2, 1/2], [1/2, 1/2]], eigenvalues 1 ± 1/√2;
    # with mu = 1, theta = 1/2 the bound is 2 λmax sqrt(2 λmax / λmin) = (2 + √2)²
    assert theorem1_bound(a=1.0, b=2.0, mu=1.0, theta=0.5) == pytest.approx((2 + np.sqrt(2)) ** 2, rel=1e-12)
    assert theorem1_bound(a=1.0, b=2.0, mu=0.0) == 0.0
    with pytest.raises(DesignError, match="theta = 1.5: must lie in"):
        theorem1_bound(1.0, 2.0, 1.0, theta=1.5)


def test_gain_design_and_checks():
    C1, C2 = gains_from_pole(-5.0, 2)
    np.testing.assert_array_equal(np.diag(C1), [10, 10])
    np.testing.assert_array_equal(np.diag(C2), [25, 25])
    C1, C2 = gains_from_pole(-50.0, 2)
    assert C1[0, 0] == 100 and C2[1, 1] == 2500
    with pytest.raises(DesignError, match="must be diagonal"):
        check_gain("C3", [[1.0, 0.1], [0.0, 1.0]])
    with pytest.raises(DesignError, match="every gain must be > 0"):
        check_gain("C3", [300.0, -40.0])
    with pytest.warns(UserWarning, match="below their Theorem 1 bounds"):
        check_c3(C1, C2, [300.0, 0.01], mu=1.0)


def test_butterworth_dc_gain_nyquist_and_zero_phase():
    t = np.arange(0, 4, 1e-3)
    f = Butterworth(wc=50.0)
    y = f.filter(t, np.ones((t.size, 1)))
    assert y[-1, 0] == pytest.approx(1.0, abs=1e-9)
    with pytest.raises(DesignError, match="below the Nyquist rate"):
        Butterworth(wc=4000.0).sos(1e-3)
    u = np.sin(2 * np.pi * 2.0 * t)[:, None]
    causal, zp = f.filter(t, u)[:, 0], f.filter(t, u, zero_phase=True)[:, 0]
    lag = lambda y: np.argmax(np.correlate(y[1000:3000], u[1000:3000, 0], "full")) - 1999  # noqa: E731
    assert lag(causal) > 5 and abs(lag(zp)) <= 1


def test_coulomb_viscous_fit_recovers_parameters(rng):
    t = np.arange(0, 6, 1e-3)
    qd = 2.0 * np.sin(2 * np.pi * 0.5 * t) + 0.5 * np.sin(2 * np.pi * 1.7 * t)
    gamma = 0.05 * np.sign(qd) + 0.02 * qd + rng.normal(0, 1e-3, t.size)
    fit = fit_coulomb_viscous(t, qd, gamma)
    assert fit.parameters["fc"] == pytest.approx(0.05, rel=0.05)
    assert fit.parameters["fv"] == pytest.approx(0.02, rel=0.05)
    assert fit.r_squared > 0.99 and fit.stderr["fc"] < 1e-3


def test_dahl_fit_recovers_parameters_bounded_or_not():
    sigma0, fc = 2.0, 0.05
    t = np.arange(0, 6, 1e-4)
    qd = 0.5 * np.sin(2 * np.pi * 1.0 * t)
    z = np.zeros_like(t)
    for k in range(t.size - 1):  # fine explicit integration of the Dahl state
        z[k + 1] = z[k] + 1e-4 * (qd[k] - sigma0 * abs(qd[k]) * z[k] / fc)
    gamma = sigma0 * z
    for bounded in (False, True):
        fit = fit_dahl(t[::10], qd[::10], gamma[::10], bounded=bounded)
        assert fit.parameters["sigma0"] == pytest.approx(sigma0, rel=0.1)
        assert fit.parameters["fc"] == pytest.approx(fc, rel=0.1)


@pytest.mark.parametrize("t, qd, match", [
    ([0.0, 0.1, 0.1, 0.3], [1, 2, 3, 4], r"t, row 2: time stamp 0.1 is duplicated"),
    ([0.0, 0.2, 0.1, 0.3], [1, 2, 3, 4], r"t, row 2: time stamp 0.1 is unsorted"),
    ([0.0, 0.1, 0.2, 0.3], [1, np.nan, 3, 4], r"qd, row 1: value nan is not a finite number"),
    ([0.0, 0.1, 0.2, 0.3], [1, 2, 3], r"qd has 3 rows but t has 4"),
])
def test_bad_records_name_column_and_row(t, qd, match):
    with pytest.raises(ConfigError, match=match):
        fit_coulomb_viscous(t, qd, np.zeros(len(t)))


def test_record_without_excitation_is_refused():
    t = np.arange(0, 1, 1e-3)
    qd = np.full(t.size, 0.3)  # one direction, one speed: sign(qd) and qd are collinear
    with pytest.raises(ConfigError, match="lacks excitation"):
        fit_coulomb_viscous(t, qd, 0.05 + 0.02 * qd)


def test_excitation_signals_respect_amplitude_and_window():
    t = np.arange(0, 10, 1e-3)
    for u in (chirp(t, 0.3, 0.5, 5.0, 2.0, 8.0), chirp(t, 0.3, 0.5, 5.0, 2.0, 8.0, method="logarithmic"),
              multisine(t, 0.3, [0.5, 1.3, 2.9], 2.0, 8.0), prbs(t, 0.3, 0.05, 2.0, 8.0)):
        assert np.abs(u).max() <= 0.3 + 1e-12 and np.abs(u).max() > 0.25
        assert np.all(u[(t < 2.0) | (t > 8.0)] == 0.0)
    with pytest.raises(ConfigError, match="amplitude = -1"):
        prbs(t, -1, 0.05, 2, 8)
