"""Mechanism files (issue 15): the shipped cart-pole, acrobot, pendubot and reaction wheel against closed forms
and the invariants every model obeys; a user's file through the CLI; every malformed file a clear error."""

import json
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from test_analysis import central_differences
from test_cli import cli

from pendulab.analysis.linearize import linearize
from pendulab.errors import ConfigError, ParameterError, PendulabError
from pendulab.systems import MECHANISMS, get_system, load_mechanism, resolve

SHIPPED = {"cartpole": "barto1983", "acrobot": "spong1995", "pendubot": "spong1995", "reaction-wheel": "desk"}
FRICTION = {"cartpole": ("bc", "bp"), "acrobot": ("b1", "b2"), "pendubot": ("b1", "b2"),
            "reaction-wheel": ("bp", "bm", "ke")}


@pytest.fixture(scope="module", params=sorted(SHIPPED))
def shipped(request):
    return resolve(request.param, SHIPPED[request.param])


def frictionless(plant):
    return plant.model.plant(plant.params.with_values(**{k: 0.0 for k in FRICTION[plant.name]}))


def test_cartpole_point_mass_linearizes_to_the_textbook_model():
    """Ip = 0, no friction: ẍ = (F − mp g θ)/mc, θ̈ = ((mc + mp) g θ − F)/(mc l) at upright."""
    base = resolve("cartpole", "barto1983")
    plant = base.model.plant(base.params.with_values(Ip=0.0, bc=0.0, bp=0.0, mc=1.3, mp=0.27, l=0.41))
    lin = linearize(plant, "upright")
    mc, mp, l, g = 1.3, 0.27, 0.41, plant.params.values["g"]
    A = np.array([[0, 0, 1, 0], [0, 0, 0, 1], [0, -mp * g / mc, 0, 0], [0, (mc + mp) * g / (mc * l), 0, 0]])
    B = np.array([[0], [0], [1 / mc], [-1 / (mc * l)]])
    np.testing.assert_allclose(lin.A, A, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(lin.B, B, rtol=1e-12, atol=1e-12)
    assert lin.state_names == ("x", "theta", "dx", "dtheta") and lin.input_names == ("F",)


def spong(v, q, dq):
    """Spong 1995's equations of the two-link arm, q1 from the horizontal: d11, d12, d22, h, φ."""
    m1, m2, l1, lc1, lc2, I1, I2, g = (v[k] for k in ("m1", "m2", "l1", "lc1", "lc2", "I1", "I2", "g"))
    c2, s2 = np.cos(q[1]), np.sin(q[1])
    d11 = m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * c2) + I1 + I2
    d12 = m2 * (lc2**2 + l1 * lc2 * c2) + I2
    d22 = m2 * lc2**2 + I2
    h1 = -m2 * l1 * lc2 * s2 * dq[1] ** 2 - 2 * m2 * l1 * lc2 * s2 * dq[1] * dq[0]
    h2 = m2 * l1 * lc2 * s2 * dq[0] ** 2
    phi2 = m2 * lc2 * g * np.cos(q[0] + q[1])
    phi1 = (m1 * lc1 + m2 * l1) * g * np.cos(q[0]) + phi2
    return np.array([[d11, d12], [d12, d22]]), np.array([h1 + phi1, h2 + phi2])


@pytest.mark.parametrize("name, joint", [("acrobot", 1), ("pendubot", 0)])
def test_two_link_arms_match_spongs_equations(name, joint, rng):
    """pendulab's q1 is Spong's q1 + π/2 (measured from hanging, not from the horizontal), same q2; Spong's
    linearization at upright is the central difference of his equations, the torque on the actuated joint."""
    plant = resolve(name, "spong1995")
    v = plant.params.values

    def rhs(x, u):
        M, n = spong(v, x[:2] - [np.pi / 2, 0.0], x[2:])
        tau = np.zeros(2)
        tau[joint] = u[0]
        return np.r_[x[2:], np.linalg.solve(M, tau - n)]

    for x in np.c_[rng.uniform(-np.pi, np.pi, (10, 2)), rng.uniform(-3, 3, (10, 2))]:
        u = rng.normal(size=1)
        np.testing.assert_allclose(plant.rhs(x, u), rhs(x, u), rtol=1e-12, atol=1e-12)
    lin = linearize(plant, "upright")
    x0, h = np.array([np.pi, 0, 0, 0]), 1e-6
    A = np.column_stack([(rhs(x0 + h * e, [0]) - rhs(x0 - h * e, [0])) / (2 * h) for e in np.eye(4)])
    np.testing.assert_allclose(lin.A, A, rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(lin.B[:, 0], rhs(x0, [1.0]) - rhs(x0, [0.0]), rtol=1e-12, atol=1e-12)


def test_invariant_energy_conserved_without_friction_or_input(shipped):
    plant = frictionless(shipped)
    x0 = np.r_[plant.equilibria["upright"][: plant.model.compiled.nq] + 0.3, 0.5, -0.2]
    sol = solve_ivp(lambda t, x: plant.rhs(x, np.zeros(plant.nu)), (0.0, 5.0), x0, method="DOP853",
                    rtol=1e-12, atol=1e-12, t_eval=np.linspace(0, 5, 101))
    E = np.array([plant.energy(x) for x in sol.y.T])
    assert np.abs(E - E[0]).max() / np.abs(E).max() < 1e-8


def test_invariant_mdot_minus_2c_is_skew(shipped, rng):
    c = shipped.compiled
    for _ in range(20):
        x = rng.uniform(-3, 3, shipped.nx)
        N = c.mass_derivative(x, shipped.p) - 2 * c.coriolis(x, shipped.p)
        np.testing.assert_allclose(N + N.T, 0.0, atol=1e-12)
        assert np.linalg.eigvalsh(c.mass(x, shipped.p)).min() > 0


def test_invariant_linearization_matches_finite_differences(shipped):
    for at in ("upright", "hanging"):
        lin = linearize(shipped, at)
        A, B = central_differences(shipped, lin.x_eq, lin.u_eq)
        np.testing.assert_allclose(lin.A, A, rtol=1e-6, atol=1e-6 * np.abs(A).max())
        np.testing.assert_allclose(lin.B, B, rtol=1e-6, atol=1e-6 * np.abs(B).max())


def test_reaction_wheel_motor_drives_the_wheel_against_the_pendulum():
    """The motor's torque acts on the relative joint: it spins the wheel one way and the pendulum the other."""
    plant = resolve("reaction-wheel", "desk")
    dx = plant.rhs(np.array([np.pi, 0, 0, 0]), [1.0])
    assert dx[3] > 0 > dx[2]
    v = plant.params.values
    assert plant.compiled.damping(np.zeros(4), plant.p)[1, 1] == pytest.approx(v["bm"] + v["km"] * v["ke"] / v["R"])


FURUTA_FILE = Path(str(resources.files("pendulab.benchmarks"))) / "furuta-dh.toml"


@pytest.fixture
def furuta_file(tmp_path):
    """The Furuta pendulum of F Table 2.1 written as a user's mechanism file (by DH rows), with the unam2020
    values in its own parameter file."""
    from pendulab.params import as_toml

    (tmp_path / "my-furuta.toml").write_text(FURUTA_FILE.read_text() + '[parameter_sets]\nthesis = "thesis.toml"\n')
    ps = resolve("furuta", "unam2020").params
    (tmp_path / "thesis.toml").write_text(as_toml(ps, get_system("furuta")).replace('variant = "thesis"\n', ""))
    return tmp_path / "my-furuta.toml"


def test_a_dh_mechanism_file_gives_the_shipped_furuta_model(furuta_file, furuta, rng):
    mine = resolve(str(furuta_file), "thesis")
    assert mine.model.state_names == furuta.model.state_names and mine.model.input_names == ("V",)
    for _ in range(10):
        x, u = rng.uniform(-3, 3, 4), rng.normal(size=1)
        np.testing.assert_allclose(mine.rhs(x, u), furuta.rhs(x, u), rtol=1e-11, atol=1e-12)
    np.testing.assert_allclose(linearize(mine, "upright").A, linearize(furuta, "upright").A, rtol=1e-12, atol=1e-12)


def test_a_users_mechanism_file_through_the_cli(furuta_file, tmp_path):
    ours = json.loads(cli("lqr", str(furuta_file), "--set", str(tmp_path / "thesis.toml"), "--Q",
                          "100*diag(25, 25, 1, 1)", "--R", "1", "--json").stdout)
    shipped = json.loads(cli("lqr", "furuta", "--Q", "100*diag(25, 25, 1, 1)", "--R", "1", "--json").stdout)
    np.testing.assert_allclose(ours["K"], shipped["K"], rtol=1e-9)
    exp = tmp_path / "exp.toml"
    shipped_file = Path(str(resources.files("pendulab.experiments"))) / "furuta-lqr.toml"
    exp.write_text(shipped_file.read_text().replace('name = "furuta"', f'name = {json.dumps(str(furuta_file))}')
                   .replace('parameter_set = "unam2020"', 'parameter_set = "thesis"'))
    run = cli("simulate", str(exp), "--out", str(tmp_path / "run"), "--no-plots", "--json")
    assert all(c["passed"] for c in json.loads(run.stdout)["checks"])


def test_shipped_mechanism_files_are_the_registered_systems():
    files = sorted(p.parent.name for p in MECHANISMS.glob("*/mechanism.toml"))
    assert files == sorted(SHIPPED)
    for name in SHIPPED:
        assert get_system(name).definition == (MECHANISMS / name / "mechanism.toml").read_text()


GOOD = """
gravity = [0, 0, "-g"]
inputs = { F = "x" }
[parameters]
m = { unit = "kg" }
g = { unit = "m/s^2" }
[[joints]]
name = "x"
type = "prismatic"
axis = [1, 0, 0]
[[bodies]]
name = "cart"
joint = "x"
mass = "m"
com = [0, 0, 0]
inertia = [0, 0, 0]
"""


@pytest.mark.parametrize("old, new, match", [
    ('type = "prismatic"', 'type = "helical"', r"joints\[0\].type = 'helical': must be one of revolute, prismatic"),
    ('inertia = [0, 0, 0]\n', "", r"bodies\[0\]: inertia is required"),
    ('inputs = { F = "x" }', 'inputs = { F = "y" }', r"inputs.F = 'y': the actuated joint must be one of the joints"),
    ('[[joints]]\nname = "x"\ntype = "prismatic"\naxis = [1, 0, 0]\n', "", r"joints = \[\]|at least one joint"),
    ('axis = [1, 0, 0]', 'axis = [0, 0, 0]', r"joints\[0\].axis = \[0, 0, 0\]: must not be zero"),
    ('mass = "m"', 'mass = "M"', r"mass = 'M': name: unknown key 'M' \(allowed: g, m, pi\)"),
    ('mass = "m"', 'mass = "m + __import__(1)"', r"may be called"),
    ('name = "cart"', 'nmae = "cart"', r"unknown key 'nmae'; did you mean 'name'"),
    ('g = { unit = "m/s^2" }', 'g = { unit = "m/s^2" }\nk = { unit = "N/m" }', r"parameters \['k'\] are declared but"),
    ('inputs = { F = "x" }', "", r"nothing is actuated"),
    ('inputs = { F = "x" }', 'motor = "x"', r"motor = 'x': the DC motor's joint must be one of the revolute joints"),
    ('com = [0, 0, 0]', 'com = [0, 0]', r"com = \[0, 0\]: must be 3 numbers"),
    ('inertia = [0, 0, 0]\n', 'inertia = [0, 0, 0]\n[[bodies]]\nname = "cart"\njoint = "x"\nmass = "m"\ncom = [0, 0, 0]\n'
     'inertia = [0, 0, 0]\n', r"bodies\[1\].name = 'cart': must be unique \(bodies\[0\] has it\)"),
])
def test_malformed_mechanism_files_are_clear_errors(tmp_path, old, new, match):
    assert old in GOOD
    path = tmp_path / "bad.toml"
    path.write_text(GOOD.replace(old, new))
    with pytest.raises(ConfigError, match=match):
        load_mechanism(path)


def test_good_file_loads_and_non_psd_inertia_is_refused_at_the_values(tmp_path):
    path = tmp_path / "good.toml"
    path.write_text(GOOD.replace("inertia = [0, 0, 0]", 'inertia = [[1, 0, 0], [0, 1, 0], [0, 0, "-m"]]'))
    system = load_mechanism(path)
    (tmp_path / "v.toml").write_text('[parameters]\nm = { value = 1.0, unit = "kg" }\ng = { value = 9.81, unit = "m/s^2" }\n')
    with pytest.raises(ParameterError, match="inertia of cart: principal moments .* must be >= 0"):
        system.model().plant(str(tmp_path / "v.toml"))


def test_mechanism_errors_on_the_cli_are_one_line(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(GOOD.replace('type = "prismatic"', 'type = "helical"'))
    for args in (["linearize", str(path)], ["lqr", str(tmp_path / "missing.toml"), "--Q", "1", "--R", "1"], ["params", str(path)]):
        run = cli(*args, check=False)
        assert run.returncode == 2 and "Traceback" not in run.stderr, run.stderr
        assert len(run.stderr.strip().splitlines()) == 1


def test_motor_parameters_come_with_the_motor(tmp_path):
    path = tmp_path / "m.toml"
    path.write_text(GOOD.replace('type = "prismatic"\naxis = [1, 0, 0]', 'type = "revolute"\naxis = [0, 1, 0]')
                    .replace('inputs = { F = "x" }', 'motor = "x"').replace('g = { unit = "m/s^2" }',
                                                                             'g = { unit = "m/s^2" }\nR = { unit = "ohm" }'))
    with pytest.raises(PendulabError, match=r"parameters \['R'\] come with the DC motor"):
        load_mechanism(path)
