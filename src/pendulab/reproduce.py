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
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from pendulab import experiment
from pendulab.analysis.linearize import linearize
from pendulab.analysis.lti import controllability, observability
from pendulab.control import lqr, pfl
from pendulab.errors import ConfigError, unknown_key_error
from pendulab.estimation.luenberger import luenberger
from pendulab.estimation.model_observer import UNCERTAINTY_ORDERS
from pendulab.estimation.sliding_mode import theorem1_bound
from pendulab.identification.motor import characterize
from pendulab.io.matrices import parse_matrix
from pendulab.params import load_linear_model
from pendulab.printed import compare, has as has_printed, tally
from pendulab.sim import observe
from pendulab.systems import resolve
from pendulab.version import __version__
from pendulab.viz.animation import frames_of, write_html
from pendulab.viz.plots import (
    plot_friction_fit,
    plot_montecarlo,
    plot_motor,
    plot_poles,
    plot_result,
    plot_roa,
    plot_swingup,
    plot_uncertainty,
)


@dataclass
class Report:
    case: str
    title: str
    source: str
    setup: dict
    checks: list  # (name, value, limit, passed)
    numbers: dict  # key numbers of the run
    thesis: list  # printed numbers beside pendulab's (pendulab.printed.Comparison)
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
    if meta.get("parameter_set") is None and getattr(plant, "source", None):  # a printed linear model
        s["parameter set"] = f"none: {plant.name} is a linear model"
        s["linear model"] = plant.source
    if plant is not None and getattr(plant, "params", None) is not None:
        s["parameters"] = {k: float(v) for k, v in (meta.get("plant_parameters") or plant.params.values).items()}
    for key in ("controller", "observer"):
        if meta.get(key):
            s[key] = meta[key]
    return s


def _motor(case: str, out: Path) -> Report:
    c = characterize()
    fig = plot_motor(c, out / "motor.png")
    numbers = {}
    for method in ("origin", "affine", "thesis"):
        e = c.estimates(method)
        numbers.update({f"R, {method} (Ω)": e["R"], f"km/R, {method} (N m/V)": e["km_over_R"],
                        f"km, {method} (N m/A)": e["km"]})
    numbers["ke from the rated point, origin R (V s/rad)"] = c.ke
    thesis = c.estimates("thesis")
    rows = [*compare(case, "R", thesis["R"]), *compare(case, "km_over_R", thesis["km_over_R"]),
            *compare(case, "km", thesis["km"])]
    checks = [("R 95 % interval excludes 0", float(-c.resistance.slope_ci95[0]), 0.0, c.resistance.slope_ci95[0] > 0),
              ("R² of V = R i", 1 - c.resistance.r_squared, 0.1, c.resistance.r_squared > 0.9)]
    return Report(case, "DC-motor characterization: locked-rotor and static-deflection tests (thesis F §3.2.1)",
                  "thesis F §3.2.1, Tables 3.2, 3.3", {"pendulab version": __version__, "data": "F Tables 3.2, 3.3"},
                  checks, numbers, rows, [fig])


def _printed_matrix_rows(rep: Report, model: str, quantities) -> None:
    """The thesis's printed controllability/observability matrices of the printed linear ``model``, entry by entry."""
    lin = load_linear_model(model)
    for q in quantities:
        M = controllability(lin.A, lin.B) if q.startswith("controllability") else observability(lin.A, lin.C)
        rep.thesis += compare(rep.case, q, M.matrix)


def _furuta_lqr_rows(rep: Report, run, out: Path) -> None:
    _printed_matrix_rows(rep, "furuta-thesis-2.52", ("controllability_2_53", "observability_2_57"))
    Q = 100 * np.diag([25.0, 25, 1, 1])
    upright = load_linear_model("furuta-thesis-2.52")
    mixed = load_linear_model("furuta-thesis-2.52-lqr")  # the hypothesis: the A of 2.52 with the B of 2.50
    rep.thesis += compare(rep.case, "K", lqr(upright, Q, 1.0).K, hypothesis=lqr(mixed, Q, 1.0).K)
    for j, k in enumerate(run.controller.K[0]):
        rep.numbers[f"LQR gain K[{j + 1}] on the table-derived model"] = float(k)


def _furuta_gain_rows(rep: Report, run, out: Path) -> None:
    rep.thesis += compare("furuta-lqr", "K", run.controller.K)  # the printed K, against the gain this model gives
    rep.notes = ("The model is the one thesis F's lqr was given (docs/furuta.md, the LQR gain); the initial "
                 "condition is the thesis's [0 180 0 0] deg read as a deviation from the operating point.")


def _furuta_observer_rows(rep: Report, run, out: Path) -> None:
    dt = run.result.meta["dt"]
    z = np.asarray(run.observer.error_eigenvalues(), complex)
    s = np.sort((np.log(z) / dt).real) if run.observer.dt is not None else np.sort(z.real)
    _printed_matrix_rows(rep, "furuta-thesis-2.50", ("controllability_2_51", "observability_2_56"))
    rep.thesis += compare(rep.case, "poles", s)
    poles = run.result.meta["experiment"]["observer"]["poles"]  # the experiment's (the thesis's) design poles
    rep.thesis += compare(rep.case, "L", luenberger(load_linear_model("furuta-thesis-2.50"), poles).L)


def _fivebar_observer_rows(rep: Report, run, out: Path) -> None:
    r = run.result
    gamma = np.column_stack([0.15 * np.sin(2 * np.pi * r.t), 0 * r.t])
    rep.figures.append(plot_uncertainty(r.t, {"γ": gamma, "γ̂": r.gamma_hat}, r.output_names, out / "uncertainty.png"))
    obs = run.observer
    acc = np.array([np.linalg.solve(obs.plant.compiled.mass(x, obs.p), g) for x, g in zip(r.x, gamma)])
    mu = np.abs(acc).max(axis=0)  # the disturbance bound the run shows, per channel
    bounds = [theorem1_bound(obs.info["C2"][i], obs.info["C1"][i], float(mu[i])) for i in range(mu.size)]
    for i, n in enumerate(r.output_names):
        rep.numbers[f"C3 on {n} (rad/s²)"] = float(obs.c3[i])
        rep.numbers[f"peak |M̂⁻¹γ| on {n} (rad/s²)"] = float(mu[i])
        rep.numbers[f"Theorem 1 bound on C3 for that peak, θ = 0.5, on {n} (rad/s²)"] = bounds[i]
    rep.notes = (f"The thesis's C3 = diag({', '.join(f'{c:g}' for c in obs.c3)}) sits just above the peak uncertainty "
                 "it must dominate (docs/observers.md), which thesis B says follows from eq. 42. It does not: for "
                 f"μ = ({', '.join(f'{m:.1f}' for m in mu)}) rad/s², the run's peaks, Theorem 1 asks for C3 above "
                 f"({', '.join(f'{b:.0f}' for b in bounds)}), with C1, C2 and θ = 0.5 as here. The theorem is "
                 "sufficient, not necessary: below its bound convergence is not guaranteed"
                 + (", yet the estimate converges here (the run's checks pass): C3 dominates the uncertainty "
                    "itself, which the bound's Lyapunov argument overestimates." if run.passed else
                    ", and the run's checks fail."))


def _friction_rows(rep: Report, run, out: Path) -> None:
    log = next(iter(run.identification.values()))["log"]
    rep.figures.append(plot_friction_fit(log, {j: it["fit"] for j, it in run.identification.items()},
                                         out / "friction_fit.png"))
    for j, it in run.identification.items():
        for k, v in it["fit"].parameters.items():
            rep.numbers[f"{k} on {j} (identified)"] = v
            rep.numbers[f"{k} on {j} (true, simulated plant)"] = it["truth"][k]
    for k in ("fv", "fc", "sigma0"):
        if has_printed(rep.case, k):
            rep.thesis += compare(rep.case, k, [[run.identification[j]["fit"].parameters[k] for j in ("q1", "q5")]])
    rep.notes = ("The thesis identified a lab record (B §4.3), pendulab a simulated plant of known friction: the "
                 "identified values are pendulab's against that plant's (key numbers), beside the thesis's.")


def fivebar_design(system: str, parameter_set: str):
    """``(lin, K, pfl)`` of thesis B's design (Q = blockdiag(8 I, 0.2 I), R = I) on ``system`` with the set."""
    plant = resolve(system, parameter_set)
    lin = linearize(plant, "upright")
    K = lqr(lin, parse_matrix("blockdiag(8 I, 0.2 I)", lin.nx, "Q"), np.eye(lin.nu))
    return lin, K, pfl(plant, lin, K)


def fivebar_comparisons(case: str, system: str) -> list:
    """Eqs. 94-104 of ``case`` beside pendulab's design on Table 1, the hypothesis on the set cicese2020-printed."""
    (lin, K, P), (lin_h, K_h, P_h) = fivebar_design(system, "cicese2020"), fivebar_design(system, "cicese2020-printed")
    n = lin.nx // 2
    lqr_case, rows = f"{system}-lqr", []
    if case == lqr_case:
        rows += compare(case, "A", lin.A, hypothesis=lin_h.A)
        if has_printed(case, "B"):  # printed as the torques on every joint
            joints = lambda B, act: np.column_stack([B[:, list(act).index(j)] if j in act else np.zeros(lin.nx)  # noqa: E731
                                                     for j in range(n)])
            rows += compare(case, "B", joints(lin.B, P.actuated), hypothesis=joints(lin_h.B, P_h.actuated))
    else:
        unactuated = [j for j in range(n) if j not in P.actuated]
        rows += compare(case, "Lambda1", P.Lam[:, unactuated], hypothesis=P_h.Lam[:, unactuated])
        rows += compare(case, "Lambda2", P.Lam[:, n:], hypothesis=P_h.Lam[:, n:])
        rows += compare(case, "Lambda3", P.Lam3, hypothesis=P_h.Lam3)
    return rows + compare(lqr_case, "K", K.K, hypothesis=K_h.K)  # the PFL's outer loop uses the same K (B §5.5)


def _fivebar_lqr_rows(rep: Report, run, out: Path, design_case: str | None = None) -> None:
    rep.thesis += fivebar_comparisons(design_case or rep.case, run.result.meta["model"])
    for (i, j), k in np.ndenumerate(run.controller.K):
        if abs(k) > 1e-9:
            rep.numbers[f"gain K[{i + 1},{j + 1}] of the run's design"] = float(k)


def run_in_order(name: str, order: str):
    """Experiment ``name`` with its sliding-mode observer's uncertainty estimate in filter ``order``."""
    cfg = experiment.load(name)
    cfg["observer"]["uncertainty_order"] = order
    return experiment.run(cfg)


def order_replay(run) -> dict:
    """``{order: γ̂}``: the run's observer replayed over its recorded outputs and inputs with the uncertainty
    estimate in each filter order (the loop's compiled observer, :func:`pendulab.sim.observe`; in the run's own
    order it gives the run's γ̂ bit for bit). With the estimate compensated, a loop run in the other order moves
    differently: this compares the two orders on one motion."""
    r = run.result
    if r.meta["integrator"] != "rk4":
        raise ConfigError(f"integrator = {r.meta['integrator']!r}: the replay integrates the observer with rk4")
    obs = replace(run.observer, substeps=r.meta["substeps"])
    return {o: observe(replace(obs, uncertainty_order=o), r.t, r.y, r.u, xhat0=r.xhat[0]).gamma_hat
            for o in UNCERTAINTY_ORDERS}


def _loop_observer_rows(rep: Report, run, out: Path) -> None:
    """B §5.5 with the observer in the loop (Figs. 26-37): the printed design beside pendulab's, and γ̂ in both orders."""
    design = rep.case.removesuffix("-calm").removesuffix("-observer")
    _fivebar_lqr_rows(rep, run, out, design)
    replay = order_replay(run)
    r, names = run.result, run.result.output_names
    other = next(o for o in UNCERTAINTY_ORDERS if o != run.observer.uncertainty_order)
    runs = {run.observer.uncertainty_order: run, other: run_in_order(rep.case, other)}
    taps = [d["t"] for d in r.meta["experiment"].get("disturbance", [])]
    rep.figures.append(plot_uncertainty(r.t, {f"γ̂ {o}": g for o, g in replay.items()}, names,
                                        out / "uncertainty.png", marks=taps))
    late = r.t >= r.t[-1] - 5.0
    for o, g in runs.items():
        rep.numbers[f"largest |position| over the last 5 s, loop with γ̂ {o} (rad)"] = \
            float(np.abs(g.result.x[late, : len(names)]).max())
    (first, a), (second, b) = replay.items()
    peak, diff = np.abs(a).max(axis=0), np.abs(b - a).max(axis=0)
    for n, pk, d in zip(names, peak, diff):
        rep.numbers[f"peak |γ̂ {n}|, {first} (N·m)"] = float(pk)
        rep.numbers[f"largest |γ̂ {n}, {second} − {first}| on the same motion (N·m)"] = float(d)
    worst = int(np.argmax(diff / peak))
    rep.notes = ("Thesis B prints no number for these figures (the seed has their captions, not their curves): its "
                 "printed gains are compared below. Its uncertainty estimate is printed filter-then-multiply (eq. 50); "
                 f"on this run's motion the two orders differ by at most {diff[worst]:.2g} N·m on {names[worst]} "
                 f"({diff[worst] / peak[worst]:.1%} of that γ̂'s peak): docs/observers.md.")


def _swingup_rows(rep: Report, run, out: Path) -> None:
    sup, r = run.controller, run.result
    energy = np.array([sup.swing.energy(run.plant, x) for x in r.x])
    rep.figures += [plot_swingup(r, energy, sup.swing.E0, out / "swingup.png"), plot_roa(sup.roa, out / "roa.png")]
    rep.numbers["region of attraction ρ"] = sup.rho_in
    rep.numbers["hand-over time (s)"] = float(r.t[np.argmax(r.mode > 0.5)])
    rep.notes = "None of the theses swung the pendulum up: there is no published number to compare."


def _swingup_ensemble_rows(rep: Report, run, out: Path) -> None:
    """A swing-up's run, then its Monte Carlo (the file's [montecarlo]: plants drawn around the nominal one, a
    state limit left or no catch a failure): the success rate, the catch time's distribution, the worst cases."""
    from pendulab.experiment import montecarlo as mc  # deferred: only these cases run an ensemble

    _swingup_rows(rep, run, out)
    cfg = experiment.load(run.name)
    res = mc.run(cfg, mc.spec_from_config(cfg))
    s = res.summary()
    catch = res.column("settling_time")[res.column("success") > 0.5]
    rep.numbers[f"success over {s['completed']} plants ±{100 * s['spread']:.0f} % (seed {s['seed']})"] = \
        s["success_rate"]
    if catch.size:
        for q in (50, 90, 100):
            rep.numbers[f"catch time into ±1°, {'max' if q == 100 else f'{q}th percentile'} (s)"] = \
                float(np.percentile(catch, q))
    row = {int(i): k for k, i in enumerate(res.index)}
    settle, bound = res.column("settling_time"), res.column("peak_bound")
    rep.numbers["worst cases (sample: catch time s, peak bound)"] = "; ".join(
        f"{i}: {settle[row[i]]:.3g}, {bound[row[i]]:.3g}" for i in map(int, res.worst_indices()))
    rep.figures += plot_montecarlo(res, out, envelope=20)


CASES = {
    "furuta-drop": ("furuta-drop", None),
    "furuta-observer": ("furuta-observer", _furuta_observer_rows),
    "furuta-lqr": ("furuta-lqr", _furuta_lqr_rows),
    "furuta-lqr-thesis-gain": ("furuta-lqr-thesis-gain", _furuta_gain_rows),
    "motor-characterization": (None, None),
    "fivebar-observer": ("fivebar-observer", _fivebar_observer_rows),
    "fivebar-observer-fast": ("fivebar-observer-fast", _fivebar_observer_rows),
    "fivebar-friction-id": ("fivebar-friction-id", _friction_rows),
    "fivebar-friction-id-dahl": ("fivebar-friction-id-dahl", _friction_rows),
    "fivebar-spherical-lqr": ("fivebar-spherical-lqr", _fivebar_lqr_rows),
    "fivebar-spherical-pfl": ("fivebar-spherical-pfl", _fivebar_lqr_rows),
    "fivebar-compound-lqr": ("fivebar-compound-lqr", _fivebar_lqr_rows),
    "fivebar-compound-pfl": ("fivebar-compound-pfl", _fivebar_lqr_rows),
    "fivebar-spherical-lqr-observer": ("fivebar-spherical-lqr-observer", _loop_observer_rows),
    "fivebar-spherical-pfl-observer": ("fivebar-spherical-pfl-observer", _loop_observer_rows),
    "fivebar-compound-lqr-observer": ("fivebar-compound-lqr-observer", _loop_observer_rows),
    "fivebar-compound-pfl-observer-calm": ("fivebar-compound-pfl-observer-calm", _loop_observer_rows),
    "fivebar-compound-pfl-observer": ("fivebar-compound-pfl-observer", _loop_observer_rows),
    "furuta-swingup": ("furuta-swingup", _swingup_rows),
    "cartpole-swingup": ("cartpole-swingup", _swingup_ensemble_rows),
    "reaction-wheel-swingup": ("reaction-wheel-swingup", _swingup_ensemble_rows),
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
    if isinstance(v, (float, np.floating)):
        return f"{v:.6g}"
    return str(v)


THESIS_HEAD = ["quantity", "source", "thesis", "pendulab", "relative difference", "verdict", "cause"]


def _thesis_table(rep: Report) -> list[list[str]]:
    rows = []
    for c in rep.thesis:
        cause = "" if c.cause is None or c.verdict == "agrees" else c.cause.text
        if cause and c.hypothesis is not None:
            cause += f" (hypothesis: {c.hypothesis:.7g})"
        rel = "–" if c.relative is None else f"{c.relative:.2e}"
        rows.append([c.quantity, c.source, c.printed, f"{c.pendulab:.7g}", rel, c.verdict, cause])
    return rows


def _tally_line(rep: Report) -> str:
    n = tally(rep.thesis)
    return (f"{len(rep.thesis)} printed numbers: {n['agrees']} agree to the printed digits, {n['explained']} differ "
            f"with the cause given, {n['unexplained']} differ unexplained.")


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
        lines += [_tally_line(rep), "", table(THESIS_HEAD, _thesis_table(rep))]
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
    thesis = (f"<p>{html.escape(_tally_line(rep))}</p>" + _html_table(THESIS_HEAD, _thesis_table(rep))
              if rep.thesis else "")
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
    def counts(r):
        n = tally(r.thesis)
        return [f"<td>{len(r.thesis)}</td><td>{n['agrees']}</td><td>{n['explained']}</td><td>{n['unexplained']}</td>"]

    rows = "".join(f"<tr><td><a href='{r.case}/index.html'>{html.escape(r.case)}</a></td><td>{_badge(r.passed)}</td>"
                   + counts(r)[0] + f"<td>{html.escape(r.title[:140])}</td></tr>" for r in reports)
    n = sum(r.passed for r in reports)
    total = tally(c for r in reports for c in r.thesis)
    return (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>pendulab reproduction</title>"
            f"<style>{STYLE}</style></head><body><h1>pendulab {__version__}: reproduction of the theses</h1>"
            f"<p>{n} of {len(reports)} cases pass. Printed numbers: {total['agrees']} agree to the printed digits, "
            f"{total['explained']} differ with the cause given, {total['unexplained']} differ unexplained.</p>"
            "<table><tr><th>case</th><th>result</th><th>printed numbers</th><th>agree</th><th>explained</th>"
            f"<th>unexplained</th><th>experiment</th></tr>{rows}</table></body></html>")
