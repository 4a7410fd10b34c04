"""Linearization with exact derivatives, and the :class:`LinearModel` it returns.

``δẋ = A δx + B δu``, ``y = C x`` about ``(x_eq, u_eq)``. A point that is not an
equilibrium is refused unless ``affine=True``; the affine form then carries the
drift ``f0 = f(x0, u0)``: ``ẋ ≈ f0 + A δx + B δu``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from pendulab.mechanics import codegen


@dataclass(frozen=True, eq=False)
class LinearModel:
    """Continuous-time LTI model about an operating point; also usable as a simulation plant."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    x_eq: np.ndarray
    u_eq: np.ndarray
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    name: str = "linear"
    source: str = ""
    system: str = ""
    f0: np.ndarray | None = None  # drift of an affine linearization (None at an equilibrium)
    params: object = field(default=None, repr=False)

    @property
    def nx(self) -> int:
        return self.A.shape[0]

    @property
    def nu(self) -> int:
        return self.B.shape[1]

    @property
    def output_names(self) -> tuple[str, ...]:
        return tuple(
            self.state_names[int(np.argmax(row))] if np.count_nonzero(row) == 1 else f"y{i + 1}"
            for i, row in enumerate(self.C)
        )

    def describe(self) -> str:
        return f"linear model {self.name!r} ({self.source})"

    # --- plant interface ---------------------------------------------------------------

    @cached_property
    def code(self):
        n, m = self.nx, self.nu
        material = f"linear:{n}:{m}:{self.state_names}:{self.input_names}"
        return codegen.load_or_generate(
            f"linear{n}x{m}", material, ("linalg", "linear", "friction", "loop"),
            lambda: codegen.linear_source(f"linear{n}x{m}", n, m, self.state_names, self.input_names),
        )

    @cached_property
    def p(self) -> np.ndarray:
        return np.concatenate([self.A.ravel(), self.B.ravel(), self.x_eq, self.u_eq]).astype(float)

    def rhs(self, x, u=None) -> np.ndarray:
        u = self.u_eq if u is None else np.asarray(u, float)
        drift = 0.0 if self.f0 is None else self.f0
        return drift + self.A @ (np.asarray(x, float) - self.x_eq) + self.B @ (u - self.u_eq)

    def jacobians(self, x=None, u=None) -> tuple[np.ndarray, np.ndarray]:
        return self.A, self.B

    def check_state(self, x) -> None:
        """Every state is admissible for a linear model."""

    def equilibrium(self, at=None) -> tuple[np.ndarray, np.ndarray]:
        """A linear model has one operating point: its own."""
        return self.x_eq, self.u_eq

    @property
    def equilibria(self) -> dict[str, np.ndarray]:
        return {"operating point": self.x_eq}

    def eigenvalues(self) -> np.ndarray:
        return np.linalg.eigvals(self.A)


def linearize(plant, at="upright", *, affine: bool = False, C: np.ndarray | None = None) -> LinearModel:
    """Linearize ``plant`` at a named equilibrium, a state vector, or a ``(x, u)`` pair.

    Jacobians come from the generated derivative code, not finite differences (closed
    chains: exact at rest, see :class:`~pendulab.mechanics.compiled.ConstrainedCompiledModel`).
    Raises :class:`~pendulab.errors.EquilibriumError` at a non-equilibrium point
    unless ``affine=True``.
    """
    if isinstance(plant, LinearModel):
        return plant
    if isinstance(at, tuple) and len(at) == 2:
        x0, u0 = (np.asarray(v, float) for v in at)
        plant.check_state(x0)
        if not affine:
            from pendulab.systems.base import check_equilibrium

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
    )
