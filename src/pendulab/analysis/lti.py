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
    s = np.linalg.svd(Mat, compute_uv=False)
    tol = max(Mat.shape) * np.finfo(float).eps * (s[0] if s.size else 0.0)
    rank = int((s > tol).sum())
    cond = float(s[0] / s[n - 1]) if rank >= n else float("inf")
    return RankTest(Mat, rank, rank == n, cond, s)


def controllability(A, B) -> RankTest:
    """``[B AB … A^(n−1) B]`` (thesis F eq. 2.49) and its rank test."""
    import control

    A = np.asarray(A, float)
    return _rank_test(np.asarray(control.ctrb(A, np.asarray(B, float))), A.shape[0])


def observability(A, C) -> RankTest:
    """``[C; CA; …; CA^(n−1)]`` (thesis F eq. 2.55) and its rank test."""
    import control

    A = np.asarray(A, float)
    return _rank_test(np.asarray(control.obsv(A, np.asarray(C, float))), A.shape[0])
