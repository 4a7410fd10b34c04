"""Partial feedback linearization with uncertainty compensation (Spong 1994; thesis B §5.3).

For ``M̂(η) η̈ + h(η, η̇) = B u`` with actuated joints ``a`` and unactuated ``u``, the
compiled law (``pfl_input`` of the generated module) computes the inputs that make
``η̈_a = ϑ`` exactly, compensating Coriolis, gravity, friction and an uncertainty
estimate γ̂ with the *nominal* model (B eqs. 77–85). The outer loop

    ϑ = Λ δx + Λ3 v,   v = −K δx,

uses ``Λ = [A21; A22]`` and ``Λ3 = B2`` on the actuated rows of the design
linearization, so the closed loop linearizes to exactly ``A − B K`` (B eq. 98): the
LQR gain designed on the linear model carries over unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pendulab.control.statefeedback import StateFeedback, eig_pairs
from pendulab.errors import DesignError


@dataclass(frozen=True)
class PartialFeedbackLinearization:
    """PFL inner loop + linear outer loop ``v = −K δx`` about ``(x_eq, u_eq)``; model params ``p``."""

    K: np.ndarray
    Lam: np.ndarray
    Lam3: np.ndarray
    actuated: np.ndarray
    p: np.ndarray
    x_eq: np.ndarray
    u_eq: np.ndarray
    closed_loop_eigenvalues: np.ndarray
    gamma: np.ndarray | None = None  # uncertainty estimate γ̂ on the joints (N·m); None: zero
    method: str = "pfl"
    dt: float | None = None
    law: int = 1

    def as_dict(self) -> dict:
        return {"method": self.method, "K": self.K.tolist(), "Lambda": self.Lam.tolist(),
                "Lambda3": self.Lam3.tolist(), "actuated": self.actuated.tolist(),
                "closed_loop_eigenvalues": eig_pairs(self.closed_loop_eigenvalues)}


def pfl(plant, lin, feedback: StateFeedback, gamma=None) -> PartialFeedbackLinearization:
    """PFL controller for ``plant`` (its parameters are the controller's model) using ``feedback``'s gain.

    ``gamma`` is a constant uncertainty estimate compensated on every joint (thesis B §5.4);
    an observer that estimates it online feeds the same input.
    """
    nq = len(plant.output_names)
    if not hasattr(plant, "compiled") or plant.nx != 2 * nq:
        raise DesignError(f"{plant.name}: partial feedback linearization needs a mechanical model with state [q, dq]")
    Bq = plant.compiled.input_matrix(lin.x_eq, plant.p)
    actuated = np.flatnonzero(np.abs(Bq).sum(axis=1) > 0)
    if actuated.size != plant.nu:
        raise DesignError(f"{plant.name}: {plant.nu} inputs drive {actuated.size} joints; PFL needs one input per actuated joint")
    if not np.allclose(feedback.x_eq, lin.x_eq):
        raise DesignError("the feedback gain was designed about a different operating point than the linearization")
    rows = nq + actuated
    return PartialFeedbackLinearization(
        K=np.asarray(feedback.K, float), Lam=lin.A[rows, :].copy(), Lam3=lin.B[rows, :].copy(),
        actuated=actuated.astype(np.int64), p=np.asarray(plant.p, float), x_eq=lin.x_eq, u_eq=lin.u_eq,
        closed_loop_eigenvalues=feedback.closed_loop_eigenvalues, dt=feedback.dt,
        gamma=None if gamma is None else np.broadcast_to(np.asarray(gamma, float), (nq,)).copy(),
    )
