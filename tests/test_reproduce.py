"""Reproduction reports (issue 6): `pendulab reproduce CASE|all --out DIR`."""

import re

import pytest
from typer.testing import CliRunner

from pendulab import __version__, reproduce
from pendulab.cli import app

FAST = ["motor-characterization", "furuta-observer", "fivebar-observer-fast"]


@pytest.fixture(scope="module")
def reports(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    return out, reproduce.run_all(out, FAST)


@pytest.mark.slow  # reproductions
def test_reports_are_written_and_self_contained(reports):
    out, reps = reports
    for rep in reps:
        page = (out / rep.case / "index.html").read_text()
        md = (out / rep.case / "report.md").read_text()
        assert rep.passed and "pass" in page
        assert __version__ in page and "parameter set" in md or rep.case == "motor-characterization"
        assert not re.search(r"""(src|href)=["'](?!data:|#)[^"']*//""", page), "the report links outside itself"
        assert page.count("data:image/png;base64,") == len(rep.figures) >= 1
        for f in rep.figures:
            assert f"]({f.name})" in md and (out / rep.case / f.name).exists()
    index = (out / "index.html").read_text()
    assert all(f"{c}/index.html" in index for c in FAST) and f"{len(FAST)} of {len(FAST)} cases pass" in index


@pytest.mark.slow  # reproductions
def test_thesis_numbers_sit_next_to_pendulabs(reports):
    _, reps = reports
    obs = next(r for r in reps if r.case == "furuta-observer")
    poles = [r for r in obs.thesis if r.quantity.startswith("observer error poles")]
    assert len(poles) == 4 and max(r.relative for r in poles) < 1e-6 and {r.verdict for r in poles} == {"agrees"}
    typo = next(r for r in obs.thesis if r.quantity.endswith("2.51[4,4]"))
    assert typo.printed == "-128.80" and typo.pendulab == pytest.approx(-1288.0, abs=0.05)
    assert typo.verdict == "explained" and "decimal" in typo.cause.text
    motor = next(r for r in reps if r.case == "motor-characterization")
    assert [r.printed for r in motor.thesis] == ["9.6172", "0.0098797", "0.09501"]
    assert all(r.verdict == "explained" and r.relative < 1e-3 for r in motor.thesis)


@pytest.mark.slow  # reproductions
def test_rerunning_a_case_gives_the_same_numbers(reports, tmp_path):
    _, reps = reports
    again = reproduce.run_case("fivebar-observer-fast", tmp_path)
    first = next(r for r in reps if r.case == "fivebar-observer-fast")
    for k, v in first.numbers.items():
        if k != "run time (s)":
            assert again.numbers[k] == v
    assert again.setup["seed"] == first.setup["seed"] is not None


def test_a_failing_check_exits_nonzero_and_names_it(tmp_path, monkeypatch):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "bad"\n[model]\nname = "furuta"\nparameter_set = "unam2020"\n'
                   '[simulation]\nduration = 0.2\ninitial_state = [0, 3.0, 0, 0]\n'
                   '[expect]\nfinal_deviation_below = 1e-9\n')
    monkeypatch.setitem(reproduce.CASES, "bad-case", (str(bad), None))
    res = CliRunner().invoke(app, ["reproduce", "bad-case", "--out", str(tmp_path / "out")])
    assert res.exit_code == 1
    assert "FAILED bad-case: final |position deviation|" in res.output


def test_any_experiment_gets_a_report(tmp_path):
    """A mechanism file's experiment, reported as the thesis cases are (units from its model)."""
    rep = reproduce.run_case("cartpole-lqr", tmp_path)
    assert rep.passed and (tmp_path / "cartpole-lqr" / "index.html").exists()
    assert "final x deviation (m)" in (tmp_path / "cartpole-lqr" / "report.md").read_text()


def test_unknown_case_is_refused(tmp_path):
    with pytest.raises(Exception, match="did you mean 'furuta-lqr'"):
        reproduce.run_case("furuta-lq", tmp_path)


@pytest.mark.slow
def test_reproduce_all_is_the_test_of_record(tmp_path):
    res = CliRunner().invoke(app, ["reproduce", "all", "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    index = (tmp_path / "index.html").read_text()
    assert f"{len(reproduce.CASES)} of {len(reproduce.CASES)} cases pass" in index and "0 differ unexplained" in index


@pytest.mark.slow
def test_observer_in_the_loop_reports_set_the_printed_design_beside_both_orders(tmp_path):
    """B §5.5.2 (Figs. 32-34): the printed gains of eqs. 100 and 104, γ̂ in both filter orders on the run's motion
    (the replay in the run's own order is the run's γ̂ bit for bit), and the loop run in each order."""
    import numpy as np

    from pendulab import experiment, printed

    rep = reproduce.run_case("fivebar-compound-pfl-observer-calm", tmp_path)
    assert rep.passed and printed.tally(rep.thesis)["unexplained"] == 0
    assert {r.source for r in rep.thesis} == {"B eq. 100", "B eq. 104"}
    assert (tmp_path / rep.case / "uncertainty.png").exists()
    assert sum("on the same motion" in k for k in rep.numbers) == 3
    assert sum("loop with γ̂" in k for k in rep.numbers) == 2 and "filter-then-multiply" in rep.notes
    run = experiment.run("fivebar-compound-pfl-observer-calm")
    replay = reproduce.order_replay(run)
    np.testing.assert_array_equal(replay["multiply-then-filter"], run.result.gamma_hat)
    assert 0 < np.abs(replay["filter-then-multiply"] - run.result.gamma_hat).max() < 0.05 * np.abs(run.result.gamma_hat).max()


@pytest.mark.slow  # a reproduction
def test_the_observer_reports_set_theorem_1_beside_the_printed_c3(tmp_path):
    """Thesis B says its C3 = diag(300, 40) follows from eq. 42; for the run's own peaks of M̂⁻¹γ the bound
    is about (1856, 715), and the report says so, and what it means."""
    from pendulab import reproduce as rp
    from pendulab.estimation.sliding_mode import theorem1_bound

    (rep,) = rp.run_all(tmp_path, ["fivebar-observer"])
    mu = [rep.numbers[f"peak |M̂⁻¹γ| on {n} (rad/s²)"] for n in ("q1", "q5")]
    bound = [rep.numbers[f"Theorem 1 bound on C3 for that peak, θ = 0.5, on {n} (rad/s²)"] for n in ("q1", "q5")]
    assert bound == [theorem1_bound(25.0, 10.0, m) for m in mu]  # C2 = 25 I, C1 = 10 I
    assert round(bound[0]) == 1856 and round(bound[1]) == 715
    assert "Theorem 1 asks for C3 above (1856, 715)" in rep.notes and "sufficient, not necessary" in rep.notes
