"""Linearization with exact derivatives; returns a :class:`~pendulab.plants.LinearModel`.

``δẋ = A δx + B δu``, ``y = C x`` about ``(x_eq, u_eq)``. A point that is not an
equilibrium is refused unless ``affine=True``; the affine form then carries the
drift ``f0 = f(x0, u0)``: ``ẋ ≈ f0 + A δx + B δu``.
"""

from __future__ import annotations

import numpy as np

from pendulab.plants import LinearModel, check_equilibrium


def linearize(plant, at="upright", *, affine: bool = False, C: np.ndarray | None = None) -> LinearModel:
    """Linearize ``plant`` at a named equilibrium, a state vector, or a ``(x, u)`` pair.

    Jacobians come from the generated derivative code, not finite differences (closed
    chains: exact at rest, see :class:`~pendulab.mechanics.compiled.ConstrainedCompiledModel`).
    Raises :class:`~pendulab.errors.EquilibriumError` at a non-equilibrium point
    unless ``affine=True``.
    """
    if isinstance(plant, LinearModel):
        return plant
    plant = plant.interpreted  # one evaluation at one point: no compilation
    if isinstance(at, tuple) and len(at) == 2:
        x0, u0 = (np.asarray(v, float) for v in at)
        plant.check_state(x0)
        if not affine:
            check_equilibrium(plant, x0, u0)
    elif affine and not isinstance(at, str):
        x0, u0 = np.asarray(at, float), np.zeros(plant.nu)
        plant.check_state(x0)
    else:
        x0, u0 = plant.equilibrium(at)
    f0 = plant.rhs(x0, u0) if affine else None
    A, B = plant.jacobians(x0, u0)
    C = plant.C if C is None else np.asarray(C, float)
    return LinearModel(
        A=A, B=B, C=C, D=np.zeros((C.shape[0], B.shape[1])), x_eq=x0, u_eq=u0,
        state_names=plant.state_names, input_names=plant.input_names,
        name=f"{plant.name}@{at if isinstance(at, str) else 'x0'}", source=f"linearization of {plant.describe()}",
        system=plant.name, f0=f0, params=getattr(plant, "params", None),
        angles=tuple(np.flatnonzero(plant.angular[: plant.nx // 2])) if plant.nx % 2 == 0 else (),
        state_units=plant.state_units, input_units=plant.input_units,
    )
