"""LQR (continuous, discrete), pole placement, Luenberger observers, and bad design requests."""

import warnings
from importlib import resources

import numpy as np
import pytest
from scipy.linalg import solve_continuous_are, solve_discrete_are

from pendulab.analysis.linearize import linearize
from pendulab.plants import LinearModel
from pendulab.control import dlqr, lqr, place
from pendulab.control.statefeedback import discretize, sampled_cost
from pendulab.errors import DesignError
from pendulab.estimation import luenberger
from pendulab.params import load_linear_model
from pendulab.systems import resolve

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
    Ad, Bd, Qd, Rd, Nd = sampled_cost(lin.A, lin.B, Q_THESIS, np.eye(1), 1e-3)  # the continuous cost, sampled
    assert np.allclose(np.hstack(discretize(lin.A, lin.B, 1e-3)), np.hstack([Ad, Bd]), rtol=1e-12, atol=1e-15)
    S = solve_discrete_are(Ad, Bd, Qd, Rd, s=Nd)
    np.testing.assert_allclose(fd.K, np.linalg.solve(Rd + Bd.T @ S @ Bd, Bd.T @ S @ Ad + Nd.T), rtol=1e-8)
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
    (np.diag([1.0, -1.0, 1.0, 1.0]), 1.0, r"Q = .*: must be positive semidefinite \(its eigenvalues"),
    (np.triu(np.ones((4, 4))), 1.0, "Q = .* must be symmetric"),
    (np.eye(4), 0.0, r"R = .*: must be positive definite \(its eigenvalues"),
    (np.eye(3), 1.0, r"Q has shape \(3, 3\): must be 4×4"),
])
def test_bad_weights_are_rejected(furuta, Q, R, match):
    with pytest.raises(DesignError, match=match):
        lqr(linearize(furuta, "upright"), Q, R)


def test_uncontrollable_pair_is_rejected():
    lin = LinearModel(A=np.diag([1.0, 2.0]), B=np.array([[1.0], [0.0]]), C=np.eye(2), D=np.zeros((2, 1)),
                      x_eq=np.zeros(2), u_eq=np.zeros(1), state_names=("a", "b"), input_names=("u",))
    with pytest.raises(DesignError, match=r"not controllable: controllability rank 1 < 2 states; the input does "
                                          r"not reach the mode at 2 \(b\); LQR"):
        lqr(lin, np.eye(2), 1.0)
    with pytest.raises(DesignError, match="not observable"):
        luenberger(lin.__class__(**{**lin.__dict__, "C": np.array([[1.0, 0.0]]), "D": np.zeros((1, 1))}), [-1.0, -2.0])


def test_the_parameter_behind_an_uncontrollable_pair_is_named():
    """A 1e-9 kg pendulum on a 1 kg cart: the pendulum's mode is out of the input's reach, and its mass is
    named; the same file with Barto's pole designs."""
    cartpole = resolve("cartpole")
    light = cartpole.model.plant(cartpole.params.with_values(mp=1e-9))
    with pytest.raises(DesignError, match=r"the mode at .* \(.*dtheta\); mp = 1e-09 kg, 9 decades from the other kg "
                                          r"parameters, is what leaves it so \(the input's reach grows as mp\^\d"):
        lqr(linearize(light, "upright"), np.eye(4), 1.0)
    assert lqr(linearize(cartpole, "upright"), np.eye(4), 1.0).K.shape == (1, 4)
    # the pendubot with its first link horizontal: out of reach whatever the parameters, and none is named
    with pytest.raises(DesignError, match=r"rank 2 < 4 states; the input does not reach the mode at -2.714 "
                                          r"\(q1, q2, dq1, dq2\); LQR needs"):
        lqr(linearize(resolve("pendubot"), np.array([np.pi / 2, np.pi / 2, 0, 0])), np.eye(4), 1.0)


def test_a_joint_that_moves_no_mass_is_named(tmp_path):
    """A mechanism whose pendulum body hangs on the cart's joint: the mass matrix is singular, and the
    joint is named before any division by zero."""
    from pendulab.errors import EquilibriumError

    shipped = resources.files("pendulab.mechanisms") / "cartpole"
    path = tmp_path / "mechanism.toml"
    path.write_text((shipped / "mechanism.toml").read_text().replace('name = "pendulum"\njoint = "theta"',
                                                                   'name = "pendulum"\njoint = "x"'))
    (tmp_path / "barto1983.toml").write_text((shipped / "barto1983.toml").read_text())
    plant = resolve(str(path))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(EquilibriumError, match=r"mass matrix of .* is singular .*: theta moves no mass or inertia"):
            linearize(plant, "upright")


def test_affine_model_simulates_its_drift(furuta):
    """The drift f0 of an affine linearization is part of the simulated model: from x = [0, 1, 0, 0]
    at rest the arm accelerates at f0[2] (19.2 rad/s² with unam2020), as the nonlinear plant does."""
    from pendulab.sim import simulate

    x = np.array([0.0, 1.0, 0.0, 0.0])
    lin = linearize(furuta, x, affine=True)
    assert lin.f0[2] > 10
    aff, nonlin = simulate(lin, x, duration=0.01), simulate(furuta, x, duration=0.01)
    assert aff.x[-1, 2] == pytest.approx(0.01 * lin.f0[2], rel=0.01)
    assert aff.x[-1, 2] == pytest.approx(nonlin.x[-1, 2], rel=0.01)


@pytest.mark.parametrize("system", ["furuta", "fivebar-spherical"])
def test_lqr_and_dlqr_are_python_controls_bit_for_bit(system):
    """pendulab solves the Riccati equations with SciPy as python-control does without Slycot: the same bits."""
    import control

    lin = linearize(resolve(system, None), "upright")
    Q, R = np.diag(np.linspace(1.0, 50.0, lin.nx)), np.eye(lin.nu)
    ours = lqr(lin, Q, R)
    for a, b in zip((ours.K, ours.S, ours.closed_loop_eigenvalues), control.lqr(lin.A, lin.B, Q, R)):
        np.testing.assert_array_equal(a, b)
    d = dlqr(lin, Q, R, 0.01)
    Ad, Bd, Qd, Rd, Nd = sampled_cost(lin.A, lin.B, Q, R, 0.01)
    for a, b in zip((d.K, d.S, d.closed_loop_eigenvalues), control.dlqr(Ad, Bd, Qd, Rd, Nd)):
        np.testing.assert_array_equal(a, b)


@pytest.mark.filterwarnings("ignore:Convergence was not reached")  # Tits-Yang on two inputs: both alike
@pytest.mark.parametrize("system", ["furuta", "fivebar-spherical"])
def test_pole_placement_and_observer_are_python_controls_bit_for_bit(system):
    """pendulab places poles by SciPy's Tits-Yang as python-control's ``place`` does: the same bits."""
    import control

    lin = linearize(resolve(system, None), "upright")
    real = -np.linspace(3.0, 9.0, lin.nx).astype(complex)  # as check_poles hands them on
    pair = np.concatenate([[-2 + 3j, -2 - 3j], real[2:]])
    for poles in (real, pair):
        np.testing.assert_array_equal(place(lin, poles).K, control.place(lin.A, lin.B, poles))
        observer = 10 * poles
        np.testing.assert_array_equal(luenberger(lin, observer).L, control.place(lin.A.T, lin.C.T, observer).T)


def test_linear_model_is_a_named_python_control_system(furuta):
    import control

    lin = linearize(furuta, "upright")
    sys = lin.ss()
    assert sys.state_labels == ["q1", "q2", "dq1", "dq2"] and sys.input_labels == ["V"]
    assert sys.output_labels == ["q1", "q2"]
    ctrl = lqr(lin, 100 * np.diag([25.0, 25, 1, 1]), 1.0)
    obs = luenberger(lin, [-40, -45, -50, -55])
    cl = lin.closed_loop(ctrl, obs)
    expected = np.concatenate([ctrl.closed_loop_eigenvalues, obs.error_eigenvalues()])
    np.testing.assert_allclose(np.sort_complex(cl.eigenvalues()), np.sort_complex(expected), rtol=1e-7)
    full = control.ss(lin.A, lin.B, np.eye(4), np.zeros((4, 1)))
    np.testing.assert_allclose(np.sort_complex(control.poles(control.feedback(full, ctrl.K))),
                               np.sort_complex(lin.closed_loop(ctrl).eigenvalues()), rtol=1e-9)
    free = control.initial_response(lin.closed_loop(ctrl).ss(), T=np.linspace(0, 3, 301), X0=[0, 0.1, 0, 0])
    assert abs(free.outputs[1, -1]) < 1e-4
    with pytest.raises(DesignError, match="discrete design"):
        lin.closed_loop(dlqr(lin, np.eye(4), 1.0, 1e-3))


def test_designs_take_a_python_control_statespace():
    """pl.lqr, dlqr, place and luenberger accept a continuous control.StateSpace, with python-control's result."""
    import control

    import pendulab as pl

    lin = linearize(resolve("furuta", "unam2020"), "upright")
    sys = lin.ss()
    Q = np.diag([100.0, 100.0, 1.0, 1.0])
    K, _, _ = control.lqr(sys, Q, 1.0)
    assert np.array_equal(pl.lqr(sys, Q, 1.0).K, K) and np.array_equal(pl.lqr(lin, Q, 1.0).K, K)
    assert np.array_equal(pl.dlqr(sys, Q, 1.0, 0.005).K, pl.dlqr(lin, Q, 1.0, 0.005).K)
    assert np.allclose(np.sort(pl.place(sys, [-1, -2, -3, -4]).closed_loop_eigenvalues.real), [-4, -3, -2, -1])
    assert np.array_equal(pl.luenberger(sys, [-40, -45, -50, -55]).L, pl.luenberger(lin, [-40, -45, -50, -55]).L)
    with pytest.raises(DesignError, match=r"dt = 0.01: a discrete StateSpace"):
        pl.lqr(control.c2d(sys, 0.01), Q, 1.0)
    with pytest.raises(DesignError, match=r"Plant: a design needs .*linearize it first"):
        pl.lqr(resolve("furuta", "unam2020"), Q, 1.0)


@pytest.mark.parametrize("change, match", [
    ({"B": np.ones((3, 2))}, r"B has shape \(3, 2\): must have 4 rows, as A is 4×4"),
    ({"A": np.ones((4, 3))}, r"A has shape \(4, 3\): must be square"),
    ({"C": np.ones((2, 3))}, r"C has shape \(2, 3\): must be 2×4"),
    ({"x_eq": np.zeros(3)}, r"x_eq has shape \(3,\): must be 4"),
    ({"A": np.full((4, 4), np.nan)}, r"A = .*: every entry must be a finite number"),
    ({"input_names": ("u",)}, r"input_names = \['u'\]: needs 2 names"),
])
def test_a_linear_model_of_inconsistent_shapes_is_refused(change, match):
    from pendulab.plants import LinearModel

    args = {"A": np.eye(4), "B": np.ones((4, 2)), "C": np.eye(2, 4), "D": np.zeros((2, 2)), "x_eq": np.zeros(4),
            "u_eq": np.zeros(2), "state_names": tuple("abcd"), "input_names": ("u", "v")}
    with pytest.raises(DesignError, match=match):
        LinearModel(**{**args, **change})
