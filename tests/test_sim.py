"""Sampled-data simulation: LQR recovery under saturation and quantization, sensors, files."""

import json

import numpy as np
import pytest
from scipy.io import loadmat
from scipy.linalg import expm

from pendulab.analysis.linearize import linearize
from pendulab.control import lqr
from pendulab.errors import ConfigError
from pendulab.io.records import read_columns
from pendulab.estimation import luenberger
from pendulab.params import load_linear_model
from pendulab.sim import Encoder, simulate
from pendulab.viz.plots import plot_result

Q_THESIS = 100 * np.diag([25.0, 25.0, 1.0, 1.0])


@pytest.fixture(scope="module")
def design(furuta):
    lin = linearize(furuta, "upright")
    return lin, lqr(lin, Q_THESIS, 1.0), luenberger(lin, [-40, -45, -50, -55])


def test_lqr_recovers_from_10_degrees_with_saturation_and_quantization(furuta, design):
    lin, ctrl, obs = design
    x0 = lin.x_eq + [0.0, -np.deg2rad(10.0), 0.0, 0.0]
    r = simulate(furuta, x0, duration=5.0, controller=ctrl, observer=obs, u_limits=(-24, 24),
                 encoder=Encoder(2000, 4), seed=3, xhat0=x0)
    assert np.abs(r.u).max() <= 24.0
    assert r.metrics()["saturation_fraction"]["V"] > 0  # the limit was active
    assert abs(r.x[-1, 1] - np.pi) < np.deg2rad(1.0)
    assert np.abs(r.x[int(2.0 / 1e-3):, 1] - np.pi).max() < np.deg2rad(2.0)


def test_encoder_readings_are_whole_counts(furuta, design):
    lin, ctrl, obs = design
    r = simulate(furuta, lin.x_eq + [0, -0.1, 0, 0], duration=0.5, controller=ctrl, observer=obs,
                 encoder=Encoder(2000, 4), u_limits=(-24, 24), seed=0)
    counts = r.y / (2 * np.pi / 8000)
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-9)


def test_noise_is_seeded_and_recorded(furuta, design):
    lin, ctrl, obs = design
    kw = dict(duration=0.5, controller=ctrl, observer=obs, noise_std=1e-3)
    x0 = lin.x_eq + [0, -0.05, 0, 0]
    a, b, c = simulate(furuta, x0, seed=7, **kw), simulate(furuta, x0, seed=7, **kw), simulate(furuta, x0, seed=8, **kw)
    np.testing.assert_array_equal(a.x, b.x)
    assert not np.array_equal(a.y, c.y)
    assert a.meta["seed"] == 7
    auto = simulate(furuta, x0, **kw)
    assert isinstance(auto.meta["seed"], int)
    np.testing.assert_array_equal(simulate(furuta, x0, seed=auto.meta["seed"], **kw).y, auto.y)


def test_linear_plant_kernel_is_exact_zoh():
    lin = load_linear_model("furuta-thesis-2.50")
    x0 = np.array([1.0, 1.0, 0.0, 0.0])
    r = simulate(lin, x0, duration=1.0, dt=1e-3, substeps=2)
    expected = expm(lin.A * 1.0) @ x0
    np.testing.assert_allclose(r.x[-1], expected, rtol=1e-9, atol=1e-10)


def test_saturation_and_feedforward(furuta):
    r = simulate(furuta, np.zeros(4), duration=0.2, u_ff=lambda t: 100.0, u_limits=(-24, 24))
    assert np.all(r.u == 24.0)
    with pytest.raises(ConfigError, match="need u_min < u_max"):
        simulate(furuta, np.zeros(4), duration=0.2, u_limits=(5, -5))
    with pytest.raises(ConfigError, match="initial_state .* needs 4 values"):
        simulate(furuta, np.zeros(3), duration=0.2)


def test_result_files(furuta, design, tmp_path):
    lin, ctrl, obs = design
    r = simulate(furuta, lin.x_eq + [0, -0.1, 0, 0], duration=0.3, controller=ctrl, observer=obs,
                 u_limits=(-24, 24), encoder=Encoder(), seed=5, name="files")
    files = {p.name for p in r.save(tmp_path) + plot_result(r, tmp_path)}
    assert {"trajectory.csv", "summary.json", "result.mat", "states.png", "input.png", "estimation_error.png"} <= files
    header = (tmp_path / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert header == ["t [s]", "q1 [rad]", "q2 [rad]", "dq1 [rad/s]", "dq2 [rad/s]", "q1_hat [rad]", "q2_hat [rad]",
                      "dq1_hat [rad/s]", "dq2_hat [rad/s]", "V [V]", "q1_meas [rad]", "q2_meas [rad]"]
    cols = read_columns(tmp_path / "trajectory.csv", ("t", "q2", "V"))  # every reader takes the name before the unit
    np.testing.assert_allclose(cols["q2"], r.x[:, 1], rtol=1e-9)
    data = np.loadtxt(tmp_path / "trajectory.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(data[:, 2], r.x[:, 1], rtol=1e-9)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["setup"]["seed"] == 5 and summary["setup"]["parameter_set"] == "unam2020"
    assert "itae" in summary["metrics"]["states"]["q2"]
    mat = loadmat(tmp_path / "result.mat")
    np.testing.assert_allclose(mat["x"], r.x)
    assert [str(s[0]) for s in mat["state_names"].ravel()] == ["q1", "q2", "dq1", "dq2"]
    units = mat["units"][0, 0]
    assert str(units["t"][0]) == "s" and [str(s[0]) for s in units["x"].ravel()] == ["rad", "rad", "rad/s", "rad/s"]
    assert [str(s[0]) for s in units["u"].ravel()] == ["V"] and [str(s[0]) for s in units["y"].ravel()] == ["rad", "rad"]


def test_hot_paths_borrow_and_allocating_callees_count(furuta, design):
    """Hot paths compile without reference counting; a function that allocates says so (COUNTED), so
    that a borrowing caller, whose flag Numba would pass on to it, can still call it
    (pendulab.mechanics.jitflags). A loop with user functions keeps the counting."""
    from numba import njit

    from pendulab.mechanics.friction import JointFriction, Viscous
    from pendulab.mechanics.jitflags import BORROWED
    from pendulab.sim import UserController
    from pendulab.sim.loop import prepare

    if not BORROWED:
        pytest.skip("this Numba has no flag to compile without reference counting")
    lin, ctrl, obs = design

    def nrt(f):
        return f.targetoptions.get("_nrt")

    code = furuta.compiled.code
    assert nrt(code.plant_rhs) is False and nrt(code.rhs) is True  # rhs allocates its scratch
    bare = prepare(furuta, duration=0.01, controller=ctrl, u_limits=(-24, 24))
    assert nrt(bare.module.run_samples) is False and nrt(bare.module.run) is None
    rubbing = prepare(furuta, duration=0.01, controller=ctrl, friction=JointFriction({"q1": (Viscous(1e-3),)}))
    assert nrt(rubbing.module.run_samples) is False and nrt(rubbing.module.friction_rhs) is True

    @njit
    def hold(t, x, y, z, u):
        u[0] = 0.0

    user = prepare(furuta, duration=0.01, controller=UserController(hold))
    assert not user.config.borrows and nrt(user.module.run_samples) is None
    friction = simulate(furuta, lin.x_eq + [0, -0.1, 0, 0], duration=0.2, controller=ctrl, u_limits=(-24, 24),
                        friction=JointFriction({"q1": (Viscous(1e-3),)}), seed=0)
    assert np.isfinite(friction.x).all()  # the borrowing loop runs the counting friction_rhs


def test_a_result_converts_to_pandas_and_xarray_with_labels_and_units(monkeypatch):
    """As python-control's TimeResponseData: a DataFrame indexed by t with a column per signal of trajectory.csv
    and their units, and an xarray Dataset on t whose variables carry their units; without the library, one
    line that says what to install."""
    from pendulab import experiment

    r = experiment.run("furuta-observer").result
    df = r.to_pandas()
    assert df.index.name == "t" and np.array_equal(df.index.to_numpy(), r.t)
    assert list(df.columns) == [n for n in r.signals if n != "t"] and np.array_equal(df["q2_hat"], r.xhat[:, 1])
    assert df.attrs["units"]["q2"] == "rad" and df.attrs["units"]["V"] == "V"
    ds = r.to_xarray()
    assert ds["t"].attrs["units"] == "s" and ds["dq1"].attrs["units"] == "rad/s"
    assert np.array_equal(ds["V"].values, r.u[:, 0]) and ds.attrs["name"] == r.meta["name"]
    import builtins

    real = builtins.__import__
    monkeypatch.setattr(builtins, "__import__", lambda name, *a, **k: (_ for _ in ()).throw(ImportError(name))
                        if name == "pandas" else real(name, *a, **k))
    monkeypatch.delitem(__import__("sys").modules, "pandas")
    with pytest.raises(ConfigError, match=r"SimulationResult.to_pandas\(\) needs pandas: pip install 'pendulab\[data\]'"):
        r.to_pandas()
