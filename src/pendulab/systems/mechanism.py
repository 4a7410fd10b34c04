"""Mechanisms described in TOML files: a user's own open chain, derived like the shipped systems.

A mechanism file declares parameters (unit, meaning, rule), joints (revolute or prismatic, placed
by a DH row or by a frame), bodies (mass, centre of mass, inertia tensor about the centre of mass,
in the frame of the joint that carries them), the gravity vector, the actuated joints (a
generalized force input, or the DC motor of :mod:`pendulab.actuators`), viscous friction and named
equilibria. :func:`load_mechanism` checks the file without SymPy and returns a
:class:`~pendulab.systems.base.System`; its model is derived by the same Lagrangian core
(:mod:`pendulab.mechanics.lagrange`), generated and cached by the same code generator and run by
the same compiled loop as the shipped systems. The format is in docs/mechanisms.md.

Frames: joint ``k``'s frame is its parent's frame (the previous joint's; ``base`` for the first)
times, by frames, ``Trans(origin) · Rz(rpy[2]) Ry(rpy[1]) Rx(rpy[0]) · Motion(q + offset)``,
``Motion`` a rotation about (revolute) or a translation along (prismatic) the unit ``axis``; or,
by DH, the standard row ``Rz(θ) Tz(d) Tx(a) Rx(α)`` with ``q`` added to ``θ`` (revolute) or to ``d``
(prismatic). Values are numbers or expressions of the declared parameters (``+ - * / **``,
``sin cos sqrt``, ``pi``).
"""

from __future__ import annotations

import ast
import math
from functools import partial
from pathlib import Path

from pendulab.errors import ConfigError, unknown_key_error
from pendulab.io.config import NUMBER, Key, Mapping, read_toml, validate
from pendulab.systems.base import MOTOR_PARAMS, ParamSpec, System

EXPR = (NUMBER, str)  # a number, or an expression of the declared parameters
VECTOR = [EXPR]  # [x, y, z]
RULES = ("positive", "nonnegative", "any")
DH_KEYS = ("a", "d", "alpha", "theta")
DH = {k: Key(EXPR, what, unit, 0) for k, what, unit in (
    ("a", "link length: translation along the new X", "m"), ("d", "link offset: translation along the old Z", "m"),
    ("alpha", "link twist: rotation about the new X", "rad"), ("theta", "joint angle offset: rotation about Z", "rad"))}
PARAMETER = {
    "unit": Key(str, "its SI unit, e.g. 'kg', 'm', 'kg m^2', 'N m s/rad' (required)"),
    "description": Key(str, "what it is (default: its name)"),
    "rule": Key(str, "what physics demands: 'positive', 'nonnegative' or 'any'", "", "positive"),
}
JOINT = {
    "name": Key(str, "the joint's coordinate: the state holds it and its rate d<name> (required)"),
    "type": Key(str, "'revolute' (an angle, rad) or 'prismatic' (a length, m) (required)"),
    "parent": Key(str, "the joint whose frame carries this one ('base' for the ground; default: the joint "
                  "before it)"),
    "origin": Key(VECTOR, "where the joint sits in its parent's frame", "m", [0, 0, 0]),
    "rpy": Key(VECTOR, "fixed rotation Rz(rpy[2]) Ry(rpy[1]) Rx(rpy[0]) applied before the motion", "rad",
               [0, 0, 0]),
    "axis": Key([NUMBER], "the joint's axis in its frame, numbers (required unless dh is given)"),
    "offset": Key(EXPR, "the motion is by coordinate + offset", "rad or m", 0),
    "dh": Key(DH, "instead of origin/rpy/axis/offset: one standard Denavit–Hartenberg row Rz(θ) Tz(d) Tx(a) Rx(α), "
              "the coordinate added to theta (revolute) or d (prismatic)"),
    "friction": Key(EXPR, "viscous friction on the joint", "N m s/rad or N s/m", 0),
}
BODY = {
    "name": Key(str, "the body's name (required)"),
    "joint": Key(str, "the joint whose frame (after its motion) carries the body (required)"),
    "mass": Key(EXPR, "mass (required)", "kg"),
    "com": Key(VECTOR, "centre of mass in the joint's frame (required)", "m"),
    "inertia": Key(list, "inertia tensor about the centre of mass, in the joint's frame: principal moments "
                   "[Ixx, Iyy, Izz] or a 3×3 matrix (required)", "kg m^2"),
}
POINT = {
    "name": Key(str, "the point's name (required)"),
    "joint": Key(str, "the joint whose frame carries it", "", "base"),
    "at": Key(VECTOR, "its position in that frame", "m", [0, 0, 0]),
}
MECHANISM = {
    "id": Key(str, "the system's name (default: the file's stem)"),
    "title": Key(str, "a title, shown by `pendulab models`"),
    "source": Key(str, "where the mechanism comes from"),
    "sign_conventions": Key(str, "the coordinates' zeros and signs, in words"),
    "gravity": Key(VECTOR, "the gravitational acceleration in the base frame", "m/s^2", [0, 0, 0]),
    "inputs": Key(Mapping(str), "input name = the joint it drives: a force (N) on a prismatic joint, a torque "
                  "(N m) on a revolute one"),
    "motor": Key(str, "a revolute joint driven by pendulab's DC motor (input V; adds the parameters R, km, ke, Jm, "
                 "bm and L)"),
    "parameters": Key(Mapping(PARAMETER), "every parameter the expressions use, by name (required)"),
    "joints": Key([JOINT], "the joints in order: the generalized coordinates (at least one)"),
    "bodies": Key([BODY], "the rigid bodies (at least one)"),
    "points": Key([POINT], "points drawn by `pendulab animate` beside the joints"),
    "equilibria": Key(Mapping(Mapping(EXPR)), "named operating points: name = { joint = value, ... }, the others 0 "
                      "(value: a number, pi, -pi, pi/2 or -pi/2)"),
    "parameter_sets": Key(Mapping(str), "set name = parameter file, relative to this file"),
    "skeleton": Key(list, "polylines of point names drawn by `pendulab animate` (default: base, the joints, the "
                    "points in order)"),
}
JOINT_TYPES = ("revolute", "prismatic")
FUNCTIONS = ("sin", "cos", "sqrt")
MOTOR_NAMES = {s.name for s in MOTOR_PARAMS}


def is_mechanism_file(name) -> bool:
    """Whether a model name is the path of a mechanism file (not a registered system's name)."""
    return str(name).endswith(".toml") or Path(str(name)).is_file()


def load_mechanism(path, registered: bool = False) -> System:
    """The :class:`System` described by the mechanism file at ``path`` (checked, not yet derived); a
    ``registered`` (shipped) one is found again by its id, a user's by the file's absolute path."""
    path = Path(path)
    text = _read_text(path)
    data = read_toml(path)
    return mechanism_system(data, str(path), path.parent, text, ref="" if registered else str(path.resolve()))


def _read_text(path: Path) -> str:
    try:
        return path.read_text()
    except (FileNotFoundError, IsADirectoryError, PermissionError, UnicodeDecodeError):
        return ""  # read_toml names the problem


def mechanism_system(data: dict, where: str, folder: Path, text: str, ref: str = "") -> System:
    """Check a parsed mechanism file and build its System (``folder`` holds its parameter sets; ``ref``: what
    finds it again, "" for a shipped one, found by its id). A user's file is checked against
    :data:`MECHANISM`; the shipped ones are checked by the test suite instead, so importing the registry
    imports no pydantic. The references between its tables are checked either way."""
    if ref:
        validate(data, MECHANISM, where)
    ident = data.get("id", Path(where).stem)
    if not ident.replace("-", "").replace("_", "").isalnum():
        raise ConfigError(f"{where}: id = {ident!r}: must be a name of letters, digits, '-' and '_'")
    params = _parameters(data, where)
    joints = data.get("joints", [])
    if not joints:
        raise ConfigError(f"{where}: joints = []: a mechanism needs at least one joint ([[joints]] tables)")
    names: list[str] = []
    for k, joint in enumerate(joints):
        field = f"{where}: joints[{k}]"
        name = _name(joint, field)
        if name in names or name == "base":
            raise ConfigError(f"{field}.name = {name!r}: must be unique and not 'base'")
        if joint.get("type") not in JOINT_TYPES:
            raise ConfigError(f"{field}.type = {joint.get('type')!r}: must be one of {', '.join(JOINT_TYPES)}")
        parent = joint.get("parent", names[-1] if names else "base")
        if parent != "base" and parent not in names:
            raise ConfigError(f"{field}.parent = {parent!r}: must be 'base' or a joint listed before it "
                              f"({', '.join(names) or 'none yet'})")
        if "dh" in joint:
            if any(key in joint for key in ("origin", "rpy", "axis", "offset")):
                raise ConfigError(f"{field}: give its frame by dh or by origin/rpy/axis/offset, not both")
            if parent != (names[-1] if names else "base"):
                raise ConfigError(f"{field}.parent = {parent!r}: a DH row follows the joint before it")
            for key in DH_KEYS:
                _expr(joint["dh"].get(key, 0), params, f"{field}.dh.{key}")
        else:
            _vector(joint.get("origin", [0, 0, 0]), params, f"{field}.origin")
            _vector(joint.get("rpy", [0, 0, 0]), params, f"{field}.rpy")
            _expr(joint.get("offset", 0), params, f"{field}.offset")
            _axis(joint.get("axis"), f"{field}.axis")
        if "friction" in joint:
            _expr(joint["friction"], params, f"{field}.friction")
        names.append(name)
    inputs = data.get("inputs", {})
    for input_name, joint in inputs.items():
        if not input_name.isidentifier() or input_name == "V" and "motor" in data:
            raise ConfigError(f"{where}: inputs.{input_name}: must be a name, other than the motor's 'V'")
        if joint not in names:
            raise ConfigError(f"{where}: inputs.{input_name} = {joint!r}: the actuated joint must be one of the "
                              f"joints ({', '.join(names)})")
    motor = data.get("motor")
    if motor is not None:
        if motor not in names or joints[names.index(motor)]["type"] != "revolute":
            raise ConfigError(f"{where}: motor = {motor!r}: the DC motor's joint must be one of the revolute joints "
                              f"({', '.join(n for n, j in zip(names, joints) if j['type'] == 'revolute')})")
        if motor in inputs.values():
            raise ConfigError(f"{where}: motor = {motor!r}: that joint already has an input in [inputs]")
    if not inputs and motor is None:
        raise ConfigError(f"{where}: nothing is actuated: give [inputs] (input name = 'joint') or motor = 'joint'")
    if len(set(inputs.values())) != len(inputs):
        raise ConfigError(f"{where}: inputs = {inputs!r}: one input per joint")
    bodies = data.get("bodies", [])
    if not bodies:
        raise ConfigError(f"{where}: bodies = []: a mechanism needs at least one body ([[bodies]] tables)")
    body_names: list[str] = []
    for k, body in enumerate(bodies):
        field = f"{where}: bodies[{k}]"
        name = _name(body, field)
        if name in body_names:
            raise ConfigError(f"{field}.name = {name!r}: must be unique (bodies[{body_names.index(name)}] has it)")
        body_names.append(name)
        if body.get("joint") not in names:
            raise ConfigError(f"{field}.joint = {body.get('joint')!r}: must be one of the joints ({', '.join(names)})")
        for key in ("mass", "com", "inertia"):
            if key not in body:
                raise ConfigError(f"{field}: {key} is required")
        _expr(body["mass"], params, f"{field}.mass")
        _vector(body["com"], params, f"{field}.com")
        _inertia(body["inertia"], params, f"{field}.inertia")
    _vector(data.get("gravity", [0, 0, 0]), params, f"{where}: gravity")
    points = data.get("points", [])
    for k, point in enumerate(points):
        field = f"{where}: points[{k}]"
        _name(point, field)
        if point.get("joint", "base") not in ["base", *names]:
            raise ConfigError(f"{field}.joint = {point['joint']!r}: must be 'base' or a joint ({', '.join(names)})")
        _vector(point.get("at", [0, 0, 0]), params, f"{field}.at")
    point_names = ["base", *names, *(p["name"] for p in points)]
    skeleton = data.get("skeleton", [point_names])
    for line in skeleton if isinstance(skeleton, list) else [skeleton]:
        if not isinstance(line, list) or any(n not in point_names for n in line):
            raise ConfigError(f"{where}: skeleton = {skeleton!r}: must be lists of point names ({', '.join(point_names)})")
    equilibria = data.get("equilibria", {})
    for eq, coords in equilibria.items():
        for key, value in coords.items():
            if key not in names:
                raise unknown_key_error(ConfigError, f"{where}: equilibria.{eq}", key, names)
            _number(value, f"{where}: equilibria.{eq}.{key}")
    sets = data.get("parameter_sets", {})
    if motor is not None and MOTOR_NAMES & set(params):
        raise ConfigError(f"{where}: parameters {sorted(MOTOR_NAMES & set(params))} come with the DC motor "
                          f"(motor = {motor!r}): do not declare them")
    used = _names_used(data)
    unused = [n for n in params if n not in used]
    if unused:
        raise ConfigError(f"{where}: parameters {unused} are declared but no expression uses them")
    specs = tuple(ParamSpec(n, s["unit"], s.get("description", n), s.get("rule", "positive")) for n, s in params.items())
    if motor is not None:
        specs += MOTOR_PARAMS
    nq = len(names)
    return System(
        id=ident,
        title=data.get("title", ident),
        source=data.get("source", where),
        params=specs,
        variants={"file": f"as described in {Path(where).name}"},
        build=partial(build, data, params),
        parameter_sets={name: "file" for name in sets},
        parameter_files={name: folder / file for name, file in sets.items()},
        equilibria={eq: partial(_equilibrium, [_number(c.get(n, 0), "") for n in names], nq)
                    for eq, c in equilibria.items()},
        angles=tuple(k for k, j in enumerate(joints) if j["type"] == "revolute"),
        sign_conventions=data.get("sign_conventions", ""),
        options={"derivation": "recursive", **({"inductance": False} if motor is not None else {})},
        skeleton=tuple(tuple(line) for line in skeleton),
        definition=text,
        file=where,
        ref=ref,
        input_units={**{n: "N" if joints[names.index(j)]["type"] == "prismatic" else "N m" for n, j in inputs.items()},
                     **({"V": "V"} if motor is not None else {})},
    )


def _equilibrium(q: list[float], nq: int, nx: int):
    import numpy as np  # deferred: a mechanism file is checked without NumPy

    x = np.zeros(nx)
    x[:nq] = q
    return x


# --- checks (no SymPy) --------------------------------------------------------------------


def _name(table: dict, field: str) -> str:
    name = table.get("name")
    if not isinstance(name, str) or not name.isidentifier():
        raise ConfigError(f"{field}.name = {name!r}: must be a name (letters, digits, '_')")
    return name


def _parameters(data: dict, where: str) -> dict:
    params = data.get("parameters", {})
    if not params:
        raise ConfigError(f"{where}: needs a [parameters] table (name = {{ unit = ..., description = ..., rule = ... }})")
    for name, spec in params.items():
        field = f"{where}: parameters.{name}"
        if not name.isidentifier() or name in ("pi", *FUNCTIONS):
            raise ConfigError(f"{field}: {name!r} cannot name a parameter")
        if "unit" not in spec:
            raise ConfigError(f"{field}.unit: every parameter needs its SI unit, e.g. 'kg'")
        if spec.get("rule", "positive") not in RULES:
            raise ConfigError(f"{field}.rule = {spec['rule']!r}: must be one of {', '.join(RULES)}")
    return params


def _expr(value, params: dict, field: str) -> None:
    """A number, or an expression of the declared parameters that :func:`_sympy` can convert."""
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise ConfigError(f"{field} = {value!r}: must be a number or an expression of the parameters")
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(f"{field} = {value!r}: must be a finite number")
    if isinstance(value, str):
        try:
            tree = ast.parse(value, mode="eval")
        except SyntaxError:
            raise ConfigError(f"{field} = {value!r}: not an expression") from None
        for node in ast.walk(tree):
            if isinstance(node, ast.Name) and node.id not in params and node.id not in ("pi", *FUNCTIONS):
                raise unknown_key_error(ConfigError, f"{field} = {value!r}: name", node.id, [*params, "pi"])
            if not isinstance(node, _ALLOWED):
                raise ConfigError(f"{field} = {value!r}: only numbers, parameters, pi, + - * / ** and "
                                  f"{', '.join(FUNCTIONS)} are allowed")
            if isinstance(node, ast.Call) and not (isinstance(node.func, ast.Name) and node.func.id in FUNCTIONS
                                                   and len(node.args) == 1 and not node.keywords):
                raise ConfigError(f"{field} = {value!r}: only {', '.join(FUNCTIONS)} of one argument may be called")


_ALLOWED = (ast.Expression, ast.BinOp, ast.UnaryOp, ast.Constant, ast.Name, ast.Load, ast.Call, ast.Add, ast.Sub,
            ast.Mult, ast.Div, ast.Pow, ast.USub, ast.UAdd)


def _vector(value, params: dict, field: str) -> None:
    if not isinstance(value, list) or len(value) != 3:
        raise ConfigError(f"{field} = {value!r}: must be 3 numbers or expressions [x, y, z]")
    for k, v in enumerate(value):
        _expr(v, params, f"{field}[{k}]")


def _axis(value, field: str) -> None:
    if not isinstance(value, list) or len(value) != 3 or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value):
        raise ConfigError(f"{field} = {value!r}: must be 3 numbers, the joint axis in its frame (e.g. [0, 0, 1])")
    if math.hypot(*value) == 0:
        raise ConfigError(f"{field} = {value!r}: must not be zero")


def _inertia(value, params: dict, field: str) -> None:
    if isinstance(value, list) and len(value) == 3 and all(isinstance(r, list) for r in value):
        for i, row in enumerate(value):
            _vector(row, params, f"{field}[{i}]")
    else:
        _vector(value, params, field + " (principal moments [Ixx, Iyy, Izz], or a 3×3 tensor)")


def _number(value, field: str) -> float:
    """An equilibrium coordinate: a number, or 'pi' times a number."""
    if isinstance(value, str):
        text = value.replace(" ", "")
        for frac, mult in (("pi", 1.0), ("-pi", -1.0), ("pi/2", 0.5), ("-pi/2", -0.5)):
            if text == frac:
                return mult * math.pi
    elif isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value):
        return float(value)
    raise ConfigError(f"{field} = {value!r}: must be a finite number, or 'pi', '-pi', 'pi/2', '-pi/2'")


def _names_used(data: dict) -> set[str]:
    """Every name that some expression of the file uses."""
    found: set[str] = set()

    def visit(value):
        if isinstance(value, str):
            try:
                found.update(n.id for n in ast.walk(ast.parse(value, mode="eval")) if isinstance(n, ast.Name))
            except SyntaxError:
                pass
        elif isinstance(value, list):
            for v in value:
                visit(v)
        elif isinstance(value, dict):
            for v in value.values():
                visit(v)

    for key in ("gravity", "joints", "bodies"):
        visit(data.get(key, []))
    return found


# --- derivation (SymPy; cold cache only) --------------------------------------------------


def _sympy(value, symbols: dict):
    """A checked number or expression as a SymPy expression (integers and decimals kept exact)."""
    import sympy as sp  # deferred: derivation, cold cache only

    if not isinstance(value, str):
        return sp.nsimplify(value) if isinstance(value, int) or float(value).is_integer() else sp.Float(value)

    def conv(node):
        if isinstance(node, ast.Expression):
            return conv(node.body)
        if isinstance(node, ast.Constant):
            return _sympy(node.value, symbols)
        if isinstance(node, ast.Name):
            return sp.pi if node.id == "pi" else symbols[node.id]
        if isinstance(node, ast.UnaryOp):
            return -conv(node.operand) if isinstance(node.op, ast.USub) else conv(node.operand)
        if isinstance(node, ast.Call):
            return getattr(sp, node.func.id)(conv(node.args[0]))
        a, b = conv(node.left), conv(node.right)
        return {ast.Add: sp.Add, ast.Sub: lambda a, b: a - b, ast.Mult: sp.Mul, ast.Div: lambda a, b: a / b,
                ast.Pow: sp.Pow}[type(node.op)](a, b)

    return conv(ast.parse(value, mode="eval"))


def build(data: dict, params: dict, variant: str = "file", inductance: bool = False, derivation: str = "recursive"):
    """Model of a checked mechanism file (with its DC motor folded in, if it has one): by default a
    :class:`~pendulab.mechanics.recursive.TreeModel` (recursive algorithms, polynomial cost); with
    ``derivation = "symbolic"`` the Lagrangian :class:`~pendulab.mechanics.lagrange.MechanicalModel`
    (simplified formulas, whose cost grows about 7× per joint: the two agree to rounding)."""
    import sympy as sp  # deferred: derivation, cold cache only

    from pendulab.actuators import DCMotor  # deferred: derivation, cold cache only

    if derivation not in DERIVATIONS:
        raise ConfigError(f"derivation = {derivation!r}: must be one of {', '.join(DERIVATIONS)}")
    assumptions = {"positive": {"positive": True}, "nonnegative": {"nonnegative": True}, "any": {"real": True}}
    symbols = {n: sp.Symbol(n, **assumptions[s.get("rule", "positive")]) for n, s in params.items()}
    S = partial(_sympy, symbols=symbols)
    joints = data["joints"]
    q = tuple(sp.Symbol(j["name"]) for j in joints)
    qd = tuple(sp.Symbol("d" + j["name"]) for j in joints)
    names = [j["name"] for j in joints]
    D = sp.diag(*[S(j.get("friction", 0)) for j in joints])
    inputs = data.get("inputs", {})
    B = sp.zeros(len(joints), len(inputs))
    for col, joint in enumerate(inputs.values()):
        B[names.index(joint), col] = 1
    gravity = tuple(S(v) for v in data.get("gravity", [0, 0, 0]))
    build_model = _tree if derivation == "recursive" else _lagrangian
    model = build_model(data, S, q, qd, tuple(symbols.values()), gravity, D, B)
    if "motor" not in data:
        return model
    return DCMotor(joint=names.index(data["motor"]), input_name="V", inductance=inductance).attach(model)


DERIVATIONS = ("recursive", "symbolic")


def _joint_transforms(joint: dict, S):
    """A joint's frame as ``before · motion(q) · after``: ``(before, axis, offset, after)``, the
    transforms homogeneous 4×4 (parameters only) and the motion a rotation by ``q + offset`` about
    the unit ``axis`` (revolute) or a translation along it (prismatic)."""
    import sympy as sp  # deferred: derivation, cold cache only

    from pendulab.mechanics.kinematics import rot_x, rot_y, rot_z, translation  # deferred: derivation

    revolute = joint["type"] == "revolute"
    if "dh" in joint:  # Rz(θ + q) Tz(d) Tx(a) Rx(α), or Rz(θ) Tz(d + q) Tx(a) Rx(α)
        dh = {key: S(joint["dh"].get(key, 0)) for key in DH_KEYS}
        z = sp.Matrix([0, 0, 1])
        if revolute:
            return sp.eye(4), z, dh["theta"], translation(z=dh["d"]) * translation(x=dh["a"]) * rot_x(dh["alpha"])
        return rot_z(dh["theta"]), z, dh["d"], translation(x=dh["a"]) * rot_x(dh["alpha"])
    origin = [S(v) for v in joint.get("origin", [0, 0, 0])]
    rx, ry, rz = (S(v) for v in joint.get("rpy", [0, 0, 0]))
    axis = sp.Matrix([sp.nsimplify(v) for v in joint["axis"]])
    axis = axis / sp.sqrt((axis.T * axis)[0])
    return translation(*origin) * rot_z(rz) * rot_y(ry) * rot_x(rx), axis, S(joint.get("offset", 0)), sp.eye(4)


def _tree(data: dict, S, q, qd, params, gravity, D, B):
    """The :class:`~pendulab.mechanics.recursive.TreeModel` of a mechanism file: each link's frame is
    its joint's frame before the fixed transform that follows the motion (a DH row's ``Tz Tx Rx``),
    which moves into its bodies, points and children."""
    import sympy as sp  # deferred: derivation, cold cache only

    from pendulab.mechanics.recursive import TreeBody, TreeJoint, TreeModel  # deferred: derivation

    names = [j["name"] for j in data["joints"]]
    joints, after = [], {"base": sp.eye(4)}
    for joint in data["joints"]:
        parent = joint.get("parent", names[len(joints) - 1] if joints else "base")
        before, axis, offset, later = _joint_transforms(joint, S)
        fixed = after[parent] * before
        joints.append(TreeJoint(names.index(parent) if parent != "base" else -1, joint["type"], fixed[:3, :3],
                                fixed[:3, 3], axis, offset))
        after[joint["name"]] = later

    def on_link(name, at):  # a position in joint `name`'s frame, in its link's frame
        return (after[name] * sp.Matrix([*at, 1]))[:3, :]

    bodies, inertias = [], []
    for body in data["bodies"]:
        inertia = _inertia_matrix(body["inertia"], S)
        R = after[body["joint"]][:3, :3]
        bodies.append(TreeBody(body["name"], names.index(body["joint"]), S(body["mass"]),
                               on_link(body["joint"], [S(v) for v in body["com"]]), R * inertia * R.T))
        inertias.append((body["name"], inertia))
    points = [("base", -1, sp.zeros(3, 1))] + [(n, k, on_link(n, [0, 0, 0])) for k, n in enumerate(names)]
    for point in data.get("points", []):
        joint = point.get("joint", "base")
        at = [S(v) for v in point.get("at", [0, 0, 0])]
        points.append((point["name"], -1, sp.Matrix(at)) if joint == "base"
                      else (point["name"], names.index(joint), on_link(joint, at)))
    n = len(q)
    return TreeModel(data.get("id", "mechanism"), q, qd, params, tuple(data.get("inputs", {})),
                     tuple(sp.Symbol(f"u_{s}") for s in data.get("inputs", {})), tuple(joints), tuple(bodies),
                     sp.Matrix(gravity), D, B, sp.zeros(n, n), Qz=sp.zeros(n, 1), inertias=tuple(inertias),
                     points=tuple(points))


def _inertia_matrix(I, S):
    """A body's inertia tensor: a 3×3 matrix, or the principal moments on the diagonal."""
    import sympy as sp  # deferred: derivation, cold cache only

    return sp.Matrix([[S(v) for v in row] for row in I]) if isinstance(I[0], list) else sp.diag(*[S(v) for v in I])


def _lagrangian(data: dict, S, q, qd, params, gravity, D, B):
    """The :class:`~pendulab.mechanics.lagrange.MechanicalModel` of a mechanism file: the bodies' energies on
    their joints' frames, differentiated and simplified by SymPy."""
    import sympy as sp  # deferred: derivation, cold cache only

    from pendulab.mechanics.kinematics import DHRow, rot_x, rot_y, rot_z, translation  # deferred: derivation
    from pendulab.mechanics.lagrange import MechanicalModel, RigidBody  # deferred: derivation, cold cache only

    frames = {"base": sp.eye(4)}
    previous = "base"
    for qk, joint in zip(q, data["joints"]):
        revolute = joint["type"] == "revolute"
        if "dh" in joint:
            dh = {key: S(joint["dh"].get(key, 0)) for key in DH_KEYS}
            row = DHRow(dh["a"], dh["d"] + (0 if revolute else qk), dh["alpha"], dh["theta"] + (qk if revolute else 0))
            frame = frames[previous] * row.transform()
        else:
            origin = [S(v) for v in joint.get("origin", [0, 0, 0])]
            rx, ry, rz = (S(v) for v in joint.get("rpy", [0, 0, 0]))
            axis = sp.Matrix([sp.nsimplify(v) for v in joint["axis"]])
            axis = axis / sp.sqrt((axis.T * axis)[0])
            motion = qk + S(joint.get("offset", 0))
            frame = frames[joint.get("parent", previous)] * translation(*origin) * rot_z(rz) * rot_y(ry) * rot_x(rx)
            frame = frame * (_axis_rotation(axis, motion) if revolute else translation(*(axis * motion)))
        frames[joint["name"]] = frame
        previous = joint["name"]
    names = [j["name"] for j in data["joints"]]
    bodies = []
    for body in data["bodies"]:
        inertia = _inertia_matrix(body["inertia"], S)
        rigid = RigidBody(body["name"], S(body["mass"]), tuple(S(v) for v in body["com"]), inertia)
        bodies.append((rigid, frames[body["joint"]]))
    points = [(n, frames[n][:3, 3]) for n in ["base", *names]]
    points += [(p["name"], (frames[p.get("joint", "base")] * sp.Matrix([*(S(v) for v in p.get("at", [0, 0, 0])), 1]))[:3, :])
               for p in data.get("points", [])]
    return MechanicalModel.from_bodies(data.get("id", "mechanism"), q, qd, bodies, params, gravity=gravity, D=D, B=B,
                                       inputs=tuple(data.get("inputs", {})), points=tuple(points))


def _axis_rotation(axis, angle):
    """Homogeneous rotation by ``angle`` about the unit ``axis`` (Rodrigues), exact for the coordinate axes."""
    import sympy as sp  # deferred: derivation, cold cache only

    from pendulab.mechanics.kinematics import rot_x, rot_y, rot_z  # deferred: derivation, cold cache only

    for k, rot in enumerate((rot_x, rot_y, rot_z)):
        if axis[k] != 0 and all(axis[i] == 0 for i in range(3) if i != k):
            return rot(angle if axis[k] > 0 else -angle)
    K = sp.Matrix([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    R = sp.eye(3) + sp.sin(angle) * K + (1 - sp.cos(angle)) * K * K
    T = sp.eye(4)
    T[:3, :3] = R
    return T
