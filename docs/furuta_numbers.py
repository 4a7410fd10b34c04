"""The generated tables of docs/furuta.md: `python docs/furuta_numbers.py` prints them; tests/test_docs.py checks
that the page holds them as printed."""

import numeric_env  # noqa: F401  (first: pins the numeric kernels before NumPy loads)

# isort: split
import numpy as np

from pendulab.control import lqr
from pendulab.identification.motor import METHODS, characterize
from pendulab.params import load_linear_model
from pendulab.printed import printed as printed_entry
from pendulab.sim import simulate

Q = 100 * np.diag([25.0, 25.0, 1.0, 1.0])


def motor_table() -> str:
    c = characterize()
    printed = {name: printed_entry("motor-characterization", q)["printed"]
               for name, q in (("R", "R"), ("km/R", "km_over_R"), ("km", "km"))}
    rows = ["| regression | R (Ω) [95 % CI] | km/R (N·m/V) [95 % CI] | km (N·m/A) |", "|---|---|---|---|"]
    for m in METHODS:
        e = c.estimates(m)
        rows.append(f"| {m} | {e['R']:.5g} [{e['R_ci95'][0]:.4g}, {e['R_ci95'][1]:.4g}] | {e['km_over_R']:.5g} "
                    f"[{e['km_over_R_ci95'][0]:.4g}, {e['km_over_R_ci95'][1]:.4g}] | {e['km']:.5g} |")
    rows.append(f"| printed (F §3.2.1) | {printed['R']} | {printed['km/R']} | {printed['km']} |")
    t = c.estimates("thesis")
    mgl = float(np.sin(np.deg2rad(c.static_angle_deg)) @ c.static_torque
                / (np.sin(np.deg2rad(c.static_angle_deg)) @ np.sin(np.deg2rad(c.static_angle_deg))))
    recomputed = np.polyfit(c.static_voltage, mgl * np.sin(np.deg2rad(c.static_angle_deg)), 1)[0]
    p = {k: float(v) for k, v in printed.items()}
    rows += ["", f"The thesis's regressions give R {t['R'] / p['R'] - 1:+.1e}, km/R {t['km_over_R'] / p['km/R'] - 1:+.2%} "
             f"and km {t['km'] / p['km'] - 1:+.2%} from the printed values. The torques recomputed as m g l sin φ from "
             f"the angle column (m g l = {mgl:.5g} N·m, least squares) give km/R = {recomputed:.5g} "
             f"({recomputed / p['km/R'] - 1:+.2%}): the table's torque column, rounded to 0.1 mN·m, carries the rest."]
    return "\n".join(rows)


def _vec(v, digits=4) -> str:
    return "[" + ", ".join(f"{x:.{digits}f}" for x in np.ravel(v)) + "]"


def gain_table() -> str:
    upright, hanging = load_linear_model("furuta-thesis-2.52"), load_linear_model("furuta-thesis-2.50")
    mixed = load_linear_model("furuta-thesis-2.52-lqr")
    printed = np.array(printed_entry("furuta-lqr", "K")["printed"][0].split(), float)
    cases = [("`lqr(A_2.52, B_2.52)`: the printed model", lqr(upright, Q, 1.0).K[0]),
             ("`lqr(A_2.52, B_2.50)`: A upright, B hanging", lqr(mixed, Q, 1.0).K[0]),
             ("`lqr(A_2.50, B_2.50)`: the hanging model", lqr(hanging, Q, 1.0).K[0])]
    rows = ["| gain | K | largest relative difference from the printed K, K2's sign aside |", "|---|---|---|"]
    rows.append(f"| printed (F §4.2) | {_vec(printed)} | |")
    for name, K in cases:
        rel = np.max(np.abs(np.abs(K) - np.abs(printed)) / np.abs(printed))
        rows.append(f"| {name} | {_vec(K)} | {rel:.1e} |")
    eig = lambda lin, K: np.sort_complex(np.linalg.eigvals(lin.A - lin.B @ np.atleast_2d(K)))  # noqa: E731
    worst = lambda lin, K: f"{eig(lin, K).real.max():.4g}"  # noqa: E731
    run = simulate(mixed, mixed.x_eq + [0, np.pi, 0, 0], duration=5.0, controller=lqr(mixed, Q, 1.0))
    rows += ["", f"Largest real part of the closed-loop eigenvalues (1/s): the printed K on the printed 2.52, "
             f"{worst(upright, printed)}; `lqr(A_2.52, B_2.50)` on the printed 2.52, {worst(upright, cases[1][1])}; "
             f"`lqr(A_2.52, B_2.50)` on the model it was designed on, {worst(mixed, cases[1][1])}. From the thesis's "
             f"initial condition read as a deviation of 180°, that loop (`furuta-lqr-thesis-gain`) is back within "
             f"{np.abs(run.x[-1] - mixed.x_eq).max():.1e} rad of the operating point after 5 s, with a peak of "
             f"{np.abs(run.u).max():.0f} V."]
    return "\n".join(rows)


def observer_line() -> str:
    """The printed observer gain of F §4.1 against its printed poles (two printed numbers, checked against each
    other) and pendulab's design for the same poles."""
    from pendulab.estimation import luenberger

    hanging = load_linear_model("furuta-thesis-2.50")
    poles = np.sort(np.array(printed_entry("furuta-observer", "poles")["printed"][0].split(), float))
    L_printed = np.array([r.split() for r in printed_entry("furuta-observer", "L")["printed"]], float)
    placed = np.sort(np.linalg.eigvals(hanging.A - L_printed @ hanging.C).real)
    L = luenberger(hanging, poles).L
    return (f"The printed L puts the eigenvalues of A − LC at {_vec(placed, 1)} rad/s, within "
            f"{np.max(np.abs(placed / poles - 1)):.1%} of the printed poles (L is printed to 2–4 significant figures). "
            f"pendulab's design for the same poles has first row [{L[0, 0]:.2f}, {L[0, 1]:.3f}] "
            f"(`pendulab.estimation.luenberger`, continuous design).")


def sections() -> list[str]:
    return [motor_table(), gain_table(), observer_line()]


if __name__ == "__main__":
    print("\n\n".join(sections()))
