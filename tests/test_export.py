"""C export of the loop's digital controller (issue 19): the generated C99 compiles cleanly, computes
the run's inputs from the run's measurements, and runs in the loop in place of the simulated controller."""

import json
import shutil
import subprocess
import typing

import numpy as np
import pytest
from scipy.io import loadmat
from test_cli import cli

from pendulab import experiment
from pendulab.export.controller import export_c
from pendulab.export.ctranslate import ExportError
from pendulab.export.sil import FLAGS, CLibrary
from pendulab.sim.loop import prepare

GCC = shutil.which("gcc")
needs_gcc = pytest.mark.skipif(GCC is None, reason="needs gcc to compile the exported C (CI has it)")
FAST = ["furuta-lqr"]  # cheap to run
IN_LOOP = ["furuta-swingup", "cartpole-swingup", "reaction-wheel-swingup", "fivebar-compound-lqr-observer",
           "fivebar-spherical-pfl-observer"]  # + SIL, slow job
BOARD_ONLY = ["furuta-montecarlo", "fivebar-compound-pfl-observer", "fivebar-compound-pfl-observer-calm",
              "fivebar-spherical-lqr-observer", "qube-servo2-lqr", "reaction-wheel-lqr"]  # slow job
SLOW = ["furuta-observer"] + IN_LOOP + BOARD_ONLY
CASES = FAST + [pytest.param(n, marks=pytest.mark.slow) for n in SLOW]
DELAYED = ["furuta-rig", "furuta-delay"]  # an observer behind an input delay: tests/test_firmware.py


def _made(name, root):
    """The experiment's run, its double and its float export, each made through the CLI."""
    run, dbl, flt = root / "run", root / "c", root / "cf"
    cli("simulate", name, "--out", str(run), "--no-plots")
    cli("export", "c", name, "--out", str(dbl))
    cli("export", "c", name, "--out", str(flt), "--real", "float")
    return run, dbl, flt


def _compiles_cleanly(name, dbl, flt, tmp_path):
    """With gcc and, where it is installed (.ci/run installs it), clang: -std=c99 -Wall -Wextra -Wpedantic -Werror."""
    for cc in (GCC, *filter(None, [shutil.which("clang")])):
        for folder in (dbl, flt):
            for extra in ([], ["-DPL_REAL_FLOAT"]):
                out = subprocess.run([cc, *FLAGS, *extra, "-c", str(folder / "controller.c"), "-o",
                                      str(tmp_path / "c.o")], capture_output=True, text=True)
                assert out.returncode == 0, f"{cc}: {out.stderr}"
    text = (dbl / "controller.h").read_text()
    for contract in ("#define PL_NY", "#define PL_NU", "#define PL_DT", "typedef double pl_real;",
                     "void pl_controller_init(pl_controller *c);",
                     "void pl_controller_step(pl_controller *c, const pl_real y[PL_NY], pl_real u[PL_NU]);",
                     "floating-point operations per step", f"experiment {name!r}", "pendulab"):
        assert contract in text
    source = (dbl / "controller.c").read_text()
    assert "malloc" not in source
    file_scope = [ln for ln in source.splitlines() if ln and not ln[0].isspace() and not ln.startswith(("#", "/*", "{", "}"))]
    assert all(ln.startswith("static const ") or "(" in ln for ln in file_scope), "mutable global state"


def _board_code_reproduces_the_inputs(name, run, dbl):
    """The code as a board compiles it (the C library's sin and cos), fed the run's measurements row by
    row at full precision, returns the run's inputs."""
    mat = loadmat(run / "result.mat")
    y, u = mat["y"], mat["u"]
    lib = CLibrary(dbl, simulation_trig=False)
    got = np.array([lib.step(row) for row in y])
    setup = experiment.build(experiment.load(name))
    lim = prepare(setup.sim_plant, **setup.loop).meta["u_max"]
    scale = max(float(np.max(np.abs(lim))) if np.all(np.isfinite(lim)) else 0.0, float(np.max(np.abs(u))), 1e-12)
    assert np.max(np.abs(got - u)) <= 1e-9 * scale


def _in_the_loop_gives_the_same_run(name, run, dbl, flt, tmp_path):
    """In double the exported code in the loop gives the built-in controller's trajectory; in float the closed
    loop still passes the experiment's checks."""
    cli("simulate", name, "--out", str(tmp_path / "sil"), "--no-plots", "--controller-from", str(dbl))
    a, b = loadmat(run / "result.mat"), loadmat(tmp_path / "sil" / "result.mat")
    assert np.max(np.abs(a["x"] - b["x"])) <= 1e-9 * max(1.0, np.max(np.abs(a["x"])))
    saturated = [json.loads((folder / "summary.json").read_text())["metrics"]["saturation_fraction"]
                 for folder in (run, tmp_path / "sil")]
    assert saturated[0] == saturated[1]  # the code saturates inside; the report still sees its limits
    r = cli("simulate", name, "--out", str(tmp_path / "silf"), "--no-plots", "--controller-from", str(flt), check=False)
    assert r.returncode == 0 and "FAIL" not in r.stdout, r.stdout + r.stderr


@needs_gcc
@pytest.mark.parametrize("name", CASES)
def test_exported_code_compiles_reproduces_the_run_and_runs_in_the_loop(name, tmp_path):
    run, dbl, flt = _made(name, tmp_path)
    _compiles_cleanly(name, dbl, flt, tmp_path)
    _board_code_reproduces_the_inputs(name, run, dbl)
    if name not in BOARD_ONLY:
        _in_the_loop_gives_the_same_run(name, run, dbl, flt, tmp_path)


@pytest.mark.slow
def test_every_exportable_shipped_experiment_is_checked():
    """The cases above are every shipped experiment that exports; the others say why they do not."""
    exportable = []
    for name in experiment.shipped_experiments():
        setup = experiment.build(name)
        try:
            export_c(prepare(setup.plant, **setup.loop), experiment=name)
        except ExportError as e:
            assert any(why in str(e) for why in ("no controller or observer", "add an observer", "analog observer",
                                                 "varies with time")), e
        else:
            exportable.append(name)
    assert sorted(exportable) == sorted(FAST + SLOW + DELAYED)


def test_export_writes_files_without_a_compiler(tmp_path, monkeypatch):
    """Export needs no compiler; software in the loop says it needs one."""
    monkeypatch.setenv("PATH", str(tmp_path))  # no gcc, no cc
    monkeypatch.delenv("CC", raising=False)
    out = tmp_path / "c"
    cli("export", "c", "furuta-lqr", "--out", str(out))
    assert {p.name for p in out.iterdir()} >= {"controller.h", "controller.c", "README.md"}
    r = cli("simulate", "furuta-lqr", "--out", str(tmp_path / "s"), "--controller-from", str(out), check=False)
    assert r.returncode == 2 and "no C compiler" in r.stderr and not (tmp_path / "s").exists()


@pytest.mark.parametrize("change, message", [
    (lambda loop: loop.update(controller=lambda t, x, y, z, u: None), "a Python function cannot be exported"),
    (lambda loop: loop.update(controller=None, observer=None), "no controller or observer to export"),
    (lambda loop: loop.update(feedback="state"), "feeds back the plant's true state"),
    (lambda loop: loop.update(observer=None, feedback=None), "add an observer to export it"),
    (lambda loop: loop.update(u_ff=lambda t: [np.sin(t)]), "varies with time"),
])
def test_what_cannot_be_exported_is_named(change, message):
    setup = experiment.build(experiment.load("furuta-lqr"))
    loop = dict(setup.loop)
    change(loop)
    with pytest.raises(ExportError, match=message):
        export_c(prepare(setup.sim_plant, **loop), experiment="furuta-lqr")


def test_bad_options_and_folders(tmp_path):
    out = tmp_path / "c"
    for args, message in ((["--real", "half"], "must be 'double' or 'float'"),
                          (["--prefix", "9x"], "must be a C identifier"),
                          (["--prefix", "a-b"], "must be a C identifier")):
        r = cli("export", "c", "furuta-lqr", "--out", str(out), *args, check=False)
        assert r.returncode == 2 and message in r.stderr and not out.exists(), r.stderr
    r = cli("export", "c", "no-such-experiment", "--out", str(out), check=False)
    assert r.returncode == 2 and "no-such-experiment" in r.stderr
    cli("export", "c", "furuta-lqr", "--out", str(out), "--prefix", "rig")
    assert "void rig_controller_step(rig_controller *c" in (out / "controller.h").read_text()
    r = cli("export", "c", "furuta-lqr", "--out", str(out), check=False)
    assert r.returncode == 2 and "--overwrite" in r.stderr
    for folder, message in ((tmp_path / "none", "no such folder"), (tmp_path, "controller.h is missing")):
        r = cli("simulate", "furuta-lqr", "--out", str(tmp_path / "s"), "--controller-from", str(folder), check=False)
        assert r.returncode == 2 and message in r.stderr, r.stderr


@needs_gcc
def test_an_export_for_another_loop_is_refused(tmp_path):
    """Another model is refused by name, even with the same shapes (the reaction wheel's 2 measurements,
    1 input and 4 states are the Furuta's); the same model with another sample period by its shapes."""
    for source, target, message in (("furuta-lqr", "fivebar-compound-lqr", "exported for model furuta"),
                                    ("reaction-wheel-lqr", "furuta-lqr", "exported for model reaction-wheel"),
                                    ("qube-servo2-lqr", "furuta-lqr", "sample period 0.002 s")):
        dbl = tmp_path / source
        cli("export", "c", source, "--out", str(dbl))
        r = cli("simulate", target, "--out", str(tmp_path / "s"), "--controller-from", str(dbl), check=False)
        assert r.returncode == 2 and message in r.stderr and not (tmp_path / "s").exists(), r.stderr


# --- the translator on its own ---------------------------------------------------------------

def _translate(sources, name, args, consts=None):
    from pendulab.export.ctranslate import Program, parse_functions, specialize

    prog = Program("t", parse_functions(sources), dict(consts or {}))
    em = specialize(prog, name, args)
    return prog, em


def _c_file(prog, entry: str) -> str:
    head = ["#include <math.h>", "typedef double pl_real;", "#define PL_K(x) x",
            *[f"#define PL_{m.upper()} {m}" for m in sorted(prog.math_used)], "#define PL_VSIN sin", "#define PL_VCOS cos"]
    return "\n".join(head + [c[1] for c in prog.constants.values()] + [e.source for e in prog.emitted] + [entry]) + "\n"


@needs_gcc
def test_translated_linear_algebra_matches_numpy(tmp_path):
    """The generated modules' Cholesky and LU solvers, translated for n = 3, solve like NumPy."""
    import ctypes
    from importlib import resources

    from pendulab.export.ctranslate import Arr, Const, specialize

    text = resources.files("pendulab.mechanics").joinpath("templates/linalg.py").read_text()
    a3 = Arr("A", (3, 3), (3, 1))
    prog, spd = _translate([text], "solve_spd", [a3, Arr("b", (3,), (1,)), Const(3)])
    lu = specialize(prog, "lu_factor", [Arr("A", (3, 3), (3, 1)), Arr("piv", (3,), (1,)), Const(3)])
    sol = specialize(prog, "lu_solve", [Arr("A", (3, 3), (3, 1)), Arr("piv", (3,), (1,)), Arr("B", (3, 2), (2, 1)),
                                        Const(3), Const(0), Const(2)])
    entry = (f"void spd(double *A, double *b) {{ {spd.name}(A, b); }}\n"
             f"void lu(double *A, double *piv, double *B) {{ {lu.name}(A, piv); {sol.name}(A, piv, B); }}")
    (tmp_path / "t.c").write_text(_c_file(prog, entry))
    subprocess.run([GCC, *FLAGS, "-fPIC", "-shared", "-o", str(tmp_path / "t.so"), str(tmp_path / "t.c"), "-lm"],
                   check=True)
    lib = ctypes.CDLL(str(tmp_path / "t.so"))
    rng = np.random.default_rng(3)
    M = rng.normal(size=(3, 3))
    S = M @ M.T + 3 * np.eye(3)
    b = rng.normal(size=3)
    A, x = S.copy(), b.copy()
    lib.spd(ctypes.c_void_p(A.ctypes.data), ctypes.c_void_p(x.ctypes.data))
    assert np.allclose(S @ x, b, rtol=1e-13, atol=1e-13)
    A, piv, B = M.copy(), np.zeros(3), rng.normal(size=(3, 2))
    X = B.copy()
    lib.lu(ctypes.c_void_p(A.ctypes.data), ctypes.c_void_p(piv.ctypes.data), ctypes.c_void_p(X.ctypes.data))
    assert np.allclose(M @ X, B, rtol=1e-12, atol=1e-12)


def test_translator_folds_constants_and_names_what_it_cannot_translate():
    from pendulab.export.ctranslate import Arr, Const, Missing, Scalar

    src = '''
def f(P, u, x):
    if P.on:
        for j in range(NU):
            u[j] = P.gain[j] * 2.0
    else:
        u[0] = x[0]
'''
    params = typing.NamedTuple("Params", [("on", bool), ("gain", np.ndarray)])
    prog, em = _translate([src], "f", [Const(params(True, np.array([1.5, 3.0]))), Arr("u", (2,), (1,)),
                                       Missing("x", "the plant's true state")], {"NU": 2})
    assert "x" not in em.source.split("{", 1)[1] and "for (j = 0; j < 2; j++)" in em.source
    with pytest.raises(ExportError, match=r"f \(line 7\): reads 'x' \(the plant's true state\)"):
        _translate([src], "f", [Const(params(False, np.zeros(2))), Arr("u", (2,), (1,)),
                                Missing("x", "the plant's true state")], {"NU": 2})
    for body, message in (("    while True:\n        pass\n", "statement While"),
                          ("    u[0] = len(u)\n", "reads 'len'"),
                          ("    for i in [1, 2]:\n        pass\n", "only `for name in range"),
                          ("    v = u[0:k]\n", "slice bounds must be constants"),
                          ("    g(u, k)\n", "g calls itself")):
        with pytest.raises(ExportError, match=message):
            _translate([f"def g(u, k):\n{body}"], "g", [Arr("u", (2,), (1,)), Scalar("k", "int")])


def test_the_readme_says_which_math_functions_the_c_uses():
    """A controller that calls no <math.h> function says so, and one that does names them."""
    for name, math in (("furuta-lqr", None), ("furuta-swingup", "cos")):
        setup = experiment.build(name)
        readme = export_c(prepare(setup.plant, **setup.loop), experiment=name).readme
        assert "for nothing" not in readme
        assert ("no `<math.h>`" in readme) if math is None else ("`<math.h>` only for" in readme and math in readme)


@needs_gcc
def test_tunable_parameters_live_in_the_struct_and_the_code_id_covers_the_rest(tmp_path):
    """The blocks' tunable parameters (gains, limits, the hand-over's metric) are ``c->parameters``, laid out as
    the header says: ``init`` loads the exported ones, ``set_parameters`` changes them, ``restart`` keeps them.
    The code id does not depend on the precision, the run's length or a gain, and changes with the model."""
    swing = experiment.build("furuta-swingup")
    code = export_c(prepare(swing.plant, **swing.loop), experiment="furuta-swingup")
    names = [p["name"] for p in code.info["parameters"]]
    assert names == ["K", "model_copy.Lo", "model_copy.So", "model_copy.c3", "swing_up.P", "swing_up.rho_in",
                     "swing_up.rho_out", "swing_up.su", "swing_up.target", "saturation.u_min", "saturation.u_max"]
    assert "#define PL_NPARAM 48" in code.header and f"#define PL_CODE_ID 0x{code.info['code_id']:08X}UL" in code.header
    code.write(tmp_path / "c")
    lib = CLibrary(tmp_path / "c")
    assert lib.code_id == code.info["code_id"] and np.array_equal(lib.parameters, code.info["parameter_values"])
    y = np.array([0.01, 3.1])
    first = lib.step(y)
    su = next(p["offset"] for p in code.info["parameters"] if p["name"] == "swing_up.su")
    lib.set_parameters([0.0], first=su)  # kE = 0: no energy pumping
    lib.restart()
    assert lib.parameters[su] == 0.0 and lib.step(y) != first
    lib.init()
    assert np.array_equal(lib.parameters, code.info["parameter_values"]) and lib.step(y) == first
    with pytest.raises(ExportError, match=r"parameters \[47, 49\): the controller has 48"):
        lib.set_parameters([1.0, 2.0], first=47)

    def code_id(cfg, **kw):
        s = experiment.build(cfg)
        loop = prepare(s.plant, **s.lasting(kw.pop("duration", None)).loop)
        return export_c(loop, experiment="x", **kw).info["code_id"]

    cfg = experiment.load("furuta-swingup")
    assert code_id(cfg, real="float") == code_id(cfg, duration=0.5) == code.info["code_id"]
    cfg["swing_up"]["kE"] *= 2
    assert code_id(cfg) == code.info["code_id"]
    cfg["model"]["parameter_set"] = "qube-servo2"
    assert code_id(cfg) != code.info["code_id"]
