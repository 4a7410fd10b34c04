# Declarations for readers and linters: the generator cuts this header (pendulab.mechanics.generated).
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import math
    import numpy as np
    from numba import njit
    from pendulab.mechanics.jitflags import BORROWED
# --- end of declarations ---
# Small dense linear algebra for generated modules (no allocation, no Python): Cholesky and LU solves.


@njit(cache=True, error_model="numpy", **BORROWED)
def solve_spd(A, b, n):
    """Solve ``A y = b`` in place (``b`` ← y) for symmetric positive definite ``A`` (overwritten).

    Closed forms for n ≤ 2 (the common small mechanisms), Cholesky otherwise; a matrix that is
    not positive definite yields NaN.
    """
    if n == 1:
        b[0] /= A[0, 0]
        return
    if n == 2:
        r = 1.0 / (A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0])
        y0 = (A[1, 1] * b[0] - A[0, 1] * b[1]) * r
        b[1] = (A[0, 0] * b[1] - A[1, 0] * b[0]) * r
        b[0] = y0
        return
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= A[j, k] * A[j, k]
        if not s > 0.0:  # not positive definite (or NaN): poison the result, the caller checks
            for i in range(n):
                b[i] = np.nan
            return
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


@njit(cache=True, error_model="numpy", **BORROWED)
def lu_factor(A, piv, n):
    """In-place LU factorization with partial pivoting (row swaps in ``piv``).

    A singular matrix fills ``A`` with NaN, so every solve with it yields NaN: kernels stay
    exception-free (parallel batches) and the closed loop reports the sample where it happened.
    """
    for k in range(n):
        m = k
        big = abs(A[k, k])
        for i in range(k + 1, n):
            if abs(A[i, k]) > big:
                big = abs(A[i, k])
                m = i
        if not big > 1e-300:  # singular (e.g. a closed chain at a singular configuration): poison
            for i in range(n):
                for j in range(n):
                    A[i, j] = np.nan
            return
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


@njit(cache=True, error_model="numpy", **BORROWED)
def lu_solve(A, piv, B, n, c0, c1):
    """Solve ``A X = B[:, c0:c1]`` in place from the factors of :func:`lu_factor` (no slicing views)."""
    for k in range(n):
        pk = min(int(piv[k]), n - 1)  # partial pivoting swaps row k with a row k <= pk < n; saying so
        if pk > k:  # lets a C compiler see that the row exists (the export, pendulab.export)
            for j in range(c0, c1):
                t = B[k, j]
                B[k, j] = B[pk, j]
                B[pk, j] = t
    for j in range(c0, c1):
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
