"""Print the five-bar reproduction tables of docs/fivebar.md (thesis B eqs. 94, 95, 97, 99, 100).

Run: ``.venv/bin/python docs/fivebar_numbers.py``; ``tests/test_docs.py`` checks that
docs/fivebar.md contains exactly this output.
"""

import numpy as np

from pendulab.analysis.linearize import linearize
from pendulab.control import lqr, pfl
from pendulab.io.matrices import parse_matrix
from pendulab.systems import resolve


def table(M, columns) -> str:
    rows = np.atleast_2d(M)
    head = "| " + " | ".join(columns) + " |\n|" + "---|" * rows.shape[1]
    body = "\n".join("| " + " | ".join(f"{0.0 if abs(v) < 1e-12 else v:.4g}" for v in r) + " |" for r in rows)
    return head + "\n" + body


def experiments_table() -> str:
    """Settling time (into ±1 mrad), ITAE and peak torque of the shipped B §5.5 experiments."""
    from pendulab import experiment

    rows = ["| experiment | controller | settling q3, ±1 mrad (s) | ITAE q3 (rad s²) | settling q4, ±1 mrad (s) | peak τ1 (N·m) | peak τ5 (N·m) |",
            "|---|---|---|---|---|---|---|"]
    for name in ("fivebar-spherical-lqr", "fivebar-spherical-pfl", "fivebar-compound-lqr", "fivebar-compound-pfl"):
        run = experiment.run(name)
        m = run.result.metrics(band=1e-3)
        q4 = m["states"].get("q4")
        rows.append(f"| {name} | {run.controller.method} | {m['states']['q3']['settling_time']:.3f} | "
                    f"{m['states']['q3']['itae']:.4g} | {'' if q4 is None else format(q4['settling_time'], '.3f')} | "
                    f"{m['peak_input']['tau1']:.3f} | {m['peak_input']['tau5']:.3f} |")
    return "\n".join(rows) + "\n"


def sections() -> str:
    out = []
    for name in ("fivebar-spherical", "fivebar-compound"):
        plant = resolve(name, "cicese2020")
        lin = linearize(plant, "upright")
        n = lin.nx // 2
        K = lqr(lin, parse_matrix("blockdiag(8 I, 0.2 I)", lin.nx, "Q"), np.eye(lin.nu))
        P = pfl(plant, lin, K)
        ev = ", ".join(f"{e.real:.4g}{e.imag:+.3g}j" if abs(e.imag) > 1e-9 else f"{e.real:.4g}"
                       for e in np.sort_complex(K.closed_loop_eigenvalues))
        out += [
            f"### {name}: states {list(lin.state_names)}, inputs {list(lin.input_names)}",
            f"Acceleration rows of A (rows {', '.join(lin.state_names[n:])}; thesis B eq. 94):",
            table(lin.A[n:], lin.state_names),
            "Acceleration rows of B (eq. 95):", table(lin.B[n:], lin.input_names),
            "LQR gain K for Q = blockdiag(8 I, 0.2 I), R = I (eq. 97; rows tau1, tau5):", table(K.K, lin.state_names),
            f"Closed-loop eigenvalues: {ev}",
            "PFL outer-loop gains Λ = [Λ1 Λ2] (actuated rows of A) and Λ3 (actuated rows of B; eqs. 99-100):",
            table(P.Lam, lin.state_names), table(P.Lam3, lin.input_names),
        ]
    return "\n\n".join(out) + "\n"


if __name__ == "__main__":
    print(sections())
    print(experiments_table())
