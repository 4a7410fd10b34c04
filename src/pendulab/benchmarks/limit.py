"""The "limit" reference of issue 5: a hand-written Numba RK4 kernel of the Furuta plant with LQR.

Closed-form 2×2 inverse, no generated code, no generality: how fast the W2 loop can run.
The engine's bare plant + LQR loop is compared against it (``pendulab bench``).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange


@njit(cache=True, fastmath=False)
def _f(x, u, th, out):
    th1, th2, th3, th4, d1, d2, k = th[0], th[1], th[2], th[3], th[4], th[5], th[6]
    s2, c2 = np.sin(x[1]), np.cos(x[1])
    dq1, dq2 = x[2], x[3]
    m11 = th1 + th2 * s2 * s2
    m12 = th3 * c2
    m22 = th2
    s22 = 2.0 * s2 * c2
    h1 = 0.5 * th2 * s22 * dq2 * dq1 + (0.5 * th2 * s22 * dq1 - th3 * s2 * dq2) * dq2 + d1 * dq1
    h2 = -0.5 * th2 * s22 * dq1 * dq1 + d2 * dq2 + th4 * s2
    f1 = k * u - h1
    f2 = -h2
    det = m11 * m22 - m12 * m12
    out[0] = dq1
    out[1] = dq2
    out[2] = (m22 * f1 - m12 * f2) / det
    out[3] = (m11 * f2 - m12 * f1) / det


@njit(cache=True, fastmath=False)
def w2(x0, th, K, xr, umax, dt, n):
    """n samples of LQR + saturation with one RK4 step per sample; returns the final state."""
    return _rollout(x0.copy(), th, K, xr, umax, dt, n)


@njit(cache=True, fastmath=False, parallel=True)
def w3(X0, TH, K, xr, umax, dt, n):
    """The rollouts of :func:`w2` from each row of ``X0`` with the parameters of each row of ``TH``, on every
    core (``prange``); returns the final states."""
    X = X0.copy()
    for r in prange(X.shape[0]):
        _rollout(X[r], TH[r], K, xr, umax, dt, n)
    return X


@njit(cache=True, fastmath=False)
def _rollout(x, th, K, xr, umax, dt, n):
    """Advance ``x`` in place by n samples of LQR + saturation, one RK4 step per sample; returns it."""
    k1 = np.empty(4)
    k2 = np.empty(4)
    k3 = np.empty(4)
    k4 = np.empty(4)
    xt = np.empty(4)
    for _ in range(n):
        u = 0.0
        for i in range(4):
            u -= K[i] * (x[i] - xr[i])
        u = min(max(u, -umax), umax)
        _f(x, u, th, k1)
        for i in range(4):
            xt[i] = x[i] + 0.5 * dt * k1[i]
        _f(xt, u, th, k2)
        for i in range(4):
            xt[i] = x[i] + 0.5 * dt * k2[i]
        _f(xt, u, th, k3)
        for i in range(4):
            xt[i] = x[i] + dt * k3[i]
        _f(xt, u, th, k4)
        for i in range(4):
            x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    return x


def thetas(values: dict) -> np.ndarray:
    """Lumped parameters θ1..θ4, d1*, d2, km/R of the thesis-form Furuta model with the motor folded in."""
    v = values
    th1 = v["m1"] * v["lc1"] ** 2 + v["m2"] * v["l1"] ** 2 + v["Iyy1"] + v["Jm"]
    th2 = v["m2"] * v["lc2"] ** 2 + v["Iyy2"]
    th3 = v["m2"] * v["l1"] * v["lc2"]
    th4 = v["m2"] * v["g"] * v["lc2"]
    d1 = v["d1"] + v["bm"] + v["km"] * v["ke"] / v["R"]
    return np.array([th1, th2, th3, th4, d1, v["d2"], v["km"] / v["R"]])
