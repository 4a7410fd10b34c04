# Declarations for readers and linters: the generator cuts this header (pendulab.mechanics.generated).
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np
    from numba import njit
    from pendulab.mechanics.generated import (
        DEPENDENT, INDEPENDENT, NC, NQ, NQF, NTRIG, NU, closure, closure_trig, coriolis_q, coulomb, damping,
        dynamics_q, gravity_q, input_matrix, jpsi, jpsi_dot, lu_factor, lu_solve, mass_q, phi_dot_qd, phi_jac,
        potential_q, solve_spd,
    )
    from pendulab.mechanics.jitflags import BORROWED, COUNTED
# --- end of declarations ---
# Template appended to generated closed-chain models (see pendulab.mechanics.constraints).
# Reduced state x = [η, η̇]; uses closure, closure_trig, phi_jac, phi_dot_qd, dynamics_q, jpsi,
# jpsi_dot, mass_q, coriolis_q, gravity_q, damping, coulomb, input_matrix, potential_q and the
# linalg template. The hot path (rhs_ws) allocates nothing: matrices live in the scratch stack
# ``wm`` and vectors in ``wv``.

WM_SHAPE = (12, NQF, NQF)  # J, dJ/dt, M, C, ρ, ρ̇, Mρ, Mρ̇ + Cρ, M̂, Ĉ, D, B (top-left blocks used)
NWV = 2 * NQF + NQF + NQF + 3 * NQ + NTRIG  # xq, G, pivots, Ĝ, F̂, Coulomb levels, trig table


@njit(cache=True, error_model="numpy", **BORROWED)
def kinematics_ws(x, p, xq, rho, rhod, J, Jd, piv):
    """Full coordinates and rates ``xq = [q, q̇]``, ``ρ = ∂q/∂η`` and ``ρ̇`` at reduced state ``x``."""
    closure(x, p, xq)
    jpsi(xq, p, J)
    lu_factor(J, piv, NQF)
    for i in range(NQF):
        for j in range(NQ):
            rho[i, j] = 1.0 if i == NC + j else 0.0
    lu_solve(J, piv, rho, NQF, 0, NQ)
    for i in range(NQF):
        s = 0.0
        for j in range(NQ):
            s += rho[i, j] * x[NQ + j]
        xq[NQF + i] = s
    jpsi_dot(xq, p, Jd)
    for i in range(NQF):
        for j in range(NQ):
            s = 0.0
            for k in range(NQF):
                s -= Jd[i, k] * rho[k, j]
            rhod[i, j] = s
    lu_solve(J, piv, rhod, NQF, 0, NQ)


@njit(cache=True, error_model="numpy", **COUNTED)
def kinematics(x, p, xq, rho, rhod):
    """Allocating form of :func:`kinematics_ws` (for Python callers)."""
    R = np.empty((NQF, NQF))
    Rd = np.empty((NQF, NQF))
    kinematics_ws(x, p, xq, R, Rd, np.empty((NQF, NQF)), np.empty((NQF, NQF)), np.empty(NQF))
    rho[:, :] = R[:, :NQ]
    rhod[:, :] = Rd[:, :NQ]


@njit(cache=True, error_model="numpy", **BORROWED)
def reduced_ws(x, p, wm, wv):
    """Fill the scratch with ``xq``, ``ρ`` and the reduced ``M̂ = ρᵀMρ``, ``Ĉ = ρᵀMρ̇ + ρᵀCρ``, ``Ĝ = ρᵀG``."""
    xq = wv[: 2 * NQF]
    Gq = wv[2 * NQF : 3 * NQF]
    piv = wv[3 * NQF : 4 * NQF]
    Gh = wv[4 * NQF : 4 * NQF + NQ]
    rho = wm[4]
    rhod = wm[5]
    kinematics_ws(x, p, xq, rho, rhod, wm[0], wm[1], piv)
    Mq = wm[2]
    Cq = wm[3]
    mass_q(xq, p, Mq)
    coriolis_q(xq, p, Cq)
    gravity_q(xq, p, Gq)
    MR = wm[6]
    T = wm[7]
    for i in range(NQF):
        for b in range(NQ):
            m = 0.0
            t = 0.0
            for k in range(NQF):
                m += Mq[i, k] * rho[k, b]
                t += Mq[i, k] * rhod[k, b] + Cq[i, k] * rho[k, b]
            MR[i, b] = m
            T[i, b] = t
    Mh = wm[8]
    Ch = wm[9]
    for a in range(NQ):
        g = 0.0
        for i in range(NQF):
            g += rho[i, a] * Gq[i]
        Gh[a] = g
        for b in range(NQ):
            m = 0.0
            c = 0.0
            for i in range(NQF):
                m += rho[i, a] * MR[i, b]
                c += rho[i, a] * T[i, b]
            Mh[a, b] = m
            Ch[a, b] = c


@njit(cache=True, error_model="numpy", **BORROWED)
def force_ws(x, u, p, wm, wv):
    """``F̂ = B u − Ĉ η̇ − Ĝ − D η̇ − F_c sign(η̇)`` into ``wv``'s F̂ slot (after :func:`reduced_ws`)."""
    Gh = wv[4 * NQF : 4 * NQF + NQ]
    F = wv[4 * NQF + NQ : 4 * NQF + 2 * NQ]
    fc = wv[4 * NQF + 2 * NQ : 4 * NQF + 3 * NQ]
    Ch = wm[9]
    D = wm[10]
    Bm = wm[11]
    damping(x, p, D)
    input_matrix(x, p, Bm)
    coulomb(x, p, fc)
    for a in range(NQ):
        s = -Gh[a]
        for j in range(NU):
            s += Bm[a, j] * u[j]
        for b in range(NQ):
            s -= (Ch[a, b] + D[a, b]) * x[NQ + b]
        v = x[NQ + a]
        if v > 0.0:
            s -= fc[a]
        elif v < 0.0:
            s += fc[a]
        F[a] = s


@njit(cache=True, inline="always", error_model="numpy")
def rhs_ws(x, u, w, p, out, wm, wv):
    """Reduced state derivative ``[η̇, M̂⁻¹ (F̂ + w)]``, ``w`` a generalized disturbance on η.

    Hot path: ψ's selection rows make ρ = [I; −φ_d⁻¹ φ_i] (rows of the independent and the
    dependent coordinates) and ``a = ρ̇ η̇`` zero on the independent rows and
    ``−φ_d⁻¹ (dφ_q/dt) q̇`` on the dependent ones, so only an NC×NC system is solved;
    ``F̂ = B u − ρᵀ (M a + C q̇ + G) − D η̇ − F_c sign(η̇)`` and ``M̂ = ρᵀ M ρ``.
    """
    xq = wv[: 2 * NQF]
    a = wv[2 * NQF : 3 * NQF]
    piv = wv[3 * NQF : 4 * NQF]
    F = wv[4 * NQF + NQ : 4 * NQF + 2 * NQ]
    fc = wv[4 * NQF + 2 * NQ : 4 * NQF + 3 * NQ]
    Jf = wm[0]
    Ad = wm[1]
    Mq = wm[2]
    R = wm[3]  # columns 0..NQ-1: −φ_i, column NQ: −(dφ_q/dt) q̇; solved in place by φ_d
    h = wm[6, 0]
    G = wm[6, 1]
    T = wv[4 * NQF + 3 * NQ :]
    closure_trig(x, p, xq, T)  # with every sine and cosine the three calls below need, once
    phi_jac(xq, T, p, Jf)
    for r in range(NC):
        for j in range(NC):
            Ad[r, j] = Jf[r, DEPENDENT[j]]
        for j in range(NQ):
            R[r, j] = -Jf[r, INDEPENDENT[j]]
    for j in range(NQ):
        xq[NQF + INDEPENDENT[j]] = x[NQ + j]
    lu_factor(Ad, piv, NC)
    lu_solve(Ad, piv, R, NC, 0, NQ)
    for r in range(NC):
        s = 0.0
        for j in range(NQ):
            s += R[r, j] * x[NQ + j]
        xq[NQF + DEPENDENT[r]] = s
    c = wv[4 * NQF : 4 * NQF + NQ]  # scratch for dφ/dt q̇ (NC ≤ NQ entries)
    phi_dot_qd(xq, T, p, c)
    for r in range(NC):
        R[r, NQ] = -c[r]
    lu_solve(Ad, piv, R, NC, NQ, NQ + 1)
    for i in range(NQF):
        a[i] = 0.0
    for r in range(NC):
        a[DEPENDENT[r]] = R[r, NQ]
    dynamics_q(xq, T, p, Mq, h, G)
    MR = wm[7]
    for i in range(NQF):  # h ← M a + C q̇ + G (a is zero on the independent rows); MR = M ρ, ρ sparse
        s = h[i] + G[i]
        for r in range(NC):
            s += Mq[i, DEPENDENT[r]] * a[DEPENDENT[r]]
        h[i] = s
        for b in range(NQ):
            m = Mq[i, INDEPENDENT[b]]
            for r in range(NC):
                m += Mq[i, DEPENDENT[r]] * R[r, b]
            MR[i, b] = m
    Mh = wm[8]
    D = wm[10]
    Bm = wm[11]
    damping(x, p, D)
    input_matrix(x, p, Bm)
    coulomb(x, p, fc)
    for cc in range(NQ):
        s = w[cc] - h[INDEPENDENT[cc]]
        for r in range(NC):
            s -= R[r, cc] * h[DEPENDENT[r]]
        for j in range(NU):
            s += Bm[cc, j] * u[j]
        for b in range(NQ):
            s -= D[cc, b] * x[NQ + b]
            if b >= cc:
                m = MR[INDEPENDENT[cc], b]
                for r in range(NC):
                    m += R[r, cc] * MR[DEPENDENT[r], b]
                Mh[cc, b] = m
                Mh[b, cc] = m
        v = x[NQ + cc]
        if v > 0.0:
            s -= fc[cc]
        elif v < 0.0:
            s += fc[cc]
        F[cc] = s
    solve_spd(Mh, F, NQ)
    for i in range(NQ):
        out[i] = x[NQ + i]
        out[NQ + i] = F[i]


@njit(cache=True, error_model="numpy", **BORROWED)
def plant_rhs(x, u, w, p, out, wm, wv):
    """:func:`rhs_ws` out of line: compiled once with the model, for the loops that call it at
    several places (stages of an adaptive step, joint friction, model-copy observers)."""
    rhs_ws(x, u, w, p, out, wm, wv)


@njit(cache=True, error_model="numpy", **COUNTED)
def rhs(x, u, p, out):
    """Reduced state derivative without disturbance (allocating convenience)."""
    plant_rhs(x, u, np.zeros(NQ), p, out, np.empty(WM_SHAPE), np.empty(NWV))  # compiled once, shared


@njit(cache=True, error_model="numpy", **COUNTED)
def mass(x, p, out):
    """Reduced inertia ``M̂(η) = ρᵀ M ρ``."""
    wm, wv = np.empty(WM_SHAPE), np.empty(NWV)
    reduced_ws(x, p, wm, wv)
    out[:, :] = wm[8, :NQ, :NQ]


@njit(cache=True, error_model="numpy", **COUNTED)
def coriolis(x, p, out):
    """Reduced Coriolis matrix ``Ĉ = ρᵀ M ρ̇ + ρᵀ C ρ``."""
    wm, wv = np.empty(WM_SHAPE), np.empty(NWV)
    reduced_ws(x, p, wm, wv)
    out[:, :] = wm[9, :NQ, :NQ]


@njit(cache=True, error_model="numpy", **COUNTED)
def gravity(x, p, out):
    """Reduced gravity torques ``Ĝ = ρᵀ G``."""
    wm, wv = np.empty(WM_SHAPE), np.empty(NWV)
    reduced_ws(x, p, wm, wv)
    out[:] = wv[4 * NQF : 4 * NQF + NQ]


@njit(cache=True, error_model="numpy", **COUNTED)
def force(x, u, p, out):
    """``F̂ = B u − Ĉ η̇ − Ĝ − D η̇ − F_c sign(η̇)`` so that ``M̂ η̈ = F̂``."""
    wm, wv = np.empty(WM_SHAPE), np.empty(NWV)
    reduced_ws(x, p, wm, wv)
    force_ws(x, u, p, wm, wv)
    out[:] = wv[4 * NQF + NQ : 4 * NQF + 2 * NQ]


@njit(cache=True, error_model="numpy", **COUNTED)
def energy(x, p):
    """Mechanical energy ``½ η̇ᵀ M̂ η̇ + V`` (J)."""
    wm, wv = np.empty(WM_SHAPE), np.empty(NWV)
    reduced_ws(x, p, wm, wv)
    e = 0.0
    for a in range(NQ):
        for b in range(NQ):
            e += 0.5 * x[NQ + a] * wm[8, a, b] * x[NQ + b]
    return e + potential_q(wv[: 2 * NQF], p)
