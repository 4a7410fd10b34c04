"""Actuators folded into mechanical models.

DC motor (thesis F §2.3, eqs. 2.30–2.37, typos fixed): armature circuit
``V = R i + L di/dt + ke q̇`` and shaft ``km i − τ = Jm q̈ + bm q̇`` on the joint
it drives. With ``L ≈ 0`` (the thesis's choice) the current is eliminated:

    τ = (km/R) V − (bm + km ke/R) q̇ − Jm q̈          (F eq. 2.35)

so the joint sees ``M*_jj = M_jj + Jm``, ``D*_jj = D_jj + bm + km ke / R`` and an
input gain ``km/R`` (F eq. 2.37 prints ``ke/R`` and drops the ``C2`` of ``M̄12``;
both are typos). With ``inductance=True`` the current ``i`` is kept as an
actuator state: ``di/dt = (V − R i − ke q̇)/L`` and the joint torque is ``km i``.

Units: V in volts, R in Ω, L in H, km in N·m/A, ke in V·s/rad, Jm in kg·m²,
bm in N·m·s/rad.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp


@dataclass(frozen=True)
class DCMotor:
    """Armature-controlled DC motor driving joint ``joint`` with voltage input ``input_name``."""

    joint: int = 0
    input_name: str = "V"
    inductance: bool = False

    def symbols(self) -> tuple[sp.Symbol, ...]:
        names = ["R", "km", "ke", "Jm", "bm"] + (["L"] if self.inductance else [])
        return tuple(sp.Symbol(n, positive=True) for n in names)

    def attach(self, model):
        """Return ``model`` (a :class:`~pendulab.mechanics.lagrange.MechanicalModel` or a
        :class:`~pendulab.mechanics.recursive.TreeModel`) with this motor folded into joint ``self.joint``."""
        syms = self.symbols()
        R, km, ke, Jm, bm = syms[:5]
        j, n = self.joint, model.nq
        E = sp.zeros(n, n)
        E[j, j] = 1
        model = model.with_added_inertia(Jm * E)
        u_new = sp.Symbol(f"u_{self.input_name}")
        e_j = sp.zeros(n, 1)
        e_j[j] = 1
        if not self.inductance:
            D = model.D + (bm + km * ke / R) * E
            B = model.B.row_join(km / R * e_j)
            return model.with_changes(
                D=D, B=B, params=model.params + syms,
                inputs=model.inputs + (self.input_name,), u=model.u + (u_new,),
            )
        L = syms[5]
        i = sp.Symbol(f"i_{self.input_name}")
        D = model.D + bm * E
        B = model.B.row_join(sp.zeros(n, 1))
        zdot = model.zdot.col_join(sp.Matrix([(u_new - R * i - ke * model.qd[j]) / L]))
        return model.with_changes(
            D=D, B=B, Qz=model.Qz + km * i * e_j, z=model.z + (i,), zdot=zdot,
            params=model.params + syms, inputs=model.inputs + (self.input_name,), u=model.u + (u_new,),
        )
