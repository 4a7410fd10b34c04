"""Print the table of docs/mechanisms.md that runs every shipped mechanism file's experiment on both derivations.

Run: ``.venv/bin/python docs/mechanisms_numbers.py``; ``tests/test_docs.py`` checks that docs/mechanisms.md
contains exactly this output.
"""

import numeric_env  # noqa: F401  (first: pins the numeric kernels before NumPy loads)

# isort: split
from unittest import mock

import numpy as np

from pendulab import experiment
from pendulab.experiment import runner

EXPERIMENTS = ("cartpole-lqr", "acrobot-lqr", "pendubot-lqr", "reaction-wheel-lqr")
RESOLVE = runner.resolve


def _symbolic(name, *args, **options):
    return RESOLVE(name, *args, derivation="symbolic", **options)


def _relative(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.abs(a - b).max() / np.abs(b).max())


def routes_table() -> str:
    """Each experiment built and run on the recursive route (what a mechanism file takes) and on the symbolic one
    (its models derived by SymPy's Lagrangian route, as before the recursive route): the largest relative
    difference of the linearization, of the gain, and of the trajectory, and the first sample whose measurement
    differs by more than rounding (an encoder reading on the other side of a count)."""
    rows = ["| experiment | A, B | gain K | trajectory x (largest difference / largest ∣x∣) | first sample whose "
            "measurement differs by more than 1e-9 | passes its checks, recursive / symbolic |",
            "|---|---|---|---|---|---|"]
    for name in EXPERIMENTS:
        rec = runner.run_setup(experiment.build(name))
        with mock.patch.object(runner, "resolve", _symbolic):
            sym = runner.run_setup(experiment.build(name))
        lin = max(_relative(rec.design_model.A, sym.design_model.A), _relative(rec.design_model.B, sym.design_model.B))
        y_rec, y_sym = rec.result.y, sym.result.y
        differ = np.flatnonzero(np.any(np.abs(y_rec - y_sym) > 1e-9, axis=1))
        rows.append(f"| {name} | {lin:.1g} | {_relative(rec.controller.K, sym.controller.K):.1g} | "
                    f"{_relative(rec.result.x, sym.result.x):.1g} | {differ[0] if differ.size else 'none'} | "
                    f"{'yes' if rec.passed else 'no'} / {'yes' if sym.passed else 'no'} |")
    return "\n".join(rows)


def sections() -> list[str]:
    return [routes_table()]


if __name__ == "__main__":
    print(*sections(), sep="\n\n")
