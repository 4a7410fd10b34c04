"""The main job, end to end on the Furuta pendulum: what ``pendulab demo`` runs.

derive (or load from cache) → linearize at upright → controllability/observability →
LQR (thesis F weights) + Luenberger observer → sampled-data simulation of the
nonlinear pendulum from 10° off upright with ±24 V saturation and 2000-pulse
(×4) encoders → files and plots.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pendulab import experiment
from pendulab.analysis.lti import controllability, observability
from pendulab.systems import get_system
from pendulab.viz.plots import plot_result, plot_roa, plot_swingup


@dataclass
class DemoReport:
    """Every number the demo prints, in order, plus the files it wrote."""

    steps: list[tuple[str, str]] = field(default_factory=list)
    run: object = None
    files: list[Path] = field(default_factory=list)

    def add(self, step: str, value: str) -> None:
        self.steps.append((step, value))


def run_demo(out: Path | str = "out/demo", progress=None, swing_up: bool = False) -> DemoReport:
    """Run the demo and write its files to ``out``; ``progress(step)`` is called before each step.

    ``swing_up``: from hanging at rest, swing up and catch (:func:`run_swingup_demo`)."""
    if swing_up:
        return run_swingup_demo(out, progress)
    say = progress or (lambda s: None)
    report = DemoReport()
    say("loading the Furuta model (derived and compiled on first use, then cached)")
    t0 = time.perf_counter()
    model = get_system("furuta").model("thesis")
    model.plant("unam2020")  # binds and validates the parameters: part of what a user waits for
    report.add("model load", f"{time.perf_counter() - t0:.2f} s ({model.name}, {model.variant} variant, set unam2020)")

    say("running the furuta-lqr experiment: linearize, design, simulate")
    cfg = experiment.load("furuta-lqr")
    run = experiment.run(cfg)
    lin, ctrl, obs, res = run.design_model, run.controller, run.observer, run.result
    ev = np.linalg.eigvals(lin.A)
    report.add("open-loop eigenvalues at upright", ", ".join(f"{e.real:.3f}" for e in sorted(ev, key=lambda e: e.real)))
    ct, ob = controllability(lin.A, lin.B), observability(lin.A, lin.C)
    report.add("controllability rank / condition", f"{ct.rank} of {lin.nx} / {ct.condition:.3g}")
    report.add("observability rank / condition", f"{ob.rank} of {lin.nx} / {ob.condition:.3g}")
    report.add("LQR gain K (V per rad, rad/s)", np.array2string(ctrl.K[0], precision=3, separator=", "))
    cl = ctrl.closed_loop_eigenvalues
    report.add("closed-loop eigenvalues", ", ".join(f"{e.real:.2f}{e.imag:+.2f}j" for e in sorted(cl, key=lambda e: e.real)))
    report.add("observer poles (rad/s)", ", ".join(f"{p.real:g}" for p in obs.poles))
    m = res.metrics()
    q2 = m["states"]["q2"]
    report.add("initial pendulum offset", f"{np.rad2deg(q2['max_abs_deviation']):.1f} deg from upright")
    report.add("pendulum settling time (±1°)", f"{q2['settling_time']:.3f} s")
    report.add("final pendulum deviation", f"{np.rad2deg(q2['final_deviation']):.4f} deg")
    report.add("peak |V| / time saturated", f"{m['peak_input']['V']:.2f} V / {100 * m['saturation_fraction']['V']:.1f} %")
    report.add("ITAE q2", f"{q2['itae']:.4g} rad s^2")
    report.add("checks", "pass" if run.passed else "FAIL: " + "; ".join(c.name for c in run.checks if not c.passed))
    for w in run.warnings:
        report.add("warning", w)
    say("writing trajectory.csv, summary.json, result.mat and plots")
    report.files = res.save(out) + plot_result(res, out)
    report.run = run
    return report


def run_swingup_demo(out: Path | str = "out/demo-swingup", progress=None) -> DemoReport:
    """Swing-up and catch on the Furuta pendulum (experiment ``furuta-swingup``): region of
    attraction of the balancing loop, then the supervised run from hanging at rest."""
    say = progress or (lambda s: None)
    report = DemoReport()
    say("estimating the balancing loop's region of attraction, then swinging up")
    t0 = time.perf_counter()
    run = experiment.run("furuta-swingup")
    sup, res = run.controller, run.result
    report.add("region of attraction", f"dᵀPd < {sup.rho_in:.4g} ({sup.roa.samples} sampled starts per level, "
               f"{sup.roa.margin:g} × the largest level all converged from)")
    switches = res.t[np.flatnonzero(np.diff(res.mode)) + 1]
    report.add("hand-overs (s)", ", ".join(f"{t:.3f}" for t in switches) or "none")
    for c in run.checks:
        report.add(c.name, f"{c.value:.4g} (limit {c.limit:.4g})")
    report.add("run time", f"{time.perf_counter() - t0:.2f} s")
    report.add("checks", "pass" if run.passed else "FAIL: " + "; ".join(c.name for c in run.checks if not c.passed))
    say("writing trajectory.csv, summary.json, result.mat and plots")
    out = Path(out)
    report.files = res.save(out) + plot_result(res, out)
    energy = np.array([sup.swing.energy(run.plant, x) for x in res.x])
    report.files.append(plot_swingup(res, energy, sup.swing.E0, out / "swingup.png"))
    report.files.append(plot_roa(sup.roa, out / "region_of_attraction.png"))
    report.run = run
    return report
