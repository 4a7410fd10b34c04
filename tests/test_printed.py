"""The theses' printed numbers beside pendulab's (issue 17): the verdicts, the motor regressions, the Furuta LQR gain."""

import json

import numpy as np
import pytest
from test_cli import cli

from pendulab import printed, reproduce
from pendulab.control import lqr
from pendulab.params import load_linear_model
from pendulab.printed import Cause, Comparison, agrees, decimals

CASES = ["motor-characterization", "furuta-observer", "furuta-lqr"]


def test_printed_digits_decide_agreement():
    assert decimals("9.6172") == 4 and decimals("-50") == 0 and decimals("1.5e-3") == 4 and decimals("-128.80") == 2
    assert agrees("9.6172", 9.61724) and not agrees("9.6172", 9.61726) and agrees("-61.2", -61.221)
    assert agrees("720", 720.4) and not agrees("720", 707.0)


def test_a_verdict_needs_a_cause_that_holds():
    row = lambda printed, value, cause=None, hyp=None: Comparison("c", "q", printed, value, "s", "", cause, hyp).verdict  # noqa: E731
    assert row("1.00", 1.004) == "agrees"
    assert row("1.00", 1.2) == "unexplained"
    assert row("1.00", 1.2, Cause("rounded inputs", within=0.25)) == "explained"
    assert row("1.00", 1.2, Cause("rounded inputs", within=0.1)) == "unexplained"
    assert row("-128.80", -1288.0, Cause("shifted point", corrected="-1288.0")) == "explained"
    assert row("-128.80", -1290.0, Cause("shifted point", corrected="-1288.0")) == "unexplained"
    assert row("384.51", 381.5, Cause("other B", corrected="-384.51"), hyp=-384.514) == "explained"
    assert row("2.0", 3.0, Cause("a statement the docs argue")) == "explained"


@pytest.fixture(scope="module")
def reports(tmp_path_factory):
    return {r.case: r for r in reproduce.run_all(tmp_path_factory.mktemp("printed"), CASES)}


@pytest.mark.slow  # reproductions
@pytest.mark.parametrize("case", CASES)
def test_every_printed_number_of_a_case_is_reported_and_none_is_unexplained(reports, case):
    rep = reports[case]
    listed = {c.quantity for c in rep.thesis}
    for quantity in printed._data()[case]:
        label = printed.printed(case, quantity).get("label", quantity)
        assert any(q == label or q.startswith(label + "[") for q in listed), f"{case}: {quantity} is not reported"
    assert printed.tally(rep.thesis)["unexplained"] == 0, [c for c in rep.thesis if c.verdict == "unexplained"]
    for c in rep.thesis:  # a cause given for one entry is needed there: it does not agree without it
        entry = next(e for q, e in printed._data()[c.case].items() if c.quantity.startswith(e.get("label", q)))
        key = c.quantity.rpartition("[")[2].rstrip("]")
        if key in entry.get("causes", {}):
            assert c.verdict == "explained", c


@pytest.mark.slow  # reproductions
def test_the_report_and_its_index_count_the_verdicts(reports, tmp_path):
    rep = reports["furuta-lqr"]
    n = printed.tally(rep.thesis)
    md = reproduce._markdown(rep)
    assert f"{len(rep.thesis)} printed numbers: {n['agrees']} agree" in md and "hypothesis: -384.519" in md
    index = reproduce._index(list(reports.values()))
    assert "0 differ unexplained" in index and "<th>unexplained</th>" in index


def test_identify_motor_reproduces_the_printed_motor_by_the_thesis_regression():
    d = json.loads(cli("identify", "motor", "--json").stdout)["methods"]["thesis"]
    assert f"{d['R']:.4g}" == f"{float(printed.printed('motor-characterization', 'R')['printed']):.4g}"
    km_over_R = float(printed.printed("motor-characterization", "km_over_R")["printed"])
    assert abs(d["km_over_R"] / km_over_R - 1) < 1e-3
    assert d["R_ci95"][0] < d["R"] < d["R_ci95"][1] and d["km"] == pytest.approx(d["R"] * d["km_over_R"])


def test_identify_motor_applies_the_same_regressions_to_a_users_tables(tmp_path):
    lr, st = tmp_path / "lr.csv", tmp_path / "st.csv"
    V = np.array([2.0, 4, 6, 8, 10])
    lr.write_text("voltage_V,current_A\n" + "".join(f"{v},{0.05 + v / 8:.6f}\n" for v in V))  # i = V/8 + 0.05
    st.write_text("voltage_V,torque_Nm\n" + "".join(f"{v},{0.001 + 0.02 * v:.6f}\n" for v in V))
    m = json.loads(cli("identify", "motor", "--locked-rotor", str(lr), "--static", str(st), "--json").stdout)["methods"]
    assert m["thesis"]["R"] == pytest.approx(8.0, rel=1e-9) and m["thesis"]["km_over_R"] == pytest.approx(0.02, rel=1e-9)
    assert m["affine"]["R"] == pytest.approx(8.0, rel=1e-9)  # an exact line: every affine regression agrees
    assert m["origin"]["R"] < 8.0  # V = 8 i − 0.4, forced through the origin


def test_the_printed_furuta_gain_is_lqr_on_the_upright_a_with_the_hanging_b():
    Q = 100 * np.diag([25.0, 25, 1, 1])
    K = lqr(load_linear_model("furuta-thesis-2.52-lqr"), Q, 1.0).K[0]
    upright, hanging = load_linear_model("furuta-thesis-2.52"), load_linear_model("furuta-thesis-2.50")
    assert np.array_equal(load_linear_model("furuta-thesis-2.52-lqr").A, upright.A)
    assert np.array_equal(load_linear_model("furuta-thesis-2.52-lqr").B, hanging.B)
    rows = printed.compare("furuta-lqr", "K", lqr(upright, Q, 1.0).K, hypothesis=K)
    assert [r.verdict for r in rows] == ["agrees", "explained", "explained", "explained"]
    assert np.linalg.eigvals(upright.A - upright.B @ K[None, :]).real.max() > 100  # it does not balance 2.52


@pytest.mark.parametrize("case", ["fivebar-spherical-lqr", "fivebar-spherical-pfl", "fivebar-compound-lqr",
                                  "fivebar-compound-pfl"])
def test_thesis_b_models_and_gains_come_from_the_printed_set(case):
    """Eqs. 94-104: Table 1 does not give them (the pendulum damping), cicese2020-printed does, to one unit in the
    last printed digit, including the gains and the compound model the estimate did not use."""
    rows = reproduce.fivebar_comparisons(case, case.rsplit("-", 1)[0])
    listed = {r.quantity.partition("[")[0] for r in rows}
    assert all(printed.printed(case, q).get("label", q) in listed for q in printed._data()[case])
    assert printed.tally(rows)["unexplained"] == 0 and printed.tally(rows)["explained"] > len(rows) / 2


@pytest.mark.slow  # a reproduction: the five-bar friction experiments
def test_the_friction_identification_reports_the_printed_values(tmp_path):
    rep = reproduce.run_case("fivebar-friction-id", tmp_path)
    assert [r.printed for r in rep.thesis] == ["0.0040", "0.0533", "0.0285", "0.0369"]
    assert printed.tally(rep.thesis)["unexplained"] == 0
