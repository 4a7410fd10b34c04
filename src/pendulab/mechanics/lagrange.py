"""Symbolic Euler–Lagrange models.

A :class:`MechanicalModel` describes

    M(q) q̈ + C(q, q̇) q̇ + D q̇ + G(q) = B u + Q_z(z)
    ż = f_z(q, q̇, z, u)

with ``q`` the generalized coordinates, ``z`` optional actuator states (a motor
current, say) that act on the joints through ``Q_z``, ``u`` the inputs and ``p``
the parameters (symbols whose values live outside the model). ``M`` is the
Hessian of the kinetic energy in ``q̇``, ``C`` comes from the Christoffel symbols
of the first kind (so ``Ṁ − 2C`` is skew-symmetric) and ``G = ∂V/∂q``.
"""

from __future__ import annotations

import functools
import hashlib
from dataclasses import dataclass, field, replace

import sympy as sp

from pendulab.mechanics import progress
from pendulab.mechanics.kinematics import DHRow, dh_chain


@dataclass(frozen=True)
class RigidBody:
    """Inertial description of one body, in the frame it is attached to.

    ``com`` is the centre of mass (m) and ``inertia`` the 3×3 inertia tensor
    about the centre of mass (kg m²), both in the body frame.
    """

    name: str
    mass: sp.Expr
    com: tuple
    inertia: sp.Matrix


def _skew_vector(W: sp.Matrix) -> sp.Matrix:
    return sp.Matrix([W[2, 1], W[0, 2], W[1, 0]])


def body_energies(
    body: RigidBody, frame: sp.Matrix, q: tuple, qd: tuple, gravity: tuple
) -> tuple[sp.Expr, sp.Expr]:
    """Kinetic and potential energy of ``body`` attached to homogeneous ``frame(q)``.

    ``gravity`` is the gravitational acceleration vector in the base frame
    (e.g. ``(0, 0, -g)``); the potential is ``-m gravity · r_com``.
    """
    R = frame[:3, :3]
    r = frame * sp.Matrix([*body.com, 1])
    r = r[:3, :]
    v = r.jacobian(q) * sp.Matrix(qd)
    Rdot = sum((R.diff(qi) * qdi for qi, qdi in zip(q, qd)), sp.zeros(3, 3))
    omega = _skew_vector(R.T * Rdot)
    T = sp.Rational(1, 2) * body.mass * (v.T * v)[0] + sp.Rational(1, 2) * (omega.T * body.inertia * omega)[0]
    V = -body.mass * (sp.Matrix(gravity).T * r)[0]
    return T, V


def christoffel_coriolis(M: sp.Matrix, q: tuple, qd: tuple) -> sp.Matrix:
    """Coriolis/centrifugal matrix from Christoffel symbols of the first kind.

    ``C[k, j] = Σ_i ½ (∂M_kj/∂q_i + ∂M_ki/∂q_j − ∂M_ij/∂q_k) q̇_i``.
    """
    n = len(q)
    dM = [M.diff(qi) for qi in q]
    C = sp.zeros(n, n)
    for k in range(n):
        for j in range(n):
            C[k, j] = sum(
                sp.Rational(1, 2) * (dM[i][k, j] + dM[j][k, i] - dM[k][i, j]) * qd[i] for i in range(n)
            )
    return C


def _tidy(expr: sp.Expr, simplify: bool) -> sp.Expr:
    """Trig-simplified, then with multiple angles expanded (sin 2q → 2 sin q cos q), so the
    generated code evaluates each sin/cos once and shares it through CSE."""
    return sp.expand_trig(sp.trigsimp(sp.expand(expr))) if simplify else expr


def _told(what: str, total: int, f):
    """``f``, telling :func:`pendulab.mechanics.progress.stage` which entry of ``what`` it simplifies."""
    count = iter(range(1, total + 1))

    def simplify(e):
        progress.stage(f"simplifying {what} (entry {next(count, total)} of up to {total})")
        return f(e)

    return simplify


@dataclass(frozen=True)
class Dynamics:
    """The expressions behind a model's generated functions (:func:`pendulab.mechanics.codegen.mechanical_source`),
    in the model's own symbols: ``M``, ``C``, ``G``, ``F = B u + Q_z − C q̇ − D q̇ − G`` and ``zdot``'s exact
    Jacobians ``Fx``, ``Fu``, ``Zx``, ``Zu``, ``dM[k] = ∂M/∂q_k``, the energy and the named points (3×1 each).
    ``rows``: the straight-line code they read, if any (a :class:`~pendulab.mechanics.recursive.Tape`)."""

    M: sp.Matrix
    C: sp.Matrix
    G: sp.Matrix
    F: sp.Matrix
    Fx: sp.Matrix
    Fu: sp.Matrix
    Zx: sp.Matrix
    Zu: sp.Matrix
    dM: list
    energy: sp.Expr
    points: list
    rows: dict = field(default_factory=dict)


class Coordinates:
    """What a model of generalized coordinates ``q`` (a frozen dataclass) answers whatever its route: their count,
    and copies with fields replaced (models are immutable)."""

    @property
    def nq(self) -> int:
        return len(self.q)

    def with_changes(self, **changes):
        return replace(self, **changes)


@dataclass(frozen=True)
class MechanicalModel(Coordinates):
    """Symbolic model ``M q̈ + C q̇ + D q̇ + G = B u + Q_z``, ``ż = f_z`` (see module doc)."""

    name: str
    q: tuple
    qd: tuple
    params: tuple
    inputs: tuple[str, ...]
    u: tuple
    M: sp.Matrix
    C: sp.Matrix
    G: sp.Matrix
    D: sp.Matrix
    B: sp.Matrix
    T: sp.Expr
    V: sp.Expr
    z: tuple = ()
    zdot: sp.Matrix = field(default_factory=lambda: sp.zeros(0, 1))
    Qz: sp.Matrix | None = None
    inertias: tuple = ()  # (label, 3×3 Matrix) pairs checked for physical consistency
    points: tuple = ()  # (name, 3×1 Matrix in q) positions of interest, base frame (m): animation, checks

    @classmethod
    def from_energies(
        cls,
        name: str,
        q: tuple,
        qd: tuple,
        T: sp.Expr,
        V: sp.Expr,
        params: tuple,
        *,
        D: sp.Matrix | None = None,
        B: sp.Matrix | None = None,
        inputs: tuple[str, ...] = (),
        inertias: tuple = (),
        points: tuple = (),
        simplify: bool | str = True,
    ) -> "MechanicalModel":
        """Derive ``M``, ``C``, ``G`` from kinetic energy ``T(q, q̇)`` and potential ``V(q)``.

        ``simplify``: True tidies every entry (:func:`_tidy`); ``"inertia"`` trig-simplifies M
        and G only and takes C from the simplified M (for chains whose Coriolis entries are too
        large to simplify themselves: the spherical five-bar's become more than ten times
        smaller this way); False keeps the raw derivatives.
        """
        n = len(q)
        if simplify == "inertia":
            M = sp.hessian(T, qd).applyfunc(functools.cache(_told("M", n * n, sp.trigsimp)))  # M[i, j] is M[j, i]
            C = christoffel_coriolis(M, q, qd)
            G = sp.Matrix([_told("G", n, sp.trigsimp)(sp.diff(V, qi)) for qi in q])
        else:
            tidy = functools.partial(_tidy, simplify=simplify)
            M = sp.hessian(T, qd).applyfunc(functools.cache(_told("M", n * n, tidy)))  # simplified once per mirror pair
            C = christoffel_coriolis(M, q, qd).applyfunc(_told("C", n * n, tidy))
            G = sp.Matrix([_told("G", n, tidy)(sp.diff(V, qi)) for qi in q])
        u = tuple(sp.Symbol(f"u_{s}") for s in inputs)
        return cls(
            name=name,
            q=tuple(q),
            qd=tuple(qd),
            params=tuple(params),
            inputs=tuple(inputs),
            u=u,
            M=M,
            C=C,
            G=G,
            D=D if D is not None else sp.zeros(n, n),
            B=B if B is not None else sp.zeros(n, len(inputs)),
            T=T,
            V=V,
            Qz=sp.zeros(n, 1),
            inertias=tuple(inertias),
            points=tuple(points),
        )

    @classmethod
    def from_bodies(
        cls,
        name: str,
        q: tuple,
        qd: tuple,
        bodies: list[tuple[RigidBody, sp.Matrix]],
        params: tuple,
        *,
        gravity: tuple,
        **kwargs,
    ) -> "MechanicalModel":
        """Sum the energies of bodies attached to frames ``T(q)`` and derive the model."""
        T = V = sp.Integer(0)
        for body, frame in bodies:
            Tb, Vb = body_energies(body, frame, q, qd, gravity)
            T, V = T + Tb, V + Vb
        inertias = tuple((b.name, b.inertia) for b, _ in bodies)
        return cls.from_energies(name, q, qd, T, V, params, inertias=inertias, **kwargs)

    @classmethod
    def from_dh(
        cls,
        name: str,
        q: tuple,
        qd: tuple,
        rows: list[DHRow],
        bodies: list[RigidBody],
        params: tuple,
        *,
        gravity: tuple,
        **kwargs,
    ) -> "MechanicalModel":
        """Serial chain from a DH table; ``bodies[i]`` is attached to frame ``i + 1``."""
        if len(rows) != len(bodies):
            raise ValueError(f"DH table has {len(rows)} rows but {len(bodies)} bodies were given")
        frames = dh_chain(rows)
        return cls.from_bodies(name, q, qd, list(zip(bodies, frames)), params, gravity=gravity, **kwargs)

    # --- composition -----------------------------------------------------------------

    def with_added_inertia(self, E: sp.Matrix) -> "MechanicalModel":
        """Copy whose mass matrix is ``M + E`` (``E`` constant) and kinetic energy ``T + ½ q̇ᵀ E q̇``."""
        qd = sp.Matrix(self.qd)
        return replace(self, M=self.M + E, T=self.T + (qd.T * E * qd)[0] / 2)

    def dynamics(self) -> Dynamics:
        """The expressions of the generated functions: this model's own, their Jacobians by SymPy."""
        nq, nz, nu = self.nq, len(self.z), len(self.u)
        F = self.generalized_force()
        x = sp.Matrix(list(self.q) + list(self.qd) + list(self.z))
        u = sp.Matrix(self.u) if nu else sp.zeros(0, 1)
        return Dynamics(
            M=self.M, C=self.C, G=self.G, F=F, Fx=F.jacobian(x), Fu=F.jacobian(u) if nu else sp.zeros(nq, 0),
            Zx=self.zdot.jacobian(x) if nz else sp.zeros(0, x.rows),
            Zu=self.zdot.jacobian(u) if nz and nu else sp.zeros(nz, nu),
            dM=[self.M.diff(qk) for qk in self.q], energy=self.energy(), points=[P for _, P in self.points])

    def generalized_force(self) -> sp.Matrix:
        """``F = B u + Q_z − C q̇ − D q̇ − G`` so that ``M q̈ = F``."""
        qd = sp.Matrix(self.qd)
        Bu = self.B * sp.Matrix(self.u) if self.u else sp.zeros(self.nq, 1)
        return Bu + self.Qz - self.C * qd - self.D * qd - self.G

    def energy(self) -> sp.Expr:
        """Mechanical energy ``½ q̇ᵀ M q̇ + V`` (J), including inertia added by actuators."""
        qd = sp.Matrix(self.qd)
        return (qd.T * self.M * qd)[0] / 2 + self.V

    def fingerprint(self) -> str:
        """Hash of every expression that defines the model (keys the code cache)."""
        parts = [self.name, repr(self.q), repr(self.qd), repr(self.params), repr(self.u), repr(self.z)]
        parts += [sp.srepr(m) for m in (self.M, self.C, self.G, self.D, self.B, self.zdot, self.Qz)]
        parts += [sp.srepr(self.T), sp.srepr(self.V)]
        parts += [label + sp.srepr(I) for label, I in self.inertias]
        parts += [name + sp.srepr(P) for name, P in self.points]
        return hashlib.sha256("\n".join(parts).encode()).hexdigest()
