"""State-feedback design on a linear model: continuous and discrete LQR, pole placement.

Every design returns a :class:`StateFeedback` ``u = u_eq − K (x − x_eq)`` that
``pendulab.sim.simulate`` takes as it is. Computations are python-control's
(``lqr``, ``dlqr``, ``place``); this module validates the request and records it.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from pendulab.analysis.lti import controllability
from pendulab.errors import DesignError


@dataclass(frozen=True)
class StateFeedback:
    """Gain ``K`` (inputs × states) about ``(x_eq, u_eq)``; ``dt`` set for discrete designs."""

    K: np.ndarray
    x_eq: np.ndarray
    u_eq: np.ndarray
    closed_loop_eigenvalues: np.ndarray
    method: str
    dt: float | None = None
    Q: np.ndarray | None = None
    R: np.ndarray | None = None
    S: np.ndarray | None = None  # Riccati solution

    def control(self, x) -> np.ndarray:
        return self.u_eq - self.K @ (np.asarray(x, float) - self.x_eq)

    def as_dict(self) -> dict:
        return dict(self._summary)

    @cached_property
    def _summary(self) -> dict:
        d = {"method": self.method, "K": self.K.tolist(),
             "closed_loop_eigenvalues": eig_pairs(self.closed_loop_eigenvalues)}
        if self.dt is not None:
            d["dt"] = self.dt
        return d


def eig_pairs(ev) -> list[list[float]]:
    """Eigenvalues as ``[re, im]`` pairs (JSON has no complex numbers), sorted by real part."""
    ev = np.asarray(ev, dtype=complex)
    ev = ev[np.lexsort((ev.imag, ev.real))]
    return [[float(e.real), float(e.imag)] for e in ev]


def check_weights(Q, R, n: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    """Q must be n×n symmetric positive semidefinite; R m×m symmetric positive definite."""
    Q, R = np.atleast_2d(np.asarray(Q, float)), np.atleast_2d(np.asarray(R, float))
    for name, W, size, strict in (("Q", Q, n, False), ("R", R, m, True)):
        if W.shape != (size, size):
            raise DesignError(f"{name} has shape {W.shape}: must be {size}×{size} for this model")
        if not np.all(np.isfinite(W)):
            raise DesignError(f"{name} = {W.tolist()}: every entry must be a finite number")
        if not np.allclose(W, W.T, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(W).max())):
            raise DesignError(f"{name} = {W.tolist()}: must be symmetric")
        ev = np.linalg.eigvalsh(W)
        tol = 1e-12 * max(1.0, np.abs(ev).max())
        if strict and not ev.min() > tol:
            raise DesignError(f"{name} has eigenvalues {ev.tolist()}: must be positive definite")
        if not strict and ev.min() < -tol:
            raise DesignError(f"{name} has eigenvalues {ev.tolist()}: must be positive semidefinite")
    return Q, R


def _check_controllable(A, B, what: str) -> None:
    test = controllability(A, B)
    if not test.full:
        raise DesignError(
            f"(A, B) is not controllable: controllability rank {test.rank} < {A.shape[0]} states; {what} needs a controllable pair"
        )


def _riccati(solve, what: str, A, B, Q, R):
    """``solve(A, B, Q, R)`` (python-control), its numerical failure as a DesignError."""
    try:
        return solve(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError, ArithmeticError) as e:
        scale = np.abs(np.concatenate([np.diag(Q), np.diag(R)]))
        raise DesignError(f"{what}: the Riccati equation has no finite solution for Q = diag({np.diag(Q).tolist()}), "
                          f"R = diag({np.diag(R).tolist()}) ({e}); weights spanning "
                          f"{np.log10(scale.max() / max(scale[scale > 0].min(), 1e-300)):.0f} decades are "
                          "numerically extreme") from e


def lqr(lin, Q, R) -> StateFeedback:
    """Continuous LQR: minimizes ∫ δxᵀQδx + δuᵀRδu dt on ``lin`` (a LinearModel)."""
    import control  # deferred: python-control takes about 1 s to import

    Q, R = check_weights(Q, R, lin.nx, lin.nu)
    _check_controllable(lin.A, lin.B, "LQR")
    K, S, E = _riccati(control.lqr, "LQR", lin.A, lin.B, Q, R)
    return StateFeedback(np.asarray(K), lin.x_eq, lin.u_eq, np.asarray(E), "lqr", None, Q, R, np.asarray(S))


def discretize(A, B, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretization ``(Φ, Γ)`` at period ``dt`` (s)."""
    from scipy.linalg import expm  # deferred: SciPy submodules load on use

    n, m = B.shape
    Mx = np.zeros((n + m, n + m))
    Mx[:n, :n], Mx[:n, n:] = A, B
    E = expm(Mx * dt)
    return E[:n, :n], E[:n, n:]


def dlqr(lin, Q, R, dt: float) -> StateFeedback:
    """Discrete LQR for the ZOH-sampled model at period ``dt``; eigenvalues are ``z``-plane."""
    import control  # deferred: python-control takes about 1 s to import

    if not (dt > 0 and np.isfinite(dt)):
        raise DesignError(f"dt = {dt!r}: sample period must be a finite number > 0 s")
    Q, R = check_weights(Q, R, lin.nx, lin.nu)
    Ad, Bd = discretize(lin.A, lin.B, dt)
    _check_controllable(Ad, Bd, "discrete LQR")
    K, S, E = _riccati(control.dlqr, "discrete LQR", Ad, Bd, Q, R)
    return StateFeedback(np.asarray(K), lin.x_eq, lin.u_eq, np.asarray(E), "dlqr", dt, Q, R, np.asarray(S))


def check_poles(poles, n: int, m: int, field: str) -> np.ndarray:
    """``n`` finite poles, complex ones in conjugate pairs, none repeated more than ``m`` times
    (the inputs, for placement: the multiplicity a pole can have)."""
    try:
        p = np.asarray(poles, dtype=complex).reshape(-1)
    except (TypeError, ValueError) as e:
        raise DesignError(f"{field} = {poles!r}: must be numbers") from e
    if p.size != n:
        raise DesignError(f"{field} = {p.tolist()}: need {n} poles for {n} states")
    if not np.all(np.isfinite(p)):
        raise DesignError(f"{field} = {p.tolist()}: every pole must be finite")
    if not np.allclose(np.sort_complex(p), np.sort_complex(p.conj())):
        raise DesignError(f"{field} = {p.tolist()}: complex poles must come in conjugate pairs")
    values, counts = np.unique(np.round(p, 12), return_counts=True)
    if counts.max() > m:
        raise DesignError(f"{field} = {p.tolist()}: {values[counts.argmax()]} is repeated {counts.max()} times; with "
                          f"{m} input{'s' if m > 1 else ''} a pole can be placed at most {m} time{'s' if m > 1 else ''}")
    return p


def place_gain(A, B, poles, field: str) -> np.ndarray:
    """python-control's ``place`` (Tits–Yang), its refusals as DesignError naming ``field``."""
    import control  # deferred: python-control takes about 1 s to import

    try:
        return np.asarray(control.place(A, B, poles))
    except (ValueError, np.linalg.LinAlgError) as e:
        raise DesignError(f"{field} = {np.asarray(poles).tolist()}: cannot be placed ({e})") from e


def place(lin, poles) -> StateFeedback:
    """Pole placement: eigenvalues of ``A − B K`` at ``poles`` (rad/s)."""
    poles = check_poles(poles, lin.nx, lin.B.shape[1], "poles")
    _check_controllable(lin.A, lin.B, "pole placement")
    K = place_gain(lin.A, lin.B, poles, "poles")
    return StateFeedback(K, lin.x_eq, lin.u_eq, np.linalg.eigvals(lin.A - lin.B @ K), "place")
