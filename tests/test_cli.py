"""CLI contract: commands, JSON keys, files, and one-line errors with non-zero exit."""

import contextlib
import io
import json
import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from pendulab.cli import main


def cli(*args, check=True, process=False):
    """Run ``pendulab ARGS``: in this process (models stay loaded between tests), or as a new one."""
    if process:
        out = subprocess.run([sys.executable, "-m", "pendulab.cli", *args], capture_output=True, text=True,
                             env=os.environ)
    else:
        stdout, stderr, code = io.StringIO(), io.StringIO(), 0
        argv = sys.argv
        sys.argv = ["pendulab", *args]
        try:
            with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
                main()
        except SystemExit as e:
            code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
        finally:
            sys.argv = argv
        out = SimpleNamespace(returncode=code, stdout=stdout.getvalue(), stderr=stderr.getvalue())
    if check and out.returncode != 0:
        raise AssertionError(out.stderr)
    return out


def test_linearize_json_contract():
    d = json.loads(cli("linearize", "furuta", "--at", "upright", "--json").stdout)
    for key in ("state_names", "input_names", "x_eq", "u_eq", "A", "B", "C", "eigenvalues", "controllable",
                "controllability_rank", "observable", "observability_rank"):
        assert key in d
    assert d["state_names"] == ["q1", "q2", "dq1", "dq2"] and d["input_names"] == ["V"]
    assert d["controllable"] and d["controllability_rank"] == 4 and d["observability_rank"] == 4
    assert all(len(e) == 2 for e in d["eigenvalues"])
    h = json.loads(cli("linearize", "furuta-thesis-2.50", "--json").stdout)
    assert h["A"][2][1] == 18.8947


def test_lqr_json_contract():
    d = json.loads(cli("lqr", "furuta-thesis-2.52", "--Q", "100*diag(25,25,1,1)", "--R", "1", "--json").stdout)
    assert len(d["K"]) == 1 and len(d["K"][0]) == 4
    assert all(re < 0 for re, _ in d["closed_loop_eigenvalues"])
    dd = json.loads(cli("lqr", "furuta", "--set", "unam2020", "--Q", "diag(1,1,1,1)", "--dt", "0.001", "--json").stdout)
    assert dd["method"] == "dlqr" and dd["dt"] == 0.001


def test_models_and_params_json():
    m = json.loads(cli("models", "--json").stdout)
    assert "furuta" in [s["id"] for s in m["systems"]]
    assert {"furuta-thesis-2.50", "furuta-thesis-2.52"} <= {x["id"] for x in m["linear_models"]}
    p = json.loads(cli("params", "furuta", "--set", "unam2020", "--json").stdout)
    row = next(r for r in p["parameters"] if r["name"] == "lc2")
    assert row["value"] == 0.125677 and row["unit"] == "m" and "Table 3.6" in row["source"]


def test_simulate_writes_files(tmp_path):
    out = tmp_path / "run"
    d = json.loads(cli("simulate", "furuta-lqr-thesis", "--out", str(out), "--json").stdout)
    assert all(c["passed"] for c in d["checks"])
    assert {"trajectory.csv", "summary.json", "result.mat", "states.png", "input.png"} <= {p.name for p in out.iterdir()}


def test_demo_runs_end_to_end(tmp_path):
    out = cli("demo", "--out", str(tmp_path / "demo"), process=True)
    assert "closed-loop eigenvalues" in out.stdout and "pass" in out.stdout
    assert (tmp_path / "demo" / "trajectory.csv").exists()


@pytest.mark.parametrize("args, message", [
    (["linearize", "furuta", "--at", "0,0.3,0,0"], "not an equilibrium of furuta"),
    (["lqr", "furuta", "--Q", "diag(1,-1,1,1)"], "positive semidefinite"),
    (["lqr", "furuta", "--Q", "diag(1,1,1,1)", "--R", "0"], "--R = [[0.0]]: must be positive definite (its eigenvalues: [0.0])"),
    (["linearize", "furutaa"], "did you mean 'furuta'"),
    (["params", "furuta", "--set", "nope"], "unknown key 'nope'"),
])
def test_errors_are_one_line_without_traceback(args, message):
    out = cli(*args, check=False, process=args[0] == "linearize")  # the real entry point, and in-process
    assert out.returncode == 2
    assert "Traceback" not in out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0]


def test_config_typo_error(tmp_path):
    cfg = tmp_path / "typo.toml"
    cfg.write_text('[model]\nname = "furuta"\n[simulaton]\nduration = 1.0\n')
    out = cli("simulate", str(cfg), "--out", str(tmp_path / "o"), check=False)
    assert out.returncode == 2 and "did you mean 'simulation'" in out.stderr


@pytest.mark.parametrize("cmd", ["models", "params", "linearize", "lqr", "simulate", "demo", "bench", "experiments"])
def test_every_command_has_help(cmd):
    assert "Usage" in cli(cmd, "--help").stdout


def test_identify_motor_with_user_files_and_plot(tmp_path):
    lr = tmp_path / "lr.csv"
    lr.write_text("# my test\nvoltage_V,current_A\n1,0.1\n2,0.2\n3,0.31\n")
    st = tmp_path / "st.csv"
    st.write_text("voltage_V,torque_Nm\n1,0.01\n2,0.02\n3,0.03\n")
    png = tmp_path / "motor.png"
    d = json.loads(cli("identify", "motor", "--locked-rotor", str(lr), "--static", str(st), "--plot", str(png),
                       "--json").stdout)
    assert abs(d["R_ohm"]["value"] - 1.43 / 0.1461) < 1e-9 and abs(d["km_over_R_Nm_per_V"]["value"] - 0.01) < 1e-12
    assert png.stat().st_size > 1000
    bad = tmp_path / "bad.csv"
    bad.write_text("voltage_V,current_A\n1,0.1\n2,x\n")
    out = cli("identify", "motor", "--locked-rotor", str(bad), check=False)
    assert out.returncode == 2 and "row 2, column 'current_A'" in out.stderr
    for text, match in (("1,nan\n2,0.2\n3,0.3\n", "row 1, column 'current_A' = nan: must be a finite number"),
                        ("1,0.1\n2,0.2\n", "2 rows: a regression with an intercept needs at least 3"),
                        ("0,0\n0,0\n0,0\n", "column 'voltage_V' takes the one value 0: a regression needs it to vary")):
        bad.write_text("voltage_V,current_A\n" + text)
        out = cli("identify", "motor", "--locked-rotor", str(bad), check=False)
        assert out.returncode == 2 and match in out.stderr and "Traceback" not in out.stderr


@pytest.mark.slow  # the five-bar friction-identification loop compiles for long
def test_identify_friction_on_a_recorded_run(tmp_path):
    """The contract of `pendulab identify friction LOG.csv --model ... --json` on a saved trajectory.csv."""
    from pendulab import experiment

    run = experiment.run("fivebar-friction-id")
    run.result.save(tmp_path / "run")
    d = json.loads(cli("identify", "friction", str(tmp_path / "run" / "trajectory.csv"), "--model", "coulomb-viscous",
                       "--from", "2", "--to", "8", "--json").stdout)
    assert set(d) == {"q1", "q5"}
    for j, item in run.identification.items():
        for k in ("fc", "fv"):
            assert abs(d[j]["parameters"][k] - item["fit"].parameters[k]) < 1e-9
        assert {"stderr", "nrmse", "r_squared", "bounded"} <= set(d[j])
    dahl = experiment.run("fivebar-friction-id-dahl")
    dahl.result.save(tmp_path / "dahl")
    b = json.loads(cli("identify", "friction", str(tmp_path / "dahl" / "trajectory.csv"), "--model", "dahl",
                       "--bounded", "--from", "2", "--to", "8", "--json").stdout)
    for j, item in dahl.identification.items():  # the Dahl law of the simulated plant, recovered from its log
        assert b[j]["nrmse"] < 0.15  # of the fit to the observer's γ̂ (whose own noise keeps R² near 0.6)
        for k, true in item["truth"].items():
            assert abs(b[j]["parameters"][k] - true) < 0.1 * true
    out = cli("identify", "friction", str(tmp_path / "run" / "trajectory.csv"), "--model", "lugre", check=False)
    assert out.returncode == 2 and "friction model" in out.stderr


def test_output_a_person_can_read(tmp_path, monkeypatch):
    """Shipped files can be copied as a start; names a user types are never cut; help shows literal brackets."""
    import tomllib

    from pendulab import experiment

    shown = cli("experiments", "--show", "furuta-lqr").stdout
    assert tomllib.loads(shown) == experiment.load("furuta-lqr")
    (tmp_path / "mine.toml").write_text(shown)
    assert experiment.load(tmp_path / "mine.toml") == experiment.load("furuta-lqr")
    rows = json.loads(cli("experiments", "--json").stdout)
    assert all(Path(r["path"]).is_file() and r["description"] for r in rows)
    monkeypatch.setenv("COLUMNS", "80")
    table = cli("models").stdout
    for name in ("unam2020-full", "cicese2020-lowfriction", "fivebar-spherical", "furuta-thesis-2.52"):
        assert name in table
    assert "[expect]" in cli("simulate", "--help").stdout
    assert "[montecarlo]" in cli("montecarlo", "--help").stdout
    out = cli("experiments", "--show", "furuta-lq", check=False)
    assert out.returncode == 2 and "did you mean 'furuta-lqr'" in out.stderr


def test_lqr_json_gives_the_closed_loop_system():
    import control

    for extra in ([], ["--dt", "0.001"]):
        d = json.loads(cli("lqr", "furuta-thesis-2.52", "--Q", "100*diag(25,25,1,1)", "--R", "1", "--json", *extra).stdout)
        c = d["closed_loop"]
        sys_cl = control.ss(c["A"], c["B"], c["C"], c["D"], *([c["dt"]] if c["dt"] else []))
        ev = sorted(np.linalg.eigvals(sys_cl.A), key=lambda z: (z.real, z.imag))
        assert np.allclose([[z.real, z.imag] for z in ev], d["closed_loop_eigenvalues"], atol=1e-9)
        assert c["input_names"] == ["r_V"] and len(c["state_names"]) == 4
