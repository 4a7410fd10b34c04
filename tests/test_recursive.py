"""The recursive derivation (mechanics/recursive.py) against the symbolic Lagrangian one, on every shipped system,
and the invariants every model obeys on trees the symbolic path would take minutes to derive."""

from importlib import resources
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp
from test_analysis import central_differences

from pendulab.analysis.linearize import linearize
from pendulab.io.config import read_toml
from pendulab.mechanics.compiled import CompiledModel
from pendulab.mechanics.kinematics import translation
from pendulab.mechanics.recursive import Tape, TreeBody, TreeJoint, TreeModel
from pendulab.systems import MECHANISMS, get_system, resolve
from pendulab.systems.mechanism import _axis_rotation, _inertia_matrix, _joint_transforms, _sympy

SHIPPED = {"cartpole": "barto1983", "acrobot": "spong1995", "pendubot": "spong1995", "reaction-wheel": "desk"}
FURUTA_FILE = Path(str(resources.files("pendulab.benchmarks"))) / "furuta-dh.toml"


def agree(a, b, rtol=1e-12):
    a, b = np.asarray(a, float), np.asarray(b, float)
    np.testing.assert_allclose(a, b, rtol=rtol, atol=rtol * max(1.0, np.abs(b).max()))


def compare(recursive, symbolic, p, nx, nu, rng, n=8):
    """Every generated function of two compiled models (run as Python) at random states and inputs."""
    r, s = recursive.interpreted, symbolic.interpreted
    p = np.asarray(p)[: len(symbolic.param_names)]  # the values, without either model's derived parameters
    for _ in range(n):
        x, u = rng.uniform(-2.5, 2.5, nx), rng.normal(size=nu)
        for name in ("mass", "coriolis", "gravity", "damping", "input_matrix", "mass_derivative"):
            agree(getattr(r, name)(x, p), getattr(s, name)(x, p))
        if r.point_names == s.point_names:  # a mechanism file's own points (the shipped Furuta names others)
            agree(r.points(x, p), s.points(x, p))
        agree(r.energy(x, p), s.energy(x, p))
        agree(r.rhs(x, u, p), s.rhs(x, u, p))
        for A, B in zip(r.jacobians(x, u, p), s.jacobians(x, u, p)):
            agree(A, B)


def test_tape_names_each_expression_once_and_differentiates_through_its_rows():
    q, v = sp.symbols("q v")
    k = sp.Symbol("k", positive=True)
    t = Tape([q, v])
    s, c = t.let(sp.sin(q)), t.let(sp.cos(q))
    assert t.let(sp.sin(q)) == s and t.let(-sp.sin(q)) == -s  # hash-consed, negation included
    assert t.let(k**2 + 1) == k**2 + 1  # parameters alone stay inline
    e = t.let(s * c * v + k * s)
    assert len(t.rows) == 3
    dq = t.derivative(e, q)
    full = dict(t.rows)
    expand = lambda x: x.xreplace(full).xreplace(full).xreplace(full)  # noqa: E731
    assert sp.simplify(expand(dq) - sp.diff(sp.sin(q) * sp.cos(q) * v + k * sp.sin(q), q)) == 0
    assert t.derivative(e, v) != 0 and t.derivative(k * s, v) == 0


@pytest.mark.parametrize("name", [n if n == "cartpole" else pytest.param(n, marks=pytest.mark.slow)  # SymPy's
                                  for n in sorted(SHIPPED)])  # derivations from scratch: the slow job
def test_shipped_mechanisms_derive_the_same_model_both_ways(name, rng):
    system = get_system(name)
    recursive = system.model()
    assert recursive.options["derivation"] == "recursive"  # the default for mechanism files
    symbolic = system.model(derivation="symbolic")
    p = recursive.plant(SHIPPED[name]).p
    compare(recursive.compiled, symbolic.compiled, p, recursive.compiled.nx, recursive.compiled.nu, rng)


def test_the_furuta_by_its_dh_rows_is_the_shipped_symbolic_furuta(furuta, tmp_path, rng):
    from pendulab.params import as_toml

    (tmp_path / "f.toml").write_text(FURUTA_FILE.read_text() + '[parameter_sets]\nthesis = "thesis.toml"\n')
    values = as_toml(furuta.params, get_system("furuta"))
    (tmp_path / "thesis.toml").write_text(values.replace('variant = "thesis"\n', ""))
    mine = resolve(str(tmp_path / "f.toml"), "thesis")
    compare(mine.compiled, furuta.compiled, furuta.p, 4, 1, rng)
    for inductance in (False, True):  # the DC motor folds into both derivations alike
        a = get_system(str(tmp_path / "f.toml")).model(inductance=inductance).compiled
        b = get_system("furuta").model("thesis", inductance=inductance).compiled
        p = resolve("furuta", "unam2020", inductance=inductance).p
        compare(a, b, p, b.nx, b.nu, rng, n=3)


def test_the_motor_pendulum_as_a_tree_is_the_shipped_pendulum(rng):
    """The characterization rig's lumped J and m g l as a body of mass mgl/g, 1 m below the shaft."""
    shipped = resolve("pendulum", "unam2020-rig")
    v = shipped.params.values
    g = 1e3  # so that the body's own inertia J − mgl/g stays positive
    J, mgl, b, R, km, ke, Jm, bm = sp.symbols("J mgl b R km ke Jm bm", positive=True)
    gg = sp.Symbol("g", positive=True)
    phi, dphi = sp.symbols("phi dphi")
    tree = TreeModel("pendulum-tree", (phi,), (dphi,), (J, mgl, b, gg), (), (),
                     (TreeJoint(-1, "revolute", sp.eye(3), sp.zeros(3, 1), sp.Matrix([0, 1, 0])),),
                     (TreeBody("bob", 0, mgl / gg, sp.Matrix([0, 0, -1]), sp.diag(0, J - mgl / gg, 0)),),
                     sp.Matrix([0, 0, -gg]), sp.Matrix([[b]]), sp.zeros(1, 0), sp.zeros(1, 1), Qz=sp.zeros(1, 1))
    from pendulab.actuators import DCMotor

    compiled = CompiledModel.from_model(DCMotor(joint=0).attach(tree))
    assert compiled.param_names == ("J", "mgl", "b", "g", "R", "km", "ke", "Jm", "bm")
    p = np.array([v["J"], v["mgl"], v["b"], g] + [v[k] for k in ("R", "km", "ke", "Jm", "bm")])
    r, s = compiled.interpreted, shipped.compiled.interpreted
    for _ in range(8):
        x, u = rng.uniform(-3, 3, 2), rng.normal(size=1)
        agree(r.rhs(x, u, p), s.rhs(x, u, shipped.p))
        agree(r.mass(x, p), s.mass(x, shipped.p))
        for A, B in zip(r.jacobians(x, u, p), s.jacobians(x, u, shipped.p)):
            agree(A, B)


def fivebar_tree(code):
    """The decoupled chain of a five-bar model (its generated ``code``) as a tree in relative angles: θ = E q
    (q1, q2 − q1, q3, q4, q5, q6 − q5), link 2 carrying the pendulum (q3 about −X, B eq. 23, then q4 about Y)."""
    names = list(code.FULL_NAMES)
    params = [sp.Symbol(n, positive=True) for n in code.PARAM_NAMES if not n.startswith(("fv", "fc"))]
    P = {str(s): s for s in params}
    z, x, y = sp.Matrix([0, 0, 1]), sp.Matrix([-1, 0, 0]), sp.Matrix([0, 1, 0])
    I3, o = sp.eye(3), sp.zeros(3, 1)
    joints = [TreeJoint(-1, "revolute", I3, o, z), TreeJoint(0, "revolute", I3, sp.Matrix([P["l1"], 0, 0]), z)]
    E = np.zeros((len(names), len(names)))
    E[0, names.index("q1")], E[1, names.index("q2")], E[1, names.index("q1")] = 1, 1, -1
    bodies = [TreeBody("link1", 0, P["m1"], sp.Matrix([P["lc1"], 0, 0]), sp.diag(0, P["I1"], P["I1"])),
              TreeBody("link2", 1, P["m2"], sp.Matrix([P["lc2"], 0, 0]), sp.diag(0, P["I2"], P["I2"]))]
    if "q3" in names:
        joints.append(TreeJoint(1, "revolute", I3, sp.Matrix([P["l2"], 0, 0]), x))
        E[2, names.index("q3")] = 1
        carrier = 2
        if "q4" in names:
            joints.append(TreeJoint(2, "revolute", I3, o, y))
            E[3, names.index("q4")] = 1
            carrier = 3
        rr = P["r1"] ** 2 + P["r2"] ** 2
        Ixx = P["m3"] * (rr / 4 + P["l3"] ** 2 / 12)
        bodies.append(TreeBody("pendulum", carrier, P["m3"], sp.Matrix([0, 0, P["l3"] / 2]),
                               sp.diag(Ixx, Ixx, P["m3"] * rr / 2)))
    k = len(joints)
    joints += [TreeJoint(-1, "revolute", I3, sp.Matrix([-P["cx"], -P["cy"], 0]), z),
               TreeJoint(k, "revolute", I3, sp.Matrix([P["l5"], 0, 0]), z)]
    E[k, names.index("q5")], E[k + 1, names.index("q6")], E[k + 1, names.index("q5")] = 1, 1, -1
    bodies += [TreeBody("link5", k, P["m5"], sp.Matrix([P["lc5"], 0, 0]), sp.diag(0, P["I5"], P["I5"])),
               TreeBody("link6", k + 1, P["m6"], sp.Matrix([P["lc6"], 0, 0]), sp.diag(0, P["I6"], P["I6"]))]
    theta = tuple(sp.Symbol(f"t{i}") for i in range(len(names)))
    gravity = sp.Matrix([0, 0, -P["g"]]) if "g" in P else sp.zeros(3, 1)
    n = len(names)
    tree = TreeModel(code.NAME + "-tree", theta, tuple(sp.Symbol(f"d{t}") for t in theta), tuple(params), (), (),
                     tuple(joints), tuple(bodies), gravity, sp.zeros(n, n), sp.zeros(n, 0), sp.zeros(n, n),
                     Qz=sp.zeros(n, 1))
    return CompiledModel.from_model(tree), E


@pytest.mark.parametrize("name", ["fivebar", "fivebar-compound", "fivebar-spherical"])
def test_the_five_bars_decoupled_chain_as_a_tree_is_the_symbolic_one(name, rng):
    plant = resolve(name, "cicese2020")
    code, p = plant.compiled.interpreted.code, plant.p  # the decoupled pieces on q: mass_q, coriolis_q, gravity_q
    tree, E = fivebar_tree(code)
    pt = np.array([plant.params.values[n] for n in tree.param_names])
    n = E.shape[0]
    for _ in range(8):
        q, qd = rng.uniform(-3, 3, n), rng.uniform(-3, 3, n)
        xq = np.r_[q, qd]
        Mq, Cq, Gq = np.empty((n, n)), np.empty((n, n)), np.empty(n)
        code.mass_q(xq, p, Mq)
        code.coriolis_q(xq, p, Cq)
        code.gravity_q(xq, p, Gq)
        xt = np.r_[E @ q, E @ qd]
        t = tree.interpreted
        agree(E.T @ t.mass(xt, pt) @ E, Mq)
        agree(E.T @ t.gravity(xt, pt), Gq)
        agree(E.T @ (t.coriolis(xt, pt) @ (E @ qd)), Cq @ qd)  # C q̇ is unique (C itself is not)


BRANCHED = """
id = "branched"
gravity = [0, 0, "-g"]
inputs = { tau = "yaw", F = "slide" }
motor = "a"
[parameters]
m0 = { unit = "kg" }
m1 = { unit = "kg" }
m2 = { unit = "kg" }
l = { unit = "m" }
tilt = { unit = "rad", rule = "any" }
g = { unit = "m/s^2" }
b = { unit = "N m s/rad", rule = "nonnegative" }
[[joints]]
name = "yaw"
type = "revolute"
axis = [0, 0, 1]
friction = "b"
[[joints]]
name = "slide"
type = "prismatic"
parent = "yaw"
origin = ["l", 0, 0]
rpy = [0, 0, 0.4]
axis = [0.3, 0, 1]
[[joints]]
name = "tip"
type = "revolute"
dh = { a = "l/3", d = 0.05, alpha = "-pi/3", theta = 0.2 }
[[joints]]
name = "a"
type = "revolute"
parent = "yaw"
origin = ["-l", 0, "l/2"]
rpy = ["tilt", 0.2, 0]
axis = [1, 1, 0]
offset = "tilt"
[[bodies]]
name = "hub"
joint = "yaw"
mass = "m0"
com = [0.01, 0.02, "l/4"]
inertia = [[0.02, 0.001, -0.002], [0.001, 0.03, 0.0005], [-0.002, 0.0005, 0.025]]
[[bodies]]
name = "arm"
joint = "a"
mass = "m1"
com = [0, "l/2", 0.01]
inertia = [[0.004, 0.0002, 0], [0.0002, 0.001, 0.0001], [0, 0.0001, 0.0045]]
[[bodies]]
name = "carriage"
joint = "slide"
mass = "m2"
com = [0.02, 0, 0]
inertia = [0.001, 0.002, 0.0015]
[[bodies]]
name = "flag"
joint = "tip"
mass = "m1"
com = [0, 0.03, "l/5"]
inertia = [[0.002, 0, 0.0001], [0, 0.0015, 0], [0.0001, 0, 0.001]]
[[points]]
name = "flag_tip"
joint = "tip"
at = [0, 0.1, 0]
[equilibria]
rest = {}
[parameter_sets]
one = "one.toml"
"""

BRANCHED_VALUES = """[parameters]
m0 = { value = 1.2, unit = "kg" }
m1 = { value = 0.4, unit = "kg" }
m2 = { value = 0.7, unit = "kg" }
l = { value = 0.3, unit = "m" }
tilt = { value = 0.25, unit = "rad" }
g = { value = 9.81, unit = "m/s^2" }
b = { value = 0.01, unit = "N m s/rad" }
R = { value = 2.0, unit = "ohm" }
km = { value = 0.05, unit = "N m/A" }
ke = { value = 0.05, unit = "V s/rad" }
Jm = { value = 1e-4, unit = "kg m^2" }
bm = { value = 1e-5, unit = "N m s/rad" }
L = { value = 1e-3, unit = "H" }
"""


@pytest.fixture(scope="module")
def branched(tmp_path_factory):
    """A branched tree in 3D: a yaw hub carrying a slide along a skew axis, which carries a DH revolute tip,
    and a tilted arm about a skew axis (DC motor, with inductance or not); full inertia tensors, two
    generalized-force inputs."""
    folder = tmp_path_factory.mktemp("branched")
    (folder / "branched.toml").write_text(BRANCHED)
    (folder / "one.toml").write_text(BRANCHED_VALUES)
    return str(folder / "branched.toml")


def body_jacobian_model(path, params: dict, q):
    """M(q) and G(q) of a mechanism file by body Jacobians, ``M = Σ m Jvᵀ Jv + Jωᵀ R I Rᵀ Jω``, ``G = −Σ m Jvᵀ g``
    (a third formulation: the symbolic path's frames, differentiated once, evaluated numerically), without
    its motor's rotor inertia."""
    data = read_toml(Path(path))
    symbols = {n: sp.Symbol(n) for n in data["parameters"]}
    frames = {"base": sp.eye(4)}
    qs = sp.symbols(f"q0:{len(q)}")
    previous = "base"
    for qk, joint in zip(qs, data["joints"]):
        before, axis, offset, after = _joint_transforms(joint, lambda v: _sympy(v, symbols))
        angle = qk + offset
        motion = _axis_rotation(axis, angle) if joint["type"] == "revolute" else translation(*(axis * angle))
        frames[joint["name"]] = frames[joint.get("parent", previous)] * before * motion * after
        previous = joint["name"]
    values = {symbols[k]: v for k, v in params.items() if k in symbols}
    at = dict(zip(qs, q))
    n = len(q)
    M, G = np.zeros((n, n)), np.zeros(n)
    g = np.array([float(_sympy(v, symbols).subs(values)) for v in data["gravity"]])
    for body in data["bodies"]:
        T = frames[body["joint"]]
        com = sp.Matrix([_sympy(v, symbols) for v in body["com"]])
        r = (T * sp.Matrix([*com, 1]))[:3, :]
        R = T[:3, :3]
        Jv = np.array(r.jacobian(qs).subs(values).subs(at), float)
        Rn = np.array(R.subs(values).subs(at), float)
        Jw = np.zeros((3, n))
        for k in range(n):
            W = Rn.T @ np.array(R.diff(qs[k]).subs(values).subs(at), float)  # body-frame angular velocity per q̇k
            Jw[:, k] = [W[2, 1], W[0, 2], W[1, 0]]
        I = np.array(_inertia_matrix(body["inertia"], lambda v: _sympy(v, symbols)).subs(values), float)
        m = float(_sympy(body["mass"], symbols).subs(values))
        M += m * Jv.T @ Jv + Jw.T @ I @ Jw
        G -= m * Jv.T @ g
    return M, G


def test_a_branched_3d_tree_agrees_with_body_jacobians(branched, rng):
    plant = resolve(branched, "one")
    v = plant.params.values
    c = plant.compiled.interpreted
    nq = c.nq
    for _ in range(3):
        q = rng.uniform(-2, 2, nq)
        M, G = body_jacobian_model(branched, v, q)
        M[3, 3] += v["Jm"]  # the motor's rotor on joint a
        x = np.r_[q, np.zeros(nq)]
        agree(c.mass(x, plant.p), M)
        agree(c.gravity(x, plant.p), G)


def test_invariants_of_a_branched_3d_tree(branched, rng):
    plant = resolve(branched, "one").interpreted  # one-off evaluations: the generated code run as Python
    c, p = plant.compiled, plant.p
    for _ in range(10):  # Ṁ − 2C skew-symmetric; C q̇ + G the bias force of recursive Newton–Euler
        x = rng.uniform(-3, 3, plant.nx)
        N = c.mass_derivative(x, p) - 2 * c.coriolis(x, p)
        np.testing.assert_allclose(N + N.T, 0.0, atol=1e-12)
        F = np.empty(c.nq)
        c.code.force(x, np.zeros(plant.nu), p, F)
        nq = c.nq
        qd = x[nq:2 * nq]
        agree(-F - c.damping(x, p) @ qd, c.coriolis(x, p) @ qd + c.gravity(x, p))
    frictionless = plant.model.plant(plant.params.with_values(b=0.0, bm=0.0, ke=0.0)).interpreted
    x0 = np.r_[rng.uniform(-1, 1, plant.compiled.nq), rng.uniform(-1, 1, plant.compiled.nq)]
    sol = solve_ivp(lambda t, x: frictionless.rhs(x, np.zeros(plant.nu)), (0.0, 1.0), x0, method="DOP853", rtol=1e-11,
                    atol=1e-11, t_eval=np.linspace(0, 1, 11))
    E = np.array([frictionless.energy(x) for x in sol.y.T])
    assert np.abs(E - E[0]).max() / np.abs(E).max() < 1e-9
    x, u = np.r_[rng.uniform(-1, 1, 4), rng.uniform(-1, 1, 4)], rng.normal(size=plant.nu)
    A, B = plant.jacobians(x, u)
    An, Bn = central_differences(plant, x, u)
    np.testing.assert_allclose(A, An, rtol=1e-6, atol=1e-6 * np.abs(A).max())
    np.testing.assert_allclose(B, Bn, rtol=1e-6, atol=1e-6 * np.abs(B).max())


def test_a_long_chain_linearizes_and_keeps_its_invariants(tmp_path, rng):
    """Six links on a cart (7 DOF), derived in seconds: its linearization against finite differences, the
    skew-symmetry of Ṁ − 2C, and an upright equilibrium that is one."""
    from pendulab.benchmarks.derivation import write_chain

    path = write_chain(tmp_path, 7)
    plant = resolve(str(path), "default").interpreted
    lin = linearize(plant, "upright")
    A, B = central_differences(plant, lin.x_eq, lin.u_eq)
    np.testing.assert_allclose(lin.A, A, rtol=1e-6, atol=1e-6 * np.abs(A).max())
    np.testing.assert_allclose(lin.B, B, rtol=1e-6, atol=1e-6 * np.abs(B).max())
    c = plant.compiled
    x = rng.uniform(-1, 1, plant.nx)
    N = c.mass_derivative(x, plant.p) - 2 * c.coriolis(x, plant.p)
    np.testing.assert_allclose(N + N.T, 0.0, atol=1e-10)


def test_shipped_mechanism_files_are_read_by_the_recursive_path():
    for name in SHIPPED:
        assert (MECHANISMS / name / "mechanism.toml").is_file()
        assert get_system(name).options["derivation"] == "recursive"
