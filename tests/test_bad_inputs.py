"""Issue 16: every bad input gets one line naming field, value and rule (exit 2); nothing is lost or mixed."""

import errno
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from test_cli import cli

from pendulab import experiment
from pendulab.errors import ConfigError
from pendulab.experiment import montecarlo as mc
from pendulab.io.outputs import MANIFEST, OutputError, OutputFolder, atomic_write, deferred_interrupt

SHIPPED = Path(experiment.__file__).parents[1] / "experiments"


def variant(tmp_path, name, old, new, base="furuta-lqr"):
    """A copy of a shipped experiment with one line changed."""
    text = (SHIPPED / f"{base}.toml").read_text()
    assert old in text
    path = tmp_path / f"{name}.toml"
    path.write_text(text.replace(old, new))
    return str(path)


def one_line_error(out, *words):
    """Exit 2 with one line on stderr, no traceback, naming every word."""
    assert out.returncode == 2, out.stderr
    lines = [ln for ln in out.stderr.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1 and "Traceback" not in out.stderr, out.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


@pytest.mark.parametrize("old,new,words", [
    ("encoder_ppr = 2000", "encoder_ppr = -2000", ("-2000", ">= 1")),
    ("encoder_ppr = 2000", "encoder_ppr = 0", ("ppr", ">= 1")),
    ("decoding = 4", "decoding = 3", ("decoding = 3", "1, 2 or 4")),
    ("[actuator]", "[actuator]\ndelay_samples = -1", ("actuator.delay_samples = -1", "samples >= 0")),
    ("[sensors]", "[sensors]\ndelay_samples = -1", ("sensors.delay_samples = -1", "samples >= 0")),
    ("[model]", "[model]\nperturbation = -0.5", ("model.perturbation = -0.5", "[0, 1)")),
    ("[actuator]", "[actuator]\ndeadband = 30.0", ("actuator.deadband = 30", "narrower than the input limit (24)")),
    ("[actuator]", "[actuator]\ndelay_samples = 1000000000", ("actuator.delay_samples) = 1000000000",
                                                              "shorter than the run, 5001 samples")),
    ("duration = 5.0", "duration = nan", ("simulation.duration", "nan", "finite")),
    ("duration = 5.0", "duration = inf", ("simulation.duration", "inf", "finite")),
    ("duration = 5.0", "duration = 1e9", ("simulation.duration", "GiB", "shorten the run")),
    ("duration = 5.0", "duration = 5e4", ("simulation.duration", "GiB", "record_every")),
    ("sample_rate = 1000.0", "sample_rate = 0.0", ("simulation.sample_rate", "> 0 Hz")),
    ("sample_rate = 1000.0", "sample_rate = -1000.0", ("simulation.sample_rate", "-1000", "> 0 Hz")),
    ('Q = "100*diag(25, 25, 1, 1)"', "Q = [[nan,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]", ("controller.Q", "finite")),
    ('type = "lqr"\nQ = "100*diag(25, 25, 1, 1)"\nR = 1', 'type = "place"\npoles = [-5.0, -5.0, -6.0, -7.0]',
     ("-5", "repeated")),
    ("poles = [-40.0, -45.0, -50.0, -55.0]", 'poles = [-40.0, -45.0, -50.0, "x"]', ("observer poles", "x", "numbers")),
])
def test_experiment_file_errors_name_field_value_rule(tmp_path, monkeypatch, old, new, words):
    monkeypatch.setattr("pendulab.sim.loop.memory_bytes", lambda: 8 * 2**30)  # the same verdict on every machine
    path = variant(tmp_path, "bad", old, new)
    out = cli("simulate", path, "--out", str(tmp_path / "o"), "--no-plots", check=False)
    one_line_error(out, *words)
    assert not (tmp_path / "o").exists() and not list(tmp_path.glob(".o.staging-*"))


def test_a_log_that_is_not_text_or_is_a_folder_is_one_line(tmp_path):
    (tmp_path / "bin.csv").write_bytes(bytes(range(128, 256)) * 8)
    one_line_error(cli("validate", str(tmp_path / "bin.csv"), "--model", "furuta", check=False), "bin.csv",
                   "not text", "must be a CSV file")
    one_line_error(cli("validate", str(tmp_path), "--model", "furuta", check=False), "is a folder", "CSV file")


def test_a_check_window_past_the_run_is_refused_before_it_runs(tmp_path):
    path = variant(tmp_path, "window", "duration = 5.0", "duration = 2.0", base="fivebar-observer")
    one_line_error(cli("simulate", path, "--out", str(tmp_path / "o"), "--no-plots", check=False),
                   "expect.estimation_error_after = 3.0", "< simulation.duration = 2 s")


@pytest.mark.parametrize("bounds,rule", [("[6.0, -3.0]", "low < high"), ("[1.0]", "low < high"), ("[0.0, nan]", "finite")])
def test_tune_bounds_are_checked_before_the_search(tmp_path, bounds, rule):
    text = (SHIPPED / "furuta-montecarlo.toml").read_text() + f"\n[tune]\nq_bounds = {bounds}\n"
    (tmp_path / "t.toml").write_text(text)
    out = cli("tune", str(tmp_path / "t.toml"), "--n", "2", "--iterations", "2", "--out", str(tmp_path / "o"),
              check=False)
    one_line_error(out, "q_bounds", rule)
    assert not (tmp_path / "o").exists()


def test_a_monte_carlo_too_large_for_memory_is_refused_at_once(tmp_path, monkeypatch):
    monkeypatch.setattr("pendulab.experiment.montecarlo.memory_bytes", lambda: 8 * 2**30)  # every machine alike
    out = cli("montecarlo", "furuta-montecarlo", "--n", str(10**12), "--out", str(tmp_path / "m"), check=False)
    one_line_error(out, "montecarlo n = 1000000000000", "GiB", "this machine has 8 GiB", "run fewer")
    assert not (tmp_path / "m").exists()


def test_a_vary_unit_no_parameter_has_is_refused(tmp_path):
    path = variant(tmp_path, "vary", 'vary = ["kg", "kg m^2"]', 'vary = ["kg", "kgg"]', base="furuta-montecarlo")
    one_line_error(cli("montecarlo", path, "--n", "4", "--out", str(tmp_path / "m"), check=False),
                   "montecarlo vary = ['kg', 'kgg']", "unit 'kgg'", "'kg m^2'")
    assert not (tmp_path / "m").exists()


def test_swing_up_margin_is_named_as_the_file_spells_it(tmp_path):
    path = variant(tmp_path, "margin", "[swing_up]", "[swing_up]\nroa_margin = 1.5", base="furuta-swingup")
    one_line_error(cli("simulate", path, "--out", str(tmp_path / "o"), "--no-plots", check=False),
                   "swing_up.roa_margin = 1.5", "(0, 1]")
    assert not (tmp_path / "o").exists()


def test_decimated_records_keep_every_nth_sample_of_the_same_run():
    setup = experiment.build("furuta-lqr")
    full = experiment.run_setup(setup).result
    setup.loop["record_every"] = 7
    kept = experiment.run_setup(setup).result
    rows = np.minimum(np.arange(kept.t.size) * 7, full.t.size - 1)
    np.testing.assert_array_equal(kept.t, full.t[rows])
    np.testing.assert_array_equal(kept.x, full.x[rows])
    np.testing.assert_array_equal(kept.u, full.u[rows])
    np.testing.assert_array_equal(kept.y, full.y[rows])


@pytest.mark.parametrize("args,words", [
    (("lqr", "furuta", "--Q", "diag(inf,1,1,1)"), ("--Q", "inf", "finite")),
    (("lqr", "furuta", "--Q", "diag(nan,1,1,1)"), ("--Q", "finite")),
    (("linearize", "furuta", "--at", "0,nan,0,0"), ("--at", "nan", "finite")),
    (("linearize", "furuta", "--at", "0,nan,0,0", "--affine"), ("--at", "finite")),
    (("linearize", "furuta", "--at", "0,1,0"), ("3 values", "4 states")),
    (("simulate", "furuta-lqr", "--out", "/proc/pendulab-test-out", "--no-plots"), ("/proc/pendulab-test-out",)),
    (("montecarlo", "furuta-montecarlo", "--n", "0"), ("montecarlo n", "0", ">= 1")),
    (("montecarlo", "furuta-montecarlo", "--spread", "nan"), ("spread", "nan")),
    (("montecarlo", "furuta-montecarlo", "--n", "2", "--dask", "local:0"), ("--dask", "local:0", "N >= 1")),
    (("montecarlo", "furuta-montecarlo", "--n", "2", "--dask", "local:-2"), ("local:-2",)),
    (("montecarlo", "furuta-montecarlo", "--n", "2", "--dask", "banana"), ("banana", "tcp://HOST:PORT")),
    (("montecarlo", "furuta-montecarlo", "--n", "2", "--dask", "tcp://h:0"), ("tcp://h:0", "1 to 65535")),
    (("tune", "furuta-montecarlo", "--n", "0"), ("tune n", "0", ">= 1")),
    (("tune", "furuta-montecarlo", "--iterations", "0"), ("tune trials = 0", "--iterations", ">= 1")),
    (("tune", "furuta-montecarlo", "--trials", "-1"), ("tune trials = -1", "--trials", ">= 1")),
    (("reproduce", "furuta-lqx"), ("furuta-lqx", "did you mean")),
])
def test_command_line_errors_name_field_value_rule(tmp_path, args, words):
    if "--out" not in args and args[0] in ("montecarlo", "tune", "reproduce"):
        args = (*args, "--out", str(tmp_path / "o"))
    one_line_error(cli(*args, check=False), *words)
    assert not (tmp_path / "o").exists()


def test_config_directory_and_out_file(tmp_path):
    one_line_error(cli("simulate", str(tmp_path), check=False), "is a directory")
    (tmp_path / "f").write_text("")
    one_line_error(cli("simulate", "furuta-lqr", "--out", str(tmp_path / "f"), check=False), "is a file")


def test_unreachable_dask_scheduler_is_named_with_what_to_do():
    """Refused after the timeout given (not a hang), in the user's words: no exception class names."""
    with pytest.raises(ConfigError, match="tcp://127.0.0.1:1.*no Dask scheduler answered there within 0.5 s") as e:
        mc.connect("tcp://127.0.0.1:1", timeout=0.5)
    assert "Error" not in str(e.value) and "dask scheduler" in str(e.value)


# --- output folders ------------------------------------------------------------------


def test_second_run_into_a_folder_is_refused_then_replaced_with_overwrite(tmp_path):
    out = tmp_path / "D"
    cli("simulate", "furuta-lqr", "--out", str(out))
    first = json.loads((out / MANIFEST).read_text())
    assert first["command"] == "simulate" and first["experiment"] == "furuta-lqr"
    assert first["pendulab_version"] and len(first["config_sha256"]) == 64
    assert sorted(p.name for p in out.iterdir() if p.name != MANIFEST) == first["files"]
    assert "estimation_error.png" in first["files"]
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    one_line_error(cli("simulate", "furuta-drop", "--out", str(out), check=False),
                   "previous run", "simulate furuta-lqr", "--overwrite")
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir()} == before  # untouched
    cli("simulate", "furuta-drop", "--out", str(out), "--overwrite")
    second = json.loads((out / MANIFEST).read_text())
    assert second["experiment"] == "furuta-drop" and second["config_sha256"] != first["config_sha256"]
    assert sorted(p.name for p in out.iterdir() if p.name != MANIFEST) == second["files"]
    assert "estimation_error.png" not in second["files"]  # the first run's files are gone
    assert not list(tmp_path.glob(".D.staging-*"))


def test_folder_of_foreign_files_is_never_overwritten(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    for extra in ((), ("--overwrite",)):
        one_line_error(cli("simulate", "furuta-lqr", "--out", str(tmp_path), *extra, check=False), "no pendulab run")
    assert [p.name for p in tmp_path.iterdir()] == ["notes.txt"]


def test_user_files_beside_a_run_survive_overwrite(tmp_path):
    f = OutputFolder(tmp_path / "r", "simulate")
    (f.path / "a.csv").write_text("1")
    (f.path / "sub").mkdir()
    (f.path / "sub" / "b.csv").write_text("2")
    f.commit()
    (tmp_path / "r" / "mine.txt").write_text("keep")
    g = OutputFolder(tmp_path / "r", "simulate", overwrite=True)
    (g.path / "c.csv").write_text("3")
    assert g.commit() == [tmp_path / "r" / "c.csv"]
    assert sorted(p.name for p in (tmp_path / "r").iterdir()) == ["c.csv", "mine.txt", MANIFEST]


def test_demo_replaces_its_own_previous_run(tmp_path):
    a = OutputFolder(tmp_path / "d", "demo")
    (a.path / "x").write_text("")
    a.commit()
    with pytest.raises(ConfigError, match="previous run"):
        OutputFolder(tmp_path / "d", "simulate", owner=True)
    b = OutputFolder(tmp_path / "d", "demo", owner=True)
    (b.path / "y").write_text("")
    b.commit()
    assert sorted(p.name for p in (tmp_path / "d").iterdir()) == [MANIFEST, "y"]


def test_failure_while_writing_leaves_no_half_folder(tmp_path, monkeypatch):
    from pendulab.sim.result import SimulationResult

    def full_disk(self, folder):
        atomic_write(Path(folder) / "trajectory.csv", lambda f: (_ for _ in ()).throw(OSError(errno.ENOSPC, "full")))

    monkeypatch.setattr(SimulationResult, "save", full_disk)
    out = cli("simulate", "furuta-lqr", "--out", str(tmp_path / "o"), check=False)
    one_line_error(out, "trajectory.csv", "the disk is full")
    assert list(tmp_path.iterdir()) == []  # no target, no staging folder, no .tmp


def test_atomic_write_cleans_up_and_says_what_happened(tmp_path):
    def fail(f):
        f.write(b"partial")
        raise OSError(errno.ENOSPC, "No space left on device")

    with pytest.raises(OutputError, match="disk is full"):
        atomic_write(tmp_path / "x.csv", fail)
    assert list(tmp_path.iterdir()) == []


def test_interrupt_during_a_run_writes_nothing(tmp_path, monkeypatch):
    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(experiment, "run_setup", interrupted)
    out = cli("simulate", "furuta-lqr", "--out", str(tmp_path / "o"), check=False)
    assert out.returncode == 130
    assert list(tmp_path.iterdir()) == []


def test_interrupt_is_held_while_results_are_written():
    done = []
    with pytest.raises(KeyboardInterrupt):
        with deferred_interrupt():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
            done.append(True)  # reached: the interrupt waited
    assert done == [True]


def test_singular_five_bar_run_saves_the_samples_before(tmp_path):
    cfg = tmp_path / "sing.toml"
    cfg.write_text('name = "fivebar-singular"\n[model]\nname = "fivebar"\nparameter_set = "cicese2020"\n'
                   "[simulation]\nduration = 5.0\nsample_rate = 1000.0\ninitial_state = [0.0, 0.0, 0.0, 0.0]\n"
                   '[excitation]\ntype = "chirp"\namplitude = [30.0, -30.0]\nf0 = 0.1\nf1 = 0.2\nt0 = 0.0\nt1 = 5.0\n')
    out = cli("simulate", str(cfg), "--out", str(tmp_path / "o"), "--no-plots", check=False)
    one_line_error(out, "non-finite", "written to")
    manifest = json.loads((tmp_path / "o" / MANIFEST).read_text())
    assert "stopped" in manifest and "trajectory.csv" in manifest["files"]
    rows = np.loadtxt(tmp_path / "o" / "trajectory.csv", delimiter=",", skiprows=1)
    assert 1 < rows.shape[0] < 5001 and np.all(np.isfinite(rows))


# --- Monte Carlo ---------------------------------------------------------------------------


def test_samples_csv_seeds_are_exact_integers_and_progress_stays_on_stderr(tmp_path):
    out = cli("montecarlo", "furuta-montecarlo", "--n", "3", "--seed", "5", "--out", str(tmp_path / "m"), "--json")
    assert json.loads(out.stdout)["completed"] == 3  # stdout is the JSON alone
    assert "Monte Carlo: 3/3" in out.stderr  # plain progress lines: stderr is not a terminal here
    lines = (tmp_path / "m" / "samples.csv").read_text().splitlines()
    header = lines[0].split(",")
    for line in lines[1:]:
        cells = dict(zip(header, line.split(",")))
        assert int(cells["seed"]) == mc.draw_seed(5, int(cells["index"]))


def test_monte_carlo_saves_what_is_asked(tmp_path):
    """--no-plots --no-worst: the samples alone, the same samples as a full save."""
    full = json.loads(cli("montecarlo", "furuta-montecarlo", "--n", "4", "--out", str(tmp_path / "a"), "--json").stdout)
    lean = json.loads(cli("montecarlo", "furuta-montecarlo", "--n", "4", "--out", str(tmp_path / "b"), "--no-plots",
                          "--no-worst", "--json").stdout)
    assert {Path(f).name for f in lean["files"]} == {"samples.csv", "summary.json", "montecarlo.mat", "montecarlo.h5"}
    assert any("worst/" in f for f in full["files"]) and any(f.endswith(".png") for f in full["files"])
    assert (tmp_path / "a" / "samples.csv").read_text() == (tmp_path / "b" / "samples.csv").read_text()


def test_interrupted_monte_carlo_exits_130_with_whole_files(tmp_path, monkeypatch):
    path = variant(tmp_path, "mc", "worst = 3", "worst = 3\nchunk = 4", base="furuta-montecarlo")
    calls = []
    real = mc.run_chunk

    def stop_after_first(*a, **k):
        if calls:
            raise KeyboardInterrupt
        calls.append(1)
        return real(*a, **k)

    monkeypatch.setattr(mc, "run_chunk", stop_after_first)
    out = cli("montecarlo", path, "--n", "12", "--out", str(tmp_path / "m"), "--json", check=False)
    assert out.returncode == 130, out.stderr
    s = json.loads((tmp_path / "m" / "summary.json").read_text())
    assert s["interrupted"] and s["completed"] == 4 and s["requested"] == 12
    assert len(np.loadtxt(tmp_path / "m" / "samples.csv", delimiter=",", skiprows=1)) == 4
    manifest = json.loads((tmp_path / "m" / MANIFEST).read_text())
    assert manifest["interrupted"] is True
    assert sum(f.startswith("worst/") and f.endswith("trajectory.csv") for f in manifest["files"]) == 3
    for f in manifest["files"]:
        assert (tmp_path / "m" / f).stat().st_size > 0
    assert json.loads(out.stdout)["completed"] == 4


def _sigint_default():
    """In the child, before it starts Python: Ctrl-C as a user's shell delivers it. A child inherits an ignored
    SIGINT (a test runner's worker may ignore it), and Python then never raises KeyboardInterrupt."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])  # a polite kill stops it as Ctrl-C does
def test_sigint_stops_a_real_monte_carlo_with_130(tmp_path, sig):
    proc = subprocess.Popen([sys.executable, "-m", "pendulab.cli", "montecarlo", "furuta-montecarlo", "--n", "200000",
                             "--out", str(tmp_path / "m")], stderr=subprocess.PIPE, text=True, preexec_fn=_sigint_default)
    for line in proc.stderr:  # plain progress lines: stderr is not a terminal
        if line.startswith("Monte Carlo:"):
            break
    proc.send_signal(sig)
    rest = proc.stderr.read()
    assert proc.wait(timeout=300) == 130, rest
    s = json.loads((tmp_path / "m" / "summary.json").read_text())
    assert s["interrupted"] and 0 < s["completed"] < 200000
    assert len(list((tmp_path / "m" / "worst").iterdir())) == s["worst"].__len__()
    assert "interrupted:" in rest and not list(tmp_path.glob(".m.staging-*"))


def test_tune_records_its_ensemble(tmp_path):
    out = cli("tune", "furuta-montecarlo", "--n", "2", "--iterations", "2", "--out", str(tmp_path / "t"), "--json")
    d = json.loads(out.stdout)
    assert d["n"] == 2 and d["evaluations"] == 2
    assert json.loads((tmp_path / "t" / "tune.json").read_text())["n"] == 2


# --- design warnings -----------------------------------------------------------------------


@pytest.mark.parametrize("old,new,words", [
    ("poles = [-40.0, -45.0, -50.0, -55.0]", "poles = [-0.1, -0.2, -0.3, -0.4]", ("slower than the closed loop",)),
    ("poles = [-40.0, -45.0, -50.0, -55.0]", "poles = [2.0, -45.0, -50.0, -55.0]", ("observer poles", "right half")),
])
def test_design_warnings_in_table_and_json(tmp_path, old, new, words):
    path = variant(tmp_path, "w", old, new)
    out = cli("simulate", path, "--out", str(tmp_path / "o"), "--no-plots", "--json", check=False)
    warned = json.loads(out.stdout)["warnings"]
    assert any(all(w in x for w in words) for x in warned), warned
    table = cli("simulate", path, "--out", str(tmp_path / "p"), "--no-plots", check=False).stdout
    assert "warning:" in table


def test_first_sample_saturation_and_theorem1_warnings():
    run = experiment.run("furuta-lqr")
    assert any("saturates the actuator at the first sample" in w for w in run.warnings)
    assert run.result.summary()["setup"]["warnings"] == run.warnings
    cfg = experiment.load("fivebar-observer")
    cfg["observer"].update(C3=0.001, mu=[1.0, 1.0])
    with pytest.warns(UserWarning, match="Theorem 1"):
        setup = experiment.build(cfg)
    assert any("Theorem 1" in w for w in experiment.runner.design_warnings(setup))
    assert not experiment.runner.design_warnings(experiment.build("fivebar-observer"))


# --- cache integrity -----------------------------------------------------------------------


def test_damaged_cache_files_are_rebuilt_with_a_notice(tmp_path, monkeypatch, caplog):
    from pendulab.mechanics import codegen

    monkeypatch.setenv("PENDULAB_CACHE_DIR", str(tmp_path))
    src = "from numba import njit\n\n@njit(cache=True)\ndef twice(x):\n    return 2.0 * x\n"
    path = tmp_path / "models" / "toy" / "model.py"
    with caplog.at_level("INFO", logger="pendulab"):
        assert codegen.cached_module("pendulab_test_toy_a", path, lambda: src, label="the toy").twice(2.0) == 4.0
    assert "compiling the toy" in caplog.text
    assert codegen.cache_problem(path) is None
    nbi = next((path.parent / "__pycache__").glob("*.nbi"))
    nbi.write_bytes(nbi.read_bytes()[:40])  # truncated, as by a crash or a full disk
    assert "corrupt" in codegen.cache_problem(path)
    caplog.clear()
    with caplog.at_level("INFO", logger="pendulab"):
        assert codegen.cached_module("pendulab_test_toy_b", path, lambda: src).twice(3.0) == 6.0
    assert "corrupt" in caplog.text and "rebuilding" in caplog.text
    nbc = next((path.parent / "__pycache__").glob("*.nbc"))
    nbc.write_bytes(nbc.read_bytes()[:-9])
    assert "truncated" in codegen.cache_problem(path)
    assert codegen.cached_module("pendulab_test_toy_b2", path, lambda: src).twice(3.0) == 6.0
    path.write_text(src[:30])  # a truncated source: would be an IndentationError
    assert "checksum" in codegen.cache_problem(path)
    assert codegen.cached_module("pendulab_test_toy_c", path, lambda: src).twice(1.0) == 2.0
    info = json.loads(cli("cache", "info", "--json").stdout)
    assert info["root"] == str(tmp_path) and info["models"] == 1 and info["problems"] == {}
    path.write_text("x")
    assert list(json.loads(cli("cache", "info", "--json").stdout)["problems"]) == [str(path.parent)]
    assert "removed 1 cached modules" in cli("cache", "clear").stdout
    assert not (tmp_path / "models").exists()
    library = tmp_path / "kernels" / "toy" / "kernels.py"  # a kernel library is a cached module of its own kind
    assert codegen.cached_module("pendulab_test_toy_d", library, lambda: src).twice(2.0) == 4.0
    assert json.loads(cli("cache", "info", "--json").stdout)["kernels"] == 1
    assert "removed 1 cached modules" in cli("cache", "clear").stdout and not library.exists()


# --- friction identification -----------------------------------------------------------------


@pytest.fixture(scope="module")
def friction_log(tmp_path_factory):
    out = tmp_path_factory.mktemp("fid") / "run"
    cli("simulate", "fivebar-friction-id", "--out", str(out), "--no-plots")
    return str(out / "trajectory.csv")


@pytest.mark.slow  # the five-bar's friction-identification loop compiles for long
def test_untrustworthy_friction_fit_says_so(friction_log):
    out = cli("identify", "friction", friction_log, "--model", "dahl", "--bounded", "--from", "2", "--to", "8",
              "--strict", "--json", check=False)
    assert out.returncode == 1  # --strict: a flagged fit
    fits = json.loads(out.stdout)
    assert fits["q5"]["warnings"], fits["q5"]  # Coulomb + viscous data: Dahl's fc is not identifiable
    assert all(v is None or v > 0 for f in fits.values() for v in f["stderr"].values())  # never a 0 error
    good = cli("identify", "friction", friction_log, "--from", "2", "--to", "8", "--strict")
    assert "warning" not in good.stdout


@pytest.mark.slow
@pytest.mark.parametrize("window,words", [(("8", "2"), ("from < to",)), (("80", "90"), ("outside the record", "[0, 10]"))])
def test_friction_window_errors(friction_log, window, words):
    one_line_error(cli("identify", "friction", friction_log, "--from", window[0], "--to", window[1], check=False), *words)


@pytest.mark.parametrize("args, words", [
    (["lqr", "furuta-thesis-2.52", "--Q", "diag(1,1,1,1)", "--dt", "inf"], ["dt = inf", "finite number > 0"]),
    (["lqr", "furuta-thesis-2.52", "--Q", "diag(1,1,1,1)", "--dt", "nan"], ["dt = nan", "finite number > 0"]),
    (["params", "furuta", "--set", "", "--toml"], ["parameter set of furuta", "unknown key ''"]),
    (["experiments", "--show", ""], ["--show", "unknown key ''"]),
    (["lqr", "furuta", "--Q", "100*diag(25,25,1,1)", "--R", "1", "--dt", "0.001", "--delay-samples", "100000"],
     ["delay_samples = 100000", "100004 states, at most 2000"]),
])
def test_changed_commands_refuse_bad_values(args, words):
    one_line_error(cli(*args, check=False), *words)


def test_ctrl_c_while_the_cli_loads_is_one_line(monkeypatch, capsys):
    """The command's entry point catches an interrupt that lands in pendulab.cli's imports (exit 130)."""
    import builtins
    import sys

    from pendulab import launch

    real_import = builtins.__import__

    def interrupted(name, *args, **kwargs):
        if name == "pendulab.cli":
            raise KeyboardInterrupt
        return real_import(name, *args, **kwargs)

    monkeypatch.delitem(sys.modules, "pendulab.cli", raising=False)
    monkeypatch.setattr(builtins, "__import__", interrupted)
    with pytest.raises(SystemExit) as e:
        launch.main()
    assert e.value.code == 130 and capsys.readouterr().err == "pendulab: interrupted while starting\n"


@pytest.mark.parametrize("value", ["0", "-1", "nan"])
def test_bench_refuses_a_repeat_below_one(value):
    out = cli("bench", "--repeat", value, check=False)
    assert out.returncode == 2 and "--repeat" in out.stderr and "Traceback" not in out.stderr


@pytest.mark.slow
def test_sigint_stops_the_bench_with_130_and_one_line():
    proc = subprocess.Popen([sys.executable, "-m", "pendulab.cli", "bench", "--quick"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=_sigint_default)
    for line in proc.stderr:  # plain progress lines: stderr is not a terminal
        if "warm load" in line:
            break
    proc.send_signal(signal.SIGINT)
    out, rest = proc.communicate(timeout=300)
    assert proc.returncode == 130, rest
    assert "bench interrupted" in rest and "Traceback" not in rest and out == ""


def test_two_runs_cannot_both_claim_one_new_out(tmp_path):
    """The first run claims the folder; a second one, while it runs, is refused; a killed run's claim is taken
    over and its staging folder removed."""
    target = tmp_path / "run"
    with OutputFolder(target, "simulate") as first:
        with pytest.raises(ConfigError, match=rf"another pendulab run \(process {os.getpid()}\) is writing there"):
            OutputFolder(target, "simulate")
        (first.path / "a.txt").write_text("1")
        first.commit()
    assert (target / "a.txt").read_text() == "1" and not list(tmp_path.glob(".run.*"))
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    (tmp_path / ".run.claim").write_text(dead.stdout.strip())  # a run killed before it could let go
    (tmp_path / f".run.staging-{dead.stdout.strip()}").mkdir()  # and its half-written files (SIGKILL)
    (tmp_path / f".run.staging-{dead.stdout.strip()}" / "half.csv").write_text("t,x\n0,")
    (tmp_path / ".run.staging-1").mkdir()  # a live process's (pid 1): not this run's to remove
    with OutputFolder(target, "simulate", overwrite=True) as again:
        (again.path / "b.txt").write_text("2")
        again.commit()
    assert sorted(p.name for p in target.iterdir()) == ["b.txt", "run.json"]
    assert [p.name for p in tmp_path.glob(".run.*")] == [".run.staging-1"]
