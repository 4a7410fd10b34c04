# Closed-loop kernel appended to every generated plant module (see pendulab.mechanics.codegen).
# It uses the plant's ``rhs(x, u, p, out)``. Nothing here calls back into Python.


@njit(cache=True)
def rk4_step(x, u, w, p, h, k1, k2, k3, k4, xt, wm, wv):
    """One classical Runge–Kutta step of length ``h`` with ``u`` and ``w`` held, in place on ``x``."""
    n = x.size
    rhs_ws(x, u, w, p, k1, wm, wv)
    for i in range(n):
        xt[i] = x[i] + 0.5 * h * k1[i]
    rhs_ws(xt, u, w, p, k2, wm, wv)
    for i in range(n):
        xt[i] = x[i] + 0.5 * h * k2[i]
    rhs_ws(xt, u, w, p, k3, wm, wv)
    for i in range(n):
        xt[i] = x[i] + h * k3[i]
    rhs_ws(xt, u, w, p, k4, wm, wv)
    for i in range(n):
        x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@njit(cache=True)
def closed_loop(x0, p, ts, nsub, u_ff, K, x_ref, u_ref, u_min, u_max,
                Cm, q_res, noise, run_observer, feedback_estimate,
                Ao, Bo_u, Bo_y, xh0, law, pc, Lam, Lam3, act, gamma, W, X, XH, U, Y):
    """Sampled-data loop at period ``ts``: sample, quantize, add noise, estimate, control, hold.

    At each instant k: y = Q(Cm x) + noise[k]; deviation estimate d = x̂ (observer) or
    x − x_ref; v = u_ff[k] − K d; ``law`` 0: u = v; ``law`` 1 (partial feedback
    linearization with model parameters ``pc``): u = pfl(x_ref + d, Lam d + Lam3 v);
    u ← clip(u, u_min, u_max); observer predictor update
    x̂⁺ = Ao x̂ + Bo_u (u − u_ref) + Bo_y (y − Cm x_ref); then ``nsub`` RK4 steps with
    u and the generalized disturbance W[k] held (zero-order hold). Rows k = 0..N of
    X, XH, U, Y are written.
    """
    n = x0.size
    m = U.shape[1]
    ny = Y.shape[1]
    na = act.size
    v = np.empty(m)
    vv = np.empty(na)
    xa = np.empty(n)
    N = U.shape[0] - 1
    h = ts / nsub
    x = x0.copy()
    xh = xh0.copy()
    xh_new = np.empty(n)
    d = np.empty(n)
    u = np.empty(m)
    y_dev = np.empty(ny)
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    xt = np.empty(n)
    wm = np.empty(WM_SHAPE)
    wv = np.empty(NWV)
    for k in range(N + 1):
        for i in range(ny):
            y = 0.0
            y_eq = 0.0
            for j in range(n):
                y += Cm[i, j] * x[j]
                y_eq += Cm[i, j] * x_ref[j]
            if q_res[i] > 0.0:
                y = q_res[i] * math.floor(y / q_res[i] + 0.5)
            y += noise[k, i]
            Y[k, i] = y
            y_dev[i] = y - y_eq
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
            xh[:] = xh_new
        for _ in range(nsub):
            rk4_step(x, u, W[k], p, h, k1, k2, k3, k4, xt, wm, wv)
