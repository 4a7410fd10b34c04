"""Print the tables of docs/swingup.md (issue 7: swing-up and catch).

Run: ``.venv/bin/python docs/swingup_numbers.py``; ``tests/test_docs.py`` checks that
docs/swingup.md contains exactly this output.
"""

import numeric_env  # noqa: F401  (first: pins the numeric kernels before NumPy loads)

# isort: split
import functools
import itertools

import numpy as np

from pendulab import experiment


@functools.cache
def setup():
    """The furuta-swingup experiment built once (building estimates its region of attraction)."""
    return experiment.build("furuta-swingup")


def furuta_table() -> str:
    run = experiment.run_setup(setup())
    sup, r = run.controller, run.result
    switches = r.t[np.flatnonzero(np.diff(r.mode)) + 1]
    rows = ["| quantity | value |", "|---|---|",
            f"| upright energy E0 (J) | {sup.swing.E0:.4g} |",
            f"| region of attraction, dᵀPd < ρ | ρ = {sup.rho_in:.4g} |",
            f"| hand-over to the LQR (s) | {', '.join(f'{t:.3f}' for t in switches)} |"]
    rows += [f"| {c.name.replace('|', '∣')} | {c.value:.4g} (limit {c.limit:.4g}) |" for c in run.checks]
    return "\n".join(rows)


def roa_table() -> str:
    roa = setup().controller.roa
    rows = ["| level ρ | starts caught |", "|---|---|"]
    for lv, ok in zip(roa.levels, roa.success):
        if 1.0 <= lv <= 2e3:
            rows.append(f"| {lv:.4g} | {100 * ok:.1f} % |")
    return "\n".join(rows)


HAND_TUNED = {"kE": 50.0, "limit": 16.0, "kp": 4.0, "kd": 0.3}  # the gains before `pendulab tune` found the file's


def robustness_table(n: int = 200, seed: int = 7) -> str:
    """The shipped gains and the hand-tuned ones they replaced, on the same drawn plants."""
    from pendulab.experiment.montecarlo import MonteCarloSpec, drawn_plants
    from pendulab.sim.batch import BatchMetric, simulate_batch

    rows = ["| gains | draws | success | median time into ±1° (s) | 90th percentile (s) | peak ∣V∣ (V) | "
            "peak ∣q1∣ (rad) |", "|---|---|---|---|---|---|---|"]
    for label, gains in (("shipped (pendulab tune)", None), ("hand-tuned, before", HAND_TUNED)):
        cfg = experiment.load("furuta-swingup")
        cfg["swing_up"].update(gains or {})
        built = setup() if gains is None else experiment.build(cfg)
        su = built.controller.swing
        spec = MonteCarloSpec(n=n, seed=seed, spread=0.2)
        P, _, _ = drawn_plants(built, spec, range(n))
        metric = BatchMetric("q2", threshold=np.deg2rad(2.0), settle_from=10.0, bound_channel="q1", bound=np.pi)
        res = simulate_batch(built.plant, np.zeros((n, 4)), metric=metric, params=P, **built.loop)
        st = res.column("settling_time")
        ok = res.success
        rows.append(f"| {label}: kE {su.kE:g}, limit {su.a_max:g}, kp {su.kp:g}, kd {su.kd:g} | {n} (±20 %, seed "
                    f"{seed}) | {100 * ok.mean():.1f} % | {np.median(st[ok]):.3g} | {np.percentile(st[ok], 90):.3g} | "
                    f"{res.column('peak_input').max():.3g} | {res.column('peak_bound').max():.3g} |")
    return "\n".join(rows)


def fivebar_table() -> str:
    """Closest approach to upright of energy pumping on fivebar-compound from (almost) hanging."""
    from pendulab.analysis.linearize import linearize
    from pendulab.control import lqr
    from pendulab.control.swingup import energy_swing_up, supervisor
    from pendulab.io.matrices import parse_matrix
    from pendulab.sim import simulate
    from pendulab.systems import resolve

    plant = resolve("fivebar-compound", "cicese2020-lowfriction")
    K = lqr(linearize(plant, "upright"), parse_matrix("blockdiag(8 I, 0.2 I)", 6, "Q"), np.eye(2))
    rows = ["| kE (N m/J) | limit (N m) | kp | kd | closest to upright (deg) | max ∣q1∣ (rad) | max ∣q5∣ (rad) |",
            "|---|---|---|---|---|---|---|"]
    for kE, lim, kp, kd in itertools.product((5.0, 20.0), (0.3, 0.7), (0.5, 2.0), (0.2,)):
        sw = energy_swing_up(plant, kE=kE, limit=lim, kp=kp, kd=kd, actuated=["q1", "q5"], pendulum="q3",
                             arm_inertia=0.0)
        r = simulate(plant, [0, np.pi - 0.01, 0, 0, 0, 0], duration=15.0, controller=supervisor(sw, K, 1.0),
                     u_limits=(-0.7, 0.7))
        rows.append(f"| {kE:g} | {lim:g} | {kp:g} | {kd:g} | {np.rad2deg(np.abs(r.deviation()[:, 1]).min()):.1f} | "
                    f"{np.abs(r.x[:, 0]).max():.2f} | {np.abs(r.x[:, 2]).max():.2f} |")
    return "\n".join(rows)


def sections() -> list[str]:
    return [furuta_table(), roa_table(), robustness_table(), fivebar_table()]


if __name__ == "__main__":
    print(*sections(), sep="\n\n")
