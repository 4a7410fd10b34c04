# Template appended to every generated mechanical model (see pendulab.mechanics.codegen).
# It uses the generated functions ``mass``, ``force`` and ``zdot`` and the constants NQ, NZ.


@njit(cache=True)
def solve_spd(A, b, n):
    """Solve ``A y = b`` in place (``b`` ← y) by Cholesky; ``A`` is overwritten."""
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= A[j, k] * A[j, k]
        if not s > 0.0:
            raise ValueError("mass matrix is not positive definite at this state")
        A[j, j] = math.sqrt(s)
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= A[i, k] * A[j, k]
            A[i, j] = s / A[j, j]
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= A[i, k] * b[k]
        b[i] = s / A[i, i]
    for i in range(n - 1, -1, -1):
        s = b[i]
        for k in range(i + 1, n):
            s -= A[k, i] * b[k]
        b[i] = s / A[i, i]


@njit(cache=True)
def rhs(x, u, p, out):
    """State derivative ``[q̇, M⁻¹ F, ż]`` of ``x = [q, q̇, z]``."""
    Mq = np.empty((NQ, NQ))
    F = np.empty(NQ)
    mass(x, p, Mq)
    force(x, u, p, F)
    solve_spd(Mq, F, NQ)
    for i in range(NQ):
        out[i] = x[NQ + i]
        out[NQ + i] = F[i]
    if NZ > 0:
        zd = np.empty(NZ)
        zdot(x, u, p, zd)
        for i in range(NZ):
            out[2 * NQ + i] = zd[i]
