"""Reference Python path of the sampled-data loop: the oracle the compiled kernels are tested against.

Same loop as the kernel of ``closed_loop.py`` written plainly with NumPy and the model's
Python-callable right-hand side: quantization, counter-based noise, observers (linear and
model copy), joint friction with stick–slip solved through M⁻¹ itself, state feedback,
partial feedback linearization (an independent NumPy implementation of B eqs. 77–85),
saturation, zero-order hold, RK4 or Dormand–Prince 5(4). It is slow (Python per step) and
meant for tests and for reading.
"""

from __future__ import annotations

import math

import numpy as np

from pendulab.mechanics.templates import friction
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


def _rhs(plant, x, u, w, FR):
    """Plant (and friction-state) derivative; friction holding forces solved with M⁻¹ itself."""
    nx, nq = plant.nx, w.size
    f = plant.rhs(x[:nx], u)
    if not (np.any(w) or FR.size) or not hasattr(plant, "compiled"):
        return f
    z = x[nx:]
    zd = np.zeros(z.size)
    wf = np.array(w, float)
    hold, tau = np.zeros(nq), np.zeros(nq)
    for row in FR:
        j, slot = int(row[1]), int(row[2])
        F, rate, level = friction.component_force(int(row[0]), row[3:], x[nq + j], z[slot] if slot >= 0 else 0.0)
        wf[j] -= F
        if slot >= 0:
            zd[slot] = rate
        if level > 0:
            hold[j] += level
            tau[j] = row[8]
    Minv = np.linalg.inv(plant.compiled.mass(x[:nx], plant.p))
    acc = f[nq : 2 * nq] + Minv @ wf
    S = np.flatnonzero(hold > 0)
    fS = np.zeros(S.size)
    free = np.ones(S.size, bool)
    for _ in range(S.size):
        F_idx, X_idx = np.flatnonzero(free), np.flatnonzero(~free)
        target = -x[nq + S] / tau[S] - acc[S]
        b = target[F_idx] - Minv[np.ix_(S[F_idx], S[X_idx])] @ fS[X_idx]
        fS[F_idx] = np.linalg.solve(Minv[np.ix_(S[F_idx], S[F_idx])], b)
        ratio = np.abs(fS) / hold[S] * free
        worst = int(np.argmax(ratio)) if S.size else 0
        if not ratio[worst] > 1.0:
            break
        fS[worst] = np.sign(fS[worst]) * hold[S[worst]]
        free[worst] = False
    f[nq : 2 * nq] = acc + Minv[:, S] @ fS
    return np.concatenate([f, zd])


def _observer_rhs(plant, lp, s, y, slope, tau, x, u):
    """Model-copy observer derivative: model, ``L e + S sign e``, integral of the injection;
    the measurement extrapolated ``tau`` past its sample (digital) or the plant's (analog)."""
    nx = plant.nx
    xh = s[:nx]
    y = lp.Cm @ x[:nx] if lp.continuous else y + tau * slope
    e = y - lp.Cm @ xh
    sg = np.sign(e)
    at = [xh, np.concatenate([y, xh[len(y):]]), x[:nx]][lp.model_at]
    dx = plant.compiled.rhs(at, u, lp.po)
    if lp.model_at == 2:
        dx[: nx // 2] = xh[nx // 2 :]
    return np.concatenate([dx + lp.Lo @ e + lp.So @ sg, lp.c3 * sg])


def _rk4(f, x, h, n):
    """``n`` classical RK4 steps of ``ẋ = f(τ, x)``, τ the time from the start."""
    for i in range(n):
        tau = i * h
        k1 = f(tau, x)
        k2 = f(tau + 0.5 * h, x + 0.5 * h * k1)
        k3 = f(tau + 0.5 * h, x + 0.5 * h * k2)
        k4 = f(tau + h, x + h * k3)
        x = x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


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
    """Run the loop of :func:`pendulab.sim.simulate` in Python; returns ``(t, X, XH, U, Y, GH, MODE)``."""
    lp = prepare(plant, **loop)
    nzf = int(np.sum(lp.FR[:, 2] >= 0)) if lp.FR.size else 0
    x = np.concatenate([_vector(x0, plant.nx, "initial_state"), np.zeros(nzf)])
    seed = check_seed(seed)
    N = lp.t.size - 1
    n, m, ny = plant.nx, plant.nu, lp.Cm.shape[0]
    X, XH, U, Y, GH = (np.full((N + 1, k), np.nan) for k in (n, n, m, ny, ny))
    MODE = np.ones(N + 1)
    mode = 0
    anchor = np.zeros(n)
    xh = lp.xh0.copy()
    gamma = lp.gamma
    xf = np.zeros(2 * ny)
    h_try = lp.dt / 4.0
    for k in range(N + 1):
        y = lp.Cm @ x[:n]
        y_eq = lp.Cm @ lp.x_ref
        quant = lp.q_res > 0
        y[quant] = lp.q_res[quant] * np.floor(y[quant] / lp.q_res[quant] + 0.5)
        y = y + np.array([lp.std[i] * gaussian(seed, k, i) if lp.std[i] > 0 else 0.0 for i in range(ny)])
        Y[k] = y
        GH[k] = xf[0::2]
        gamma = GH[k] if lp.compensate else gamma
        est = xh[:n] - lp.x_ref if lp.obs_kind == 2 else xh
        d = est.copy() if lp.feedback_estimate else x[:n] - lp.x_ref
        X[k], XH[k] = x[:n], lp.x_ref + est
        supervised, P, rho_in, rho_out, wrap, cyclic, su, su_act, su_pend = lp.sup
        swing = False
        if supervised:
            per, cyc = wrap > 0, cyclic > 0
            d[per] -= wrap[per] * np.floor(d[per] / wrap[per] + 0.5)
            d[cyc] -= anchor[cyc]
            dv = np.where(cyc, 0.0, d) if mode == 0 else d
            V = dv @ P @ dv
            if mode == 1 and V > rho_out:
                mode, anchor = 0, np.zeros(n)
            elif mode == 0 and V < rho_in:
                mode, anchor = 1, np.where(cyc, d, 0.0)
                d[cyc] = 0.0
            MODE[k] = mode
            swing = mode == 0
        v = lp.U_ff[k] - lp.K @ d
        if swing:
            xa = (lp.x_ref + est) if lp.feedback_estimate else x[:n].copy()
            E = plant.compiled.energy(xa, lp.pc) - 0.5 * su[6] * np.sum(xa[n // 2 + su_act] ** 2)
            b = plant.compiled.mass(xa, lp.pc)[su_pend, su_act] * xa[n // 2 + su_pend]
            cmd = su[0] * (E - su[1]) * np.where(b >= 0, 1.0, -1.0) - su[3] * xa[su_act] - su[4] * xa[n // 2 + su_act]
            cmd = np.clip(cmd, -su[2], su[2])
            v = _pfl(plant, xa, cmd, lp.pc, su_act, gamma) if su[5] > 0 else lp.u_ref + cmd
        elif lp.law == 1:
            v = _pfl(plant, lp.x_ref + d, lp.Lam @ d + lp.Lam3 @ v, lp.pc, lp.act, gamma)
        u = np.minimum(np.maximum(v, lp.lo), lp.hi)
        U[k] = u
        if k == N:
            break
        if lp.obs_kind == 1:
            xh = lp.Ao @ xh + lp.Bo_u @ (u - lp.u_ref) + lp.Bo_y @ (y - y_eq)
        w = lp.W[k]
        if lp.obs_kind == 2:  # plant and observer in the same RK4 stages
            nxe = x.size
            a0 = xh[n:].copy()
            back = min(lp.window, k)
            slope = (Y[k] - Y[k - back]) / (back * lp.dt) if back else np.zeros(ny)
            z = _rk4(lambda tau, z, y=y, u=u, w=w, slope=slope: np.concatenate(
                [_rhs(plant, z[:nxe], u, w, lp.FR), _observer_rhs(plant, lp, z[nxe:], y, slope, tau, z[:nxe], u)]),
                     np.concatenate([x, xh]), lp.dt / lp.substeps, lp.substeps)
            x, xh = z[:nxe], z[nxe:]
            g = -plant.compiled.mass(xh[:n], lp.po) @ (xh[n:] - a0) / lp.dt
            xf = lp.Af @ xf + lp.Bf @ g
        elif lp.substeps > 0:
            x = _rk4(lambda tau, s, u=u, w=w: _rhs(plant, s, u, w, lp.FR), x, lp.dt / lp.substeps, lp.substeps)
        else:
            x, h_try = _dopri5(plant, x, u, w, lp.FR, lp.dt, h_try, *lp.tol)
    return lp.t, X, XH, U, Y, GH, MODE


def _dopri5(plant, x, u, w, FR, T, h, rtol, atol):
    t = 0.0
    ks = [_rhs(plant, x, u, w, FR)] + [None] * 6
    while t < T:
        last = t + h >= T * (1.0 - 1e-12)
        hh = T - t if last else h
        for st in range(1, 7):
            xt = x + hh * sum(a * ks[j] for j, a in enumerate(DP_A[st]))
            ks[st] = _rhs(plant, xt, u, w, FR)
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
