"""Region of attraction of a closed loop, estimated by sampling level sets of ``V = dᵀ P d``.

The estimate is the largest tested level ``ρ`` all of whose sampled starts converged, shrunk
by a margin. Whether a start converges is the caller's to decide (``converged``: a batch of
nonlinear closed-loop rollouts, e.g. :func:`pendulab.sim.batch.converges`), so this module
needs no simulator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pendulab.errors import ConfigError, DesignError


@dataclass
class RegionOfAttraction:
    """``{d : dᵀ P d ≤ rho}``: the largest level whose sampled starts all converged, shrunk by ``margin``."""

    P: np.ndarray
    rho: float
    levels: np.ndarray  # tested levels
    success: np.ndarray  # fraction of converged samples per level
    margin: float
    samples: int
    cyclic: np.ndarray | None = None

    def as_dict(self) -> dict:
        return {"rho": self.rho, "levels": self.levels.tolist(), "success": self.success.tolist(),
                "margin": self.margin, "samples_per_level": self.samples}


def ellipsoid_samples(P: np.ndarray, rho: float, n: int, rng, surface: bool = True, cyclic=None) -> np.ndarray:
    """``n`` deviations on (or uniformly inside) ``dᵀ P d = rho``, zero on the ``cyclic`` states."""
    keep = np.ones(P.shape[0], bool) if cyclic is None else np.asarray(cyclic) == 0
    L = np.linalg.cholesky(P[np.ix_(keep, keep)])
    z = rng.standard_normal((n, keep.sum()))
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    if not surface:
        z *= rng.uniform(0, 1, (n, 1)) ** (1.0 / keep.sum())
    d = np.zeros((n, P.shape[0]))
    d[:, keep] = np.linalg.solve(L.T, (np.sqrt(rho) * z).T).T
    return d


def estimate_roa(P, x_eq, converged, *, cyclic=None, samples: int = 64, seed: int = 0, levels=None,
                 margin: float = 0.8, progress=None) -> RegionOfAttraction:
    """Largest sampled-safe level of ``V = dᵀ P d`` about ``x_eq``, shrunk by ``margin``.

    For each of ``levels`` (default 31 from 1e-2 to 1e4, geometric), ``samples`` starts on the
    level set's surface (the ``cyclic`` states at their reference, as a supervisor hands over)
    are passed as one array ``X0`` (samples × states) to ``converged(X0)``, which returns a
    boolean per start; the estimate is ``margin`` times the largest level below which every
    sampled start converged.
    """
    P = np.asarray(P, float)
    if not 0 < margin <= 1:
        raise ConfigError(f"margin = {margin!r}: must lie in (0, 1]")
    keep = np.ones(P.shape[0], bool) if cyclic is None else np.asarray(cyclic) == 0
    if not (np.all(np.isfinite(P)) and np.linalg.eigvalsh(P[np.ix_(keep, keep)]).min() > 0):
        raise DesignError("the Riccati solution P is not positive definite on the non-cyclic states (a Q that "
                          "weights none of them?): its level sets do not bound a region of attraction; give Q > 0 "
                          "on those states, or the hand-over level swing_up.rho")
    levels = np.geomspace(1e-2, 1e4, 31) if levels is None else np.asarray(levels, float)
    rng = np.random.default_rng(seed)
    x_eq = np.asarray(x_eq, float)
    ok = []
    for i, rho in enumerate(levels):
        X0 = x_eq + ellipsoid_samples(P, rho, samples, rng, cyclic=cyclic)
        ok.append(float(np.mean(converged(X0))))
        if progress:
            progress(i + 1, len(levels))
    ok = np.array(ok)
    good = np.flatnonzero(np.cumprod(ok == 1.0))
    if good.size == 0:
        raise DesignError(f"no tested level of dᵀPd (from {levels[0]:.3g}) had all {samples} sampled starts converge")
    return RegionOfAttraction(P, float(margin * levels[good[-1]]), levels, ok, margin, samples,
                              None if cyclic is None else np.asarray(cyclic, float))
