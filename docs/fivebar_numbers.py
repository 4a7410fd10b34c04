"""Print the five-bar reproduction tables of docs/fivebar.md (thesis B eqs. 94, 95, 97, 99, 100).

Run: ``.venv/bin/python docs/fivebar_numbers.py``; ``tests/test_docs.py`` checks that
docs/fivebar.md contains exactly this output.
"""

import numeric_env  # noqa: F401  (first: pins the numeric kernels before NumPy loads)

# isort: split
import numpy as np

from pendulab.analysis.linearize import linearize
from pendulab.printed import decimals, printed as printed_entry
from pendulab.reproduce import fivebar_comparisons, fivebar_design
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


ESTIMATED = ("fv3", "fv4", "cy")  # what eqs. 94-95 were computed with, unlike Table 1


def _printed(case, quantity) -> tuple[np.ndarray, np.ndarray]:
    """A printed matrix and the half unit of each entry's last digit."""
    rows = [r.split() for r in printed_entry(case, quantity)["printed"]]
    return (np.array([[float(t) for t in r] for r in rows]),
            np.array([[0.5 * 10.0 ** -decimals(t) for t in r] for r in rows]))


def estimate() -> tuple[np.ndarray, np.ndarray]:
    """fv3, fv4, cy from the printed A and B of eqs. 94-95 by least squares, each entry weighted by its rounding;
    the 95 % intervals of the rounding alone (uniform within half a digit)."""
    base = resolve("fivebar-spherical", "cicese2020")
    (A, uA), (B, uB) = _printed("fivebar-spherical-lqr", "A"), _printed("fivebar-spherical-lqr", "B")
    target, half = np.concatenate([A.ravel(), B[:, [0, 3]].ravel()]), np.concatenate([uA.ravel(), uB[:, [0, 3]].ravel()])

    def model(p):
        lin = linearize(base.model.plant(base.params.with_values(**dict(zip(ESTIMATED, p)))), "upright")
        return np.concatenate([lin.A.ravel(), lin.B.ravel()])

    p = np.array([5e-4, 5e-4, base.params.values["cy"]])
    for _ in range(4):  # Gauss-Newton on the weighted residuals
        f0 = model(p)
        J = np.column_stack([(model(p + np.eye(3)[k] * 1e-4 * p[k]) - f0) / (1e-4 * p[k]) for k in range(3)]) / half[:, None]
        p = p + np.linalg.lstsq(J, (target - f0) / half, rcond=None)[0]
    cov = np.linalg.inv(J.T @ J) / 3.0
    return p, 1.96 * np.sqrt(np.diag(cov))


def single_parameter_line() -> str:
    """With the pendulum friction estimated, which one Table 1 parameter, changed alone, explains the rest of
    eqs. 94-95: the largest remaining residual of each, in half-digits."""
    base = resolve("fivebar-spherical", "cicese2020")
    fv = dict(zip(ESTIMATED[:2], estimate()[0][:2]))
    (A, uA), (B, uB) = _printed("fivebar-spherical-lqr", "A"), _printed("fivebar-spherical-lqr", "B")
    target, half = np.concatenate([A.ravel(), B[:, [0, 3]].ravel()]), np.concatenate([uA.ravel(), uB[:, [0, 3]].ravel()])

    def residual(**values):
        lin = linearize(base.model.plant(base.params.with_values(**fv, **values)), "upright")
        return (np.concatenate([lin.A.ravel(), lin.B.ravel()]) - target) / half

    r0, worst = residual(), {}
    for name, value in base.params.values.items():
        if value == 0 or name in ESTIMATED[:2]:
            continue
        d = (residual(**{name: value * (1 + 1e-4)}) - r0) / 1e-4
        if d @ d > 0:
            worst[name] = np.abs(r0 - (d @ r0) / (d @ d) * d).max()
    ranked = sorted(worst, key=worst.get)
    return (f"With the pendulum friction estimated and Table 1 otherwise, the largest residual is {np.abs(r0).max():.0f} "
            f"half-digits; changing one more parameter alone, {ranked[0]} leaves {worst[ranked[0]]:.1f}, the next best "
            f"({ranked[1]}) {worst[ranked[1]]:.0f}.")


def printed_model_table() -> str:
    """The estimate beside Table 1 and the shipped set, and what the shipped set reproduces of thesis B."""
    p, ci = estimate()
    table1, shipped = resolve("fivebar-spherical", "cicese2020").params, resolve("fivebar-spherical", "cicese2020-printed").params
    rows = ["| parameter | Table 1 | estimated from eqs. 94-95 (95 % of the rounding) | cicese2020-printed |", "|---|---|---|---|"]
    rows += [f"| {n} | {table1.values[n]:.7g} | {v:.7g} ± {c:.2g} | {shipped.values[n]:.7g} |"
             for n, v, c in zip(ESTIMATED, p, ci)]
    checks = ["", "| printed | entries | agree to the printed digits, Table 1 | within one unit of the last digit, "
              "cicese2020-printed |", "|---|---|---|---|"]
    for system in ("fivebar-spherical", "fivebar-compound"):  # the comparisons the reports make, per quantity
        groups = {}
        for case in (f"{system}-lqr", f"{system}-pfl"):
            for r in fivebar_comparisons(case, system):
                groups.setdefault(r.quantity.partition("[")[0], {})[r.quantity] = r  # K is in both: once
        for label, by_entry in groups.items():
            rs = list(by_entry.values())
            within = sum(abs(r.hypothesis - r.value) <= 2 * 0.5 * 10.0 ** -decimals(r.printed) * (1 + 1e-9) for r in rs)
            checks.append(f"| {label} | {len(rs)} | {sum(r.verdict == 'agrees' for r in rs)} | {within} |")
    return "\n".join(rows + ["", single_parameter_line()] + checks)


H0 = np.array([0, 0.1, 0.01, -0.1, 0, 0, 0, 0])  # the thesis's initial state, B §5.5.1


def divergence_line() -> str:
    """What happens to the Table 1 closed loop from H0: where it stops, how far from a singular configuration."""
    from pendulab.errors import SimulationError
    from pendulab.sim import simulate

    plant = resolve("fivebar-spherical", "cicese2020")
    lin, K, _ = fivebar_design("fivebar-spherical", "cicese2020")
    try:
        simulate(plant, H0, duration=2.0, controller=K)
        return "The Table 1 closed loop converges from H(0)."
    except SimulationError as e:
        r = e.partial
    names = plant.compiled.full_names[: plant.compiled.nqf]
    sane = np.abs(r.u).max(axis=1) < 1e4  # before the numbers themselves blow up
    gap = []
    for x in r.x[sane]:
        q = dict(zip(names, plant.compiled.kinematics(x, plant.p)[0]))
        gap.append(abs(np.sin(q["q6"] - q["q2"])))
    linear = simulate(lin, lin.x_eq + H0, duration=2.0, controller=K)
    return (f"With the LQR of eq. 96 on Table 1, the nonlinear loop from H(0) stops at t = {r.t[-1] + r.t[1]:.3f} s with "
            f"a non-finite state: the torques it commands, {np.abs(r.u[0]).max():.0f} N·m at the start, pass 100 N·m "
            f"at {r.t[np.argmax(np.abs(r.u).max(axis=1) > 100)]:.3f} s and 10⁴ N·m at "
            f"{r.t[np.argmax(~sane)]:.3f} s. Up to then the linkage stays far from its singular configurations: "
            f"|sin(q6 − q2)| ≥ {min(gap):.2f} (0 is singular). The linear closed loop "
            f"from the same state swings link 1 by up to {np.abs(linear.x[:, 0]).max():.2f} rad: the nonlinear "
            "loop leaves the region where the linearization holds, and diverges.")


def design_tables() -> str:
    """A, B, the LQR gain, the closed-loop eigenvalues and the PFL gains of both pendulums (thesis B eqs. 94-100)."""
    out = []
    for name in ("fivebar-spherical", "fivebar-compound"):
        lin, K, P = fivebar_design(name, "cicese2020")
        n = lin.nx // 2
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
    return "\n\n".join(out)


def sections() -> list[str]:
    """The page's generated parts, in its order."""
    return [design_tables(), printed_model_table(), divergence_line(), experiments_table().rstrip()]  # page order


if __name__ == "__main__":
    print(*sections(), sep="\n\n")
