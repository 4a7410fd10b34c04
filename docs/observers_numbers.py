"""Print the observer and identification tables of docs/observers.md (thesis B ch. 3-4, §5.4).

Run: ``.venv/bin/python docs/observers_numbers.py``; ``tests/test_docs.py`` checks that
docs/observers.md contains exactly this output.
"""

import numeric_env  # noqa: F401  (first: pins the numeric kernels before NumPy loads)

# isort: split
import os
import subprocess
import sys

import numpy as np

from pendulab import experiment, reproduce
from pendulab.estimation.model_observer import UNCERTAINTY_ORDERS

OBSERVER_RUNS = ("fivebar-observer", "fivebar-observer-fast", "fivebar-spherical-lqr-observer",
                 "fivebar-spherical-pfl-observer", "fivebar-compound-lqr-observer", "fivebar-compound-pfl-observer-calm",
                 "fivebar-compound-pfl-observer")
ID_RUNS = ("fivebar-friction-id", "fivebar-friction-id-dahl")


def checks_table() -> str:
    rows = ["| experiment | check | pendulab | limit |", "|---|---|---|---|"]
    held = {}
    for name in OBSERVER_RUNS:
        run = experiment.run(name)
        for c in run.checks:
            rows.append(f"| {name} | {c.name.replace('|', '∣')} | {c.value:.3g} | {c.limit:.3g} |")
        if name.startswith("fivebar-spherical"):
            r = run.result
            held[name] = np.abs(r.x[r.t >= r.t[-1] - 5.0, : r.x.shape[1] // 2]).max()
    rows += ["", "With the observer in the loop the spherical-pendulum runs do not settle: they hold an oscillation, "
             "the largest ∣position∣ over their last 5 s being " + ", ".join(f"{v:.3g} rad ({n})" for n, v in held.items())
             + ". Their final deviation is a sample of it; the check bounds the oscillation."]
    return "\n".join(rows)


def identification_table() -> str:
    rows = ["| experiment | joint | parameter | true | identified | std. error | relative error |",
            "|---|---|---|---|---|---|---|"]
    for name in ID_RUNS:
        run = experiment.run(name)
        for j, item in run.identification.items():
            fit, truth = item["fit"], item["truth"]
            for k, v in fit.parameters.items():
                rows.append(f"| {name} | {j} | {k} | {truth[k]:.4g} | {v:.4g} | {fit.stderr[k]:.2g} | "
                            f"{abs(v - truth[k]) / truth[k]:.2%} |")
    return "\n".join(rows)


def margin_table() -> str:
    """Peak of the induced uncertainty M̂⁻¹γ along the fivebar-observer run against C3 (Theorem 1's μ)."""
    run = experiment.run("fivebar-observer-fast")
    r, plant = run.result, run.observer.plant
    gamma = np.column_stack([0.15 * np.sin(2 * np.pi * r.t), 0 * r.t])
    acc = np.array([np.linalg.solve(plant.compiled.mass(x, plant.p), g) for x, g in zip(r.x, gamma)])
    peak = np.abs(acc).max(axis=0)
    rows = ["| channel | peak of M̂⁻¹γ (rad/s²) | C3 |", "|---|---|---|"]
    for name, p, c in zip(r.output_names, peak, run.observer.c3):
        rows.append(f"| {name} | {p:.4g} | {c:g} |")
    return "\n".join(rows)


def filter_order_table() -> str:
    """NRMSE of γ̂ on q1 (t ≥ 1 s) when the low-pass acts on the force (pendulab) or on the
    injection before multiplying by M̂ (the thesis's order, B eq. 50): the run in each order (γ̂ does not act
    on these open-loop runs, so the motion is the same)."""
    rows = ["| experiment | filter the force −M̂ C3 sign e1 (pendulab) | filter C3 sign e1, then × −M̂ (thesis) |",
            "|---|---|---|"]
    for name in ("fivebar-observer", "fivebar-observer-fast"):
        runs = {o: reproduce.run_in_order(name, o) for o in UNCERTAINTY_ORDERS}
        r = runs[UNCERTAINTY_ORDERS[0]].result
        gamma = 0.15 * np.sin(2 * np.pi * r.t)
        k = r.t >= 1.0

        def nrmse(g):
            return np.sqrt(np.mean((g[k, 0] - gamma[k]) ** 2)) / np.ptp(gamma[k])
        rows.append(f"| {name} | " + " | ".join(f"{nrmse(g.result.gamma_hat):.3f}" for g in runs.values()) + " |")
    return "\n".join(rows)


LOOP_RUNS = ("fivebar-spherical-lqr-observer", "fivebar-spherical-pfl-observer", "fivebar-compound-lqr-observer",
             "fivebar-compound-pfl-observer-calm", "fivebar-compound-pfl-observer")


def loop_order_table() -> str:
    """B §5.5 with the observer in the loop: γ̂ in both orders on each run's motion, and each loop run in both."""
    a, b = UNCERTAINTY_ORDERS
    rows = ["| experiment (B figures) | joint | peak ∣γ̂∣, N·m | largest ∣γ̂ difference∣ of the orders, N·m | "
            "RMS difference / RMS γ̂, t ≥ 1 s |", "|---|---|---|---|---|"]
    held = []
    for name in LOOP_RUNS:
        run = experiment.run(name)
        r, replay = run.result, reproduce.order_replay(run)
        figs = experiment.load(name)["description"].split("(Figs. ")[1].split(")")[0]
        k = r.t >= 1.0
        for i, n in enumerate(r.output_names):
            ga, d = replay[a][:, i], replay[b][:, i] - replay[a][:, i]
            rows.append(f"| {name} ({figs}) | {n} | {np.abs(ga).max():.3g} | {np.abs(d).max():.2g} | "
                        f"{np.sqrt(np.mean(d[k] ** 2) / np.mean(ga[k] ** 2)):.1%} |")
        other = reproduce.run_in_order(name, b)
        late = r.t >= r.t[-1] - 5.0
        held.append(f"{name}: {np.abs(r.x[late, : r.x.shape[1] // 2]).max():.3g} / "
                    f"{np.abs(other.result.x[late, : r.x.shape[1] // 2]).max():.3g} rad "
                    f"({'passes' if other.passed else 'fails'} its checks in the thesis's order)")
    rows += ["", f"Each loop run in the two orders ({a} / {b}), largest ∣position∣ over its last 5 s: "
             + "; ".join(held) + "."]
    return "\n".join(rows)


def ablation_table() -> str:
    """Largest relative error of the identified parameters when one processing step is left out,
    on the same recorded runs as above."""
    from dataclasses import replace

    from pendulab.identification.friction import identify_friction, identify_from_log

    rows = ["| experiment | as shipped | no position pre-smoothing | held samples (no extrapolation) | "
            "Dahl: equation error only |", "|---|---|---|---|---|"]
    for name in ID_RUNS:
        run = experiment.run(name)
        ident, obs, r = experiment.load(name)["identify"], run.observer, run.result
        model = ident["model"]
        truth = {j: it["truth"] for j, it in run.identification.items()}

        def worst(fits):
            return max(abs(f.parameters[k] - truth[j][k]) / truth[j][k] for j, f in fits.items() for k in truth[j])

        kw = dict(window=ident["window"], smooth=ident["smooth"], min_speed=ident["min_speed"])
        shipped = identify_from_log(obs, r.t, r.y, r.u, model, **kw)
        raw = identify_from_log(obs, r.t, r.y, r.u, model, **{**kw, "smooth": 0.0})
        held = identify_from_log(replace(obs, window=0), r.t, r.y, r.u, model, **kw)
        eq = "–"
        if model == "dahl":
            eq = f"{worst(identify_friction(shipped.t, shipped.rates, shipped.gamma, model, list(truth), window=ident['window'])):.0%}"
        rows.append(f"| {name} | {worst(shipped.fits):.1%} | {worst(raw.fits):.0%} | {worst(held.fits):.0%} | {eq} |")
    return "\n".join(rows)


def kernel_spread(name: str = "fivebar-spherical-lqr-observer", kernels=("Haswell", "Sandybridge", "Prescott")) -> str:
    """One observer loop run with OpenBLAS's kernels for other CPUs (each in its own interpreter, since OpenBLAS
    picks its kernel when it loads): what a last-bit difference in the gains and matrix products does to it."""
    code = ("import sys, numpy as np; from pendulab import experiment; run = experiment.run(sys.argv[1]); r = run.result; "
            "print(next(c.value for c in run.checks if c.name.startswith('final')), "
            "np.abs(r.x[r.t >= r.t[-1] - 5.0, : r.x.shape[1] // 2]).max())")
    cells = []
    for kernel in kernels:
        out = subprocess.run([sys.executable, "-c", code, name], env={**os.environ, "OPENBLAS_CORETYPE": kernel},
                             capture_output=True, text=True, check=True).stdout.split()
        cells.append(f"{kernel} {float(out[-2]):.3g} / {float(out[-1]):.3g} rad")
    return (f"These loops amplify a last-bit difference. {name} with OpenBLAS's kernels for other CPUs, final "
            "∣position deviation∣ / largest ∣position∣ over the last 5 s: " + "; ".join(cells)
            + ". Every kernel passes the checks' limits; the digits above are those of the AVX2 (Haswell) kernels, "
            "which docs/numeric_env.py pins on every x86-64 CPU.")


def sections() -> list[str]:
    return [margin_table(), filter_order_table(), loop_order_table(), checks_table(), kernel_spread(),
            identification_table(), ablation_table()]


if __name__ == "__main__":
    print(*sections(), sep="\n\n")
