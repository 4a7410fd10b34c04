"""Model-copy observers on the nonlinear model: sliding-mode (thesis B) and nonlinear Luenberger.

Both integrate a copy of the plant's compiled model, with parameters of their own (the
nominal set), corrected by the output error ``e = y − C x̂``:

    x̂̇ = f(x̂, u) + L e + S sign(e)

- sliding-mode (B eq. 44, Rosas et al. 2007): ``y = η`` (positions), ``L = [C1; C2]``,
  ``S = [0; C3]``; the equivalent injection gives the uncertainty estimate (B eq. 50)
  ``γ̂ = LPF[−M̂(η̂) C3 sign(e1)]`` for the convention ``M̂ η̈ = τ − Ĉ η̇ − Ĝ − γ`` (γ a force
  that, like friction, opposes), with a second-order Butterworth low-pass at ``ωc``. The
  thesis filters ``C3 sign(e1)`` and multiplies by ``M̂`` afterwards (``uncertainty_order =
  "filter-then-multiply"``); over the large motions of its observer experiment (M̂ changes by
  a factor of several within the filter's delay) that order is wrong by up to 10× the
  signal, so pendulab filters the force by default ("multiply-then-filter",
  docs/observers.md).
  The filter runs at the sample rate on the period mean of the injection (its exact ZOH
  input), so the offline zero-phase variant filters the very same samples;
- nonlinear Luenberger: ``S = 0``, ``L`` placed on the linearization.

In the loop the observer runs continuously between samples with the last measurement and
input held (``substeps`` RK4 steps per period), so x̂ at a sample uses the outputs up to
the one before, like the linear predictor. Offline, :func:`observe` runs the same compiled
code over a recorded run.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pendulab.errors import DesignError
from pendulab.estimation.filters import Butterworth
from pendulab.estimation.luenberger import luenberger
from pendulab.estimation.sliding_mode import check_c3, check_gain

MODEL_AT = ("estimate", "measured", "plant")  # order: the kernel's MODEL_AT_* codes
UNCERTAINTY_ORDERS = ("multiply-then-filter", "filter-then-multiply")  # order: the kernel's code (0: the force)


@dataclass(frozen=True)
class ModelObserver:
    """Gains of a model-copy observer and the model it copies (``plant``: a nonlinear Plant).

    ``model_at``: where the copied model is evaluated — ``"estimate"`` (x̂), ``"measured"``
    (measured positions with estimated rates, B eq. 91) or ``"plant"`` (the simulated plant's
    own state, B eq. 44 as printed: ``f(η, η̇)``; a simulation-only oracle that reproduces the
    thesis's error dynamics exactly). ``continuous``: the observer sees ``y(t)`` continuously
    (an analog observer, as in the thesis's simulations) instead of the held samples.
    ``uncertainty_order``: low-pass the force ``−M̂ c3 sign(e)`` ("multiply-then-filter") or
    the injection ``c3 sign(e)``, multiplied by ``−M̂`` afterwards ("filter-then-multiply",
    B eq. 50 as printed).
    """

    kind: str  # "sliding-mode" | "luenberger"
    plant: object
    C: np.ndarray
    L: np.ndarray
    S: np.ndarray
    c3: np.ndarray  # per output channel: the gain of sign(e) fed to the uncertainty filter
    wc: float  # filter cut-off, rad/s (0: no uncertainty estimate)
    substeps: int = 10  # RK4 steps per sample when run offline (in the loop: the plant's)
    model_at: str = "estimate"
    continuous: bool = False
    window: int = 1  # digital: between samples, extend the secant over this many periods (0: hold)
    uncertainty_order: str = "multiply-then-filter"
    x_eq: np.ndarray | None = None
    u_eq: np.ndarray | None = None
    info: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.model_at not in MODEL_AT:
            raise DesignError(f"model_at = {self.model_at!r}: must be one of {list(MODEL_AT)}")
        if self.uncertainty_order not in UNCERTAINTY_ORDERS:
            raise DesignError(f"uncertainty_order = {self.uncertainty_order!r}: must be one of "
                              f"{list(UNCERTAINTY_ORDERS)}")

    @property
    def model_code(self) -> int:
        return MODEL_AT.index(self.model_at)

    @property
    def p(self) -> np.ndarray:
        return np.asarray(self.plant.p, float)

    @property
    def n_states(self) -> int:
        """Observer state size: x̂ and the integral of the injection (one per channel)."""
        return self.plant.nx + self.C.shape[0]

    def filter_sections(self, dt: float) -> np.ndarray:
        """Second-order sections of the uncertainty low-pass at period ``dt`` (none when ``wc`` = 0);
        refuses a cut-off at or above the Nyquist rate."""
        return Butterworth(self.wc).sos(dt) if self.wc > 0 else np.zeros((0, 6))

    def as_dict(self) -> dict:
        return {"type": self.kind, "L": self.L.tolist(), "S": self.S.tolist(), "wc": self.wc,
                "model_at": self.model_at, "continuous": self.continuous, "window": self.window,
                "uncertainty_order": self.uncertainty_order, "model": self.plant.describe(), **self.info}


def without_friction(plant):
    """``plant`` with its parameter set's friction (``fv*``, ``fc*``) set to zero: the model an
    observer copies when its uncertainty estimate is to be the friction itself (B §4.3)."""
    return plant.model.plant(plant.params.with_values(**{k: 0.0 for k in plant.params.values if k[:2] in ("fv", "fc")}))


def _mechanical(plant, what: str):
    if not hasattr(plant, "compiled"):
        raise DesignError(f"{what} copies a nonlinear model: {plant.name} is a linear model")
    nq = len(plant.output_names)
    if plant.nx != 2 * nq:
        raise DesignError(f"{what} needs the state [positions, rates]: {plant.name} has {plant.nx} states "
                          f"for {nq} positions (actuator states are not observed by it)")
    return nq


def sliding_mode_observer(plant, C1, C2, C3, *, wc: float = 0.0, mu=None, theta: float = 0.5,
                          substeps: int = 10, model_at: str = "estimate", continuous: bool = False,
                          window: int = 1, uncertainty_order: str = "multiply-then-filter") -> ModelObserver:
    """Discontinuous observer of B eq. 44 on ``plant``'s model, measuring every position.

    ``C1, C2, C3`` positive diagonal (matrices or diagonals); ``wc`` the Butterworth cut-off
    of the uncertainty estimate (rad/s, 0 for none); ``mu`` a disturbance bound per channel
    to check ``C3`` against Theorem 1 (warns below the bound; ``info`` keeps the bounds);
    ``uncertainty_order`` which of the estimate's two factors is filtered (:class:`ModelObserver`).
    """
    nq = _mechanical(plant, "the sliding-mode observer")
    C1, C2, C3 = (check_gain(n, G) for n, G in (("C1", C1), ("C2", C2), ("C3", C3)))
    for name, G in (("C1", C1), ("C2", C2), ("C3", C3)):
        if G.shape != (nq, nq):
            raise DesignError(f"{name} is {G.shape[0]}x{G.shape[1]}: {plant.name} measures {nq} positions "
                              f"{list(plant.output_names)}")
    if not wc >= 0:
        raise DesignError(f"wc = {wc!r}: the cut-off must be >= 0 rad/s (0: no uncertainty estimate)")
    if int(substeps) < 1:
        raise DesignError(f"substeps = {substeps!r}: must be an integer >= 1")
    info = {"C1": np.diag(C1).tolist(), "C2": np.diag(C2).tolist(), "C3": np.diag(C3).tolist(),
            "error_poles": [np.roots([1.0, C1[i, i], C2[i, i]]).tolist() for i in range(nq)]}
    if mu is not None:
        info["theorem1_bounds"] = check_c3(C1, C2, C3, mu, theta).tolist()
    Z = np.zeros((nq, nq))
    return ModelObserver("sliding-mode", plant, np.hstack([np.eye(nq), Z]), np.vstack([C1, C2]), np.vstack([Z, C3]),
                         np.diag(C3).copy(), float(wc), int(substeps), model_at, bool(continuous), int(window),
                         uncertainty_order, info=info)


def nonlinear_luenberger(plant, lin, poles, *, C=None, substeps: int = 4, continuous: bool = False) -> ModelObserver:
    """Model copy corrected by ``L e``, ``L`` placed on the linearization ``lin`` (continuous poles)."""
    if not hasattr(plant, "compiled"):
        raise DesignError(f"a nonlinear Luenberger observer copies a nonlinear model: {plant.name} is linear")
    lo = luenberger(lin, poles, C=C)
    ny = lo.C.shape[0]
    return ModelObserver("luenberger", plant, lo.C, lo.L, np.zeros_like(lo.L), np.zeros(ny), 0.0, int(substeps),
                         "estimate", bool(continuous), info={"poles": [complex(p).real if complex(p).imag == 0 else str(p) for p in lo.poles]})
