"""Luenberger observer on a linear model, designed by placement on the dual pair.

Continuous design (thesis F §4.1): ``L = place(Aᵀ, Cᵀ, poles)ᵀ`` so that ``A − L C``
has the requested eigenvalues; the observer ``x̂̇ = A x̂ + B δu + L (δy − C x̂)`` runs
in the sampled loop as its exact zero-order-hold discretization (inputs held over a
period). Discrete design: ``L_d = place(Φᵀ, Cᵀ, e^{poles·dt})ᵀ`` on the ZOH model
``(Φ, Γ)``, predictor form ``x̂⁺ = Φ x̂ + Γ δu + L_d (δy − C x̂)``. Estimates are
deviations from ``x_eq``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pendulab.analysis.lti import observability
from pendulab.control.statefeedback import check_poles, discretize, eig_pairs, place_gain
from pendulab.errors import DesignError
from pendulab.plants import LinearModel


@dataclass(frozen=True)
class LuenbergerObserver:
    """Observer gain ``L`` for ``(A, B, C)`` about ``(x_eq, u_eq)``; ``dt`` set for discrete designs."""

    L: np.ndarray
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    x_eq: np.ndarray
    u_eq: np.ndarray
    poles: np.ndarray
    dt: float | None = None
    predict: bool = False  # run as a predictor across the loop's measurement delay (sim.blocks.luenberger_predictor)
    _sampled: dict = field(default_factory=dict, repr=False, compare=False)  # dt -> (A_o, B_u, B_y); "eig"

    def error_eigenvalues(self) -> np.ndarray:
        if self.dt is None:
            return np.linalg.eigvals(self.A - self.L @ self.C)
        Ad, _ = discretize(self.A, self.B, self.dt)
        return np.linalg.eigvals(Ad - self.L @ self.C)

    def sampled(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(A_o, B_u, B_y)`` of the predictor ``x̂⁺ = A_o x̂ + B_u δu + B_y δy`` at period ``dt`` (cached)."""
        if dt not in self._sampled:
            self._sampled[dt] = self._discretize(dt)
        return self._sampled[dt]

    def _discretize(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self.dt is not None:
            if abs(dt - self.dt) > 1e-12 * self.dt:
                raise DesignError(f"observer designed for dt = {self.dt} s used at dt = {dt} s")
            Ad, Bd = discretize(self.A, self.B, dt)
            return Ad - self.L @ self.C, Bd, self.L
        Ao, Bo = discretize(self.A - self.L @ self.C, np.hstack([self.B, self.L]), dt)
        return Ao, Bo[:, : self.B.shape[1]], Bo[:, self.B.shape[1]:]

    def as_dict(self) -> dict:
        if "eig" not in self._sampled:
            self._sampled["eig"] = eig_pairs(self.error_eigenvalues())
        d = {"L": self.L.tolist(), "error_eigenvalues": self._sampled["eig"]}
        if self.dt is not None:
            d["dt"] = self.dt
        if self.predict:
            d["predict"] = True
        return d


def luenberger(lin, poles, *, dt: float | None = None, C=None) -> LuenbergerObserver:
    """Observer gain by placement on the dual; ``dt`` given ⇒ discrete design with z = e^{s·dt}; ``lin`` a
    LinearModel or a control.StateSpace."""
    lin = LinearModel.of(lin)
    C = lin.C if C is None else np.atleast_2d(np.asarray(C, float))
    if dt is not None and not (np.isfinite(dt) and dt > 0):
        raise DesignError(f"dt = {dt!r}: the sample period must be a finite number > 0 s")
    poles = check_poles(poles, lin.nx, C.shape[0], "observer poles")
    A = lin.A
    if dt is not None:
        A, _ = discretize(lin.A, lin.B, dt)
        poles = np.exp(poles * dt)
    test = observability(A, C)
    if not test.full:
        raise DesignError(f"(A, C) is not observable: observability rank {test.rank} < {lin.nx}; no observer can place all poles")
    L = place_gain(A.T, C.T, poles, "observer poles").T
    return LuenbergerObserver(L, lin.A, lin.B, C, lin.x_eq, lin.u_eq, poles, dt)
