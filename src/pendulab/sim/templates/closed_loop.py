# Closed-loop kernels appended to every generated plant module (see pendulab.mechanics.codegen).
# They use the plant's ``rhs_ws`` and, for partial feedback linearization, ``pfl_input``.
# Nothing here calls back into Python; a rollout that leaves the admissible set stops and
# reports the sample, so batches never raise inside their parallel loop.

from numba import prange


@njit(cache=True, error_model="numpy")
def _mix64(z):
    """SplitMix64 finalizer (uint64 → uint64)."""
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


@njit(cache=True, error_model="numpy")
def gaussian(seed, k, i):
    """Standard normal draw for (seed, sample k, channel i): counter-based, so the same in any
    process or thread and for any batch split (Box–Muller on two SplitMix64 uniforms)."""
    base = _mix64(np.uint64(seed) * np.uint64(0x9E3779B97F4A7C15) + np.uint64(k) * np.uint64(0xD1B54A32D192ED03)
                  + np.uint64(i) * np.uint64(0x8CB92BA72F3D8DD7))
    a = _mix64(base ^ np.uint64(0x243F6A8885A308D3))
    b = _mix64(base ^ np.uint64(0x13198A2E03707344))
    u1 = (float(a >> np.uint64(11)) + 1.0) * (1.0 / 9007199254740992.0)
    u2 = float(b >> np.uint64(11)) * (1.0 / 9007199254740992.0)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


RK4_A = np.array([0.0, 0.5, 0.5, 1.0])  # classical Runge–Kutta: stage offsets and weights
RK4_B = np.array([1.0, 2.0, 2.0, 1.0]) / 6.0


@njit(cache=True, inline="always", error_model="numpy")
def rk4_step(x, u, w, p, h, ks, xt, wm, wv):
    """One classical Runge–Kutta step of length ``h`` with ``u`` and ``w`` held, in place on ``x``.

    Written as a loop over the tableau's stages so that the right-hand side is inlined once.
    """
    n = NX  # a compile-time constant: the loops unroll
    for st in range(4):
        for i in range(n):
            xt[i] = x[i] if st == 0 else x[i] + RK4_A[st] * h * ks[st - 1, i]
        rhs_ws(xt, u, w, p, ks[st], wm, wv)
    for i in range(n):
        x[i] += h * (RK4_B[0] * ks[0, i] + RK4_B[1] * ks[1, i] + RK4_B[2] * ks[2, i] + RK4_B[3] * ks[3, i])


# Dormand–Prince 5(4) tableau (Dormand & Prince 1980), FSAL.
DP_A = np.array([
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [1 / 5, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3 / 40, 9 / 40, 0.0, 0.0, 0.0, 0.0],
    [44 / 45, -56 / 15, 32 / 9, 0.0, 0.0, 0.0],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0.0, 0.0],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656, 0.0],
    [35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84],
])
DP_E = np.array([35 / 384 - 5179 / 57600, 0.0, 500 / 1113 - 7571 / 16695, 125 / 192 - 393 / 640,
                 -2187 / 6784 + 92097 / 339200, 11 / 84 - 187 / 2100, -1 / 40])


@njit(cache=True, error_model="numpy")
def dopri5_interval(x, u, w, p, T, h, rtol, atol, Ks, xt, wm, wv):
    """Integrate over [0, T] with u, w held by adaptive Dormand–Prince 5(4), landing exactly on T.

    ``h`` is the step to try first; returns the step to try next (carried across samples).
    Error norm: RMS of e_i / (atol + rtol max(|x_i|, |x_new_i|)).
    """
    n = x.size
    t = 0.0
    rhs_ws(x, u, w, p, Ks[0], wm, wv)
    while t < T:
        last = False
        if t + h >= T * (1.0 - 1e-12):
            hh = T - t
            last = True
        else:
            hh = h
        for st in range(1, 7):
            for i in range(n):
                s = x[i]
                for j in range(st):
                    s += hh * DP_A[st, j] * Ks[j, i]
                xt[i] = s
            rhs_ws(xt, u, w, p, Ks[st], wm, wv)
        err = 0.0
        for i in range(n):
            e = 0.0
            for j in range(7):
                e += DP_E[j] * Ks[j, i]
            sc = atol + rtol * max(abs(x[i]), abs(xt[i]))
            err += (hh * e / sc) ** 2
        err = math.sqrt(err / n)
        if err <= 1.0 or hh < 1e-14:
            t = T if last else t + hh
            for i in range(n):
                x[i] = xt[i]
                Ks[0, i] = Ks[6, i]
            if not last:  # a step clipped to land on T keeps the proposal it was cut from
                h = hh * (5.0 if err == 0.0 else min(5.0, max(0.2, 0.9 * err ** -0.2)))
        else:
            h = hh * max(0.2, 0.9 * err ** -0.2)
            if not np.isfinite(err):
                for i in range(n):
                    x[i] = np.nan
                return h
    return h


@njit(cache=True, error_model="numpy")
def closed_loop(x0, p, ts, nsub, u_ff, K, x_ref, u_ref, u_min, u_max,
                Cm, q_res, noise_std, seed, run_observer, feedback_estimate,
                Ao, Bo_u, Bo_y, xh0, law, pc, Lam, Lam3, act, gamma, W, tol, X, XH, U, Y):
    """Sampled-data loop at period ``ts``: sample, quantize, add noise, estimate, control, hold.

    Integration over each period: ``nsub`` ≥ 1 classical RK4 steps, or with ``nsub`` = 0 the
    adaptive Dormand–Prince 5(4) of :func:`dopri5_interval` with ``tol = (rtol, atol)``,
    landing exactly on every sample instant.

    At each instant k: y = Q(Cm x) + noise_std · gaussian(seed, k, ·); deviation estimate
    d = x̂ (observer) or x − x_ref; v = u_ff[k] − K d; ``law`` 0: u = v; ``law`` 1 (partial
    feedback linearization with model parameters ``pc``): u = pfl(x_ref + d, Lam d + Lam3 v);
    u ← clip(u, u_min, u_max); observer predictor update
    x̂⁺ = Ao x̂ + Bo_u (u − u_ref) + Bo_y (y − Cm x_ref); then ``nsub`` RK4 steps with
    u and the generalized disturbance W[k] held (zero-order hold). Rows k = 0..N of
    X, XH, U, Y are written. Returns −1, or the first sample whose state is not finite
    (rows from there on are left untouched).
    """
    n = NX  # compile-time constants of the module
    m = NU
    ny = Y.shape[1]
    na = act.size
    v = np.empty(m)
    vv = np.empty(na)
    xa = np.empty(n)
    N = U.shape[0] - 1
    h = ts / max(nsub, 1)
    x = x0.copy()
    xh = xh0.copy()
    xh_new = np.empty(n)
    d = np.empty(n)
    u = np.empty(m)
    y_dev = np.empty(ny)
    ks = np.empty((4, n))
    xt = np.empty(n)
    wm = np.empty(WM_SHAPE)
    wv = np.empty(NWV)
    Ks = np.empty((7, n))
    hstep = ts / 4.0
    y_eq = np.empty(ny)
    for i in range(ny):
        s = 0.0
        for j in range(n):
            s += Cm[i, j] * x_ref[j]
        y_eq[i] = s
    for k in range(N + 1):
        for i in range(n):
            if not np.isfinite(x[i]):
                return k
        for i in range(ny):
            y = 0.0
            for j in range(n):
                y += Cm[i, j] * x[j]
            if q_res[i] > 0.0:
                y = q_res[i] * math.floor(y / q_res[i] + 0.5)
            if noise_std[i] > 0.0:
                y += noise_std[i] * gaussian(seed, k, i)
            Y[k, i] = y
            y_dev[i] = y - y_eq[i]
        for i in range(n):
            d[i] = xh[i] if feedback_estimate else x[i] - x_ref[i]
            X[k, i] = x[i]
            XH[k, i] = x_ref[i] + xh[i]
        for j in range(m):
            s = u_ff[k, j]
            for i in range(n):
                s -= K[j, i] * d[i]
            v[j] = s
        if law == 1:
            for a in range(na):
                s = 0.0
                for i in range(n):
                    s += Lam[a, i] * d[i]
                for j in range(m):
                    s += Lam3[a, j] * v[j]
                vv[a] = s
            for i in range(n):
                xa[i] = x_ref[i] + d[i]
            pfl_input(xa, vv, pc, act, gamma, v)
        for j in range(m):
            u[j] = min(max(v[j], u_min[j]), u_max[j])
            U[k, j] = u[j]
        if k == N:
            break
        if run_observer:
            for i in range(n):
                s = 0.0
                for j in range(n):
                    s += Ao[i, j] * xh[j]
                for j in range(m):
                    s += Bo_u[i, j] * (u[j] - u_ref[j])
                for j in range(ny):
                    s += Bo_y[i, j] * y_dev[j]
                xh_new[i] = s
            xh, xh_new = xh_new, xh
        if nsub > 0:
            for _ in range(nsub):
                rk4_step(x, u, W[k], p, h, ks, xt, wm, wv)
        else:
            hstep = dopri5_interval(x, u, W[k], p, ts, hstep, tol[0], tol[1], Ks, xt, wm, wv)
    return -1


@njit(cache=True, parallel=True, error_model="numpy")
def closed_loop_batch(X0, P, K, PC, seeds, ts, nsub, u_ff, x_ref, u_ref, u_min, u_max,
                      Cm, q_res, noise_std, run_observer, feedback_estimate, Ao, Bo_u, Bo_y, xh0,
                      law, Lam, Lam3, act, gamma, W, tol, channel, band, settle_from, threshold, OUT):
    """Rollout r of a batch uses initial state X0[r], plant parameters P[r], gain K[r] and model
    parameters PC[r] (partial feedback linearization), noise seed seeds[r]; otherwise as
    :func:`closed_loop`. Each rollout writes OUT[r] = [failed sample (−1 if none), success,
    settling time, ITAE, peak |u|, final |deviation|] of state ``channel`` (deviation from
    x_ref): success means |deviation| ≤ threshold for t ≥ settle_from; settling is into ±band.
    Rollouts are independent, so the result does not depend on the number of threads.
    """
    R = X0.shape[0]
    N = u_ff.shape[0] - 1
    n = X0.shape[1]
    m = u_ff.shape[1]
    ny = Cm.shape[0]
    for r in prange(R):
        X = np.empty((N + 1, n))
        XH = np.empty((N + 1, n))
        U = np.empty((N + 1, m))
        Y = np.empty((N + 1, ny))
        fail = closed_loop(X0[r], P[r], ts, nsub, u_ff, K[r], x_ref, u_ref, u_min, u_max, Cm, q_res,
                           noise_std, seeds[r], run_observer, feedback_estimate, Ao, Bo_u, Bo_y, xh0,
                           law, PC[r], Lam, Lam3, act, gamma, W, tol, X, XH, U, Y)
        last = N if fail < 0 else fail - 1
        itae = 0.0
        peak = 0.0
        settle = 0.0
        ok = fail < 0
        prev = 0.0
        for k in range(last + 1):
            e = abs(X[k, channel] - x_ref[channel])
            t = k * ts
            f = t * e
            if k > 0:
                itae += 0.5 * (f + prev) * ts
            prev = f
            if e > band:
                settle = (k + 1) * ts
            if t >= settle_from and e > threshold:
                ok = False
            for j in range(m):
                if abs(U[k, j]) > peak:
                    peak = abs(U[k, j])
        if fail >= 0 or settle > last * ts:
            settle = np.inf
        OUT[r, 0] = fail
        OUT[r, 1] = 1.0 if ok else 0.0
        OUT[r, 2] = settle
        OUT[r, 3] = itae
        OUT[r, 4] = peak
        OUT[r, 5] = abs(X[last, channel] - x_ref[channel]) if last >= 0 else np.inf
