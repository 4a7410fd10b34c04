"""Numeric view of a generated model: the functions every analysis and simulation uses.

A :class:`CompiledModel` wraps a generated module (see :mod:`pendulab.mechanics.codegen`).
It holds no parameter values: every call takes the parameter vector ``p``, so one
compiled model serves a linearization, an observer copy and a Monte Carlo ensemble.
State ``x = [q, q̇, z]`` (z: actuator states), input ``u``.
"""

from __future__ import annotations

from types import ModuleType

import numpy as np

from pendulab.mechanics import codegen


class CompiledModel:
    """Compiled ``M``, ``C``, ``G``, ``D``, ``B``, right-hand side and exact Jacobians."""

    def __init__(self, module: ModuleType):
        self.code = module
        self.name: str = module.NAME
        self.nq: int = module.NQ
        self.nz: int = module.NZ
        self.nx: int = module.NX
        self.nu: int = module.NU
        self.state_names: tuple[str, ...] = module.STATE_NAMES
        self.input_names: tuple[str, ...] = module.INPUT_NAMES
        self.param_names: tuple[str, ...] = module.PARAM_NAMES
        self.inertia_labels: tuple[str, ...] = module.INERTIA_LABELS

    @classmethod
    def from_model(cls, model, material: str | None = None) -> "CompiledModel":
        """Compile a :class:`~pendulab.mechanics.lagrange.MechanicalModel` (cached on disk).

        ``material`` keys the cache; by default the model's own fingerprint. A caller
        that can name a model without deriving it (a registered system) passes a
        callable-free key via :meth:`load` instead and skips SymPy when warm.
        """
        key = material if material is not None else model.fingerprint()
        return cls.load(model.name, key, lambda: model)

    @classmethod
    def load(cls, name: str, material: str, build) -> "CompiledModel":
        """Load the cached code for ``material`` or derive ``build()`` and generate it."""
        module = codegen.load_or_generate(
            name, material, ("mechanical", "loop"), lambda: codegen.mechanical_source(build())
        )
        return cls(module)

    # --- numeric evaluation (allocating convenience wrappers) ---------------------------

    def _x(self, x) -> np.ndarray:
        x = np.ascontiguousarray(x, dtype=float)
        if x.shape != (self.nx,):
            raise ValueError(f"state must have shape ({self.nx},), got {x.shape}")
        return x

    def _u(self, u) -> np.ndarray:
        u = np.ascontiguousarray(np.zeros(self.nu) if u is None else u, dtype=float).reshape(-1)
        if u.shape != (self.nu,):
            raise ValueError(f"input must have shape ({self.nu},), got {u.shape}")
        return u

    def rhs(self, x, u, p) -> np.ndarray:
        """``ẋ = f(x, u; p)``."""
        out = np.empty(self.nx)
        self.code.rhs(self._x(x), self._u(u), np.asarray(p, float), out)
        return out

    def mass(self, x, p) -> np.ndarray:
        out = np.empty((self.nq, self.nq))
        self.code.mass(self._x(x), np.asarray(p, float), out)
        return out

    def coriolis(self, x, p) -> np.ndarray:
        out = np.empty((self.nq, self.nq))
        self.code.coriolis(self._x(x), np.asarray(p, float), out)
        return out

    def gravity(self, x, p) -> np.ndarray:
        out = np.empty(self.nq)
        self.code.gravity(self._x(x), np.asarray(p, float), out)
        return out

    def damping(self, x, p) -> np.ndarray:
        out = np.empty((self.nq, self.nq))
        self.code.damping(self._x(x), np.asarray(p, float), out)
        return out

    def input_matrix(self, x, p) -> np.ndarray:
        out = np.empty((self.nq, self.nu))
        self.code.input_matrix(self._x(x), np.asarray(p, float), out)
        return out

    def mass_derivative(self, x, p) -> np.ndarray:
        """``Ṁ = Σ_k ∂M/∂q_k q̇_k``."""
        x = self._x(x)
        dM = np.empty((self.nq, self.nq, self.nq))
        self.code.mass_jac(x, np.asarray(p, float), dM)
        return np.einsum("kij,k->ij", dM, x[self.nq : 2 * self.nq])

    def energy(self, x, p) -> float:
        """Mechanical energy ``T + V`` (J)."""
        return float(self.code.energy(self._x(x), np.asarray(p, float)))

    def inertia_tensors(self, p) -> np.ndarray:
        out = np.empty((len(self.inertia_labels), 3, 3))
        self.code.inertia_tensors(np.asarray(p, float), out)
        return out

    def jacobians(self, x, u, p) -> tuple[np.ndarray, np.ndarray]:
        """Exact ``A = ∂f/∂x`` and ``B = ∂f/∂u`` at ``(x, u)``.

        With ``M q̈ = F``: ``∂q̈/∂x_j = M⁻¹ (∂F/∂x_j − ∂M/∂x_j q̈)``; valid at any
        point, not only at equilibria.
        """
        x, u, p = self._x(x), self._u(u), np.asarray(p, float)
        nq, nx, nu = self.nq, self.nx, self.nu
        Mq = self.mass(x, p)
        F = np.empty(nq)
        self.code.force(x, u, p, F)
        qdd = np.linalg.solve(Mq, F)
        Fx, Fu = np.empty((nq, nx)), np.empty((nq, nu))
        self.code.force_jac(x, u, p, Fx, Fu)
        dM = np.empty((nq, nq, nq))
        self.code.mass_jac(x, p, dM)
        Fx[:, :nq] -= np.einsum("kij,j->ik", dM, qdd)
        A = np.zeros((nx, nx))
        B = np.zeros((nx, nu))
        A[:nq, nq : 2 * nq] = np.eye(nq)
        A[nq : 2 * nq] = np.linalg.solve(Mq, Fx)
        B[nq : 2 * nq] = np.linalg.solve(Mq, Fu)
        if self.nz:
            Zx, Zu = np.empty((self.nz, nx)), np.empty((self.nz, nu))
            self.code.zdot_jac(x, u, p, Zx, Zu)
            A[2 * nq :] = Zx
            B[2 * nq :] = Zu
        return A, B
