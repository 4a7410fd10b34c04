"""Every pendulab number quoted in docs/ is recomputed here and must appear in the text."""

from pathlib import Path

import numpy as np
import pytest

from pendulab.analysis.linearize import linearize
from pendulab.control import lqr, pfl
from pendulab.estimation import luenberger
from pendulab.io.matrices import parse_matrix
from pendulab.params import load_linear_model
from pendulab.sim import simulate
from pendulab.systems import resolve

DOC = (Path(__file__).parents[1] / "docs" / "furuta.md").read_text()
Q = 100 * np.diag([25.0, 25.0, 1.0, 1.0])


def vec(v, digits=3):
    return "[" + ", ".join(f"{x:.{digits}f}" for x in v) + "]"


def assert_in_doc(text):
    assert text in DOC, f"{text!r} not found in docs/furuta.md"


DOCS = Path(__file__).parents[1] / "docs"


def _numbers(page):
    import importlib.util
    import sys

    if str(DOCS) not in sys.path:
        sys.path.append(str(DOCS))  # for the scripts' `import numeric_env`
    path = DOCS / f"{page}_numbers.py"
    spec = importlib.util.spec_from_file_location(f"{page}_numbers", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _generated():
    """docs/generated.py: the marked regions of a page."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("generated", DOCS / "generated.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_motor_numbers():
    assert_in_doc(_numbers("furuta").motor_table())
    assert_in_doc("thesis's own (F §3.2.1: R = 9.6172 Ω, km = 0.09501 N·m/A)")


def test_gravity_entries_and_gains(furuta):
    lin = linearize(furuta, "upright")
    assert_in_doc(f"`A[2,1]` = {lin.A[2, 1]:.2f}")
    assert_in_doc(f"`A[3,1]` = {lin.A[3, 1]:.2f}")
    assert_in_doc("`K` = " + vec(lqr(load_linear_model("furuta-thesis-2.52"), Q, 1.0).K[0]))
    assert_in_doc("`K` = " + vec(lqr(lin, Q, 1.0).K[0]))
    L = luenberger(load_linear_model("furuta-thesis-2.50"), [-210.7, -279.5, -434.3, -485.9]).L
    assert_in_doc(f"first row [{L[0, 0]:.2f}, {L[0, 1]:.3f}]")


def test_printed_gain_balances_nonlinear_plant(furuta):
    K = lqr(load_linear_model("furuta-thesis-2.52"), Q, 1.0)
    x_eq = np.array([0.0, np.pi, 0.0, 0.0])
    r = simulate(furuta, x_eq + [0, -np.deg2rad(10), 0, 0], duration=5.0, controller=K, u_limits=(-24, 24))
    assert np.abs(r.x[-1] - x_eq).max() < 1e-4


@pytest.mark.slow
def test_fivebar_printed_set_lies_within_the_estimate():
    mod = _numbers("fivebar")
    p, ci = mod.estimate()  # the shipped set lies within the estimate's rounding interval
    shipped = resolve("fivebar-spherical", "cicese2020-printed").params.values
    assert all(abs(shipped[n] - v) <= c for n, v, c in zip(mod.ESTIMATED, p, ci))


@pytest.mark.slow
def test_table1_closed_loop_diverges_far_from_a_singular_configuration():
    from pendulab.errors import SimulationError

    plant = resolve("fivebar-spherical", "cicese2020")
    lin = linearize(plant, "upright")
    K = lqr(lin, parse_matrix("blockdiag(8 I, 0.2 I)", 8, "Q"), np.eye(2))
    H0 = np.array([0, 0.1, 0.01, -0.1, 0, 0, 0, 0])
    for ctrl in (K, pfl(plant, lin, K)):
        with pytest.raises(SimulationError, match="simulation stopped near t = .* non-finite") as info:
            simulate(plant, H0, duration=2.0, controller=ctrl)
        r = info.value.partial
        assert 0 < r.t.size < 2001 and np.all(np.isfinite(r.x))
        names = plant.compiled.full_names[: plant.compiled.nqf]
        for x in r.x[np.abs(r.u).max(axis=1) < 1e4]:
            q = dict(zip(names, plant.compiled.kinematics(x, plant.p)[0]))
            assert abs(np.sin(q["q6"] - q["q2"])) > 0.3  # never near l2 l6 sin(q6 - q2) = 0
        r = simulate(plant, 0.01 * H0, duration=10.0, controller=ctrl)
        assert np.abs(r.x[-1, :4]).max() < 2e-3


@pytest.mark.slow
def test_the_printed_set_recovers_from_the_thesis_state():
    plant = resolve("fivebar-spherical", "cicese2020-printed")
    lin = linearize(plant, "upright")
    K = lqr(lin, parse_matrix("blockdiag(8 I, 0.2 I)", 8, "Q"), np.eye(2))
    for ctrl in (K, pfl(plant, lin, K)):
        r = simulate(plant, [0, 0.1, 0.01, -0.1, 0, 0, 0, 0], duration=10.0, controller=ctrl)
        assert np.abs(r.x[-1, :4]).max() < 1e-2
        assert np.abs(r.u).max() < 2.0


def test_performance_page_shows_the_recorded_bench_run():
    """docs/performance.md's current table is docs/performance.json's run, as docs/performance_numbers.py prints it."""
    text = (DOCS / "performance.md").read_text()
    assert _generated().regions(text, "performance") == _numbers("performance").sections()


@pytest.mark.slow
@pytest.mark.parametrize("page", ["observers", "swingup", "rig", "furuta", "mechanisms", "fivebar"])
def test_generated_tables_are_current(page):
    """Each page's script, run in a fresh interpreter as a user runs it, so that docs/numeric_env.py pins the
    numeric kernels before NumPy loads."""
    import json
    import subprocess
    import sys

    code = (f"import json, runpy, sys; sys.path.insert(0, {str(DOCS)!r}); "
            f"print(json.dumps(runpy.run_path({str(DOCS / f'{page}_numbers.py')!r})['sections']()))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    text = (DOCS / f"{page}.md").read_text()
    assert _generated().regions(text, page) == json.loads(out.splitlines()[-1]), \
        f"docs/{page}.md is stale: .venv/bin/python docs/generated.py {page}"


def test_prose_values_derived_from_the_parameter_sets():
    """The parameter values the pages quote in words, as the shipped sets give them."""
    furuta = resolve("furuta", "unam2020").params.values
    swingup = (DOCS / "swingup.md").read_text()
    assert f"the pendulum ({furuta['m2']:g} kg at {furuta['lc2']:.3f} m)" in swingup
    assert (f"24 V · km/R = 24 · {furuta['km']:.5g}/{furuta['R']:.5g} = {24 * furuta['km'] / furuta['R']:.3f} N·m"
            in swingup.replace("\n  ", " "))
    fivebar = resolve("fivebar", "cicese2020").params.values
    assert f"(l1 = {100 * fivebar['l1']:.0f} cm, l5 = {100 * fivebar['l5']:.1f} cm)" in swingup.replace("\n", " ")


def test_fivebar_page_gives_the_open_loop_poles_of_table_1():
    """The overdamped pendulum of Table 1: the pendulum's stable open-loop pole (the second fastest) and the
    unstable one."""
    ev = np.sort(np.linalg.eigvals(linearize(resolve("fivebar-spherical", "cicese2020"), "upright").A).real)
    text = (DOCS / "fivebar.md").read_text().replace("\n", " ")
    assert f"near −{-ev[1]:.0f} and +{ev[-1]:.2f} rad/s" in text
