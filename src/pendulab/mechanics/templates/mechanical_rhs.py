# Template appended to every generated mechanical model (see pendulab.mechanics.codegen).
# It uses the generated functions ``mass``, ``force`` and ``zdot``, the constants NQ, NZ and the linalg template.


WM_SHAPE = (NQ, NQ)  # matrix scratch of rhs_ws (the mass matrix)
NWV = NQ + NZ  # vector scratch of rhs_ws


@njit(cache=True, inline="always", error_model="numpy")
def rhs_ws(x, u, w, p, out, wm, wv):
    """State derivative ``[q̇, M⁻¹ (F + w), ż]`` of ``x = [q, q̇, z]``; ``wm``, ``wv`` are scratch."""
    F = wv
    mass_force(x, u, p, wm, F)
    for i in range(NQ):
        F[i] += w[i]
    solve_spd(wm, F, NQ)
    for i in range(NQ):
        out[i] = x[NQ + i]
        out[NQ + i] = F[i]
    if NZ > 0:
        zd = wv[NQ:]
        zdot(x, u, p, zd)
        for i in range(NZ):
            out[2 * NQ + i] = zd[i]


@njit(cache=True, error_model="numpy")
def rhs(x, u, p, out):
    """State derivative without disturbance (allocating convenience)."""
    rhs_ws(x, u, np.zeros(NQ), p, out, np.empty(WM_SHAPE), np.empty(NWV))
