"""Reference Python path of the sampled-data loop: the oracle the compiled kernels are tested against.

Same loop as the kernel of ``closed_loop.py`` written plainly with NumPy and the model's
Python-callable right-hand side: quantization, counter-based noise, observer, state feedback,
partial feedback linearization (an independent NumPy implementation of B eqs. 77–85),
saturation, zero-order hold, RK4 or Dormand–Prince 5(4). It is slow (Python per step) and
meant for tests and for reading.
"""

from __future__ import annotations

import math

import numpy as np

from pendulab.sim.closed_loop import _vector, check_seed, prepare

MASK = (1 << 64) - 1


def _mix64(z: int) -> int:
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK
    return z ^ (z >> 31)


def gaussian(seed: int, k: int, i: int) -> float:
    """The kernel's counter-based standard normal draw, in plain Python integers."""
    base = _mix64((seed * 0x9E3779B97F4A7C15 + k * 0xD1B54A32D192ED03 + i * 0x8CB92BA72F3D8DD7) & MASK)
    a = _mix64(base ^ 0x243F6A8885A308D3)
    b = _mix64(base ^ 0x13198A2E03707344)
    u1 = (float(a >> 11) + 1.0) * (1.0 / 9007199254740992.0)
    u2 = float(b >> 11) * (1.0 / 9007199254740992.0)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


DP_C = np.array([0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1, 1])
DP_A = [[], [1 / 5], [3 / 40, 9 / 40], [44 / 45, -56 / 15, 32 / 9],
        [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729],
        [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656],
        [35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84]]
DP_E = np.array([35 / 384 - 5179 / 57600, 0.0, 500 / 1113 - 7571 / 16695, 125 / 192 - 393 / 640,
                 -2187 / 6784 + 92097 / 339200, 11 / 84 - 187 / 2100, -1 / 40])


def _rhs(plant, x, u, w):
    f = plant.rhs(x, u)
    if np.any(w) and hasattr(plant, "compiled"):
        nq = w.size
        f[nq : 2 * nq] += np.linalg.solve(plant.compiled.mass(x, plant.p), w)
    return f


def _pfl(plant, x, v, pc, act, gamma):
    c = plant.compiled
    M = c.mass(x, pc)
    F = np.empty(c.nq)
    c.code.force(np.asarray(x, float), np.zeros(c.nu), pc, F)
    h = gamma - F
    una = np.array([i for i in range(c.nq) if i not in set(act.tolist())], dtype=int)
    tau = h[act] + M[np.ix_(act, act)] @ v
    if una.size:
        qdd_u = -np.linalg.solve(M[np.ix_(una, una)], M[np.ix_(una, act)] @ v + h[una])
        tau = tau + M[np.ix_(act, una)] @ qdd_u
    Ba = c.input_matrix(x, pc)[act]
    return np.linalg.solve(Ba, tau)


def simulate_reference(plant, x0, *, seed=None, **loop):
    """Run the loop of :func:`pendulab.sim.simulate` in Python; returns ``(t, X, XH, U, Y)``."""
    lp = prepare(plant, **loop)
    x = _vector(x0, plant.nx, "initial_state").copy()
    seed = check_seed(seed)
    N = lp.t.size - 1
    n, m, ny = plant.nx, plant.nu, lp.Cm.shape[0]
    X, XH, U, Y = (np.full((N + 1, k), np.nan) for k in (n, n, m, ny))
    xh = lp.xh0.copy()
    h_try = lp.dt / 4.0
    for k in range(N + 1):
        y = lp.Cm @ x
        y_eq = lp.Cm @ lp.x_ref
        quant = lp.q_res > 0
        y[quant] = lp.q_res[quant] * np.floor(y[quant] / lp.q_res[quant] + 0.5)
        y = y + np.array([lp.std[i] * gaussian(seed, k, i) if lp.std[i] > 0 else 0.0 for i in range(ny)])
        Y[k] = y
        d = xh.copy() if lp.feedback_estimate else x - lp.x_ref
        X[k], XH[k] = x, lp.x_ref + xh
        v = lp.U_ff[k] - lp.K @ d
        if lp.law == 1:
            v = _pfl(plant, lp.x_ref + d, lp.Lam @ d + lp.Lam3 @ v, lp.pc, lp.act, lp.gamma)
        u = np.minimum(np.maximum(v, lp.lo), lp.hi)
        U[k] = u
        if k == N:
            break
        if lp.run_observer:
            xh = lp.Ao @ xh + lp.Bo_u @ (u - lp.u_ref) + lp.Bo_y @ (y - y_eq)
        w = lp.W[k]
        if lp.substeps > 0:
            hs = lp.dt / lp.substeps
            for _ in range(lp.substeps):
                k1 = _rhs(plant, x, u, w)
                k2 = _rhs(plant, x + 0.5 * hs * k1, u, w)
                k3 = _rhs(plant, x + 0.5 * hs * k2, u, w)
                k4 = _rhs(plant, x + hs * k3, u, w)
                x = x + hs / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        else:
            x, h_try = _dopri5(plant, x, u, w, lp.dt, h_try, *lp.tol)
    return lp.t, X, XH, U, Y


def _dopri5(plant, x, u, w, T, h, rtol, atol):
    t = 0.0
    ks = [_rhs(plant, x, u, w)] + [None] * 6
    while t < T:
        last = t + h >= T * (1.0 - 1e-12)
        hh = T - t if last else h
        for st in range(1, 7):
            xt = x + hh * sum(a * ks[j] for j, a in enumerate(DP_A[st]))
            ks[st] = _rhs(plant, xt, u, w)
        e = hh * sum(DP_E[j] * ks[j] for j in range(7))
        sc = atol + rtol * np.maximum(np.abs(x), np.abs(xt))
        err = math.sqrt(float(np.mean((e / sc) ** 2)))
        if err <= 1.0 or hh < 1e-14:
            t = T if last else t + hh
            x = xt
            ks[0] = ks[6]
            if not last:
                h = hh * (5.0 if err == 0.0 else min(5.0, max(0.2, 0.9 * err ** -0.2)))
        else:
            h = hh * max(0.2, 0.9 * err ** -0.2)
    return x, h
