"""Least-squares friction identification from (q̇, γ̂) records (thesis B eqs. 57–64).

- Coulomb + viscous: ``γ = fc sign(q̇) + fv q̇``, regressor ``Φ = [sign q̇, q̇]``.
- Dahl, trapezoidal discretization of ``γ̇ = σ0 q̇ − (σ0/fc) |q̇| γ``:
  ``γ_{k+1} − γ_k = T/2 [q̇_{k+1} + q̇_k, −(|q̇_{k+1}| γ_{k+1} + |q̇_k| γ_k)] · [σ0, σ0/fc]``.

Fits report standard errors, NRMSE and R²; ``bounded=True`` keeps the parameters
non-negative (``scipy.optimize.lsq_linear``: the thesis's unconstrained Dahl fit came out
negative). A singular or ill-conditioned ΦᵀΦ raises: the record lacks excitation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pendulab.errors import ConfigError
from pendulab.identification.records import check_record

MAX_CONDITION = 1e10


@dataclass(frozen=True)
class FrictionFit:
    """Parameters by name with standard errors and fit quality."""

    model: str
    parameters: dict[str, float]
    stderr: dict[str, float]
    nrmse: float
    r_squared: float
    condition: float
    bounded: bool

    def as_dict(self) -> dict:
        return {"model": self.model, "parameters": self.parameters, "stderr": self.stderr, "nrmse": self.nrmse,
                "r_squared": self.r_squared, "condition": self.condition, "bounded": self.bounded}


def _solve(Phi, y, names, bounded: bool):
    from scipy.optimize import lsq_linear

    G = Phi.T @ Phi
    cond = float(np.linalg.cond(G))
    if not np.isfinite(cond) or cond > MAX_CONDITION:
        raise ConfigError(f"regressor matrix Phi^T Phi has condition {cond:.3g} (> {MAX_CONDITION:.0e}): the record "
                          f"lacks excitation for {', '.join(names)}; move the joint in both directions over a range of speeds")
    theta = lsq_linear(Phi, y, bounds=(0, np.inf)).x if bounded else np.linalg.lstsq(Phi, y, rcond=None)[0]
    r = y - Phi @ theta
    dof = max(len(y) - len(theta), 1)
    cov = (r @ r / dof) * np.linalg.inv(G)
    nrmse = float(np.sqrt(np.mean(r**2)) / (np.ptp(y) if np.ptp(y) > 0 else 1.0))
    r2 = float(1 - (r @ r) / (((y - y.mean()) ** 2).sum() or 1.0))
    return theta, np.sqrt(np.diag(cov)), nrmse, r2, cond


def fit_coulomb_viscous(t, qd, gamma, bounded: bool = False) -> FrictionFit:
    """``γ = fc sign(q̇) + fv q̇`` by least squares."""
    t, qd, gamma = check_record(t, qd, gamma, names=("qd", "gamma"))
    Phi = np.column_stack([np.sign(qd), qd])
    th, se, nrmse, r2, cond = _solve(Phi, gamma, ("fc", "fv"), bounded)
    return FrictionFit("coulomb-viscous", {"fc": th[0], "fv": th[1]}, {"fc": se[0], "fv": se[1]}, nrmse, r2, cond, bounded)


def fit_dahl(t, qd, gamma, bounded: bool = False) -> FrictionFit:
    """Dahl ``σ0`` and ``fc`` from the trapezoidal regression of B eqs. 60–64 (θ = [σ0, σ0/fc])."""
    t, qd, gamma = check_record(t, qd, gamma, names=("qd", "gamma"))
    T = np.diff(t)
    Phi = np.column_stack([T / 2 * (qd[1:] + qd[:-1]), -T / 2 * (np.abs(qd[1:]) * gamma[1:] + np.abs(qd[:-1]) * gamma[:-1])])
    y = np.diff(gamma)
    th, se, nrmse, r2, cond = _solve(Phi, y, ("sigma0", "sigma0/fc"), bounded)
    sigma0, ratio = th
    fc = sigma0 / ratio if ratio != 0 else np.inf
    # standard error of fc = σ0/ratio by first-order propagation
    fc_se = abs(fc) * np.sqrt((se[0] / sigma0) ** 2 + (se[1] / ratio) ** 2) if sigma0 and ratio else np.inf
    return FrictionFit("dahl", {"sigma0": sigma0, "fc": fc}, {"sigma0": se[0], "fc": fc_se}, nrmse, r2, cond, bounded)
