"""Closed kinematic chains reduced to independent coordinates (Ghorbel et al. 2000; thesis B eqs. 32–36).

A :class:`ConstrainedModel` holds the *decoupled* model on all coordinates ``q``
(the chain cut open), the holonomic constraints ``φ(q) = 0``, the indices of the
independent coordinates ``η ⊂ q`` and a closed-form solution of the dependent
coordinates in terms of ``η``. With ``ψ(q) = [φ(q); η]``,

    q̇ = ρ η̇,   ρ = (∂ψ/∂q)⁻¹ [0; I],   ρ̇ = −(∂ψ/∂q)⁻¹ d/dt(∂ψ/∂q) ρ,
    M̂ = ρᵀ M ρ,  Ĉ = ρᵀ M ρ̇ + ρᵀ C ρ,  Ĝ = ρᵀ G,  τ̂ = ρᵀ τ,

and the reduced dynamics ``M̂ η̈ + Ĉ η̇ + Ĝ + D η̇ + F_c sign(η̇) = B u`` are
evaluated numerically from the compiled pieces (never by expanding ρᵀ M ρ
symbolically). Because the dependent coordinates are recomputed from η in closed
form at every evaluation, every simulated configuration satisfies φ(q) = 0 to
rounding error.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import sympy as sp

from pendulab.mechanics.lagrange import MechanicalModel


@dataclass(frozen=True)
class ConstrainedModel:
    """Decoupled model + constraints + closed-form closure; see the module docstring.

    ``closure`` maps each dependent coordinate symbol to its expression in the
    independent coordinates and parameters. ``D`` (viscous) and ``coulomb`` (levels)
    act on the independent joints; ``B`` maps the inputs to the independent joints.
    ``points`` names positions of interest (end effector, pendulum tip) as 3-vectors in q.
    """

    name: str
    decoupled: MechanicalModel
    phi: sp.Matrix
    independent: tuple[int, ...]
    closure: dict
    params: tuple
    inputs: tuple[str, ...]
    B: sp.Matrix
    D: sp.Matrix
    coulomb: sp.Matrix
    points: tuple = ()  # (name, 3×1 Matrix) pairs

    @property
    def dependent(self) -> tuple[int, ...]:
        return tuple(i for i in range(self.decoupled.nq) if i not in self.independent)

    def fingerprint(self) -> str:
        parts = [self.name, self.decoupled.fingerprint(), sp.srepr(self.phi), repr(self.independent),
                 repr(self.params), repr(self.inputs), sp.srepr(self.B), sp.srepr(self.D), sp.srepr(self.coulomb)]
        parts += [f"{k}:{sp.srepr(v)}" for k, v in self.closure.items()]
        parts += [f"{k}:{sp.srepr(v)}" for k, v in self.points]
        return hashlib.sha256("\n".join(parts).encode()).hexdigest()
