"""LQR (continuous, discrete), pole placement, Luenberger observers, and bad design requests."""

import numpy as np
import pytest
from scipy.linalg import solve_continuous_are, solve_discrete_are

from pendulab.analysis.linearize import linearize
from pendulab.plants import LinearModel
from pendulab.control import dlqr, lqr, place
from pendulab.control.statefeedback import discretize
from pendulab.errors import DesignError
from pendulab.estimation import luenberger
from pendulab.params import load_linear_model

Q_THESIS = 100 * np.diag([25.0, 25.0, 1.0, 1.0])


def test_lqr_solves_riccati_on_printed_model():
    lin = load_linear_model("furuta-thesis-2.52")
    fb = lqr(lin, Q_THESIS, 1.0)
    S = solve_continuous_are(lin.A, lin.B, Q_THESIS, np.eye(1))
    np.testing.assert_allclose(fb.K, lin.B.T @ S, rtol=1e-8)
    assert np.all(fb.closed_loop_eigenvalues.real < 0)
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(lin.A - lin.B @ fb.K)),
                               np.sort_complex(fb.closed_loop_eigenvalues), rtol=1e-8)


def test_dlqr_at_1khz_close_to_continuous(furuta):
    lin = linearize(furuta, "upright")
    fd, fc = dlqr(lin, Q_THESIS, 1.0, 1e-3), lqr(lin, Q_THESIS, 1.0)
    Ad, Bd = discretize(lin.A, lin.B, 1e-3)
    S = solve_discrete_are(Ad, Bd, Q_THESIS, np.eye(1))
    np.testing.assert_allclose(fd.K, np.linalg.solve(np.eye(1) + Bd.T @ S @ Bd, Bd.T @ S @ Ad), rtol=1e-8)
    assert np.all(np.abs(fd.closed_loop_eigenvalues) < 1)
    np.testing.assert_allclose(fd.K, fc.K, rtol=0.1)


def test_pole_placement_and_observer(furuta):
    lin = linearize(furuta, "upright")
    poles = [-10.0, -11.0, -12.0, -13.0]
    fb = place(lin, poles)
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(lin.A - lin.B @ fb.K).real), sorted(poles), rtol=1e-8)
    thesis_poles = [-210.7, -279.5, -434.3, -485.9]
    obs = luenberger(load_linear_model("furuta-thesis-2.50"), thesis_poles)
    np.testing.assert_allclose(np.sort(obs.error_eigenvalues().real), sorted(thesis_poles), rtol=1e-8)
    dobs = luenberger(lin, poles, dt=1e-3)
    np.testing.assert_allclose(np.sort(np.abs(dobs.error_eigenvalues())), np.sort(np.exp(np.array(poles) * 1e-3)), rtol=1e-8)


@pytest.mark.parametrize("Q, R, match", [
    (np.diag([1.0, -1.0, 1.0, 1.0]), 1.0, "Q has eigenvalues .* positive semidefinite"),
    (np.triu(np.ones((4, 4))), 1.0, "Q = .* must be symmetric"),
    (np.eye(4), 0.0, "R has eigenvalues .* positive definite"),
    (np.eye(3), 1.0, r"Q has shape \(3, 3\): must be 4×4"),
])
def test_bad_weights_are_rejected(furuta, Q, R, match):
    with pytest.raises(DesignError, match=match):
        lqr(linearize(furuta, "upright"), Q, R)


def test_uncontrollable_pair_is_rejected():
    lin = LinearModel(A=np.diag([1.0, 2.0]), B=np.array([[1.0], [0.0]]), C=np.eye(2), D=np.zeros((2, 1)),
                      x_eq=np.zeros(2), u_eq=np.zeros(1), state_names=("a", "b"), input_names=("u",))
    with pytest.raises(DesignError, match="not controllable: controllability rank 1 < 2"):
        lqr(lin, np.eye(2), 1.0)
    with pytest.raises(DesignError, match="not observable"):
        luenberger(lin.__class__(**{**lin.__dict__, "C": np.array([[1.0, 0.0]])}), [-1.0, -2.0])
