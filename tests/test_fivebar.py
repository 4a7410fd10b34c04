"""Five-bar family: closed-chain kinematics, reduced dynamics, invariants, DAE agreement, thesis B's printed terms."""

import math

import numpy as np
import pytest

from pendulab.analysis.linearize import linearize
from pendulab.errors import ParameterError
from pendulab.systems import get_system
from pendulab.systems.fivebar import loop_closure

SYSTEMS = ["fivebar", "fivebar-compound", "fivebar-spherical"]


@pytest.fixture(scope="module", params=SYSTEMS)
def plant(request):
    return get_system(request.param).model().plant("cicese2020")


@pytest.fixture(scope="module")
def spherical():
    return get_system("fivebar-spherical").model().plant("cicese2020")


def random_reduced_states(plant, rng, n, spread=0.3, rate=2.0):
    ne = plant.compiled.nq
    out = []
    while len(out) < n:
        x = np.concatenate([rng.uniform(-spread, spread, ne), rng.uniform(-rate, rate, ne)])
        try:
            plant.check_state(x)
        except ParameterError:
            continue
        out.append(x)
    return out


def test_closure_satisfies_loop_and_both_branches(plant, rng):
    plant = plant.interpreted  # one-off evaluations: the generated code run as Python
    v = plant.params.values
    for x in random_reduced_states(plant, rng, 20):
        assert np.abs(plant.compiled.constraint_residual(x, plant.p)).max() < 1e-12
        q1, q5 = x[0], x[plant.compiled.nq - 1]
        args = (q1, q5, v["l1"], v["l2"], v["l5"], v["l6"], v["cx"], v["cy"])
        fns = dict(sqrt=math.sqrt, atan2=math.atan2, cos=math.cos, sin=math.sin)
        for branch in ("thesis", "other"):
            q2, q6, _ = loop_closure(*args, branch=branch, **fns)
            ux = v["l1"] * math.cos(q1) + v["l2"] * math.cos(q2) - (v["l5"] * math.cos(q5) + v["l6"] * math.cos(q6) - v["cx"])
            uy = v["l1"] * math.sin(q1) + v["l2"] * math.sin(q2) - (v["l5"] * math.sin(q5) + v["l6"] * math.sin(q6) - v["cy"])
            assert abs(ux) < 1e-12 and abs(uy) < 1e-12
        assert abs(loop_closure(*args, branch="thesis", **fns)[1] - loop_closure(*args, branch="other", **fns)[1]) > 1e-3


def test_velocity_map_rho(plant, rng):
    """q̇ = ρ η̇ keeps the constraint: ∂φ/∂q ρ = 0, and ρ has identity rows for the independent coordinates."""
    c = plant.compiled
    for x in random_reduced_states(plant, rng, 10):
        xq, rho, rhod = c.kinematics(x, plant.p)
        h = 1e-6
        e = x.copy()
        e[: c.nq] += h * x[c.nq:]
        e2 = x.copy()
        e2[: c.nq] -= h * x[c.nq:]
        dq_fd = (c.kinematics(e, plant.p)[0][: c.nqf] - c.kinematics(e2, plant.p)[0][: c.nqf]) / (2 * h)
        np.testing.assert_allclose(xq[c.nqf:], dq_fd, atol=1e-7)
        np.testing.assert_allclose(rho[list(c.independent)], np.eye(c.nq), atol=1e-14)


def test_workspace_and_singularity_errors(plant):
    x = np.zeros(plant.nx)
    x[0] = math.pi  # link 1 folded back: ends of links 1 and 5 too close? check message either way
    far = np.zeros(plant.nx)
    far[plant.compiled.nq - 1] = math.pi / 2
    far[0] = -math.pi / 2
    plant.check_state(np.zeros(plant.nx))
    bad = plant.model.plant(plant.params.with_values(l2=0.05, l6=0.05))
    with pytest.raises(ParameterError, match=r"loop cannot close; the distance .* outside the workspace \[\|l2 - l6\|, l2 \+ l6\]"):
        bad.check_state(np.zeros(plant.nx))
    with pytest.raises(ParameterError, match="loop cannot close"):
        linearize(bad, np.zeros(plant.nx))


def test_singularity_is_refused(plant):
    v = plant.params.values
    # choose l6 so that links 2 and 6 are collinear at η = 0: |d| = l2 + l6 exactly (boundary) → sin(q6 - q2) = 0
    dx = v["l5"] - v["cx"] - v["l1"]
    dy = -v["cy"]
    dist = math.hypot(dx, dy)
    sing = plant.model.plant(plant.params.with_values(l6=dist - v["l2"] + 1e-9)) if dist > v["l2"] else None
    if sing is None:
        sing = plant.model.plant(plant.params.with_values(l2=0.1, l6=dist - 0.1 + 1e-12))
    with pytest.raises(ParameterError, match="singular configuration"):
        sing.check_state(np.zeros(plant.nx))


def test_frictionless_energy_drift(plant):
    from scipy.integrate import solve_ivp

    zero = {k: 0.0 for k in plant.params.values if k.startswith(("fv", "fc"))}
    p = plant.model.plant(plant.params.with_values(**zero))
    x0 = np.zeros(p.nx)
    x0[p.compiled.nq:] = 0.5
    if p.compiled.nq > 2:
        x0[1] = 0.1
    sol = solve_ivp(lambda t, x: p.rhs(x, [0.0, 0.0]), (0, 10), x0, method="DOP853", rtol=1e-12, atol=1e-12,
                    t_eval=np.linspace(0, 10, 101))
    assert sol.success
    E = np.array([p.energy(x) for x in sol.y.T])
    assert np.abs(E - E[0]).max() / max(np.abs(E).max(), 1e-12) < 1e-8
    resid = max(np.abs(p.compiled.constraint_residual(x, p.p)).max() for x in sol.y.T)
    assert resid < 1e-10


def test_reduced_mdot_minus_2c_is_skew(plant, rng):
    c = plant.compiled.interpreted
    for x in random_reduced_states(plant, rng, 10):
        N = c.mass_derivative(x, plant.p) - 2 * c.coriolis(x, plant.p)
        assert np.abs(N + N.T).max() < 1e-12 * max(1.0, np.abs(N).max())
        M = c.mass(x, plant.p)
        h = 1e-6
        xp, xm = x.copy(), x.copy()
        xp[: c.nq] += h * x[c.nq:]
        xm[: c.nq] -= h * x[c.nq:]
        np.testing.assert_allclose(c.mass_derivative(x, plant.p), (c.mass(xp, plant.p) - c.mass(xm, plant.p)) / (2 * h),
                                   atol=1e-8)
        assert np.linalg.eigvalsh(M).min() > 0


def dae_accelerations(plant, x, u):
    """Lagrange-multiplier formulation on the decoupled chain: [M −Jᵀ; J 0][q̈; λ] = [τ − Cq̇ − G − f; −J̇q̇]."""
    c, p = plant.compiled, plant.p
    n, ne, nc = c.nqf, c.nq, c.nc
    xq, _, _ = c.kinematics(x, p)
    qd = xq[n:]
    M, C, G, J, Jd = np.empty((n, n)), np.empty((n, n)), np.empty(n), np.empty((n, n)), np.empty((n, n))
    c.code.mass_q(xq, p, M)
    c.code.coriolis_q(xq, p, C)
    c.code.gravity_q(xq, p, G)
    c.code.jpsi(xq, p, J)
    c.code.jpsi_dot(xq, p, Jd)
    tau = np.zeros(n)
    D, Bm = c.damping(x, p), c.input_matrix(x, p)
    idx = list(c.independent)
    tau[idx] = Bm @ u - D @ x[ne:]
    Jphi, Jphid = J[:nc], Jd[:nc]
    K = np.block([[M, -Jphi.T], [Jphi, np.zeros((nc, nc))]])
    rhs = np.concatenate([tau - C @ qd - G, -Jphid @ qd])
    qdd = np.linalg.solve(K, rhs)[:n]
    return qdd[idx]


def test_reduced_dynamics_equal_lagrange_multiplier_formulation(plant, rng):
    for x in random_reduced_states(plant, rng, 20):
        u = rng.normal(size=2) * 0.1
        np.testing.assert_allclose(plant.rhs(x, u)[plant.compiled.nq:], dae_accelerations(plant, x, u),
                                   rtol=1e-9, atol=1e-9)


def test_linearization_exact_at_rest_matches_finite_differences(plant, rng):
    plant = plant.interpreted
    for x in random_reduced_states(plant, rng, 5, rate=0.0) + [np.zeros(plant.nx)]:
        u = rng.normal(size=2) * 0.05
        A, B = plant.jacobians(x, u)
        Af, Bf = plant.compiled._central_differences(x, u, plant.p)
        np.testing.assert_allclose(A, Af, rtol=1e-6, atol=1e-6 * np.abs(Af).max())
        np.testing.assert_allclose(B, Bf, rtol=1e-6, atol=1e-6 * np.abs(Bf).max())


def test_planar_fivebar_matches_thesis_section_2_7_2(rng):
    """B §2.7.2 prints the decoupled 2-DOF inertia terms; the reduced M̂ = ρᵀMρ built from them must match."""
    plant = get_system("fivebar").model().plant("cicese2020")
    v = plant.params.values
    c = plant.compiled
    for x in random_reduced_states(plant, rng, 5):
        xq, rho, _ = c.kinematics(x, plant.p)
        q1, q2, q5, q6 = xq[:4]
        m11 = v["I1"] + v["l1"] ** 2 * v["m2"] + v["lc1"] ** 2 * v["m1"]
        m12 = v["l1"] * v["lc2"] * v["m2"] * math.cos(q2 - q1)
        m22 = v["I2"] + v["lc2"] ** 2 * v["m2"]
        m55 = v["I5"] + v["l5"] ** 2 * v["m6"] + v["lc5"] ** 2 * v["m5"]
        m56 = v["l5"] * v["lc6"] * v["m6"] * math.cos(q6 - q5)
        m66 = v["I6"] + v["lc6"] ** 2 * v["m6"]
        M = np.array([[m11, m12, 0, 0], [m12, m22, 0, 0], [0, 0, m55, m56], [0, 0, m56, m66]])
        np.testing.assert_allclose(rho.T @ M @ rho, c.mass(x, plant.p), rtol=1e-12)


def test_spherical_decoupled_model_equals_thesis_eq_36(spherical, rng):
    """Every printed m_ij of B eq. 36 (m22 with its 1/96 bracket mended), G, and the pendulum rows of C q̇."""
    from math import cos, sin

    c, v = spherical.compiled, spherical.params.values
    l1, l2, l3, m1, m2, m3, lc2, I2 = (v[k] for k in ("l1", "l2", "l3", "m1", "m2", "m3", "lc2", "I2"))
    rr = v["r1"] ** 2 + v["r2"] ** 2
    for x in random_reduced_states(spherical, rng, 5):
        xq, _, _ = c.kinematics(x, spherical.p)
        q1, q2, q3, q4, q5, q6 = xq[:6]
        d1, d2, d3, d4 = xq[6:10]
        M, G, C = np.empty((6, 6)), np.empty(6), np.empty((6, 6))
        c.code.mass_q(xq, spherical.p, M)
        c.code.gravity_q(xq, spherical.p, G)
        c.code.coriolis_q(xq, spherical.p, C)
        a, b = q1 - q2, -q1 + q2
        printed = {
            (0, 0): v["I1"] + l1**2 * m3 + l1**2 * m2 + v["lc1"] ** 2 * m1,
            (0, 1): l1 / 8 * ((8 * lc2 * m2 + 8 * l2 * m3) * cos(q2 - q1) + 2 * l3 * m3 * sin(a + q4)
                              + 2 * l3 * m3 * sin(b + q4) + l3 * m3 * cos(a - q3 + q4) - l3 * m3 * cos(b - q3 + q4)
                              - l3 * m3 * cos(a + q3 + q4) + l3 * m3 * cos(b + q3 + q4)),
            (0, 2): l1 * l3 * m3 / 8 * (cos(a - q3 + q4) + cos(b - q3 + q4) + cos(a + q3 + q4) + cos(b + q3 + q4)),
            (0, 3): l1 * l3 * m3 / 8 * (-2 * sin(a + q4) + 2 * sin(b + q4) - cos(a - q3 + q4) - cos(b - q3 + q4)
                                        + cos(a + q3 + q4) + cos(b + q3 + q4)),
            (1, 1): (96 * lc2**2 * m2 + (96 * l2**2 + 24 * l3**2) * m3 + 96 * I2
                     - 8 * l3**2 * m3 * (cos(2 * q3) + cos(2 * q4))
                     + 3 * m3 * (2 * cos(2 * q3) + 2 * cos(2 * q4) + 10 + cos(2 * (q4 - q3)) + cos(2 * (q3 + q4))) * rr
                     + 96 * l2 * l3 * m3 * sin(q4) - 4 * l3**2 * m3 * (cos(2 * (q4 - q3)) + cos(2 * (q3 + q4)))) / 96,
            (1, 2): -m3 / 48 * (3 * (sin(2 * q4 - q3) + sin(q3 + 2 * q4)) * rr - 12 * l2 * l3 * (cos(q4 - q3) + cos(q3 + q4))
                                - 4 * l3**2 * (sin(2 * q4 - q3) + sin(q3 + 2 * q4))),
            (1, 3): -m3 / 12 * (4 * l3**2 * sin(q3) + 3 * l2 * l3 * (cos(q4 - q3) - cos(q3 + q4)) + 3 * sin(q3) * rr),
            (2, 2): -m3 / 24 * (-4 * l3**2 * (1 + cos(2 * q4)) + (3 * cos(2 * q4) - 9) * rr),
            (3, 3): m3 / 12 * (4 * l3**2 + 3 * rr),
            (4, 4): v["I5"] + v["l5"] ** 2 * v["m6"] + v["lc5"] ** 2 * v["m5"],
            (4, 5): v["l5"] * v["lc6"] * v["m6"] * cos(q6 - q5),
            (5, 5): v["I6"] + v["lc6"] ** 2 * v["m6"],
        }
        for (i, j), val in printed.items():
            assert M[i, j] == pytest.approx(val, rel=1e-12, abs=1e-15), (i, j)
        g = v["g"]
        np.testing.assert_allclose(G, [0, 0, -0.5 * g * l3 * m3 * sin(q3) * cos(q4),
                                       -0.5 * g * l3 * m3 * cos(q3) * sin(q4), 0, 0], atol=1e-15)
        c31 = l1 * l3 * m3 / 8 * d1 * (-sin(a - q3 + q4) + sin(b - q3 + q4) - sin(a + q3 + q4) + sin(b + q3 + q4))
        c32 = -m3 / 96 * (4 * l3**2 * (d2 * (2 * sin(2 * q3) + sin(2 * (q3 + q4)) - sin(2 * (q4 - q3)))
                                       - 4 * d4 * (2 * cos(q3) + cos(2 * q4 - q3) + cos(q3 + 2 * q4)))
                          + 3 * (d2 * (sin(2 * (q4 - q3)) - 2 * sin(2 * q3) - sin(2 * (q3 + q4)))
                                 + 4 * d4 * (cos(2 * q4 - q3) + cos(q3 + 2 * q4) - 2 * cos(q3))) * rr)
        c33 = m3 / 12 * d4 * sin(2 * q4) * (3 * rr - 4 * l3**2)
        c41 = l1 * l3 * m3 / 8 * d1 * (sin(a - q3 + q4) - sin(b - q3 + q4) - 2 * cos(a + q4) - 2 * cos(b + q4)
                                       - sin(a + q3 + q4) + sin(b + q3 + q4))
        c42 = m3 / 96 * (-4 * l3 * (4 * l3 * d3 * (2 * cos(q3) + cos(2 * q4 - q3) + cos(q3 + 2 * q4))
                                    + d2 * (12 * l2 * cos(q4) + l3 * (2 * sin(2 * q4) + sin(2 * (q4 - q3)) + sin(2 * (q3 + q4)))))
                         + 3 * (d2 * (sin(2 * (q4 - q3)) + sin(2 * (q3 + q4)) + 2 * sin(2 * q4))
                                + 4 * d3 * (cos(2 * q4 - q3) + cos(q3 + 2 * q4) - 2 * cos(q3))) * rr)
        c43 = -m3 / 24 * d3 * sin(2 * q4) * (3 * rr - 4 * l3**2)
        Cq = C @ xq[6:]
        assert Cq[2] == pytest.approx(c31 * d1 + c32 * d2 + c33 * d3, rel=1e-10, abs=1e-15)
        assert Cq[3] == pytest.approx(c41 * d1 + c42 * d2 + c43 * d3, rel=1e-10, abs=1e-15)


def test_upright_is_unstable_and_controllable(spherical):
    from pendulab.analysis.lti import controllability

    lin = linearize(spherical, "upright")
    assert np.linalg.eigvals(lin.A).real.max() > 0
    assert controllability(lin.A, lin.B).full


def test_named_points_follow_the_loop(spherical, rng):
    """End effector and pendulum tip from the generated kinematics (used by animation) match the geometry."""
    c, v = spherical.compiled, spherical.params.values
    for x in random_reduced_states(spherical, rng, 5):
        xq, _, _ = c.kinematics(x, spherical.p)
        q1, q2, q3, q4 = xq[:4]
        pts = dict(zip(c.point_names, c.points(x, spherical.p)))
        U = np.array([v["l1"] * math.cos(q1) + v["l2"] * math.cos(q2), v["l1"] * math.sin(q1) + v["l2"] * math.sin(q2), 0])
        np.testing.assert_allclose(pts["end_effector"], U, atol=1e-12)
        tip = pts["pendulum_tip"] - U
        assert np.linalg.norm(tip) == pytest.approx(v["l3"], rel=1e-12)
        assert tip[2] == pytest.approx(v["l3"] * math.cos(q3) * math.cos(q4), rel=1e-9)


@pytest.mark.slow
def test_simplified_spherical_dynamics_equal_the_raw_derivatives(rng):
    """The trig-simplified M (and C taken from it) equal the raw Hessian of T and its
    Christoffel C at random points, and C is more than ten times smaller."""
    import sympy as sp

    from pendulab.mechanics.lagrange import christoffel_coriolis
    from pendulab.systems.fivebar import build

    d = build("fivebar-spherical").decoupled
    M_raw = sp.hessian(d.T, d.qd)
    C_raw = christoffel_coriolis(M_raw, d.q, d.qd)
    assert sum(map(sp.count_ops, C_raw)) > 10 * sum(map(sp.count_ops, d.C))
    args = (*d.q, *d.qd, *d.params)
    raw = sp.lambdify(args, [*M_raw, *C_raw], "math")
    tidy = sp.lambdify(args, [*d.M, *d.C], "math")
    for _ in range(5):
        v = np.concatenate([rng.uniform(-3, 3, 2 * len(d.q)), rng.uniform(0.05, 1.0, len(d.params))])
        np.testing.assert_allclose(tidy(*v), raw(*v), rtol=1e-9, atol=1e-12)
