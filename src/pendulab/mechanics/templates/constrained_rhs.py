# Template appended to generated closed-chain models (see pendulab.mechanics.constraints).
# Reduced state x = [η, η̇]; uses closure, jpsi, jpsi_dot, mass_q, coriolis_q, gravity_q, damping,
# coulomb, input_matrix, potential_q and the linalg template.


@njit(cache=True)
def kinematics(x, p, xq, rho, rhod):
    """Full coordinates and rates ``xq = [q, q̇]``, ``ρ = ∂q/∂η`` and ``ρ̇`` at reduced state ``x``."""
    J = np.empty((NQF, NQF))
    piv = np.empty(NQF, dtype=np.int64)
    closure(x, p, xq)
    jpsi(xq, p, J)
    lu_factor(J, piv, NQF)
    for i in range(NQF):
        for j in range(NQ):
            rho[i, j] = 1.0 if i == NC + j else 0.0
    lu_solve(J, piv, rho, NQF)
    for i in range(NQF):
        s = 0.0
        for j in range(NQ):
            s += rho[i, j] * x[NQ + j]
        xq[NQF + i] = s
    Jd = np.empty((NQF, NQF))
    jpsi_dot(xq, p, Jd)
    for i in range(NQF):
        for j in range(NQ):
            s = 0.0
            for k in range(NQF):
                s -= Jd[i, k] * rho[k, j]
            rhod[i, j] = s
    lu_solve(J, piv, rhod, NQF)


@njit(cache=True)
def reduced_terms(x, p, xq, rho, Mh, Ch, Gh):
    """Fill ``xq``, ``ρ`` and the reduced ``M̂ = ρᵀMρ``, ``Ĉ = ρᵀMρ̇ + ρᵀCρ``, ``Ĝ = ρᵀG``."""
    rhod = np.empty((NQF, NQ))
    kinematics(x, p, xq, rho, rhod)
    Mq = np.empty((NQF, NQF))
    Cq = np.empty((NQF, NQF))
    Gq = np.empty(NQF)
    mass_q(xq, p, Mq)
    coriolis_q(xq, p, Cq)
    gravity_q(xq, p, Gq)
    MR = Mq @ rho
    T = Mq @ rhod + Cq @ rho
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


@njit(cache=True)
def reduced(x, p):
    """``(xq, M̂, Ĉ, Ĝ)`` at reduced state ``x`` (allocating convenience over ``reduced_terms``)."""
    xq = np.empty(2 * NQF)
    rho = np.empty((NQF, NQ))
    Mh = np.empty((NQ, NQ))
    Ch = np.empty((NQ, NQ))
    Gh = np.empty(NQ)
    reduced_terms(x, p, xq, rho, Mh, Ch, Gh)
    return xq, Mh, Ch, Gh


@njit(cache=True)
def mass(x, p, out):
    """Reduced inertia ``M̂(η) = ρᵀ M ρ``."""
    out[:, :] = reduced(x, p)[1]


@njit(cache=True)
def coriolis(x, p, out):
    """Reduced Coriolis matrix ``Ĉ = ρᵀ M ρ̇ + ρᵀ C ρ``."""
    out[:, :] = reduced(x, p)[2]


@njit(cache=True)
def gravity(x, p, out):
    """Reduced gravity torques ``Ĝ = ρᵀ G``."""
    out[:] = reduced(x, p)[3]


@njit(cache=True)
def force(x, u, p, out):
    """``F̂ = B u − Ĉ η̇ − Ĝ − D η̇ − F_c sign(η̇)`` so that ``M̂ η̈ = F̂``."""
    _, _, Ch, Gh = reduced(x, p)
    reduced_force(x, u, p, Ch, Gh, out)


@njit(cache=True)
def reduced_force(x, u, p, Ch, Gh, out):
    D = np.empty((NQ, NQ))
    Bm = np.empty((NQ, NU))
    fc = np.empty(NQ)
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
        out[a] = s


@njit(cache=True)
def rhs_w(x, u, w, p, out):
    """Reduced state derivative ``[η̇, M̂⁻¹ (F̂ + w)]``, ``w`` a generalized disturbance on η."""
    _, Mh, Ch, Gh = reduced(x, p)
    F = np.empty(NQ)
    reduced_force(x, u, p, Ch, Gh, F)
    for i in range(NQ):
        F[i] += w[i]
    solve_spd(Mh, F, NQ)
    for i in range(NQ):
        out[i] = x[NQ + i]
        out[NQ + i] = F[i]


@njit(cache=True)
def rhs(x, u, p, out):
    """Reduced state derivative without disturbance."""
    rhs_w(x, u, np.zeros(NQ), p, out)


@njit(cache=True)
def energy(x, p):
    """Mechanical energy ``½ η̇ᵀ M̂ η̇ + V`` (J)."""
    xq, Mh, _, _ = reduced(x, p)
    e = 0.0
    for a in range(NQ):
        for b in range(NQ):
            e += 0.5 * x[NQ + a] * Mh[a, b] * x[NQ + b]
    return e + potential_q(xq, p)
