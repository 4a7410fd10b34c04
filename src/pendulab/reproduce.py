"""Reproduction reports: ``pendulab reproduce CASE|all --out DIR``.

Each case runs its experiment and writes ``DIR/CASE/index.html`` (self-contained, figures
embedded) and ``DIR/CASE/report.md`` (figures beside it). A report gives the setup
(pendulab version, parameter set, parameters, gains, initial state, seed), the figures
matching the thesis's, the checks and key numbers, and every number the thesis publishes
for that experiment next to pendulab's, with the relative difference and, where they
disagree, the cause (the documents under docs/ give the investigation). Every figure and
number is produced by the run; nothing is stored. ``all`` adds ``DIR/index.html`` with a
pass/fail badge per case.
"""

from __future__ import annotations

import base64
import html
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pendulab import experiment
from pendulab.analysis.lti import controllability, observability
from pendulab.control import lqr
from pendulab.errors import ConfigError, unknown_key_error
from pendulab.identification.motor import characterize
from pendulab.params import load_linear_model, printed_matrices
from pendulab.version import __version__
from pendulab.viz.animation import frames_of, write_html
from pendulab.viz.plots import (
    plot_friction_fit,
    plot_motor,
    plot_poles,
    plot_result,
    plot_roa,
    plot_swingup,
    plot_uncertainty,
)


@dataclass
class Row:
    """One published number: the thesis's (None when the shipped copy withholds it) and pendulab's."""

    quantity: str
    thesis: float | None
    pendulab: float
    source: str
    note: str = ""

    @property
    def relative(self) -> float | None:
        return None if self.thesis in (None, 0) else abs(self.pendulab - self.thesis) / abs(self.thesis)


@dataclass
class Report:
    case: str
    title: str
    source: str
    setup: dict
    checks: list  # (name, value, limit, passed)
    numbers: dict  # key numbers of the run
    thesis: list[Row]
    figures: list[Path] = field(default_factory=list)
    notes: str = ""
    animation: Path | None = None  # the 3D player of the run (also embedded in index.html)

    @property
    def passed(self) -> bool:
        return all(c[3] for c in self.checks)


# --- cases ----------------------------------------------------------------------------------

def _experiment_report(case: str, name: str, out: Path, extra=None) -> Report:
    cfg = experiment.load(name)
    run = experiment.run(cfg)
    r = run.result
    figures = plot_result(r, out)
    m = r.metrics()
    numbers = {}
    for s in r.output_names:
        unit = r.units[s] or "-"
        numbers[f"final {s} deviation ({unit})"] = m["states"][s]["final_deviation"]
        numbers[f"ITAE {s} ({unit} s²)"] = m["states"][s]["itae"]
    for u, v in m.get("peak_input", {}).items():
        numbers[f"peak |{u}|"] = v
    if r.xhat is not None:
        numbers.update({f"final estimation error {k}": v for k, v in m["estimation_error_final"].items()})
    poles = plot_poles(run, out / "poles.png")
    if poles is not None:
        figures.append(poles)
    setup = _setup(cfg, run)
    rep = Report(case, cfg.get("description", name), cfg.get("source", ""), setup,
                 [(c.name, c.value, c.limit, c.passed) for c in run.checks], numbers, [], figures)
    if hasattr(run.plant, "compiled") and run.plant.compiled.point_names:

        rep.animation = write_html(frames_of(run.plant, r.t, r.x, f"{case} — {run.plant.describe()}", fps=25),
                                   out / "animation.html")
    if extra:
        extra(rep, run, out)
    return rep


def _setup(cfg: dict, run) -> dict:
    meta = run.result.meta
    plant = run.plant
    s = {"pendulab version": __version__, "experiment": cfg.get("name"), "model": meta.get("plant"),
         "parameter set": meta.get("parameter_set"), "seed": meta.get("seed"), "dt (s)": meta.get("dt"),
         "initial state": np.round(run.result.x[0], 6).tolist()}
    if plant is not None and getattr(plant, "params", None) is not None:
        s["parameters"] = {k: float(v) for k, v in (meta.get("plant_parameters") or plant.params.values).items()}
    for key in ("controller", "observer"):
        if meta.get(key):
            s[key] = meta[key]
    return s


def _motor(case: str, out: Path) -> Report:
    c = characterize()
    fig = plot_motor(c, out / "motor.png")
    numbers = {"R through the origin (Ω)": c.R, "R with intercept (Ω)": c.resistance_affine.slope,
               "km/R through the origin (N m/V)": c.torque_per_volt.slope,
               "km/R with intercept (N m/V)": c.torque_per_volt_affine.slope, "ke from the rated point (V s/rad)": c.ke}
    rows = [Row("R (F §3.2.1, Fig. 3.8)", None, c.R, "F §3.2.1",
                "withheld in the shipped copy; pendulab's through-origin fit (the affine fit gives "
                f"{c.resistance_affine.slope:.4g})"),
            Row("km/R (F eq. 3.1, Fig. 3.9)", None, c.torque_per_volt.slope, "F §3.2.1",
                f"withheld; the affine fit gives {c.torque_per_volt_affine.slope:.3g}")]
    checks = [("R 95 % interval excludes 0", float(-c.resistance.slope_ci95[0]), 0.0, c.resistance.slope_ci95[0] > 0),
              ("R² of V = R i", 1 - c.resistance.r_squared, 0.1, c.resistance.r_squared > 0.9)]
    return Report(case, "DC-motor characterization: locked-rotor and static-deflection tests (thesis F §3.2.1)",
                  "thesis F §3.2.1, Tables 3.2, 3.3", {"pendulab version": __version__, "data": "F Tables 3.2, 3.3"},
                  checks, numbers, rows, [fig])


def _printed_matrix_rows(rep: Report, model: str) -> None:
    """Every entry of the thesis's printed controllability/observability matrices of ``model``."""
    lin = load_linear_model(model)
    for eq, item in printed_matrices().items():
        if item["model"] != model:
            continue
        M = (controllability(lin.A, lin.B) if item["kind"] == "controllability" else observability(lin.A, lin.C)).matrix
        typos = {(int(r) - 1, int(c) - 1): v for r, c, v in item.get("typos", [])}
        for (i, j), v in np.ndenumerate(np.asarray(item["matrix"], float)):
            if v not in (0.0, 1.0):
                note = ""
                if (i, j) in typos:
                    note = f"a shifted decimal point: the product is {v:g} (docs/furuta.md)"
                    v = typos[(i, j)]
                rep.thesis.append(Row(f"{item['kind']} matrix {eq.replace('eq_', '').replace('_', '.')}[{i + 1},{j + 1}]",
                                      v, float(M[i, j]), f"F eq. {eq[3:].replace('_', '.')}", note))


def _furuta_lqr_rows(rep: Report, run, out: Path) -> None:
    _printed_matrix_rows(rep, "furuta-thesis-2.52")
    K = lqr(load_linear_model("furuta-thesis-2.52"), 100 * np.diag([25.0, 25, 1, 1]), 1.0).K[0]
    rep.thesis += [Row(f"LQR gain K[{j + 1}] on the printed model 2.52", None, float(k), "F §4.2",
                       "withheld; pendulab's lqr(A, B, Q, R) on the printed A, B") for j, k in enumerate(K)]
    rep.thesis += [Row(f"LQR gain K[{j + 1}] on the table-derived model", None, float(k), "F Tables 3.5/3.6",
                       "the printed 2.52 cannot be derived from the tables (docs/furuta.md, item 1)")
                   for j, k in enumerate(run.controller.K[0])]


def _furuta_observer_rows(rep: Report, run, out: Path) -> None:
    poles = sorted(run.result.meta["experiment"]["observer"]["poles"])
    dt = run.result.meta["dt"]
    z = np.asarray(run.observer.error_eigenvalues(), complex)
    s = np.sort((np.log(z) / dt).real) if run.observer.dt is not None else np.sort(z.real)
    _printed_matrix_rows(rep, "furuta-thesis-2.50")
    rep.thesis += [Row(f"observer error pole {i + 1} (rad/s)", p, float(v), "F §4.1",
                       "the discrete design places z = exp(s dt); shown as ln(z)/dt")
                   for i, (p, v) in enumerate(zip(poles, s))]


def _fivebar_observer_rows(rep: Report, run, out: Path) -> None:
    r = run.result
    gamma = np.column_stack([0.15 * np.sin(2 * np.pi * r.t), 0 * r.t])
    rep.figures.append(plot_uncertainty(r.t, gamma, r.gamma_hat, r.output_names, out / "uncertainty.png"))
    obs = run.observer
    acc = np.array([np.linalg.solve(obs.plant.compiled.mass(x, obs.p), g) for x, g in zip(r.x, gamma)])
    for i, n in enumerate(r.output_names):
        rep.thesis.append(Row(f"C3 on {n} vs peak |M̂⁻¹γ| (rad/s²)", float(obs.c3[i]), float(np.abs(acc[:, i]).max()),
                              "B §3.4", "the thesis's C3 sits just above the peak uncertainty (docs/observers.md)"))


def _friction_rows(rep: Report, run, out: Path) -> None:
    log = next(iter(run.identification.values()))["log"]
    rep.figures.append(plot_friction_fit(log, {j: it["fit"] for j, it in run.identification.items()},
                                         out / "friction_fit.png"))
    for j, it in run.identification.items():
        for k, v in it["fit"].parameters.items():
            rep.numbers[f"{k} on {j} (identified)"] = v
            rep.numbers[f"{k} on {j} (true, simulated plant)"] = it["truth"][k]
            rep.thesis.append(Row(f"{k} on {j}", None, v, "B §4.3",
                                  "withheld; the thesis identified a lab record, pendulab a simulated plant of known friction"))


def _fivebar_lqr_rows(rep: Report, run, out: Path) -> None:
    for j, k in enumerate(run.controller.K.ravel()):
        if abs(k) > 1e-9:
            rep.thesis.append(Row(f"gain K[{j // run.controller.K.shape[1] + 1},{j % run.controller.K.shape[1] + 1}]",
                                  None, float(k), "B eqs. 94-100", "withheld; docs/fivebar.md tabulates them"))


def _swingup_rows(rep: Report, run, out: Path) -> None:
    sup, r = run.controller, run.result
    energy = np.array([sup.swing.energy(run.plant, x) for x in r.x])
    rep.figures += [plot_swingup(r, energy, sup.swing.E0, out / "swingup.png"), plot_roa(sup.roa, out / "roa.png")]
    rep.numbers["region of attraction ρ"] = sup.rho_in
    rep.numbers["hand-over time (s)"] = float(r.t[np.argmax(r.mode > 0.5)])
    rep.notes = "None of the theses swung the pendulum up: there is no published number to compare."


CASES = {
    "furuta-drop": ("furuta-drop", None),
    "furuta-observer": ("furuta-observer", _furuta_observer_rows),
    "furuta-lqr": ("furuta-lqr", _furuta_lqr_rows),
    "motor-characterization": (None, None),
    "fivebar-observer": ("fivebar-observer", _fivebar_observer_rows),
    "fivebar-observer-fast": ("fivebar-observer-fast", _fivebar_observer_rows),
    "fivebar-friction-id": ("fivebar-friction-id", _friction_rows),
    "fivebar-friction-id-dahl": ("fivebar-friction-id-dahl", _friction_rows),
    "fivebar-spherical-lqr": ("fivebar-spherical-lqr", _fivebar_lqr_rows),
    "fivebar-spherical-pfl": ("fivebar-spherical-pfl", _fivebar_lqr_rows),
    "fivebar-compound-lqr": ("fivebar-compound-lqr", _fivebar_lqr_rows),
    "fivebar-compound-pfl": ("fivebar-compound-pfl", _fivebar_lqr_rows),
    "furuta-swingup": ("furuta-swingup", _swingup_rows),
}


def run_case(case: str, out) -> Report:
    """Run ``case`` and write its report into ``out/case``. A case is a thesis experiment of :data:`CASES`, or
    any experiment (a shipped one's name or a file, e.g. one on a mechanism file): its report then has
    pendulab's numbers and checks, with no thesis to set beside them."""
    if case in CASES:
        name, extra = CASES[case]
    elif case in experiment.shipped_experiments() or Path(case).is_file():
        name, extra, case = case, None, Path(case).stem
    else:
        raise unknown_key_error(ConfigError, "reproduction case (or an experiment: a shipped name or a file)", case,
                                list(CASES))
    folder = Path(out) / case
    folder.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    rep = _motor(case, folder) if name is None else _experiment_report(case, name, folder, extra)
    rep.numbers["run time (s)"] = time.perf_counter() - t0
    if not rep.thesis and not rep.notes:
        rep.notes = "The thesis publishes this experiment as figures only: there is no number to compare."
    (folder / "report.md").write_text(_markdown(rep))
    (folder / "index.html").write_text(_html(rep))
    return rep


def run_all(out, cases=None, progress=None) -> list[Report]:
    """Every case (or ``cases``), then ``out/index.html`` linking them with a pass/fail badge."""
    reports = []
    for i, case in enumerate(cases or CASES):
        if progress:
            progress(i, case)
        reports.append(run_case(case, out))
    (Path(out) / "index.html").write_text(_index(reports))
    return reports


# --- writing -----------------------------------------------------------------------------

def _fmt(v) -> str:
    if v is None:
        return "withheld"
    if isinstance(v, (float, np.floating)):
        return f"{v:.6g}"
    return str(v)


def _thesis_table(rep: Report) -> list[list[str]]:
    return [[r.quantity, r.source, _fmt(r.thesis), _fmt(r.pendulab),
             "–" if r.relative is None else f"{r.relative:.2%}", r.note] for r in rep.thesis]


def _markdown(rep: Report) -> str:
    def table(head, rows):
        return "\n".join(["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
                         + ["| " + " | ".join(str(c).replace("|", "∣") for c in row) + " |" for row in rows])

    lines = [f"# {rep.case}", "", rep.title, "", f"Source: {rep.source}", "",
             f"**{'PASS' if rep.passed else 'FAIL'}**", "", "## Setup", "",
             table(["item", "value"], [[k, _fmt(v) if not isinstance(v, dict) else ", ".join(
                 f"{a} = {_fmt(b)}" for a, b in v.items())] for k, v in rep.setup.items()]),
             "", "## Checks", "", table(["check", "value", "limit", "result"],
                                        [[n, _fmt(v), _fmt(lim), "pass" if ok else "FAIL"] for n, v, lim, ok in rep.checks]),
             "", "## Key numbers", "", table(["quantity", "value"], [[k, _fmt(v)] for k, v in rep.numbers.items()]),
             "", "## The thesis's numbers", ""]
    if rep.thesis:
        lines.append(table(["quantity", "source", "thesis", "pendulab", "relative difference", "note"], _thesis_table(rep)))
    if rep.notes:
        lines += ["", rep.notes]
    lines += ["", "## Figures", ""] + [f"![{f.stem}]({f.name})" for f in rep.figures]
    if rep.animation:
        lines += ["", f"3D animation of the run: [{rep.animation.name}]({rep.animation.name})"]
    return "\n".join(lines) + "\n"


def _html_table(head, rows) -> str:
    h = "".join(f"<th>{html.escape(c)}</th>" for c in head)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in row) + "</tr>" for row in rows)
    return f"<table><tr>{h}</tr>{body}</table>"


STYLE = ("body{font:14px sans-serif;max-width:1000px;margin:20px auto;padding:0 10px}"
         "table{border-collapse:collapse;margin:8px 0}td,th{border:1px solid #ccc;padding:3px 8px;text-align:left;"
         "vertical-align:top}img{max-width:100%}.pass{background:#2ca02c;color:#fff;padding:2px 8px;border-radius:4px}"
         ".fail{background:#d62728;color:#fff;padding:2px 8px;border-radius:4px}")


def _badge(ok: bool) -> str:
    return f'<span class="{"pass" if ok else "fail"}">{"pass" if ok else "fail"}</span>'


def _html(rep: Report) -> str:
    setup_rows = [[k, _fmt(v) if not isinstance(v, dict) else ", ".join(f"{a} = {_fmt(b)}" for a, b in v.items())]
                  for k, v in rep.setup.items()]
    figs = "".join(f'<figure><img alt="{f.stem}" src="data:image/png;base64,'
                   f'{base64.b64encode(f.read_bytes()).decode()}"><figcaption>{f.stem}</figcaption></figure>'
                   for f in rep.figures)
    thesis = _html_table(["quantity", "source", "thesis", "pendulab", "relative difference", "note"],
                         _thesis_table(rep)) if rep.thesis else ""
    return (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(rep.case)}</title>"
            f"<style>{STYLE}</style></head><body><h1>{html.escape(rep.case)} {_badge(rep.passed)}</h1>"
            f"<p>{html.escape(rep.title)}</p><p>Source: {html.escape(rep.source)}</p><h2>Setup</h2>"
            f"{_html_table(['item', 'value'], setup_rows)}<h2>Checks</h2>"
            + _html_table(["check", "value", "limit", "result"],
                          [[n, _fmt(v), _fmt(lim), "pass" if ok else "FAIL"] for n, v, lim, ok in rep.checks])
            + f"<h2>Key numbers</h2>{_html_table(['quantity', 'value'], [[k, _fmt(v)] for k, v in rep.numbers.items()])}"
            f"<h2>The thesis's numbers</h2>{thesis}<p>{html.escape(rep.notes)}</p><h2>Figures</h2>{figs}"
            + (f"<h2>3D animation</h2><iframe title='animation' width='760' height='640' style='border:0' "
               f"srcdoc=\"{html.escape(rep.animation.read_text(), quote=True)}\"></iframe>" if rep.animation else "")
            + "</body></html>")


def _index(reports: list[Report]) -> str:
    rows = "".join(f"<tr><td><a href='{r.case}/index.html'>{html.escape(r.case)}</a></td><td>{_badge(r.passed)}</td>"
                   f"<td>{html.escape(r.title[:140])}</td></tr>" for r in reports)
    n = sum(r.passed for r in reports)
    return (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>pendulab reproduction</title>"
            f"<style>{STYLE}</style></head><body><h1>pendulab {__version__}: reproduction of the theses</h1>"
            f"<p>{n} of {len(reports)} cases pass.</p><table><tr><th>case</th><th>result</th><th>experiment</th></tr>"
            f"{rows}</table></body></html>")
