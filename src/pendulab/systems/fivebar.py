"""Five-bar linkage in the horizontal plane, alone or carrying a compound or spherical pendulum — thesis B (CICESE 2020), SPEC §3.

Geometry (B Fig. 4, eqs. 1–2): links 1, 2 hang from the origin, links 5, 6 from the
base point ``(−Cx, −Cy)``; all planar angles are absolute, counter-clockwise about Z.
The loop closes at the end effector

    U = l1 e(q1) + l2 e(q2) = l5 e(q5) + l6 e(q6) − (Cx, Cy),   e(a) = (cos a, sin a).

Closed form (B eqs. 9–15; eqs. 3–8 are missing from the thesis and rebuilt here): with
``d = (l5 e(q5) − C) − l1 e(q1)`` (end of link 5 minus end of link 1), the loop equation
``|d + l6 e(q6)| = l2`` reads ``β1 sin q6 + β2 cos q6 = β3`` with
``β1 = 2 l6 d_y``, ``β2 = 2 l6 d_x``, ``β3 = l2² − l6² − |d|²``; then
``q6 = 2 atan2(β1 ∓ √(β1² + β2² − β3²), β2 + β3)`` (``−``: the thesis's branch, eq. 13)
and ``q2 = atan2(d_y + l6 sin q6, d_x + l6 cos q6)`` (eq. 15). Real only when
``|d| ∈ [|l2 − l6|, l2 + l6]``; singular when ``l2 l6 sin(q6 − q2) = 0``.

Pendulum (link 3, hollow cylinder l3, r1 < r2, m3) based at U: ``T3 = Td Tc Tb Ta``
(B eqs. 22–25): ``q3`` about X with the thesis's matrix (eq. 23), ``q4`` about Y,
relative to link 2; upright at ``q3 = q4 = 0``, potential ``½ m3 g l3 cos q3 cos q4``.
Planar links are slender rods along their x axes (only ``I_i`` about Z matters).

Systems: ``fivebar`` (η = [q1, q5]), ``fivebar-compound`` (η = [q1, q3, q5], q4 ≡ 0),
``fivebar-spherical`` (η = [q1, q3, q4, q5]); inputs τ1, τ5 (N·m) on q1, q5; viscous
``fv`` and Coulomb ``fc`` friction on the η joints.
"""

from __future__ import annotations

import math

from pendulab.errors import ParameterError
from pendulab.mechanics.compiled import ConstrainedCompiledModel
from pendulab.systems.base import ParamSpec, System, rest

PARAMS = (
    ParamSpec("l1", "m", "link 1 length"),
    ParamSpec("l2", "m", "link 2 length"),
    ParamSpec("l3", "m", "pendulum (cylinder) length"),
    ParamSpec("l5", "m", "link 5 length"),
    ParamSpec("l6", "m", "link 6 length"),
    ParamSpec("m1", "kg", "link 1 mass"),
    ParamSpec("m2", "kg", "link 2 mass"),
    ParamSpec("m3", "kg", "pendulum mass"),
    ParamSpec("m5", "kg", "link 5 mass"),
    ParamSpec("m6", "kg", "link 6 mass"),
    ParamSpec("lc1", "m", "link 1 centre-of-mass distance"),
    ParamSpec("lc2", "m", "link 2 centre-of-mass distance"),
    ParamSpec("lc5", "m", "link 5 centre-of-mass distance"),
    ParamSpec("lc6", "m", "link 6 centre-of-mass distance"),
    ParamSpec("I1", "kg m^2", "link 1 inertia about its centre of mass (Z)"),
    ParamSpec("I2", "kg m^2", "link 2 inertia about its centre of mass (Z)"),
    ParamSpec("I5", "kg m^2", "link 5 inertia about its centre of mass (Z)"),
    ParamSpec("I6", "kg m^2", "link 6 inertia about its centre of mass (Z)"),
    ParamSpec("r1", "m", "pendulum inner radius"),
    ParamSpec("r2", "m", "pendulum outer radius"),
    ParamSpec("cx", "m", "base offset Cx of link 5"),
    ParamSpec("cy", "m", "base offset Cy of link 5"),
    ParamSpec("g", "m/s^2", "gravitational acceleration"),
    ParamSpec("fv1", "N m s/rad", "viscous friction of joint 1", "nonnegative"),
    ParamSpec("fv3", "N m s/rad", "viscous friction of pendulum joint q3", "nonnegative"),
    ParamSpec("fv4", "N m s/rad", "viscous friction of pendulum joint q4", "nonnegative"),
    ParamSpec("fv5", "N m s/rad", "viscous friction of joint 5", "nonnegative"),
    ParamSpec("fc1", "N m", "Coulomb friction of joint 1", "nonnegative"),
    ParamSpec("fc3", "N m", "Coulomb friction of pendulum joint q3", "nonnegative"),
    ParamSpec("fc4", "N m", "Coulomb friction of pendulum joint q4", "nonnegative"),
    ParamSpec("fc5", "N m", "Coulomb friction of joint 5", "nonnegative"),
)

SINGULARITY_TOLERANCE = 1e-3  # |sin(q6 − q2)| below this is refused as (near-)singular


def loop_closure(q1, q5, l1, l2, l5, l6, cx, cy, *, branch: str, sqrt, atan2, cos, sin):
    """``(q2, q6, |d|)`` of the closed loop, written once for SymPy and for floats.

    ``branch``: ``"thesis"`` (the ``−`` root of B eq. 13) or ``"other"``.
    """
    dx = l5 * cos(q5) - cx - l1 * cos(q1)
    dy = l5 * sin(q5) - cy - l1 * sin(q1)
    b1, b2 = 2 * l6 * dy, 2 * l6 * dx
    b3 = l2**2 - l6**2 - dx**2 - dy**2
    root = sqrt(b1**2 + b2**2 - b3**2)
    q6 = 2 * atan2(b1 - root if branch == "thesis" else b1 + root, b2 + b3)
    q2 = atan2(dy + l6 * sin(q6), dx + l6 * cos(q6))
    return q2, q6, sqrt(dx**2 + dy**2)


def build(system_id: str, branch: str = "thesis"):
    """Symbolic closed-chain model of ``system_id`` (decoupled chain + constraints + closure)."""
    import sympy as sp  # deferred: derivation, cold cache only

    from pendulab.mechanics.constraints import ConstrainedModel  # deferred: derivation, cold cache only
    from pendulab.mechanics.kinematics import rot_y, rot_z, translation  # deferred: derivation, cold cache only
    from pendulab.mechanics.lagrange import MechanicalModel, RigidBody  # deferred: derivation, cold cache only

    sym = {s.name: sp.Symbol(s.name, positive=True) for s in PARAMS}
    P = type("P", (), sym)
    q1, q2, q3, q4, q5, q6 = sp.symbols("q1:7")
    dq = dict(zip("123456", sp.symbols("dq1:7")))
    pendulum = system_id != "fivebar"
    spherical = system_id == "fivebar-spherical"

    def rod(name, m, lc, I, frame):
        return RigidBody(name, m, (lc, 0, 0), sp.diag(0, I, I)), frame

    bodies = [
        rod("link1", P.m1, P.lc1, P.I1, rot_z(q1)),
        rod("link2", P.m2, P.lc2, P.I2, translation(P.l1 * sp.cos(q1), P.l1 * sp.sin(q1)) * rot_z(q2)),
        rod("link5", P.m5, P.lc5, P.I5, translation(-P.cx, -P.cy) * rot_z(q5)),
        rod("link6", P.m6, P.lc6, P.I6,
            translation(P.l5 * sp.cos(q5) - P.cx, P.l5 * sp.sin(q5) - P.cy) * rot_z(q6)),
    ]
    names = ["l1", "l2", "l5", "l6", "m1", "m2", "m5", "m6", "lc1", "lc2", "lc5", "lc6",
             "I1", "I2", "I5", "I6", "cx", "cy"]
    q = [q1, q2, q5, q6]
    independent_syms = [q1, q5]
    points = []
    U = sp.Matrix([P.l1 * sp.cos(q1) + P.l2 * sp.cos(q2), P.l1 * sp.sin(q1) + P.l2 * sp.sin(q2), 0])
    if pendulum:
        Td = rot_z(q1)
        Tc = translation(P.l1) * rot_z(q2 - q1)
        # B eq. 23: rotation about X as printed (equal to a rotation by −q3), then the offset l2
        Tb = translation(P.l2) * sp.Matrix([[1, 0, 0, 0], [0, sp.cos(q3), sp.sin(q3), 0],
                                            [0, -sp.sin(q3), sp.cos(q3), 0], [0, 0, 0, 1]])
        Ta = rot_y(q4) if spherical else sp.eye(4)
        # Td·Tc is link 2's frame; simplified first, so that the dynamics carry cos q2 rather than
        # cos q1 cos(q2 − q1) − sin q1 sin(q2 − q1) (a third fewer operations in the generated code)
        T3 = (Td * Tc).applyfunc(sp.trigsimp) * Tb * Ta
        rr = P.r1**2 + P.r2**2
        Ixx = P.m3 * (rr / 4 + P.l3**2 / 12)
        bodies.insert(2, (RigidBody("pendulum", P.m3, (0, 0, P.l3 / 2), sp.diag(Ixx, Ixx, P.m3 * rr / 2)), T3))
        names += ["l3", "m3", "r1", "r2", "g"]
        q = [q1, q2, q3] + ([q4] if spherical else []) + [q5, q6]
        independent_syms = [q1, q3] + ([q4] if spherical else []) + [q5]
        tip = T3 * sp.Matrix([0, 0, P.l3, 1])
        points = [("pendulum_tip", tip[:3, :])]
    qd = [dq[str(s)[1]] for s in q]
    eta_names = [str(s)[1] for s in independent_syms]
    friction_v = [sym[f"fv{k}"] for k in eta_names]
    friction_c = [sym[f"fc{k}"] for k in eta_names]
    decoupled_params = tuple(sym[n] for n in names)
    decoupled = MechanicalModel.from_bodies(
        f"{system_id}-decoupled", tuple(q), tuple(qd), bodies, decoupled_params,
        gravity=(0, 0, -sym["g"]) if pendulum else (0, 0, 0), simplify="inertia",
    )
    phi = sp.Matrix([
        P.l1 * sp.cos(q1) + P.l2 * sp.cos(q2) - P.l5 * sp.cos(q5) - P.l6 * sp.cos(q6) + P.cx,
        P.l1 * sp.sin(q1) + P.l2 * sp.sin(q2) - P.l5 * sp.sin(q5) - P.l6 * sp.sin(q6) + P.cy,
    ])
    q2e, q6e, _ = loop_closure(q1, q5, P.l1, P.l2, P.l5, P.l6, P.cx, P.cy, branch=branch,
                               sqrt=sp.sqrt, atan2=sp.atan2, cos=sp.cos, sin=sp.sin)
    B = sp.zeros(len(independent_syms), 2)
    B[0, 0] = 1
    B[len(independent_syms) - 1, 1] = 1
    A_end = sp.Matrix([P.l1 * sp.cos(q1), P.l1 * sp.sin(q1), 0])
    B_end = sp.Matrix([P.l5 * sp.cos(q5) - P.cx, P.l5 * sp.sin(q5) - P.cy, 0])
    points = [("base1", sp.zeros(3, 1)), ("base5", sp.Matrix([-P.cx, -P.cy, 0])), ("elbow1", A_end),
              ("elbow5", B_end), ("end_effector", U)] + points
    return ConstrainedModel(
        name=system_id, decoupled=decoupled, phi=phi,
        independent=tuple(q.index(s) for s in independent_syms), closure={q2: q2e, q6: q6e},
        params=decoupled_params + tuple(friction_v) + tuple(friction_c), inputs=("tau1", "tau5"),
        B=B, D=sp.diag(*friction_v), coulomb=sp.Matrix(friction_c), points=tuple(points),
    )


def check_state(plant, x) -> None:
    """Refuse configurations outside the workspace or within tolerance of a singularity."""
    v = plant.params.values
    names = plant.state_names
    q1, q5 = x[names.index("q1")], x[names.index("q5")]
    branch = plant.model.options.get("branch", "thesis")
    q2, q6, dist = loop_closure(q1, q5, v["l1"], v["l2"], v["l5"], v["l6"], v["cx"], v["cy"], branch=branch,
                                sqrt=lambda a: math.sqrt(max(a, 0.0)), atan2=math.atan2, cos=math.cos, sin=math.sin)
    lo, hi = abs(v["l2"] - v["l6"]), v["l2"] + v["l6"]
    if not lo <= dist <= hi:
        raise ParameterError(
            f"(q1, q5) = ({q1:.6g}, {q5:.6g}) rad: the five-bar loop cannot close; the distance between the "
            f"ends of links 1 and 5 is {dist:.6g} m, outside the workspace [|l2 - l6|, l2 + l6] = [{lo:.6g}, {hi:.6g}] m")
    s = math.sin(q6 - q2)
    if abs(s) < SINGULARITY_TOLERANCE:
        raise ParameterError(
            f"(q1, q5) = ({q1:.6g}, {q5:.6g}) rad: singular configuration, l2 l6 sin(q6 - q2) = "
            f"{v['l2'] * v['l6'] * s:.3g} m^2 (|sin(q6 - q2)| = {abs(s):.3g} < {SINGULARITY_TOLERANCE})")


def check_params(values: dict) -> None:
    if "r1" in values and "r2" in values and not values["r1"] < values["r2"]:
        raise ParameterError(f"r1 = {values['r1']!r}: the inner radius must be smaller than r2 = {values['r2']!r} m")


def _system(system_id: str, title: str, source: str, equilibrium: str) -> System:
    return System(
        id=system_id, title=title, source=source, params=PARAMS,
        variants={"thesis": "thesis B model (slender planar links, hollow-cylinder pendulum)"},
        build=lambda variant, branch="thesis": build(system_id, branch),
        parameter_sets={"cicese2020": "thesis", "cicese2020-lowfriction": "thesis", "cicese2020-printed": "thesis"}, equilibria={equilibrium: rest},
        angles={"fivebar": (0, 1), "fivebar-compound": (0, 1, 2)}.get(system_id, (0, 1, 2, 3)),
        sign_conventions="planar angles absolute, CCW about Z; q3, q4 relative to link 2 (B eqs. 22-25)",
        options={"branch": "thesis"}, compiled_class=ConstrainedCompiledModel,
        check_state=check_state, check_params=check_params, params_folder="fivebar",
        input_units={"tau1": "N m", "tau5": "N m"},
        skeleton=(("base1", "elbow1", "end_effector", "elbow5", "base5"),)
        + ((("end_effector", "pendulum_tip"),) if system_id != "fivebar" else ()),
    )


FIVEBAR = _system("fivebar", "Five-bar linkage (horizontal plane)", "thesis B §2.7.2, ch. 3-4; SPEC §3", "home")
FIVEBAR_COMPOUND = _system("fivebar-compound", "Five-bar with compound (planar) pendulum",
                           "thesis B §2.7.1, §5.5.2; SPEC §3", "upright")
FIVEBAR_SPHERICAL = _system("fivebar-spherical", "Five-bar with spherical pendulum (hollow cylinder)",
                            "thesis B ch. 2, §5.5.1; SPEC §3", "upright")
