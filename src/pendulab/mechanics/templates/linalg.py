# Small dense linear algebra for generated modules (no allocation, no Python): Cholesky and LU solves.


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
def lu_factor(A, piv, n):
    """In-place LU factorization with partial pivoting; raises on a singular matrix."""
    for k in range(n):
        m = k
        big = abs(A[k, k])
        for i in range(k + 1, n):
            if abs(A[i, k]) > big:
                big = abs(A[i, k])
                m = i
        if not big > 1e-300:
            raise ValueError("singular matrix (closed chain at a singular configuration?)")
        piv[k] = m
        if m != k:
            for j in range(n):
                t = A[k, j]
                A[k, j] = A[m, j]
                A[m, j] = t
        for i in range(k + 1, n):
            A[i, k] /= A[k, k]
            for j in range(k + 1, n):
                A[i, j] -= A[i, k] * A[k, j]


@njit(cache=True)
def lu_solve(A, piv, B, n):
    """Solve ``A X = B`` in place (``B`` ← X, n×m) from the factors of :func:`lu_factor`."""
    m = B.shape[1]
    for k in range(n):
        if piv[k] != k:
            for j in range(m):
                t = B[k, j]
                B[k, j] = B[piv[k], j]
                B[piv[k], j] = t
    for j in range(m):
        for i in range(n):
            s = B[i, j]
            for k in range(i):
                s -= A[i, k] * B[k, j]
            B[i, j] = s
        for i in range(n - 1, -1, -1):
            s = B[i, j]
            for k in range(i + 1, n):
                s -= A[i, k] * B[k, j]
            B[i, j] = s / A[i, i]
