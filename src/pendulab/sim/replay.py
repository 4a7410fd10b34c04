"""The loop's observer run offline, over a recorded run: the same compiled code as inside the loop.

:func:`observe` feeds a model-copy observer (sliding-mode or nonlinear Luenberger,
:mod:`pendulab.estimation.model_observer`) the recorded measurements and inputs of a run, as
the loop would have fed it at each sample, and returns its estimates, its causal uncertainty
estimate γ̂ and the injection force of every period (for zero-phase filtering, which
offline identification uses instead of the causal γ̂).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pendulab.errors import ConfigError
from pendulab.estimation.filters import Butterworth
from pendulab.estimation.model_observer import ModelObserver
from pendulab.io.records import check_record
from pendulab.sim import assemble
from pendulab.sim.blocks.base import Context, LoopParams
from pendulab.sim.blocks.model_copy import ModelCopy
from pendulab.sim.integrators import RK4


@dataclass
class ObserverRecord:
    """An offline observer run: estimates, uncertainty estimate and the injection force."""

    t: np.ndarray
    xhat: np.ndarray
    gamma_hat: np.ndarray  # causal: the low-pass as run in the loop
    injection: np.ndarray  # −M̂(η̂) · mean of C3 sign(e1) over each period (N·m)
    wc: float

    def gamma_zero_phase(self) -> np.ndarray:
        """The injection low-passed forward and backward: ``γ̂`` without the filter's delay."""
        return Butterworth(self.wc).filter(self.t, self.injection, zero_phase=True)


def observe(observer: ModelObserver, t, y, u, xhat0=None) -> ObserverRecord:
    """Run ``observer`` over recorded outputs ``y`` and inputs ``u`` sampled at ``t`` (uniform),
    ``observer.substeps`` RK4 steps per period with the sample held."""
    if not isinstance(observer, ModelObserver):
        raise ConfigError(f"observer = {type(observer).__name__}: offline runs take a model-copy observer")
    t, y, u = check_record(t, y, u, names=("y", "u"))
    y, u = (np.ascontiguousarray(np.reshape(a, (t.size, -1)), float) for a in (y, u))
    plant = observer.plant
    ny, nx = observer.C.shape
    if y.shape[1] != ny:
        raise ConfigError(f"y has {y.shape[1]} columns: the observer measures {ny} outputs")
    if u.shape[1] != plant.nu:
        raise ConfigError(f"u has {u.shape[1]} columns: {plant.name} has {plant.nu} inputs")
    dt = float(t[1] - t[0])
    if not np.allclose(np.diff(t), dt, rtol=1e-6, atol=1e-12):
        raise ConfigError("t: the observer needs uniformly sampled records")
    if observer.model_at == "plant" or observer.continuous:
        raise ConfigError(f"observer model_at = {observer.model_at!r}, continuous = {observer.continuous}: "
                          "a recorded run has only its samples (use model_at 'estimate' or 'measured')")
    x0 = np.linalg.pinv(observer.C) @ y[0] if xhat0 is None else np.asarray(xhat0, float)
    if x0.shape != (nx,):
        raise ConfigError(f"xhat0 has {x0.size} values: the observer has {nx} states")
    nq = plant.compiled.nq
    ctx = Context(plant, dt, t, nx, plant.nu, nq, np.zeros(nx), np.zeros(plant.nu), ny=ny, C=observer.C, observer=observer,
                  notes={"xhat0": x0})
    block = ModelCopy.build(observer, ctx)
    cfg = assemble.Configuration(plant.code, (block,), RK4, nx, False, ny, observe_only=True)
    L = LoopParams(np.zeros(nx), np.zeros(plant.nu), np.zeros((1, plant.nu)), np.ascontiguousarray(observer.C, float),
                   np.zeros(ny), True, np.zeros(nx))
    n1 = t.size
    XH, GH, VR = np.empty((n1, nx)), np.empty((n1, ny)), np.empty((n1, ny))
    assemble.load(cfg).observe(y, u, dt, int(observer.substeps), L, block.params, block.state, block.continuous,
                               XH, GH, VR)
    return ObserverRecord(t, XH, GH, VR, observer.wc)
