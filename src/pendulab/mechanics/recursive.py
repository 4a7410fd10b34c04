"""Rigid-body trees derived by the recursive algorithms, as straight-line code.

A :class:`TreeModel` is a kinematic tree of revolute and prismatic joints carrying rigid bodies, with
the same lumped terms as a :class:`~pendulab.mechanics.lagrange.MechanicalModel`:

    M(q) q̈ + C(q, q̇) q̇ + D q̇ + G(q) = B u + Q_z(z),   ż = f_z(q, q̇, z, u).

Instead of expanding and simplifying the Lagrangian, it writes the algorithms of Pinocchio, Drake and
MuJoCo (Featherstone, *Rigid Body Dynamics Algorithms*, 2008) as a :class:`Tape`: a list of
assignments, each a small SymPy expression of earlier ones, parameters and the state.

- ``M``: the composite-rigid-body algorithm (Featherstone §6.2), O(n²) rows;
- ``C q̇ + G``: recursive Newton–Euler with ``q̈ = 0`` (§5.3), O(n) rows; ``G`` by the same with ``q̇ = 0``;
- the exact Jacobians ``∂M/∂q`` and ``∂F/∂x``: the tape differentiated forward-mode, row by row
  (each row's partial derivatives by SymPy, chained through the rows it reads);
- ``C``: the Christoffel symbols of ``∂M/∂q``, so that ``Ṁ − 2C`` is skew-symmetric as on the symbolic path.

Spatial vectors are pairs of 3-vectors in the link's frame, about its origin: motion ``(ω, v)``, force
``(n, f)``. Link ``i``'s frame is its parent's frame times a fixed transform ``(E_i, r_i)`` times the
joint's motion: a rotation by ``q_i + offset_i`` about the unit axis ``a_i`` (Rodrigues), or a translation
along it. The cost grows polynomially with the number of joints: the rows of ``∂M/∂q`` as n³, the rest as n².
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field, replace

import sympy as sp

from pendulab.mechanics import progress
from pendulab.mechanics.lagrange import Coordinates, Dynamics


class Tape:
    """Straight-line code: rows ``_tK = expr``, each expression small and reading only earlier rows.

    :meth:`let` names an expression that depends on the state (``variables``); expressions of the
    parameters alone stay inline (the code generator hoists them, computed once per parameter vector).
    An expression already on the tape, or its negation, returns the existing row (hash-consing: a
    common-subexpression elimination as the code is written). Each row remembers which variables it
    depends on, so that :meth:`derivative` visits only rows that can be nonzero.
    """

    def __init__(self, variables):
        self.variables = tuple(variables)
        self.rows: dict[sp.Symbol, sp.Expr] = {}
        self._index: dict[sp.Expr, sp.Symbol] = {}
        self._depends: dict[sp.Symbol, frozenset] = {v: frozenset([v]) for v in self.variables}
        self._derivatives: dict[tuple, sp.Expr] = {}

    def depends(self, e) -> frozenset:
        """The variables ``e`` depends on (through the rows it reads)."""
        out = frozenset()
        for s in e.free_symbols:
            out |= self._depends.get(s, frozenset())
        return out

    def let(self, e) -> sp.Expr:
        """``e`` as a row symbol (or unchanged: a number, a symbol, a negated symbol, parameters alone)."""
        e = sp.sympify(e)
        if e.is_Atom or (e.is_Mul and len(e.args) == 2 and e.args[0] == -1 and e.args[1].is_Symbol):
            return e
        deps = self.depends(e)
        if not deps:
            return e
        if e in self._index:
            return self._index[e]
        neg = -e
        if neg in self._index:
            return -self._index[neg]
        s = sp.Symbol(f"_t{len(self.rows)}")
        self.rows[s] = e
        self._index[e] = s
        self._depends[s] = deps
        return s

    def derivative(self, e, var) -> sp.Expr:
        """``∂e/∂var``, on the tape: the chain rule through every row ``e`` reads (forward mode)."""
        e = sp.sympify(e)
        if var not in self.depends(e):
            return sp.Integer(0)
        # the rows e reads that depend on var, differentiated in tape order (no recursion)
        need, stack = set(), [s for s in e.free_symbols if s in self.rows and var in self._depends[s]]
        while stack:
            s = stack.pop()
            if s not in need and (s, var) not in self._derivatives:
                need.add(s)
                stack += [a for a in self.rows[s].free_symbols if a in self.rows and var in self._depends[a]]
        order = {s: k for k, s in enumerate(self.rows)}
        for s in sorted(need, key=order.__getitem__):
            self._derivatives[(s, var)] = self.let(self._chain(self.rows[s], var))
        return self.let(self._chain(e, var))

    def _chain(self, e, var) -> sp.Expr:
        total = sp.Integer(0)
        for a in e.free_symbols:
            if a == var:
                total += sp.diff(e, a)
            elif a in self.rows and var in self._depends[a]:
                total += sp.diff(e, a) * self._derivatives[(a, var)]
        return total


# --- 3-vectors and 3×3 matrices as lists, each entry a row of the tape ---------------------------


def _add(t, a, b):
    return [t.let(x + y) for x, y in zip(a, b)]


def _cross(t, a, b):
    return [t.let(a[1] * b[2] - a[2] * b[1]), t.let(a[2] * b[0] - a[0] * b[2]), t.let(a[0] * b[1] - a[1] * b[0])]


def _mul(t, R, v):
    """``R v``."""
    return [t.let(sum((R[i][k] * v[k] for k in range(3)), sp.Integer(0))) for i in range(3)]


def _mul_t(t, R, v):
    """``Rᵀ v``."""
    return [t.let(sum((R[k][i] * v[k] for k in range(3)), sp.Integer(0))) for i in range(3)]


def _dot(t, a, b):
    return t.let(sum((x * y for x, y in zip(a, b)), sp.Integer(0)))


def _scale(t, s, v):
    return [t.let(s * x) for x in v]


def _matmul(t, A, B):
    return [[t.let(sum((A[i][k] * B[k][j] for k in range(3)), sp.Integer(0))) for j in range(3)] for i in range(3)]


def _skew(v):
    return [[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]]


ZERO = [sp.Integer(0)] * 3


@dataclass(frozen=True)
class TreeJoint:
    """Joint ``q`` of a tree: its frame is ``parent``'s frame (``-1``: the base) times the fixed
    ``(rotation, origin)`` times a rotation by ``q + offset`` about the unit ``axis`` (``revolute``)
    or a translation by ``q + offset`` along it (``prismatic``)."""

    parent: int
    kind: str
    rotation: sp.Matrix  # 3×3, the fixed rotation into the joint's frame before its motion
    origin: sp.Matrix  # 3×1, in the parent's frame (m)
    axis: sp.Matrix  # 3×1 unit, exact
    offset: sp.Expr = sp.Integer(0)


@dataclass(frozen=True)
class TreeBody:
    """A rigid body on joint ``joint``'s frame: mass (kg), centre of mass (3×1, m) and inertia tensor
    about the centre of mass (3×3, kg m²), both in that frame."""

    name: str
    joint: int
    mass: sp.Expr
    com: sp.Matrix
    inertia: sp.Matrix


@dataclass(frozen=True)
class TreeModel(Coordinates):
    """``M q̈ + C q̇ + D q̇ + G = B u + Q_z``, ``ż = f_z`` of a kinematic tree (see the module doc).

    ``added_inertia`` is a constant n×n matrix added to the tree's ``M`` (a motor's rotor,
    :mod:`pendulab.actuators`); ``points`` are ``(name, joint, position in its frame)`` (joint ``-1``:
    the base), drawn by the animation; ``inertias`` the bodies' tensors as given, checked for
    physical consistency.
    """

    name: str
    q: tuple
    qd: tuple
    params: tuple
    inputs: tuple[str, ...]
    u: tuple
    joints: tuple[TreeJoint, ...]
    bodies: tuple[TreeBody, ...]
    gravity: sp.Matrix
    D: sp.Matrix
    B: sp.Matrix
    added_inertia: sp.Matrix
    z: tuple = ()
    zdot: sp.Matrix = field(default_factory=lambda: sp.zeros(0, 1))
    Qz: sp.Matrix | None = None
    inertias: tuple = ()
    points: tuple = ()

    def with_added_inertia(self, E: sp.Matrix) -> "TreeModel":
        """Copy whose mass matrix is ``M + E`` (``E`` constant)."""
        return replace(self, added_inertia=self.added_inertia + E)

    def fingerprint(self) -> str:
        """Hash of every expression that defines the model (keys the code cache)."""
        parts = [self.name, repr(self.q), repr(self.qd), repr(self.params), repr(self.u), repr(self.z)]
        parts += [f"{j.parent}{j.kind}{sp.srepr(j.rotation)}{sp.srepr(j.origin)}{sp.srepr(j.axis)}{sp.srepr(j.offset)}"
                  for j in self.joints]
        parts += [f"{b.name}{b.joint}{sp.srepr(b.mass)}{sp.srepr(b.com)}{sp.srepr(b.inertia)}" for b in self.bodies]
        parts += [sp.srepr(m) for m in (self.gravity, self.D, self.B, self.added_inertia, self.zdot, self.Qz)]
        parts += [f"{n}{j}{sp.srepr(P)}" for n, j, P in self.points]
        return hashlib.sha256("\n".join(parts).encode()).hexdigest()

    def dynamics(self) -> Dynamics:
        """The expressions of the generated functions, on one :class:`Tape` (each stage told to
        :func:`pendulab.mechanics.progress.stage`)."""
        say = progress.stage
        r = Recursion(self, say)
        n, nu, nz = self.nq, len(self.u), len(self.z)
        say("the mass matrix's derivatives (forward mode)")
        dM = r.mass_jacobian()
        C = r.coriolis(dM)
        say("the force's derivatives (forward mode)")
        Fx = r.jacobian(r.F, r.states)
        Fu = r.jacobian(r.F, self.u)
        Zx = r.jacobian(list(self.zdot), r.states)
        Zu = r.jacobian(list(self.zdot), self.u)
        return Dynamics(M=sp.Matrix(r.M), C=sp.Matrix(C), G=sp.Matrix(r.G), F=sp.Matrix(r.F),
                        Fx=sp.Matrix(Fx) if n else sp.zeros(0, len(r.states)), Fu=sp.Matrix(n, nu, sum(Fu, [])),
                        Zx=sp.Matrix(nz, len(r.states), sum(Zx, [])), Zu=sp.Matrix(nz, nu, sum(Zu, [])),
                        dM=[sp.Matrix(d) for d in dM], energy=r.energy, points=[sp.Matrix(P) for P in r.points],
                        rows=dict(r.tape.rows))


class Recursion:
    """The recursive algorithms run on one :class:`Tape` (:meth:`TreeModel.dynamics`).

    Attributes are lists (matrices as lists of rows) of tape expressions: ``M``, ``bias``
    (``C q̇ + G``), ``G``, ``F`` (``B u + Q_z − C q̇ − D q̇ − G``), ``points`` and ``energy``;
    the methods give the derivatives.
    """

    def __init__(self, model: TreeModel, progress):
        self.model = m = model
        n = m.nq
        self.states = list(m.q) + list(m.qd) + list(m.z)
        self.tape = t = Tape(self.states + list(m.u))
        progress("kinematics")
        self._links(t)
        progress("mass matrix (composite rigid bodies)")
        crba = self._crba(t)
        self.M = [[t.let(crba[i][j] + m.added_inertia[i, j]) for j in range(n)] for i in range(n)]
        progress("bias forces (recursive Newton-Euler)")
        self.bias = self._rnea(t, m.qd)
        self.G = self._rnea(t, [0] * n)
        qd = sp.Matrix(m.qd)
        Bu = m.B * sp.Matrix(m.u) if m.u else sp.zeros(n, 1)
        Qz = m.Qz if m.Qz is not None else sp.zeros(n, 1)
        lumped = Bu + Qz - m.D * qd
        self.F = [t.let(lumped[i] - self.bias[i]) for i in range(n)]
        progress("kinematics of the points and the energy")
        self.points = [self._world_point(t, j, P) for _, j, P in m.points]
        kinetic = sp.Rational(1, 2) * sum((m.qd[i] * self.M[i][j] * m.qd[j] for i in range(n) for j in range(n)),
                                          sp.Integer(0))
        self.energy = t.let(kinetic + self._potential(t))

    # --- the algorithms ---------------------------------------------------------------------

    def _links(self, t: Tape) -> None:
        """Per link: rotation ``R`` (link to parent), origin ``p`` (in the parent's frame), and the
        world frame ``(W, P)``; the bodies' spatial inertias ``(m, h = m c, Ī about the origin)``."""
        m = self.model
        self.R, self.p, self.W, self.P = [], [], [], []
        for k, j in enumerate(m.joints):
            E = [[j.rotation[r, c] for c in range(3)] for r in range(3)]
            a = [j.axis[i] for i in range(3)]
            angle = m.q[k] + j.offset
            if j.kind == "revolute":
                s, c = t.let(sp.sin(angle)), t.let(sp.cos(angle))
                K = _skew(a)
                KK = [[sum(K[r][i] * K[i][cc] for i in range(3)) for cc in range(3)] for r in range(3)]
                rot = [[t.let((1 if r == cc else 0) + s * K[r][cc] + (1 - c) * KK[r][cc]) for cc in range(3)]
                       for r in range(3)]
                R, p = _matmul(t, E, rot), [j.origin[i] for i in range(3)]
            else:
                R = E
                p = _add(t, [j.origin[i] for i in range(3)], _mul(t, E, _scale(t, angle, a)))
            self.R.append(R)
            self.p.append(p)
            if j.parent < 0:
                self.W.append(R)
                self.P.append(p)
            else:
                W0, P0 = self.W[j.parent], self.P[j.parent]
                self.W.append(_matmul(t, W0, R))
                self.P.append(_add(t, P0, _mul(t, W0, p)))
        self.inertia = []
        for k in range(m.nq):
            mass, h, I = sp.Integer(0), sp.zeros(3, 1), sp.zeros(3, 3)
            for b in m.bodies:
                if b.joint == k:
                    c = b.com
                    mass, h = mass + b.mass, h + b.mass * c
                    I = I + b.inertia + b.mass * ((c.T * c)[0] * sp.eye(3) - c * c.T)  # parallel axes
            self.inertia.append((mass, [h[i] for i in range(3)], [[I[r, cc] for cc in range(3)] for r in range(3)]))

    def _S(self, k):
        """Joint ``k``'s motion subspace: ``(a, 0)`` revolute, ``(0, a)`` prismatic."""
        j = self.model.joints[k]
        a = [j.axis[i] for i in range(3)]
        return (a, ZERO) if j.kind == "revolute" else (ZERO, a)

    def _rnea(self, t: Tape, qd) -> list:
        """Joint forces of the motion ``(q, qd)`` with ``q̈ = 0`` under gravity (Featherstone §5.3)."""
        m = self.model
        n = m.nq
        g = [m.gravity[i] for i in range(3)]
        w, v, al, ac, fn, ff = [None] * n, [None] * n, [None] * n, [None] * n, [None] * n, [None] * n
        for k, j in enumerate(m.joints):
            R, p = self.R[k], self.p[k]
            if j.parent < 0:
                w0, v0, al0, ac0 = ZERO, ZERO, ZERO, [-x for x in g]  # the base accelerates against gravity
            else:
                w0, v0, al0, ac0 = w[j.parent], v[j.parent], al[j.parent], ac[j.parent]
            Sw, Sv = self._S(k)
            sw, sv = _scale(t, qd[k], Sw), _scale(t, qd[k], Sv)
            w[k] = _add(t, _mul_t(t, R, w0), sw)
            v[k] = _add(t, _mul_t(t, R, _add(t, v0, _cross(t, w0, p))), sv)
            # a = X a_parent + v ×m (S q̇): (ω × sω, ω × sv + v × sω)
            al[k] = _add(t, _mul_t(t, R, al0), _cross(t, w[k], sw))
            ac[k] = _add(t, _mul_t(t, R, _add(t, ac0, _cross(t, al0, p))),
                         _add(t, _cross(t, w[k], sv), _cross(t, v[k], sw)))
            mass, h, I = self.inertia[k]
            # f = I a + v ×f (I v), with I (ω, v) = (Ī ω + h × v, m v − h × ω)
            L = _add(t, _mul(t, I, w[k]), _cross(t, h, v[k]))
            P = _add(t, _scale(t, mass, v[k]), _cross(t, w[k], h))
            fn[k] = _add(t, _add(t, _mul(t, I, al[k]), _cross(t, h, ac[k])),
                         _add(t, _cross(t, w[k], L), _cross(t, v[k], P)))
            ff[k] = _add(t, _add(t, _scale(t, mass, ac[k]), _cross(t, al[k], h)), _cross(t, w[k], P))
        tau = [None] * n
        for k in reversed(range(n)):
            Sw, Sv = self._S(k)
            tau[k] = t.let(_dot(t, Sw, fn[k]) + _dot(t, Sv, ff[k]))
            parent = m.joints[k].parent
            if parent >= 0:
                Rf = _mul(t, self.R[k], ff[k])
                fn[parent] = _add(t, fn[parent], _add(t, _mul(t, self.R[k], fn[k]), _cross(t, self.p[k], Rf)))
                ff[parent] = _add(t, ff[parent], Rf)
        return tau

    def _crba(self, t: Tape) -> list:
        """The tree's mass matrix (Featherstone §6.2): composite inertias, then each joint's column."""
        m = self.model
        n = m.nq
        comp = list(self.inertia)
        for k in reversed(range(n)):
            parent = m.joints[k].parent
            if parent >= 0:
                comp[parent] = self._inertia_sum(t, comp[parent], self._to_parent(t, k, comp[k]))
        M = [[None] * n for _ in range(n)]
        for i in range(n):
            mass, h, I = comp[i]
            Sw, Sv = self._S(i)
            # F = I S: (Ī sω + h × sv, m sv − h × sω)
            Fn = _add(t, _mul(t, I, Sw), _cross(t, h, Sv))
            Ff = _add(t, _scale(t, mass, Sv), _cross(t, Sw, h))
            M[i][i] = _dot(t, Sw, Fn) + _dot(t, Sv, Ff)
            k = i
            while m.joints[k].parent >= 0:
                Rf = _mul(t, self.R[k], Ff)
                Fn, Ff = _add(t, _mul(t, self.R[k], Fn), _cross(t, self.p[k], Rf)), Rf
                k = m.joints[k].parent
                Sw, Sv = self._S(k)
                M[i][k] = M[k][i] = t.let(_dot(t, Sw, Fn) + _dot(t, Sv, Ff))
        for i in range(n):
            for j in range(n):
                if M[i][j] is None:
                    M[i][j] = sp.Integer(0)  # joints on different branches
        return M

    def _to_parent(self, t: Tape, k: int, inertia):
        """Link ``k``'s spatial inertia ``(m, h, Ī)`` in its parent's frame, about the parent's origin."""
        mass, h, I = inertia
        R, p = self.R[k], self.p[k]
        hr = _mul(t, R, h)
        RI = _matmul(t, R, I)
        Ir = [[t.let(sum((RI[r][i] * R[c][i] for i in range(3)), sp.Integer(0))) if c >= r else None
               for c in range(3)] for r in range(3)]
        P, H = _skew(p), _skew(hr)
        out = [[None] * 3 for _ in range(3)]
        for r in range(3):
            for c in range(r, 3):
                shift = sum((P[r][i] * H[i][c] + H[r][i] * P[i][c] + mass * P[r][i] * P[i][c] for i in range(3)),
                            sp.Integer(0))
                out[r][c] = out[c][r] = t.let(Ir[r][c] - shift)
        return mass, _add(t, hr, _scale(t, mass, p)), out

    @staticmethod
    def _inertia_sum(t: Tape, a, b):
        rows = [[t.let(x + y) for x, y in zip(ra, rb)] for ra, rb in zip(a[2], b[2])]
        return a[0] + b[0], _add(t, a[1], b[1]), rows

    def _world_point(self, t: Tape, joint: int, P) -> list:
        local = [P[i] for i in range(3)]
        if joint < 0:
            return local
        return _add(t, self.P[joint], _mul(t, self.W[joint], local))

    def _potential(self, t: Tape) -> sp.Expr:
        """``V = −gᵀ Σ (m P + W h)`` over the links (J)."""
        g = [self.model.gravity[i] for i in range(3)]
        total = sp.Integer(0)
        for k, (mass, h, _) in enumerate(self.inertia):
            if mass == 0:
                continue
            r = _add(t, _scale(t, mass, self.P[k]), _mul(t, self.W[k], h))
            total -= _dot(t, g, r)
        return total

    # --- derivatives ------------------------------------------------------------------------

    def mass_jacobian(self) -> list:
        """``dM[k][i][j] = ∂M_ij/∂q_k``."""
        t, n = self.tape, self.model.nq
        return [[[t.derivative(self.M[i][j], self.model.q[k]) for j in range(n)] for i in range(n)] for k in range(n)]

    def coriolis(self, dM) -> list:
        """``C[k][j] = Σ_i ½ (∂M_kj/∂q_i + ∂M_ki/∂q_j − ∂M_ij/∂q_k) q̇_i`` (Christoffel symbols of the first kind)."""
        t, n, qd = self.tape, self.model.nq, self.model.qd
        half = sp.Rational(1, 2)
        return [[t.let(sum((half * (dM[i][k][j] + dM[j][k][i] - dM[k][i][j]) * qd[i] for i in range(n)),
                           sp.Integer(0))) for j in range(n)] for k in range(n)]

    def jacobian(self, exprs, variables) -> list:
        """``J[i][j] = ∂exprs_i/∂variables_j`` on the tape."""
        return [[self.tape.derivative(e, v) for v in variables] for e in exprs]
