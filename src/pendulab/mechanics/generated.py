"""The names a generated module defines, declared for readers, linters and type checkers.

The templates (``templates/*.py``), the block kernels (:mod:`pendulab.sim.blocks`) and the loop kernels
(:mod:`pendulab.sim.kernels`) are written against names that exist only once pendulab has generated a
model's module (:mod:`.codegen`) or a loop (:mod:`pendulab.sim.assemble`). They import them from here
under ``typing.TYPE_CHECKING`` (a template's declarations end at :data:`END_OF_DECLARATIONS`, which the
generator cuts), so nothing here runs: this module is the contract, and ``tests/test_architecture.py``
checks that every name in it exists in generated code. Arrays are NumPy float arrays unless said;
``out`` arguments are written in place. Units are the model's (SI).
"""

from __future__ import annotations

END_OF_DECLARATIONS = "# --- end of declarations ---\n"  # a template's text before this line is not generated

# Sizes of every generated plant module
NQ: int  # generalized coordinates (independent ones for a closed chain)
NX: int  # plant states [q, q̇, actuator states]
NU: int  # inputs
NZ: int  # actuator states (motor currents)
NANGLE: int  # angles whose sines and cosines the mechanical right-hand side tabulates

# Sizes of a closed chain's module
NQF: int  # full coordinates, independent and dependent
NC: int  # loop-closure constraints
NTRIG: int  # sines and cosines the closure tabulates
INDEPENDENT: tuple  # indices of the independent coordinates in the full ones
DEPENDENT: tuple  # indices of the dependent coordinates

# Size of a generated loop
NY: int  # measured channels


def mass(x, p, out) -> None:
    """Mass matrix ``M(q)`` (NQ × NQ) at state ``x`` with parameters ``p``."""


def force(x, u, p, out) -> None:
    """Generalized forces without inertia, ``F(x, u)``, so that ``M q̈ = F`` (NQ)."""


def input_matrix(x, p, out) -> None:
    """``B(x)`` (NQ × NU): the generalized forces per unit input."""


def energy(x, p) -> float:
    """Kinetic plus potential energy (J) at ``x``."""


def plant_rhs(x, u, w, p, out, wm, wv) -> None:
    """``ẋ = f(x, u)`` with the generalized disturbance ``w`` (NQ), scratch ``wm``, ``wv``."""


def rhs_table(x, T, t, l, S, u, w, p, out, wm, wv) -> None:
    """:func:`plant_rhs` given the tabulated angles ``T`` and their sines ``S`` and cosines (lanes ``t``, ``l``)."""


def trig_args(x, p, A, a, l, S) -> None:
    """The angles of the mechanical right-hand side into lane ``l`` of ``A``, ``a`` (NANGLE)."""


def mass_force_t(x, T, t, l, S, u, p, M, F) -> None:
    """Mass matrix ``M`` and forces ``F`` from the tabulated sines and cosines."""


def zdot(x, u, p, l, S, out) -> None:
    """Actuator state rates (NZ), e.g. a motor's current."""


def damping(x, p, out) -> None:
    """Viscous damping forces (NQ)."""


def coulomb(x, p, out) -> None:
    """Coulomb friction levels per joint (NQ)."""


def component_force(kind, P, v, z) -> float:
    """The force of one friction component of ``kind`` with parameters ``P`` at rate ``v``, state ``z``."""


def solve_spd(A, b, n) -> None:
    """Solve ``A y = b`` in place for symmetric positive definite ``A`` (linalg template)."""


def lu_factor(A, piv, n) -> None:
    """LU factorization of the leading ``n × n`` block of ``A`` in place, pivots ``piv`` (linalg template)."""


def lu_solve(A, piv, B, n, c0, c1) -> None:
    """Solve for columns ``c0:c1`` of ``B`` in place with :func:`lu_factor`'s factors (linalg template)."""


def pfl_input(x, v, pc, act, gamma, u) -> None:
    """Inputs ``u`` that make the ``act`` joints' accelerations ``v`` (pfl template)."""


def closure(x, p, xq) -> None:
    """Full coordinates and rates ``xq`` (2 NQF) of a closed chain at reduced state ``x``."""


def closure_trig(x, p, xq, T) -> None:
    """:func:`closure` with the sines and cosines ``T`` (NTRIG) of the full coordinates."""


def jpsi(xq, p, out) -> None:
    """Jacobian of the full coordinates' constraint and selection (NQF × NQF)."""


def jpsi_dot(xq, p, out) -> None:
    """Its time derivative."""


def phi_jac(xq, T, p, out) -> None:
    """Constraint Jacobian ``∂φ/∂q`` (NC × NQF)."""


def phi_dot_qd(xq, T, p, out) -> None:
    """``(d/dt ∂φ/∂q) q̇`` (NC)."""


def dynamics_q(xq, T, p, M, h, G) -> None:
    """Full-coordinate mass matrix ``M``, Coriolis ``h`` and gravity ``G`` of the open tree."""


def mass_q(xq, p, out) -> None:
    """Full-coordinate mass matrix (NQF × NQF)."""


def coriolis_q(xq, p, out) -> None:
    """Full-coordinate Coriolis and centrifugal forces (NQF)."""


def gravity_q(xq, p, out) -> None:
    """Full-coordinate gravity forces (NQF)."""


def potential_q(xq, p) -> float:
    """Potential energy (J) at full coordinates."""


def user_controller(t, x, y, z, v) -> None:
    """A user's compiled controller (:mod:`pendulab.sim.blocks.user`): input ``v`` at time ``t``."""


def user_observer(t, y, u, xhat) -> None:
    """A user's compiled observer: the estimate ``xhat`` from the measurement and the last input."""
