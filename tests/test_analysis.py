"""Equilibria, linearization (exact vs finite differences), controllability/observability."""

import numpy as np
import pytest
from conftest import random_states

from pendulab import printed
from pendulab.analysis.linearize import linearize
from pendulab.analysis.lti import controllability, observability
from pendulab.errors import EquilibriumError
from pendulab.params import load_linear_model


def central_differences(plant, x, u, h=1e-6):
    n, m = x.size, u.size
    A, B = np.zeros((n, n)), np.zeros((n, m))
    for j in range(n):
        e = np.zeros(n)
        e[j] = h * max(1.0, abs(x[j]))
        A[:, j] = (plant.rhs(x + e, u) - plant.rhs(x - e, u)) / (2 * e[j])
    for j in range(m):
        e = np.zeros(m)
        e[j] = h
        B[:, j] = (plant.rhs(x, u + e) - plant.rhs(x, u - e)) / (2 * h)
    return A, B


@pytest.mark.parametrize("at", ["hanging", "upright"])
def test_linearization_matches_finite_differences_at_equilibria(furuta, at):
    lin = linearize(furuta, at)
    A, B = central_differences(furuta, lin.x_eq, lin.u_eq)
    np.testing.assert_allclose(lin.A, A, rtol=1e-6, atol=1e-6 * np.abs(A).max())
    np.testing.assert_allclose(lin.B, B, rtol=1e-6, atol=1e-6 * np.abs(B).max())


def test_jacobians_match_finite_differences_anywhere(furuta, furuta_full, rng):
    for plant in (furuta, furuta_full):
        for x in random_states(rng, 10):
            u = rng.normal(size=1) * 5
            A, B = plant.jacobians(x, u)
            Af, Bf = central_differences(plant, x, u)
            np.testing.assert_allclose(A, Af, rtol=1e-6, atol=1e-6 * np.abs(Af).max())
            np.testing.assert_allclose(B, Bf, rtol=1e-6, atol=1e-6 * np.abs(Bf).max())


def furuta_upright_closed_form(v: dict):
    """``(A, B)`` of F eq. 2.47 with consistent signs (g > 0, U = −m2 g lc2 C2) and the motor folded in (θ1*, d1*),
    written from the parameter values alone."""
    th1 = v["m1"] * v["lc1"] ** 2 + v["m2"] * v["l1"] ** 2 + v["Iyy1"] + v["Jm"]
    th2 = v["m2"] * v["lc2"] ** 2 + v["Iyy2"]
    th3 = v["m2"] * v["l1"] * v["lc2"]
    th4 = v["m2"] * v["g"] * v["lc2"]
    d1 = v["d1"] + v["bm"] + v["km"] * v["ke"] / v["R"]
    d2, k = v["d2"], v["km"] / v["R"]
    det = th1 * th2 - th3**2
    A = np.array([[0, 0, 1, 0], [0, 0, 0, 1],
                  [0, th3 * th4 / det, -th2 * d1 / det, -th3 * d2 / det],
                  [0, th1 * th4 / det, -th3 * d1 / det, -th1 * d2 / det]])
    B = np.array([[0], [0], [k * th2 / det], [k * th3 / det]])
    return A, B


def test_upright_linearization_closed_form(furuta):
    A, B = furuta_upright_closed_form(furuta.params.values)
    lin = linearize(furuta, "upright")
    np.testing.assert_allclose(lin.A, A, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(lin.B, B, rtol=1e-12)
    hang = linearize(furuta, "hanging")
    assert np.all(np.linalg.eigvals(hang.A).real <= 1e-12)
    assert np.linalg.eigvals(lin.A).real.max() > 1.0


def test_non_equilibrium_is_refused_unless_affine(furuta):
    x = np.array([0.0, 0.3, 0.0, 0.0])
    with pytest.raises(EquilibriumError, match="not an equilibrium"):
        linearize(furuta, x)
    aff = linearize(furuta, x, affine=True)
    np.testing.assert_allclose(aff.f0, furuta.rhs(x, [0.0]))
    np.testing.assert_allclose(aff.rhs(x + 1e-4), furuta.rhs(x + 1e-4, [0.0]), atol=1e-6)
    with pytest.raises(EquilibriumError, match="unknown key 'uprigth'; did you mean 'upright'"):
        linearize(furuta, "uprigth")


def test_q1_free_family_of_equilibria(furuta):
    x = np.array([1.234, np.pi, 0.0, 0.0])
    lin = linearize(furuta, x)
    np.testing.assert_allclose(lin.A, linearize(furuta, "upright").A, atol=1e-10)


@pytest.mark.parametrize("case, name, quantities", [
    ("furuta-observer", "furuta-thesis-2.50", ("controllability_2_51", "observability_2_56")),
    ("furuta-lqr", "furuta-thesis-2.52", ("controllability_2_53", "observability_2_57"))])
def test_printed_controllability_and_observability_matrices(case, name, quantities):
    """F eqs. 2.51, 2.53, 2.56, 2.57 as printed (pendulab/data/printed.toml): every entry agrees to the printed
    digits or within the thesis's rounding of A, B (3e-5 relative), but the one typo."""
    lin = load_linear_model(name)
    ct, ob = controllability(lin.A, lin.B), observability(lin.A, lin.C)
    assert ct.full and ob.full and ct.rank == 4 and ob.rank == 4
    rows = printed.compare(case, quantities[0], ct.matrix) + printed.compare(case, quantities[1], ob.matrix)
    assert len(rows) >= 24 and all(r.verdict != "unexplained" for r in rows)
    assert [r.quantity for r in rows if r.verdict == "explained" and r.relative > 3e-5] == (
        ["controllability matrix 2.51[4,4]"] if case == "furuta-observer" else [])


def test_printed_model_2_51_typo_entry():
    """Documented typo: F eq. 2.51 prints -128.80 where A³B gives -1288.0."""
    lin = load_linear_model("furuta-thesis-2.50")
    assert controllability(lin.A, lin.B).matrix[3, 3] == pytest.approx(-1288.0, abs=0.05)


def test_printed_models_disagree_with_tables(furuta):
    """SPEC §2: the printed 2.52 cannot be derived from Tables 3.5/3.6 (gravity entries ~13x smaller)."""
    printed = load_linear_model("furuta-thesis-2.52")
    derived = linearize(furuta, "upright")
    ratio = derived.A[2:, 1] / printed.A[2:, 1]
    assert np.all(ratio > 5)
    v = furuta.params.values
    th2 = v["m2"] * v["lc2"] ** 2 + v["Iyy2"]
    th3 = v["m2"] * v["l1"] * v["lc2"]
    assert th2 / th3 == pytest.approx(0.76, abs=0.01)
    assert printed.B[2, 0] / printed.B[3, 0] == pytest.approx(1.04, abs=0.01)


def test_rank_deficient_pair_is_reported():
    A = np.diag([1.0, 2.0])
    B = np.array([[1.0], [0.0]])
    t = controllability(A, B)
    assert not t.full and t.rank == 1 and t.condition == float("inf")


@pytest.mark.parametrize("system", ["furuta", "fivebar-spherical"])
def test_kalman_matrices_are_python_controls_bit_for_bit(system):
    import control

    from pendulab.systems import resolve

    lin = linearize(resolve(system, None), "upright")
    np.testing.assert_array_equal(controllability(lin.A, lin.B).matrix, control.ctrb(lin.A, lin.B))
    np.testing.assert_array_equal(observability(lin.A, lin.C).matrix, control.obsv(lin.A, lin.C))


@pytest.mark.parametrize("system", ["furuta", pytest.param("fivebar-spherical", marks=pytest.mark.slow), "cartpole"])
def test_linearization_runs_the_model_uncompiled_with_the_compiled_bits(system, rng):
    """linearize evaluates the generated model as Python (no compilation for a one-off): at every equilibrium
    its Jacobians are the compiled code's bit for bit, elsewhere equal up to the vector sines' rounding."""
    from pendulab.systems import resolve

    plant = resolve(system, None)
    twin = plant.interpreted
    assert twin.compiled.code is not plant.compiled.code and not hasattr(twin.code.rhs, "py_func")
    for at in plant.equilibria:
        x, u = plant.equilibrium(at)
        for a, b in zip(twin.jacobians(x, u), plant.jacobians(x, u)):
            np.testing.assert_array_equal(a, b)
    x = plant.equilibria[next(iter(plant.equilibria))] + 0.05 * rng.standard_normal(plant.nx)
    np.testing.assert_allclose(twin.rhs(x, np.ones(plant.nu)), plant.rhs(x, np.ones(plant.nu)), rtol=1e-12, atol=1e-12)
