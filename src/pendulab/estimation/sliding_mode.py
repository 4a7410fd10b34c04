"""Design pieces of the discontinuous (sliding-mode) observer of thesis B (Rosas et al. 2007; B §3.1–3.3).

Observer: a copy of the model driven by the measured positions, corrected by
``[C1 e1; C2 e1 + C3 sign(e1)]`` with ``e1 = η − η̂`` and C1, C2, C3 positive diagonal. Per
channel the error obeys ``ë1 = −c2 e1 − c1 ė1 − c3 sign(e1) + ξ`` (B eq. 47), so

- ``c1, c2`` place the linear error poles: ``s² + c1 s + c2`` with a double pole at λ gives
  ``c1 = −2λ``, ``c2 = λ²`` (λ = −5 ⇒ C1 = 10 I, C2 = 25 I; λ = −50 ⇒ 100 I, 2500 I);
- Theorem 1 (B eq. 42) bounds ``c3`` from below for a disturbance bound ``|ξ| ≤ μ``;
- the equivalent control, averaged by a second-order Butterworth low-pass (B eqs. 51–53;
  :class:`pendulab.estimation.filters.Butterworth`), estimates the uncertainty:
  ``γ̂ = −M̂(η) · LPF[C3 sign(e1)]`` (B eq. 50).
"""

from __future__ import annotations

import warnings

import numpy as np

from pendulab.errors import DesignError


def gains_from_pole(pole: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``C1 = −2λ I``, ``C2 = λ² I`` for a double error pole at ``pole`` = λ < 0 (rad/s)."""
    if not pole < 0:
        raise DesignError(f"pole = {pole!r}: the error pole must be negative (rad/s)")
    return -2.0 * pole * np.eye(n), pole**2 * np.eye(n)


def check_gain(name: str, C) -> np.ndarray:
    """A gain must be a positive diagonal matrix (or a vector of its diagonal)."""
    C = np.asarray(C, dtype=float)
    if C.ndim == 1:
        C = np.diag(C)
    if C.ndim != 2 or C.shape[0] != C.shape[1]:
        raise DesignError(f"{name} has shape {C.shape}: must be a square diagonal matrix")
    off = C - np.diag(np.diag(C))
    if np.any(off != 0):
        raise DesignError(f"{name} = {C.tolist()}: must be diagonal (one gain per channel)")
    if not np.all(np.diag(C) > 0):
        raise DesignError(f"{name} diagonal = {np.diag(C).tolist()}: every gain must be > 0")
    return C


def theorem1_bound(a: float, b: float, mu: float, theta: float = 0.5) -> float:
    """Lower bound on ``c`` of B eq. 42: ``2 λmax(P) √(λmax(P) a μ / (λmin(P) θ))``.

    ``P`` solves ``AᵀP + PA = −I`` for ``A = [[0, 1], [−a, −b]]`` (B eqs. 40–41); ``a = c2``,
    ``b = c1`` for an observer channel, ``μ`` bounds the disturbance, ``0 < θ < 1``.
    """
    from scipy.linalg import solve_continuous_lyapunov  # deferred: SciPy submodules load on use

    if not (a > 0 and b > 0):
        raise DesignError(f"a = {a!r}, b = {b!r}: both must be > 0 (a Hurwitz error polynomial)")
    if not mu >= 0:
        raise DesignError(f"mu = {mu!r}: the disturbance bound must be >= 0")
    if not 0 < theta < 1:
        raise DesignError(f"theta = {theta!r}: must lie in (0, 1)")
    A = np.array([[0.0, 1.0], [-a, -b]])
    P = solve_continuous_lyapunov(A.T, -np.eye(2))
    ev = np.linalg.eigvalsh(P)
    return float(2.0 * ev[-1] * np.sqrt(ev[-1] * a * mu / (ev[0] * theta)))


def check_c3(C1, C2, C3, mu, theta: float = 0.5) -> np.ndarray:
    """Per-channel Theorem 1 bounds; warns for every channel whose ``c3`` is below its bound."""
    C1, C2, C3 = (check_gain(n, C) for n, C in (("C1", C1), ("C2", C2), ("C3", C3)))
    mu = np.broadcast_to(np.asarray(mu, float), (C1.shape[0],))
    bounds = np.array([theorem1_bound(C2[i, i], C1[i, i], mu[i], theta) for i in range(C1.shape[0])])
    low = np.flatnonzero(np.diag(C3) <= bounds)
    if low.size:
        warnings.warn(f"C3 channels {low.tolist()} are below their Theorem 1 bounds "
                      f"{np.round(bounds[low], 4).tolist()} (c3 = {np.diag(C3)[low].tolist()}, mu = {mu[low].tolist()}, "
                      f"theta = {theta}): convergence is not guaranteed", stacklevel=2)
    return bounds
