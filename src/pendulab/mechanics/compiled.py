"""Numeric view of a generated model: the functions every analysis and simulation uses.

A :class:`CompiledModel` wraps a generated module (see :mod:`pendulab.mechanics.codegen`).
It holds no parameter values: every call takes the parameter vector ``p``, so one
compiled model serves a linearization, an observer copy and a Monte Carlo ensemble.
State ``x = [q, q̇, z]`` (z: actuator states), input ``u``.
"""

from __future__ import annotations

from functools import cached_property
from types import ModuleType

import numpy as np

from pendulab.mechanics import codegen


class CompiledModel:
    """Compiled ``M``, ``C``, ``G``, ``D``, ``B``, right-hand side and exact Jacobians."""

    TEMPLATES = ("linalg", "mechanical", "pfl", "friction")
    SOURCE = staticmethod(codegen.mechanical_source)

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
        self.point_names: tuple[str, ...] = module.POINT_NAMES
        self.n_derived: int = module.NPD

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
    def load(cls, name: str, material: str, build, shipped=None) -> "CompiledModel":
        """Load the cached code for ``material`` or generate it: ``shipped()``'s model source if it gives one
        (a derivation shipped with pendulab, :mod:`pendulab.systems.derived`), else derived from ``build()``."""
        module = codegen.load_or_generate(
            name, material, cls.TEMPLATES, lambda: (shipped and shipped()) or cls.SOURCE(build()))
        return cls(module)

    @cached_property
    def interpreted(self) -> "CompiledModel":
        """The same model run as Python (:func:`~pendulab.mechanics.codegen.interpreted`), for one-off
        evaluations that should not wait for a compilation: linearizations, parameter checks."""
        return self if self.code.__name__.endswith("_interpreted") else type(self)(codegen.interpreted(self.code))

    def extend(self, p) -> np.ndarray:
        """Parameter vector extended by the hoisted parameter-only subexpressions (see codegen)."""
        p = np.asarray(p, dtype=float)
        if p.size == len(self.param_names) + self.n_derived:
            return p
        if p.size != len(self.param_names):
            raise ValueError(f"parameter vector has {p.size} values, {self.name} needs {len(self.param_names)}")
        ext = np.concatenate([p, np.empty(self.n_derived)])
        self.code.derive(ext)
        return ext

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
        self.code.rhs(self._x(x), self._u(u), self.extend(p), out)
        return out

    def mass(self, x, p) -> np.ndarray:
        out = np.empty((self.nq, self.nq))
        self.code.mass(self._x(x), self.extend(p), out)
        return out

    def coriolis(self, x, p) -> np.ndarray:
        out = np.empty((self.nq, self.nq))
        self.code.coriolis(self._x(x), self.extend(p), out)
        return out

    def gravity(self, x, p) -> np.ndarray:
        out = np.empty(self.nq)
        self.code.gravity(self._x(x), self.extend(p), out)
        return out

    def damping(self, x, p) -> np.ndarray:
        out = np.empty((self.nq, self.nq))
        self.code.damping(self._x(x), self.extend(p), out)
        return out

    def input_matrix(self, x, p) -> np.ndarray:
        out = np.empty((self.nq, self.nu))
        self.code.input_matrix(self._x(x), self.extend(p), out)
        return out

    def mass_derivative(self, x, p) -> np.ndarray:
        """``Ṁ = Σ_k ∂M/∂q_k q̇_k``."""
        x = self._x(x)
        dM = np.empty((self.nq, self.nq, self.nq))
        self.code.mass_jac(x, self.extend(p), dM)
        return np.einsum("kij,k->ij", dM, x[self.nq : 2 * self.nq])

    def energy(self, x, p) -> float:
        """Mechanical energy ``T + V`` (J)."""
        return float(self.code.energy(self._x(x), self.extend(p)))

    def inertia_tensors(self, p) -> np.ndarray:
        out = np.empty((len(self.inertia_labels), 3, 3))
        self.code.inertia_tensors(self.extend(p), out)
        return out

    def points(self, x, p) -> np.ndarray:
        """Named points (``point_names``), one 3-vector each, in the base frame (m)."""
        out = np.empty((len(self.point_names), 3))
        self.code.points(self._x(x), self.extend(p), out)
        return out

    def jacobians(self, x, u, p) -> tuple[np.ndarray, np.ndarray]:
        """Exact ``A = ∂f/∂x`` and ``B = ∂f/∂u`` at ``(x, u)``.

        With ``M q̈ = F``: ``∂q̈/∂x_j = M⁻¹ (∂F/∂x_j − ∂M/∂x_j q̈)``; valid at any
        point, not only at equilibria.
        """
        x, u, p = self._x(x), self._u(u), self.extend(p)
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


class ConstrainedCompiledModel(CompiledModel):
    """Compiled closed chain reduced to ``x = [η, η̇]`` (see :mod:`pendulab.mechanics.constraints`).

    Jacobians are exact at any configuration at rest (``η̇ = 0``, which includes every
    equilibrium): ``∂η̈/∂η = M̂⁻¹(∂F̂/∂η − ∂M̂/∂η η̈)`` with ``∂ρ/∂η_k = −ψ_q⁻¹ (∂ψ_q/∂η_k) ρ``,
    and ``∂η̈/∂η̇ = −M̂⁻¹ D`` because ``Ĉ`` vanishes at rest; Coulomb friction is not
    differentiated at ``η̇ = 0``. Away from rest they fall back to central differences.
    """

    TEMPLATES = ("linalg", "constrained", "pfl", "friction")
    SOURCE = staticmethod(codegen.constrained_source)

    def __init__(self, module: ModuleType):
        super().__init__(module)
        self.nqf: int = module.NQF
        self.nc: int = module.NC
        self.independent: tuple[int, ...] = module.INDEPENDENT
        self.full_names: tuple[str, ...] = module.FULL_NAMES

    def kinematics(self, x, p) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``([q, q̇], ρ, ρ̇)`` of the decoupled chain at reduced state ``x``."""
        xq, rho, rhod = np.empty(2 * self.nqf), np.empty((self.nqf, self.nq)), np.empty((self.nqf, self.nq))
        self.code.kinematics(self._x(x), self.extend(p), xq, rho, rhod)
        return xq, rho, rhod

    def constraint_residual(self, x, p) -> np.ndarray:
        """``φ(q)`` at the closed-form configuration of ``x`` (zero up to rounding)."""
        xq, _, _ = self.kinematics(x, p)
        out = np.empty(self.nc)
        self.code.phi_q(xq, self.extend(p), out)
        return out

    def points(self, x, p) -> np.ndarray:
        """Named points (``point_names``), one 3-vector each, in the base frame (m)."""
        xq, _, _ = self.kinematics(x, p)
        out = np.empty((len(self.point_names), 3))
        self.code.points_q(xq, self.extend(p), out)
        return out

    def mass_derivative(self, x, p) -> np.ndarray:
        """``d/dt M̂ = ρ̇ᵀMρ + ρᵀṀρ + ρᵀMρ̇`` (exact)."""
        p = self.extend(p)
        xq, rho, rhod = self.kinematics(x, p)
        n = self.nqf
        Mq, dM = np.empty((n, n)), np.empty((n, n, n))
        self.code.mass_q(xq, p, Mq)
        self.code.mass_jac_q(xq, p, dM)
        Mdot = np.einsum("kij,k->ij", dM, xq[n:])
        return rhod.T @ Mq @ rho + rho.T @ Mdot @ rho + rho.T @ Mq @ rhod

    def jacobians(self, x, u, p) -> tuple[np.ndarray, np.ndarray]:
        x, u, p = self._x(x), self._u(u), self.extend(p)
        ne, n = self.nq, self.nqf
        if np.any(x[ne:] != 0.0):
            return self._central_differences(x, u, p)
        xq, rho, _ = self.kinematics(x, p)
        Mh = self.mass(x, p)
        F = np.empty(ne)
        self.code.force(x, u, p, F)
        etadd = np.linalg.solve(Mh, F)
        J = np.empty((n, n))
        self.code.jpsi(xq, p, J)
        H = np.empty((self.nc, n, n))
        self.code.phi_hess(xq, p, H)
        Mq, dM, G, Gq = np.empty((n, n)), np.empty((n, n, n)), np.empty(n), np.empty((n, n))
        self.code.mass_q(xq, p, Mq)
        self.code.mass_jac_q(xq, p, dM)
        self.code.gravity_q(xq, p, G)
        self.code.gravity_jac_q(xq, p, Gq)
        dF = np.empty((ne, ne))
        for k in range(ne):
            dJ = np.zeros((n, n))
            dJ[: self.nc] = np.einsum("rij,j->ri", H, rho[:, k])
            drho = -np.linalg.solve(J, dJ @ rho)
            dMq = np.einsum("kij,k->ij", dM, rho[:, k])
            dMh = drho.T @ Mq @ rho + rho.T @ dMq @ rho + rho.T @ Mq @ drho
            dF[:, k] = -(drho.T @ G) - rho.T @ (Gq @ rho[:, k]) - dMh @ etadd
        D, Bm = self.damping(x, p), self.input_matrix(x, p)
        A = np.zeros((2 * ne, 2 * ne))
        A[:ne, ne:] = np.eye(ne)
        A[ne:, :ne] = np.linalg.solve(Mh, dF)
        A[ne:, ne:] = -np.linalg.solve(Mh, D)
        B = np.zeros((2 * ne, self.nu))
        B[ne:] = np.linalg.solve(Mh, Bm)
        return A, B

    def _central_differences(self, x, u, p, h: float = 1e-6):
        n, m = x.size, u.size
        A, B = np.empty((n, n)), np.empty((n, m))
        for j in range(n):
            e = np.zeros(n)
            e[j] = h * max(1.0, abs(x[j]))
            A[:, j] = (self.rhs(x + e, u, p) - self.rhs(x - e, u, p)) / (2 * e[j])
        for j in range(m):
            e = np.zeros(m)
            e[j] = h * max(1.0, abs(u[j]))
            B[:, j] = (self.rhs(x, u + e, p) - self.rhs(x, u - e, p)) / (2 * e[j])
        return A, B
