"""Controllability and observability with rank and conditioning (python-control underneath)."""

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


def _rank_test(Mat: np.ndarray, n: int) -> RankTest:
    """Rank from the SVD of the column-normalized matrix (the Kalman blocks grow like ‖A‖^k, and
    scaling columns changes no rank); the condition number is that of the matrix as it is."""
    norms = np.linalg.norm(Mat, axis=0)
    scaled = Mat[:, norms > 0] / norms[norms > 0]
    s_scaled = np.linalg.svd(scaled, compute_uv=False) if scaled.size else np.zeros(0)
    tol = max(Mat.shape) * np.finfo(float).eps * (s_scaled[0] if s_scaled.size else 0.0) * 1e3
    rank = int((s_scaled > tol).sum())
    s = np.linalg.svd(Mat, compute_uv=False)
    cond = float(s[0] / s[n - 1]) if rank >= n and s[n - 1] > 0 else float("inf")
    return RankTest(Mat, rank, rank == n, cond, s)


def controllability(A, B) -> RankTest:
    """``[B AB … A^(n−1) B]`` (thesis F eq. 2.49) and its rank test."""
    import control  # deferred: python-control takes about 1 s to import

    A = np.asarray(A, float)
    return _rank_test(np.asarray(control.ctrb(A, np.asarray(B, float))), A.shape[0])


def observability(A, C) -> RankTest:
    """``[C; CA; …; CA^(n−1)]`` (thesis F eq. 2.55) and its rank test."""
    import control  # deferred: python-control takes about 1 s to import

    A = np.asarray(A, float)
    return _rank_test(np.asarray(control.obsv(A, np.asarray(C, float))), A.shape[0])
