"""The hand-written "limit" kernel of issue 5 lives in the package so that ``pendulab bench`` can run it.

See ``pendulab.benchmarks.limit``: a Numba RK4 of the thesis-form Furuta plant with LQR and a
closed-form 2×2 inverse. Run ``.venv/bin/python benchmarks/limit_kernel.py`` for its W2 time.
"""

import time

import numpy as np

from pendulab.analysis.linearize import linearize
from pendulab.benchmarks.limit import thetas, w2
from pendulab.control import lqr
from pendulab.systems import resolve

if __name__ == "__main__":
    plant = resolve("furuta", "unam2020")
    lin = linearize(plant, "upright")
    K = lqr(lin, 100 * np.diag([25.0, 25, 1, 1]), 1.0).K[0]
    x0 = lin.x_eq + np.array([0, -np.deg2rad(10), 0, 0])
    th = thetas(plant.params.values)
    w2(x0, th, K, lin.x_eq, 24.0, 1e-3, 10)
    times = []
    for _ in range(9):
        t0 = time.perf_counter()
        w2(x0, th, K, lin.x_eq, 24.0, 1e-3, 10_000)
        times.append(time.perf_counter() - t0)
    print(f"W2 limit kernel: median {1e3 * np.median(times):.3f} ms over 9 runs")
