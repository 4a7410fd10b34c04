"""Mechanics core: closed forms of SPEC §2, Christoffel structure, two formulations, code cache."""

import os
import subprocess
import sys

import numpy as np
import pytest
import sympy as sp

from conftest import random_states
from pendulab.mechanics.compiled import CompiledModel
from pendulab.mechanics.lagrange import MechanicalModel


def thetas(p):
    v = p.params.values
    th1 = v["m1"] * v["lc1"] ** 2 + v["m2"] * v["l1"] ** 2 + v["Iyy1"] + v["Jm"]
    th2 = v["m2"] * v["lc2"] ** 2 + v["Iyy2"]
    th3 = v["m2"] * v["l1"] * v["lc2"]
    th4 = v["m2"] * v["g"] * v["lc2"]
    return th1, th2, th3, th4, v


def test_mass_coriolis_gravity_match_thesis_closed_form(furuta, rng):
    th1, th2, th3, th4, v = thetas(furuta)
    c = furuta.compiled
    for x in random_states(rng, 20):
        q2, dq1, dq2 = x[1], x[2], x[3]
        S2, C2, S22 = np.sin(q2), np.cos(q2), np.sin(2 * q2)
        M = np.array([[th1 + th2 * S2**2, th3 * C2], [th3 * C2, th2]])
        C = np.array([[0.5 * th2 * S22 * dq2, 0.5 * th2 * S22 * dq1 - th3 * S2 * dq2], [-0.5 * th2 * S22 * dq1, 0.0]])
        np.testing.assert_allclose(c.mass(x, furuta.p), M, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(c.coriolis(x, furuta.p), C, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(c.gravity(x, furuta.p), [0.0, th4 * S2], rtol=1e-12, atol=1e-15)
    D = c.damping(np.zeros(4), furuta.p)
    d1_star = v["d1"] + v["bm"] + v["km"] * v["ke"] / v["R"]
    np.testing.assert_allclose(D, np.diag([d1_star, v["d2"]]), rtol=1e-12)
    np.testing.assert_allclose(c.input_matrix(np.zeros(4), furuta.p), [[v["km"] / v["R"]], [0.0]], rtol=1e-12)


def test_full_variant_closed_form(furuta_full, rng):
    plant = furuta_full.model.plant(furuta_full.params.with_values(Ixx2=3e-5, Izz2=2.2e-4))
    v = plant.params.values
    for x in random_states(rng, 10):
        S2, C2 = np.sin(x[1]), np.cos(x[1])
        M11 = (v["m1"] * v["lc1"] ** 2 + v["Iyy1"] + v["m2"] * v["l1"] ** 2 + v["m2"] * v["lc2"] ** 2 * S2**2
               + v["Ixx2"] * C2**2 + v["Iyy2"] * S2**2 + v["Jm"])
        M22 = v["m2"] * v["lc2"] ** 2 + v["Izz2"]
        M = plant.compiled.mass(x, plant.p)
        assert M[0, 0] == pytest.approx(M11, rel=1e-12)
        assert M[1, 1] == pytest.approx(M22, rel=1e-12)


def test_full_variant_with_thesis_inertias_equals_thesis_variant(furuta, furuta_full, rng):
    for x in random_states(rng, 10):
        u = rng.normal(size=1)
        np.testing.assert_allclose(furuta_full.rhs(x, u), furuta.rhs(x, u), rtol=1e-11, atol=1e-11)


@pytest.mark.parametrize("which", ["furuta", "furuta_full"])
def test_mdot_minus_2c_skew_and_mass_spd(which, request, rng):
    plant = request.getfixturevalue(which)
    c = plant.compiled
    for x in random_states(rng, 50):
        M = c.mass(x, plant.p)
        N = c.mass_derivative(x, plant.p) - 2 * c.coriolis(x, plant.p)
        np.testing.assert_allclose(N + N.T, 0.0, atol=1e-12)
        np.testing.assert_allclose(M, M.T, atol=1e-15)
        assert np.linalg.eigvalsh(M).min() > 0


def _furuta_from_hand_energies():
    """Energies written directly from SPEC §2 (F eq. 2.15 centres of mass), not from the DH table."""
    q1, q2, dq1, dq2 = sp.symbols("q1 q2 dq1 dq2")
    m1, l1, lc1, Iyy1, m2, lc2, Iyy2, g, Jm = sp.symbols("m1 l1 lc1 Iyy1 m2 lc2 Iyy2 g Jm", positive=True)
    S1, C1, S2, C2 = sp.sin(q1), sp.cos(q1), sp.sin(q2), sp.cos(q2)
    r1 = sp.Matrix([-lc1 * S1, lc1 * C1, 0])
    r2 = sp.Matrix([-l1 * S1 - lc2 * C1 * S2, l1 * C1 - lc2 * S1 * S2, -lc2 * C2])
    qd = sp.Matrix([dq1, dq2])
    v1, v2 = r1.jacobian([q1, q2]) * qd, r2.jacobian([q1, q2]) * qd
    # pendulum spins about the horizontal arm axis at dq2 and, with the arm, about the vertical at dq1:
    # its transverse inertia Iyy2 sees (S2 dq1)^2 + dq2^2 (slender rod, thesis simplification)
    T = (m1 * (v1.T * v1)[0] + Iyy1 * dq1**2 + m2 * (v2.T * v2)[0] + Iyy2 * (S2**2 * dq1**2 + dq2**2) + Jm * dq1**2) / 2
    V = m2 * g * r2[2] + m1 * g * r1[2]
    params = (m1, l1, lc1, Iyy1, m2, lc2, Iyy2, g, Jm)
    return MechanicalModel.from_energies("furuta-hand", (q1, q2), (dq1, dq2), T, V, params), params


def test_dh_model_agrees_with_hand_written_energies(furuta, rng, tmp_path, monkeypatch):
    monkeypatch.setenv("PENDULAB_CACHE_DIR", str(tmp_path))
    model, params = _furuta_from_hand_energies()
    compiled = CompiledModel.from_model(model)
    v = furuta.params.values
    p = np.array([v[str(s)] for s in params])
    for x in random_states(rng, 20):
        np.testing.assert_allclose(compiled.mass(x, p), furuta.compiled.mass(x, furuta.p), rtol=1e-12)
        np.testing.assert_allclose(compiled.coriolis(x, p), furuta.compiled.coriolis(x, furuta.p), rtol=1e-10, atol=1e-14)
        np.testing.assert_allclose(compiled.gravity(x, p), furuta.compiled.gravity(x, furuta.p), rtol=1e-12, atol=1e-15)


def test_code_cache_is_keyed_and_reused(tmp_path, monkeypatch):
    monkeypatch.setenv("PENDULAB_CACHE_DIR", str(tmp_path))
    model, _ = _furuta_from_hand_energies()
    a = CompiledModel.from_model(model)
    files = sorted(tmp_path.glob("models/*/model.py"))
    assert len(files) == 1
    b = CompiledModel.from_model(model)
    assert b.code is a.code
    changed = model.with_changes(V=model.V * 2)
    CompiledModel.from_model(changed)
    assert len(sorted(tmp_path.glob("models/*/model.py"))) == 2
    source = files[0].read_text()
    assert "_c0" in source  # common subexpressions were eliminated


def test_warm_load_needs_no_sympy(furuta):
    code = ("import sys; from pendulab.systems import get_system; "
            "p = get_system('furuta').model('thesis').plant('unam2020'); "
            "import numpy as np; p.rhs(np.zeros(4)); print('sympy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=os.environ)
    assert out.stdout.strip() == "False"


def test_inductance_option_adds_current_state(rng):
    from pendulab.systems import get_system

    plant = get_system("furuta").model("thesis", inductance=True).plant("unam2020")
    assert plant.state_names == ("q1", "q2", "dq1", "dq2", "i_V")
    v = plant.params.values
    # steady current at stall: i = V/R, and the quasi-static model's torque equals km i
    x = np.array([0.0, 0.0, 0.0, 0.0, 0.0])
    f = plant.rhs(x, [12.0])
    assert f[4] == pytest.approx(12.0 / v["L"])
    x[4] = 12.0 / v["R"]
    quasi = get_system("furuta").model("thesis").plant("unam2020")
    np.testing.assert_allclose(plant.rhs(x, [12.0])[:4], quasi.rhs(x[:4], [12.0]), rtol=1e-12)


def test_sincos_lanes_equal_the_single_argument_call_within_4_ulp(rng):
    """A rollout's sines are the same bits alone (lane 0) or in a batch (any lane), and close to glibc's."""
    from numba import njit

    from pendulab.mechanics import vecmath

    @njit
    def single(a):
        s, c = np.empty(a.size), np.empty(a.size)
        for j in range(a.size):
            s[j], c[j] = vecmath.sincos(a[j])
        return s, c

    @njit
    def lanes(a):
        T = np.empty(2 * a.size)
        vecmath.sincos_lanes(a, 0, T, 0, a.size, a.size)
        return T[: a.size], T[a.size:]

    huge = rng.choice([-1.0, 1.0], 996) * 10.0 ** rng.uniform(-300, 300, 996)
    a = np.concatenate([rng.uniform(-10, 10, 4000), rng.uniform(-1e6, 1e6, 1000), huge, [np.nan, np.inf, -np.inf, 0.0]])
    rng.shuffle(a)
    s1, c1 = single(a)
    s2, c2 = lanes(a)
    np.testing.assert_array_equal(s1, s2)
    np.testing.assert_array_equal(c1, c2)
    ok = np.isfinite(a)
    assert np.all(np.isnan(s1[~ok])) and np.all(np.isnan(c1[~ok]))
    for mine, ref in ((s1[ok], np.sin(a[ok])), (c1[ok], np.cos(a[ok]))):
        assert np.max(np.abs(mine - ref) / np.spacing(np.abs(ref))) <= 4.0


def test_sincos_falls_back_to_math_when_asked():
    code = ("import math, numpy as np\nfrom numba import njit\nfrom pendulab.mechanics import vecmath\n"
            "assert vecmath.WIDTH == 1\n"
            "@njit\ndef f(a):\n    T = np.empty(2 * a.size)\n    vecmath.sincos_lanes(a, 0, T, 0, a.size, a.size)\n"
            "    return T, vecmath.sincos(a[0])\n"
            "a = np.linspace(-7.0, 7.0, 9)\nT, one = f(a)\n"
            "assert T.tolist() == [math.sin(v) for v in a] + [math.cos(v) for v in a]\n"
            "assert one == (math.sin(a[0]), math.cos(a[0]))\n")
    env = {**os.environ, "PENDULAB_SINCOS": "scalar"}
    subprocess.run([sys.executable, "-c", code], check=True, env=env)


def test_staged_sines_are_taken_after_the_angles_they_need(rng):
    from pendulab.mechanics import codegen

    x = [sp.Symbol(f"x[{i}]") for i in range(5)]
    inner = sp.atan2(sp.sin(x[0]) + x[2], sp.cos(x[1]))  # needs the sines of stage 0
    outer = sp.cos(x[4] - inner)  # stage 1 (SymPy writes sin(inner) algebraically)
    exprs = [sp.sin(x[0]) * sp.cos(x[3]), outer + sp.sin(x[1]), sp.sin(inner) * sp.cos(x[2] + sp.sin(outer))]
    source = codegen.function_source("f", "x, out", [(f"out[{i}]", e) for i, e in enumerate(exprs)], staged=True)
    # stages x3, x0, x1 | x4 − inner | outer (for sin outer) | x2 + sin outer: one call each
    assert source.count("sincos4(") == 4 and "math.sin" not in source and "math.cos" not in source
    namespace = {}
    exec(codegen.HEADER.format(version="test", name="staged", key="-") + source.replace("cache=True", "cache=False"),
         namespace)
    f = sp.lambdify([x], exprs, "numpy")
    out = np.empty(3)
    for xv in rng.uniform(-3.0, 3.0, (20, 5)):
        namespace["f"](xv, out)
        np.testing.assert_allclose(out, f(list(xv)), rtol=0, atol=1e-14)
