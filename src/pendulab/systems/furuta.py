"""Furuta (rotary inverted) pendulum driven by a DC motor — thesis F (UNAM 2020), SPEC §2.

Coordinates and signs: ``q1`` arm angle in the horizontal plane, ``q2`` pendulum
angle with ``q2 = 0`` hanging down and ``q2 = π`` upright, both counter-clockwise
positive; state ``x = [q1, q2, dq1, dq2]`` (plus the motor current ``i_V`` when
the inductance is kept). Input: motor voltage ``V`` (volts).

DH table (F Table 2.1): link 1 ``a=0, d=0, α=−90°, θ=q1``; link 2 ``a=l2, d=l1,
α=0, θ=90°+q2``. Link 1 (arm) lies along z1 with its centre of mass at ``lc1``;
link 2 (pendulum) along x2 with its centre of mass ``lc2`` from the joint.
This reproduces F eq. 2.15: ``r1 = [−lc1 S1, lc1 C1, 0]``,
``r2 = [−l1 S1 − lc2 C1 S2, l1 C1 − lc2 S1 S2, −lc2 C2]``; gravity ``(0, 0, −g)``.

Variants:

- ``thesis`` (default): the thesis's slender-rod inertias (arm ``diag(Iyy1, Iyy1, 0)``,
  pendulum ``diag(0, Iyy2, Iyy2)``), giving ``M = [[θ1 + θ2 S2², θ3 C2], [θ3 C2, θ2]]``.
- ``full``: pendulum inertia ``diag(Ixx2, Iyy2, Izz2)`` (Cazzolato & Prime 2011):
  ``M11 = m1 lc1² + Iyy1 + m2 l1² + m2 lc2² S2² + Ixx2 C2² + Iyy2 S2²``, ``M22 = m2 lc2² + Izz2``.

Viscous friction ``D = diag(d1, d2)``; the DC motor (:class:`pendulab.actuators.DCMotor`)
drives joint 1 (option ``inductance`` keeps its current as a state).
"""

from __future__ import annotations

from pendulab.systems.base import MOTOR_PARAMS, ParamSpec, System, inverted, rest

PARAMS = (
    ParamSpec("m1", "kg", "arm mass"),
    ParamSpec("l1", "m", "arm length (joint 1 axis to pendulum joint)"),
    ParamSpec("lc1", "m", "arm centre-of-mass distance (0: an arm balanced on its axis)", "nonnegative"),
    ParamSpec("Iyy1", "kg m^2", "arm inertia about the vertical axis through its centre of mass"),
    ParamSpec("m2", "kg", "pendulum mass"),
    ParamSpec("l2", "m", "pendulum length"),
    ParamSpec("lc2", "m", "pendulum centre-of-mass distance from its joint", "nonnegative"),
    ParamSpec("Ixx2", "kg m^2", "pendulum inertia about its long axis (full variant)", "nonnegative"),
    ParamSpec("Iyy2", "kg m^2", "pendulum transverse inertia about its centre of mass"),
    ParamSpec("Izz2", "kg m^2", "pendulum inertia about the joint axis direction (full variant)"),
    ParamSpec("d1", "N m s/rad", "arm joint viscous friction", "nonnegative"),
    ParamSpec("d2", "N m s/rad", "pendulum joint viscous friction", "nonnegative"),
    ParamSpec("g", "m/s^2", "gravitational acceleration"),
) + MOTOR_PARAMS


def build(variant: str = "thesis", inductance: bool = False):
    """Symbolic Furuta model of ``variant`` with the DC motor folded into joint 1."""
    import sympy as sp  # deferred: derivation, cold cache only

    from pendulab.actuators import DCMotor  # deferred: derivation, cold cache only
    from pendulab.mechanics.kinematics import DHRow, dh_chain  # deferred: derivation, cold cache only
    from pendulab.mechanics.lagrange import MechanicalModel, RigidBody  # deferred: derivation, cold cache only

    q1, q2, dq1, dq2 = sp.symbols("q1 q2 dq1 dq2")
    m1, l1, lc1, Iyy1, m2, l2, lc2, Iyy2, d1, d2, g = sp.symbols(
        "m1 l1 lc1 Iyy1 m2 l2 lc2 Iyy2 d1 d2 g", positive=True
    )
    params = [m1, l1, lc1, Iyy1, m2, l2, lc2]
    if variant == "full":
        Ixx2, Izz2 = sp.symbols("Ixx2 Izz2", positive=True)
        pendulum_inertia = sp.diag(Ixx2, Iyy2, Izz2)
        params += [Ixx2, Iyy2, Izz2]
    else:
        pendulum_inertia = sp.diag(0, Iyy2, Iyy2)
        params += [Iyy2]
    params += [d1, d2, g]
    rows = [DHRow(0, 0, -sp.pi / 2, q1), DHRow(l2, l1, 0, sp.pi / 2 + q2)]
    bodies = [
        RigidBody("arm", m1, (0, 0, lc1), sp.diag(Iyy1, Iyy1, 0)),
        RigidBody("pendulum", m2, (lc2 - l2, 0, 0), pendulum_inertia),
    ]
    T1, T2 = dh_chain(rows)
    points = (("base", sp.zeros(3, 1)), ("arm_tip", (T1 * sp.Matrix([0, 0, l1, 1]))[:3, :]),
              ("pendulum_tip", T2[:3, 3]))
    model = MechanicalModel.from_dh(
        "furuta", (q1, q2), (dq1, dq2), rows, bodies, tuple(params),
        gravity=(0, 0, -g), D=sp.diag(d1, d2), B=sp.zeros(2, 0), points=points,
    )
    return DCMotor(joint=0, input_name="V", inductance=inductance).attach(model)


SYSTEM = System(
    id="furuta",
    title="Furuta pendulum with DC motor (voltage input)",
    source="thesis F (UNAM 2020) ch. 2-4; SPEC §2",
    params=PARAMS,
    variants={"thesis": "slender-rod inertias (F §2.2)", "full": "separate Ixx2, Iyy2, Izz2 (Cazzolato & Prime 2011)"},
    build=build,
    parameter_sets={"unam2020": "thesis", "unam2020-full": "full", "qube-servo2": "thesis"},
    equilibria={"hanging": rest, "upright": inverted(1)},
    angles=(0, 1),
    sign_conventions="q2 = 0 hanging, q2 = pi upright; q1, q2 counter-clockwise positive",
    options={"inductance": False},
    input_units={"V": "V"},
    arm_inertia=lambda v: v["m1"] * v["lc1"] ** 2 + v["Iyy1"] + v["Jm"],
    skeleton=(("base", "arm_tip", "pendulum_tip"),),
)
