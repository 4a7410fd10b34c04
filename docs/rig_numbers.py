"""Print the tables of docs/rig.md (issue 14: the digital twin, discrete design at the rig's rate).

Run: ``.venv/bin/python docs/rig_numbers.py``; ``tests/test_docs.py`` checks that docs/rig.md
contains exactly this output.
"""

import numeric_env  # noqa: F401  (first: pins the numeric kernels before NumPy loads)

# isort: split
import numpy as np

from pendulab import experiment
from pendulab.analysis.linearize import linearize
from pendulab.control import dlqr, lqr
from pendulab.systems import resolve

Q = 100 * np.diag([25.0, 25.0, 1.0, 1.0])


def design_table() -> str:
    """The LQR gain of F §4.2's cost at the rig's rates, against the continuous design."""
    lin = linearize(resolve("furuta", "unam2020"), "upright")
    Kc = lqr(lin, Q, 1.0).K
    rows = ["| design | K (q1, q2, dq1, dq2; then V[k−1] …) | largest ∣z∣ or Re s | ∣K − K_continuous∣ / ∣K_continuous∣ |",
            "|---|---|---|---|", f"| continuous | {_gain(Kc)} | {lqr(lin, Q, 1.0).closed_loop_eigenvalues.real.max():.4g} | — |"]
    for rate, d in ((1000, 0), (200, 0), (100, 0), (200, 3)):
        fb = dlqr(lin, Q, 1.0, 1 / rate, d)
        K = np.hstack([fb.K, fb.K_history]) if d else fb.K
        gap = np.abs(fb.K - Kc).max() / np.abs(Kc).max()
        rows.append(f"| {rate} Hz{f', {d} samples of delay' if d else ''} | {_gain(K)} | "
                    f"{np.abs(fb.closed_loop_eigenvalues).max():.4f} | {gap:.3f} |")
    return "\n".join(rows)


def _gain(K) -> str:
    return ", ".join(f"{k:.4g}" for k in np.ravel(K))


def bridge_table() -> str:
    """The motor current and the link in the furuta-delay run, against the MC33926's ratings."""
    run = experiment.run("furuta-delay")
    r, v = run.result, resolve("furuta", "unam2020").params.values
    current = (r.u[:, 0] - v["ke"] * r.x[:, 2]) / v["R"]
    speed = np.abs(r.x[:, 2]).max()
    rows = ["| quantity | value |", "|---|---|",
            f"| stall current at the 24 V supply, 24 V / R | {24 / v['R']:.3g} A |",
            f"| largest ∣i∣ in furuta-delay, (V − ke q̇1)/R | {np.abs(current).max():.3g} A |",
            f"| reversing at the run's top arm speed {speed:.3g} rad/s, (24 V + ke ∣q̇1∣)/R | "
            f"{(24 + v['ke'] * speed) / v['R']:.3g} A |",
            f"| arm speed at which a reversal would draw the 5 A peak, (5 A R − 24 V)/ke | "
            f"{(v['i_peak'] * v['R'] - 24) / v['ke']:.4g} rad/s |",
            f"| commands lost on the link (drop_rate 1 %) | {int((r.link[:, 0] == 0).sum())} of {r.t.size} |",
            f"| watchdog trips | {int(r.link[:, 1].max())} |"]
    rows += [f"| {c.name.replace('|', '∣')} | {c.value:.4g} (limit {c.limit:.4g}) |" for c in run.checks]
    return "\n".join(rows)


def motor_constants() -> str:
    """The note `pendulab params furuta` prints about km and ke, with its consequence for the model."""
    v = resolve("furuta", "unam2020").params.values
    km, ke, R = v["km"], v["ke"], v["R"]
    return (f"`pendulab params furuta` prints a note: the shipped set has km = {km:.4g} N·m/A (the thesis's, F §3.2.1) "
            f"and ke = {ke:.4g} V·s/rad (Table 3.1's rated point), {km / ke:.3g}× apart, while in SI units a DC "
            "motor's torque and back-EMF constants are the same constant (the power km·i·ω leaving the shaft is "
            "the power ke·ω·i entering the armature). The model keeps both as the thesis's data give them; the "
            f"consequence is in the back-EMF damping km·ke/R = {km * ke / R:.3g} N·m·s/rad, which with ke = km "
            f"would be {km / ke:.3g}× larger ({km * km / R:.3g} N·m·s/rad), while the input gain km/R is "
            "unaffected. One of the two values is wrong, and only a run recorded on the rig can tell which.")


TRUE = {"Jm": 3e-5, "d1": 2e-3, "d2": 2.5e-4, "ke": 0.09}  # a plant that is not the shipped set


def identification_table() -> str:
    """validate and identify on a log of a plant with the TRUE values (`step_log`), against the shipped set."""
    import tempfile
    from pathlib import Path

    from pendulab.identification.logs import identify, read_record, step_log, validate

    shipped = resolve("furuta", "unam2020")
    true = shipped.model.plant(shipped.params.with_values(**TRUE))
    with tempfile.TemporaryDirectory() as tmp:
        record = read_record(step_log(true, Path(tmp) / "log.csv"), shipped, current="i")
    res = identify(shipped, record, tuple(TRUE))
    rows = ["| parameter | the log's plant | unam2020 | identified ± 95 % |", "|---|---|---|---|"]
    rows += [f"| {n} | {TRUE[n]:.4g} | {p:.4g} | {v:.5g} ± {c:.2g} |"
             for n, v, c, p in zip(res.names, res.values, res.ci95, res.nominal)]
    fits = ", ".join(f"{c} {b:.1f} % → {a:.1f} %" for c, b, a in zip(res.fit_after.channels, res.fit_before.fit,
                                                                     res.fit_after.fit))
    good = validate(true, record)
    rows += ["", f"Fit of the replay (unam2020 → identified): {fits}; the log's own plant: "
             + ", ".join(f"{c} {f:.1f} %" for c, f in zip(good.channels, good.fit)) + "."]
    return "\n".join(rows)


def delay_sweep_table() -> str:
    """`pendulab montecarlo furuta-delay --n 100 --vary actuator.delay_samples=0:5 --vary
    controller.delay_aware=false,true`: the success rate of each design against the delay."""
    from pendulab.experiment import montecarlo, sweep

    cfg = experiment.load("furuta-delay")
    varies = (sweep.parse_vary("actuator.delay_samples=0:5"), sweep.parse_vary("controller.delay_aware=false,true"))
    rows = sweep.run(cfg, montecarlo.spec_from_config(cfg, n=100), varies).rows()
    rate = {(r["actuator.delay_samples"], r["controller.delay_aware"]): r["success_rate"] for r in rows}
    lines = ["| delay (samples) | plain: success | delay-aware: success |", "|---|---|---|"]
    for d in varies[0].values:
        lines.append(f"| {d} | {100 * rate[d, False]:.0f} % | {100 * rate[d, True]:.0f} % |")
    return "\n".join(lines)


def realtime_table() -> str:
    """The real-time runs recorded by docs/rig_realtime.py (docs/rig_realtime.json): what this machine gave."""
    import json
    from pathlib import Path

    data = json.loads(Path(__file__).with_name("rig_realtime.json").read_text())
    m = data["machine"]
    rows = [f"Recorded by `docs/rig_realtime.py` on {m['cores']} cores of an {m['cpu']} (Python {m['python']}), "
            "10 s each:", "",
            "| rate | load | achieved rate | on time | deadline misses | late samples (host) | lost commands | "
            "worst gap | success |", "|---|---|---|---|---|---|---|---|---|"]
    for r in data["runs"]:
        rows.append(f"| {r['rate_hz']} Hz | {'two busy processes' if r['loaded'] else 'idle'} | "
                    f"{r['achieved_rate_hz']:.1f} Hz | {100 * r['on_time']:.1f} % | {r['deadline_misses']} of "
                    f"{r['samples']} | {r['late_samples']} | {r['lost_commands']} | {1e3 * r['worst_gap_s']:.1f} ms | "
                    f"{'yes' if r['success'] else 'no'} |")
    return "\n".join(rows)


def sections() -> list[str]:
    return [bridge_table(), motor_constants(), design_table(), delay_sweep_table(), identification_table(),
            realtime_table()]  # page order


if __name__ == "__main__":
    print("\n\n".join(sections()))
