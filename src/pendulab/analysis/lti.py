"""Controllability and observability with rank and conditioning.

The Kalman matrices are built by python-control's recurrence (``ctrb``, ``obsv``; equal bit for bit,
tested) without importing it: its seconds of start-up are most of a command that needs one test."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RankTest:
    """A Kalman rank test: the matrix, its numerical rank and its 2-norm condition number."""

    matrix: np.ndarray
    rank: int
    full: bool
    condition: float
    singular_values: np.ndarray


def _rank_test(A: np.ndarray, B: np.ndarray, Mat: np.ndarray) -> RankTest:
    """Rank of ``Mat = [B AB … A^(n−1) B]`` from the SVD of its column-normalized form (the Kalman blocks
    grow like ‖A‖^k, and scaling columns changes no rank). A column at the rounding level of its block,
    ``‖A^k B‖ ≤ 1e3 n ε ‖A‖^k ‖B‖``, is zero: normalized, rounding noise would look like a direction
    (the pendubot with its first link horizontal is uncontrollable, but its ``A B`` is 1e-15, not 0).
    The condition number is that of the matrix as it is."""
    n, m = B.shape
    norms = np.linalg.norm(Mat, axis=0)
    block = np.arange(Mat.shape[1]) // max(m, 1)
    noise = 1e3 * n * np.finfo(float).eps * np.linalg.norm(A, 2) ** block * np.linalg.norm(B, 2)
    keep = norms > noise
    scaled = Mat[:, keep] / norms[keep]
    s_scaled = np.linalg.svd(scaled, compute_uv=False) if scaled.size else np.zeros(0)
    tol = max(Mat.shape) * np.finfo(float).eps * (s_scaled[0] if s_scaled.size else 0.0) * 1e3
    rank = int((s_scaled > tol).sum())
    s = np.linalg.svd(Mat, compute_uv=False)
    cond = float(s[0] / s[n - 1]) if rank >= n and s[n - 1] > 0 else float("inf")
    return RankTest(Mat, rank, rank == n, cond, s)


def kalman_matrix(A, B) -> np.ndarray:
    """``[B AB … A^(n−1) B]``, each block ``A`` times the one before."""
    n, m = B.shape
    Mat = np.zeros((n, n * m))
    Mat[:, :m] = B
    for k in range(1, n):
        Mat[:, k * m:(k + 1) * m] = np.dot(A, Mat[:, (k - 1) * m:k * m])
    return Mat


def weakest_mode(A, B) -> tuple[complex, np.ndarray, float]:
    """The eigenvalue of ``A`` the input reaches least (the PBH test), its left eigenvector's magnitude
    per state (largest 1), and how strongly it is reached: the smallest singular value of
    ``[A − λI, B]`` over ``‖[A, B]‖`` (0 for a mode the input cannot reach)."""
    A, B = np.asarray(A, float), np.asarray(B, float)
    ev, W = np.linalg.eig(A.T)
    scale = np.linalg.norm(np.hstack([A, B]), 2) or 1.0
    pbh = [np.linalg.svd(np.hstack([A - lam * np.eye(A.shape[0]), B]), compute_uv=False)[-1] / scale for lam in ev]
    i = int(np.argmin(pbh))
    w = np.abs(W[:, i])
    return complex(ev[i]), w / (w.max() or 1.0), float(pbh[i])


def controllability(A, B) -> RankTest:
    """``[B AB … A^(n−1) B]`` (thesis F eq. 2.49) and its rank test."""
    A, B = np.asarray(A, float), np.asarray(B, float)
    return _rank_test(A, B, kalman_matrix(A, B))


def observability(A, C) -> RankTest:
    """``[C; CA; …; CA^(n−1)]`` (thesis F eq. 2.55) and its rank test."""
    A, C = np.asarray(A, float), np.asarray(C, float)
    n, p = A.shape[0], C.shape[0]
    Mat = np.zeros((n * p, n))
    Mat[:p] = C
    for k in range(1, n):
        Mat[k * p:(k + 1) * p] = np.dot(Mat[(k - 1) * p:k * p], A)
    test = _rank_test(A.T, C.T, Mat.T)  # the dual pair: the rows of [C; CA; …] are the columns of its Kalman matrix
    return RankTest(Mat, test.rank, test.full, test.condition, test.singular_values)
