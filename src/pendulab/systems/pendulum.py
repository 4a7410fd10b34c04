"""Simple pendulum on the DC-motor shaft: the motor characterization rig of thesis F §3.2.1 (SPEC §1).

Coordinate ``phi`` from hanging (``phi = 0`` down, ``π`` up), counter-clockwise positive;
state ``[phi, dphi]``, input the motor voltage ``V``. Lumped parameters: ``J`` the
pendulum's inertia about the shaft and ``mgl`` its gravity moment (``m g l``, N·m), so

    (J + Jm) φ̈ + (b + bm + km ke / R) φ̇ + mgl sin φ = (km/R) V,

the static-deflection law ``mgl sin φ = (km/R) V`` (F eq. 3.1) at rest. ``mgl`` comes
from Table 3.3 itself (``τg / sin φ``, see :mod:`pendulab.identification.motor`).
"""

from __future__ import annotations

from pendulab.systems.base import MOTOR_PARAMS, ParamSpec, System, inverted, rest

PARAMS = (
    ParamSpec("J", "kg m^2", "pendulum inertia about the motor shaft"),
    ParamSpec("mgl", "N m", "pendulum gravity moment m g l"),
    ParamSpec("b", "N m s/rad", "pendulum bearing viscous friction", "nonnegative"),
) + MOTOR_PARAMS


def build(variant: str = "rig", inductance: bool = False):
    """Symbolic pendulum-on-motor model."""
    import sympy as sp  # deferred: derivation, cold cache only

    from pendulab.actuators import DCMotor  # deferred: derivation, cold cache only
    from pendulab.mechanics.lagrange import MechanicalModel  # deferred: derivation, cold cache only

    phi, dphi = sp.symbols("phi dphi")
    J, mgl, b = sp.symbols("J mgl b", positive=True)
    model = MechanicalModel.from_energies(
        "pendulum", (phi,), (dphi,), J * dphi**2 / 2, -mgl * sp.cos(phi), (J, mgl, b),
        D=sp.Matrix([[b]]), B=sp.zeros(1, 0),
    )
    return DCMotor(joint=0, input_name="V", inductance=inductance).attach(model)


SYSTEM = System(
    id="pendulum",
    title="Simple pendulum on the DC motor shaft (characterization rig)",
    source="thesis F §3.2.1; SPEC §1",
    params=PARAMS,
    variants={"rig": "lumped inertia and gravity moment"},
    build=build,
    parameter_sets={"unam2020-rig": "rig"},
    equilibria={"hanging": rest, "upright": inverted(0)},
    angles=(0,),
    sign_conventions="phi = 0 hanging, counter-clockwise positive",
    options={"inductance": False},
    input_units={"V": "V"},
)
