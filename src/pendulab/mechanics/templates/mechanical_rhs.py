# Template appended to every generated mechanical model (see pendulab.mechanics.codegen).
# It uses the generated functions ``mass``, ``force`` and ``zdot``, the constants NQ, NZ and the linalg template.


@njit(cache=True)
def rhs_w(x, u, w, p, out):
    """State derivative ``[q̇, M⁻¹ (F + w), ż]`` of ``x = [q, q̇, z]`` with generalized disturbance ``w``."""
    Mq = np.empty((NQ, NQ))
    F = np.empty(NQ)
    mass(x, p, Mq)
    force(x, u, p, F)
    for i in range(NQ):
        F[i] += w[i]
    solve_spd(Mq, F, NQ)
    for i in range(NQ):
        out[i] = x[NQ + i]
        out[NQ + i] = F[i]
    if NZ > 0:
        zd = np.empty(NZ)
        zdot(x, u, p, zd)
        for i in range(NZ):
            out[2 * NQ + i] = zd[i]


@njit(cache=True)
def rhs(x, u, p, out):
    """State derivative without disturbance."""
    rhs_w(x, u, np.zeros(NQ), p, out)
