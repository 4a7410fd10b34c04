# Closed-loop kernels appended to every generated plant module (see pendulab.mechanics.codegen).
# They use the plant's ``rhs_ws`` and ``mass``, the friction template's ``component_force`` and,
# for partial feedback linearization, ``pfl_input``.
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


BIG = 1.7976931348623157e308  # the largest float: |v| <= BIG is false for inf and NaN alone
RK4_A = np.array([0.0, 0.5, 0.5, 1.0])  # classical Runge–Kutta: stage offsets and weights
RK4_B = np.array([1.0, 2.0, 2.0, 1.0]) / 6.0


@njit(cache=True, error_model="numpy")
def plant_rhs(x, u, w, p, out, wm, wv):
    """The generated right-hand side out of line, for the paths beside the hot loop (stuck
    joints, model-copy observers): compiled once there instead of inlined at each."""
    rhs_ws(x, u, w, p, out, wm, wv)


@njit(cache=True, error_model="numpy")
def friction_rhs(x, u, w, p, FR, out, wm, wv, fw):
    """Plant derivative with the joint friction table ``FR`` (pendulab.mechanics.friction).

    ``x = [plant state, friction states]``. Components add ``−F`` to their joint's force;
    joints inside a Karnopp stick band get the holding force instead: accelerations are
    affine in the joint forces, so one extra right-hand side per stuck joint gives the
    columns of M⁻¹ among them, and the forces that make ``q̈_j = −q̇_j / stick_time`` are
    solved for, each clipped to its breakaway level (a clipped joint breaks away).
    """
    nq = w.size
    wf = fw[:nq]
    hold = fw[nq : 2 * nq]
    tau = fw[2 * nq : 3 * nq]
    for j in range(nq):
        wf[j] = w[j]
        hold[j] = 0.0
    for c in range(FR.shape[0]):
        j = int(FR[c, 1])
        s = int(FR[c, 2])
        f, zd, hd = component_force(int(FR[c, 0]), FR[c, 3:], x[nq + j], x[NX + s] if s >= 0 else 0.0)
        wf[j] -= f
        if s >= 0:
            out[NX + s] = zd
        if hd > 0.0:
            hold[j] += hd
            tau[j] = FR[c, 8]
    ns = 0
    for j in range(nq):
        if hold[j] > 0.0:
            ns += 1
    S = np.empty(ns, np.int64)
    k = 0
    for j in range(nq):
        if hold[j] > 0.0:
            S[k] = j
            k += 1
    tmp = np.empty(out.size)
    cols = np.empty((ns, nq))  # cols[i]: accelerations per unit force on joint S[i]
    for i in range(-1, ns):  # i = −1: the derivative itself; one call site keeps the inlined code single
        if i >= 0:
            wf[S[i]] += 1.0
        plant_rhs(x, u, wf, p, out if i < 0 else tmp, wm, wv)
        if i >= 0:
            wf[S[i]] -= 1.0
            for r in range(nq):
                cols[i, r] = tmp[nq + r] - out[nq + r]
    if ns == 0:
        return
    f = np.zeros(ns)
    free = np.ones(ns, np.bool_)
    A = np.empty((ns, ns))
    b = np.empty((ns, 1))
    piv = np.empty(ns)
    idx = np.empty(ns, np.int64)
    for _ in range(ns):
        nf = 0
        for i in range(ns):
            if free[i]:
                idx[nf] = i
                nf += 1
        for a in range(nf):
            ja = S[idx[a]]
            rhs_a = -x[nq + ja] / tau[ja] - out[nq + ja]
            for i in range(ns):
                if not free[i]:
                    rhs_a -= cols[i, ja] * f[i]
            b[a, 0] = rhs_a
            for c in range(nf):
                A[a, c] = cols[idx[c], ja]
        lu_factor(A, piv, nf)
        lu_solve(A, piv, b, nf, 0, 1)
        worst = -1
        ratio = 1.0
        for a in range(nf):
            i = idx[a]
            f[i] = b[a, 0]
            r = abs(f[i]) / hold[S[i]]
            if r > ratio:
                ratio = r
                worst = i
        if worst < 0:
            break
        f[worst] = hold[S[worst]] if f[worst] > 0.0 else -hold[S[worst]]
        free[worst] = False
    for i in range(ns):
        for r in range(nq):
            out[nq + r] += cols[i, r] * f[i]


@njit(cache=True, inline="always", error_model="numpy")
def loop_rhs(x, u, w, p, FR, out, wm, wv, fw):
    """Plant derivative off the hot path (adaptive steps, friction, observers): out of line."""
    if FR.shape[0] == 0:
        plant_rhs(x, u, w, p, out, wm, wv)
    else:
        friction_rhs(x, u, w, p, FR, out, wm, wv, fw)


@njit(cache=True, inline="always", error_model="numpy")
def rk4_plant(x, u, w, p, h, ks, xt, wm, wv):
    """The hot path: one RK4 step of the bare plant (no friction table, no model-copy observer),
    sized by the compile-time ``NX`` and written out stage by stage, as a hand-written kernel would be."""
    n = NX
    k1, k2, k3, k4 = ks[0], ks[1], ks[2], ks[3]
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


@njit(cache=True, error_model="numpy")
def rk4_step(x, s, u, w, y, tau, p, FR, om, with_plant, with_obs, h, ks, xt, ko, st, wm, wv, fw, zw, oe, xm):
    """One classical Runge–Kutta step of length ``h``, in place, of the plant state ``x`` and/or
    the model-copy observer state ``s`` (one stage sequence for both, so an observer that reads
    the plant's state sees it at every stage), with ``u``, ``w`` held; the step starts ``tau``
    seconds after the measurement ``y`` was sampled.

    The general path (plant with friction states, observers); :func:`rk4_plant` is the bare one.
    """
    n = x.size
    no = s.size
    for stage in range(4):
        c = RK4_A[stage] * h
        if with_plant:
            for i in range(n):
                xt[i] = x[i] if stage == 0 else x[i] + c * ks[stage - 1, i]
            loop_rhs(xt, u, w, p, FR, ks[stage], wm, wv, fw)
        if with_obs:
            for i in range(no):
                st[i] = s[i] if stage == 0 else s[i] + c * ko[stage - 1, i]
            observer_rhs(st, y, tau + c, xt, u, om, ko[stage], wm, wv, zw, oe, xm)
    if with_plant:
        for i in range(n):
            x[i] += h * (RK4_B[0] * ks[0, i] + RK4_B[1] * ks[1, i] + RK4_B[2] * ks[2, i] + RK4_B[3] * ks[3, i])
    if with_obs:
        for i in range(no):
            s[i] += h * (RK4_B[0] * ko[0, i] + RK4_B[1] * ko[1, i] + RK4_B[2] * ko[2, i] + RK4_B[3] * ko[3, i])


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
def dopri5_interval(x, u, w, p, FR, T, h, rtol, atol, Ks, xt, wm, wv, fw):
    """Integrate over [0, T] with u, w held by adaptive Dormand–Prince 5(4), landing exactly on T.

    ``h`` is the step to try first; returns the step to try next (carried across samples).
    Error norm: RMS of e_i / (atol + rtol max(|x_i|, |x_new_i|)).
    """
    n = x.size
    t = 0.0
    first = 0  # stage 0 (the derivative at x) only on entry: FSAL reuses stage 6 afterwards
    while t < T:
        last = False
        if t + h >= T * (1.0 - 1e-12):
            hh = T - t
            last = True
        else:
            hh = h
        for st in range(first, 7):  # one call site: the right-hand side is inlined once
            for i in range(n):
                s = x[i]
                for j in range(st):
                    s += hh * DP_A[st, j] * Ks[j, i]
                xt[i] = s
            loop_rhs(xt, u, w, p, FR, Ks[st], wm, wv, fw)
        first = 1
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


MODEL_AT_ESTIMATE, MODEL_AT_MEASURED, MODEL_AT_PLANT = 0, 1, 2


@njit(cache=True, error_model="numpy")
def measurement_track(Y, k, ts, window, ye):
    """``ye = [y_k, ẏ_k]``: the sample and the slope the observer extends it with between samples,
    the secant over the last ``window`` periods, ``(y_k − y_{k−window}) / (window ts)`` (0: hold)."""
    ny = Y.shape[1]
    back = min(window, k)
    for i in range(ny):
        ye[i] = Y[k, i]
        ye[ny + i] = (Y[k, i] - Y[k - back, i]) / (back * ts) if back > 0 else 0.0


@njit(cache=True, error_model="numpy")
def output_error(s, y, Cm, oe):
    """``oe = [e, sign e]`` with ``e = y − Cm x̂``."""
    ny = oe.size // 2
    for i in range(ny):
        e = y[i]
        for j in range(Cm.shape[1]):
            e -= Cm[i, j] * s[j]
        oe[i] = e
        oe[ny + i] = 1.0 if e > 0.0 else (-1.0 if e < 0.0 else 0.0)


@njit(cache=True, error_model="numpy")
def observer_rhs(s, y, tau, x, u, om, out, wm, wv, zw, oe, xm):
    """Model-copy observer ``x̂̇ = f(x_m, u; po) + Lo e + So sign(e)``, ``e = y − Cm x̂``.

    ``om = (po, Cm, Lo, So, c3, model_at, continuous)``. The model is evaluated at
    ``x_m`` = x̂ (``model_at`` 0), at the measured positions with the estimated rates (1,
    B eq. 91) or at the plant's own state ``x`` (2, B eq. 44 as printed: a simulation-only
    oracle). ``continuous``: the error is ``Cm x − Cm x̂`` at every stage (an analog
    observer); otherwise the measurement between samples is ``y = [y_k, ẏ_k]`` extrapolated
    ``τ`` seconds past its instant, ``y_k + τ ẏ_k`` (a digital observer: a held staircase
    would bias the estimate by the motion over each period, like extra viscous friction). ``s = [x̂, a]`` with ``ȧ = c3 sign(e)``, whose increments over a period give
    the period average of the injection. ``So = 0`` gives a nonlinear Luenberger observer;
    the sliding-mode observer of B eq. 44 has ``Lo = [C1; C2]``, ``So = [0; C3]``.
    """
    po, Cm, Lo, So, c3, model_at, continuous = om
    n = NX
    ny = oe.size // 2
    for i in range(ny):
        yi = y[i] + tau * y[ny + i]
        if continuous:
            yi = 0.0
            for j in range(n):
                yi += Cm[i, j] * x[j]
        xm[i] = yi
    output_error(s, xm, Cm, oe)
    if model_at == MODEL_AT_MEASURED:
        for j in range(ny, n):
            xm[j] = s[j]
    at = s if model_at == MODEL_AT_ESTIMATE else (xm if model_at == MODEL_AT_MEASURED else x)
    plant_rhs(at, u, zw, po, out, wm, wv)
    if model_at == MODEL_AT_PLANT:
        for j in range(ny):
            out[j] = s[n // 2 + j]
    for r in range(n):
        a = 0.0
        for i in range(ny):
            a += Lo[r, i] * oe[i] + So[r, i] * oe[ny + i]
        out[r] += a
    for i in range(ny):
        out[n + i] = c3[i] * oe[ny + i]


@njit(cache=True, error_model="numpy")
def injection_force(s, a0, ts, po, Mb, g):
    """Period mean of the injection mapped to joint forces, ``g = −M̂(η̂) · mean(c3 sign e)``
    (B eq. 50 before its low-pass: filtering forces rather than accelerations keeps the
    estimate right while M̂ changes along the motion)."""
    ny = g.size
    mass(s, po, Mb)
    for i in range(ny):
        acc = 0.0
        for j in range(ny):
            acc -= Mb[i, j] * (s[NX + j] - a0[j]) / ts
        g[i] = acc


@njit(cache=True, error_model="numpy")
def filter_step(xf, g, Af, Bf, tmp, out):
    """One sample of the per-channel Butterworth low-pass (ZOH form); ``out`` its output before the step."""
    ny = g.size
    for i in range(ny):
        out[i] = xf[2 * i]
    for r in range(xf.size):
        acc = 0.0
        for c in range(xf.size):
            acc += Af[r, c] * xf[c]
        for c in range(ny):
            acc += Bf[r, c] * g[c]
        tmp[r] = acc
    for r in range(xf.size):
        xf[r] = tmp[r]


@njit(cache=True, error_model="numpy")
def observe(Y, U, ts, om, nsub, window, s0, Af, Bf, XH, GH, VR):
    """Run the model-copy observer offline over recorded outputs ``Y`` and inputs ``U`` (rows at
    ``k·ts``), ``nsub`` RK4 steps per period with the sample held: estimates ``XH``, causal
    uncertainty estimate ``GH`` (filter ``Af, Bf``) and the injection force ``VR`` of each
    period (for zero-phase filtering; last row 0). The same code as inside the loop."""
    N = Y.shape[0] - 1
    ny = Y.shape[1]
    s = s0.copy()
    ko = np.empty((4, s.size))
    st = np.empty(s.size)
    x = np.zeros(NX)
    wm = np.empty(WM_SHAPE)
    wv = np.empty(NWV)
    zw = np.zeros(ny)
    oe = np.empty(2 * ny)
    xm = np.empty(NX)
    Mb = np.empty((ny, ny))
    FR = np.zeros((0, 9))
    ks = np.empty((4, NX))
    fw = np.empty(3 * ny)
    xf = np.zeros(Af.shape[0])
    tmp = np.empty(Af.shape[0])
    a0 = np.empty(ny)
    ye = np.empty(2 * ny)
    h = ts / nsub
    for k in range(N + 1):
        for i in range(NX):
            XH[k, i] = s[i]
        if k == N:
            for i in range(ny):
                GH[k, i] = xf[2 * i]
                VR[k, i] = 0.0
            break
        for i in range(ny):
            a0[i] = s[NX + i]
        measurement_track(Y, k, ts, window, ye)
        for sub in range(nsub):
            rk4_step(x, s, U[k], zw, ye, sub * h, om[0], FR, om, False, True, h, ks, x, ko, st, wm, wv, fw, zw, oe,
                     xm)
        injection_force(s, a0, ts, om[0], Mb, VR[k])
        filter_step(xf, VR[k], Af, Bf, tmp, GH[k])


@njit(cache=True, error_model="numpy")
def energy_pumping(x, pc, su, act, pend, Mb, v):
    """Actuated command ``v`` of energy swing-up (Åström & Furuta 2000) at state ``x``.

    ``su = [kE, E0, v_max, kp, kd, pfl, Ja]``: ``E`` is the energy of the unactuated bodies,
    the model's energy less the actuated link's own kinetic energy ``½ Ja q̇_act²``; with
    ``b = M[pend, act]`` their inertial coupling, ``dE/dt = −b q̇_pend q̈_act`` up to Coriolis
    terms, so ``v = sat_{v_max}(kE (E − E0) sign(b q̇_pend) − kp q_act − kd q̇_act)`` drives E
    to E0 while the arm terms keep ``q_act`` bounded; ``sign(0) = +1`` starts it from rest.
    """
    nq = NX // 2
    E = energy(x, pc)
    mass(x, pc, Mb)
    for a in range(act.size):
        j = act[a]
        E -= 0.5 * su[6] * x[nq + j] ** 2
    for a in range(act.size):
        j = act[a]
        c = Mb[pend, j] * x[nq + pend]
        cmd = su[0] * (E - su[1]) * (1.0 if c >= 0.0 else -1.0) - su[3] * x[j] - su[4] * x[nq + j]
        v[a] = min(max(cmd, -su[2]), su[2])


@njit(cache=True, error_model="numpy")
def supervise(d, P, rho_in, rho_out, wrap, cyclic, anchor, mode):
    """The supervisor's step (see :func:`closed_loop`): wrap ``d`` in place, re-anchor the
    cyclic states, switch on ``dᵀ P d`` with hysteresis; returns the new mode."""
    n = d.size
    for i in range(n):
        if wrap[i] > 0.0:
            d[i] -= wrap[i] * math.floor(d[i] / wrap[i] + 0.5)
        if cyclic[i] > 0.0:
            d[i] -= anchor[i]
    V = 0.0
    for i in range(n):
        for j in range(n):
            V += d[i] * P[i, j] * d[j] * (0.0 if mode == 0 and (cyclic[i] > 0.0 or cyclic[j] > 0.0) else 1.0)
    if mode == 1 and V > rho_out:
        for i in range(n):
            anchor[i] = 0.0
        return 0
    if mode == 0 and V < rho_in:
        for i in range(n):  # balance about the cyclic coordinates where they are now
            if cyclic[i] > 0.0:
                anchor[i] = d[i]
                d[i] = 0.0
        return 1
    return mode


@njit(cache=True, inline="always", error_model="numpy")
def measure(x, Cm, q_res, noise_std, seed, k, Y, row):
    """Sample k of the sensors: ``Y[row] = Q(Cm x) + noise_std · gaussian(seed, k, ·)``, with Q
    the rounding to the resolution ``q_res`` (0: none). The row is indexed, not sliced: a view
    per sample would cost reference counting in the hot loop."""
    for i in range(Cm.shape[0]):
        yi = 0.0
        for j in range(Cm.shape[1]):
            yi += Cm[i, j] * x[j]
        if q_res[i] > 0.0:
            yi = q_res[i] * math.floor(yi / q_res[i] + 0.5)
        if noise_std[i] > 0.0:
            yi += noise_std[i] * gaussian(seed, k, i)
        Y[row, i] = yi


SCORE_START = (0.0, 0.0, 0.0, 0.0, 1.0, 0.0, np.inf)  # the running score before sample 0 (score_sample)


@njit(cache=True, inline="always", error_model="numpy")
def finite_state(x):
    """Whether the first ``NX`` entries of ``x`` are finite: one test through their sum in the
    common case (a sum is finite unless an entry is not, or it overflowed)."""
    total = 0.0
    for i in range(NX):
        total += x[i]
    if abs(total) <= BIG:
        return True
    for i in range(NX):
        if not abs(x[i]) <= BIG:
            return False
    return True


@njit(cache=True, inline="always", error_model="numpy")
def linear_output(Cm, x, y):
    """``y = Cm x``."""
    for i in range(y.size):
        s = 0.0
        for j in range(NX):
            s += Cm[i, j] * x[j]
        y[i] = s


@njit(cache=True, inline="always", error_model="numpy")
def linear_feedback(u_ff, k, K, d, v):
    """``v = u_ff[k] − K d``."""
    for j in range(NU):
        s = u_ff[k, j]
        for i in range(NX):
            s -= K[j, i] * d[i]
        v[j] = s


@njit(cache=True, inline="always", error_model="numpy")
def saturate(v, u_min, u_max, u):
    """``u = clip(v, u_min, u_max)``."""
    for j in range(NU):
        u[j] = min(max(v[j], u_min[j]), u_max[j])


@njit(cache=True, inline="always", error_model="numpy")
def luenberger_update(Ao, Bo_u, Bo_y, xh, u, u_ref, y_dev, xh_new):
    """The linear observer's step on deviations, ``x̂ ← Ao x̂ + Bo_u (u − u_ref) + Bo_y y_dev``."""
    for i in range(NX):
        s = 0.0
        for j in range(NX):
            s += Ao[i, j] * xh[j]
        for j in range(NU):
            s += Bo_u[i, j] * (u[j] - u_ref[j])
        for j in range(y_dev.size):
            s += Bo_y[i, j] * y_dev[j]
        xh_new[i] = s
    for i in range(NX):  # copied, not swapped: rebinding arrays in the loop costs reference counting
        xh[i] = xh_new[i]


@njit(cache=True, error_model="numpy")
def closed_loop(x0, p, K, pc, seed, ts, nsub, tol, plant_in, sensor, observer, control, X, XH, U, Y, GH, VR, MODE,
                metric, score):
    """Sampled-data loop at period ``ts``: sample, quantize, add noise, estimate, control, hold.

    ``plant_in = (W, FR)``: generalized disturbance per sample and the joint friction table;
    ``sensor = (Cm, q_res, noise_std)``; ``observer = (kind, feedback_estimate, Ao, Bo_u,
    Bo_y, xh0, om, Af, Bf, window, compensate)`` with ``om`` as in :func:`observer_rhs`,
    ``Af, Bf`` the sampled uncertainty low-pass and ``window`` the secant of the observer's
    intersample measurement (:func:`measurement_track`); ``control = (u_ff,
    x_ref, u_ref, u_min, u_max, law, Lam, Lam3, act, gamma, sup)`` with the supervisor
    ``sup = (supervised, P, rho_in, rho_out, wrap, su, su_act, su_pend)``.

    Integration over each period: ``nsub`` ≥ 1 classical RK4 steps, or with ``nsub`` = 0 the
    adaptive Dormand–Prince 5(4) of :func:`dopri5_interval` with ``tol = (rtol, atol)``,
    landing exactly on every sample instant.

    At each instant k: y = Q(Cm x) + noise_std · gaussian(seed, k, ·); estimate d of the
    deviation from x_ref: observer ``kind`` 1 (linear, predictor form on deviations)
    ``x̂⁺ = Ao x̂ + Bo_u (u − u_ref) + Bo_y (y − Cm x_ref)``; ``kind`` 2 the model copy of
    :func:`observer_rhs` (absolute x̂), integrated in the plant's RK4 stages with y held, and
    γ̂ = LPF[−M̂ c3 sign e] sampled (:func:`injection_force`, :func:`filter_step`);
    otherwise d = x − x_ref. v = u_ff[k] − K d; ``law`` 0: u = v; ``law`` 1 (partial
    feedback linearization with model parameters ``pc``): u = pfl(x_ref + d, Lam d + Lam3 v)
    compensating ``gamma``, or the observer's γ̂ when ``compensate``; u ← clip(u, u_min,
    u_max), held with W[k] over the period. Supervised: deviations are wrapped by ``wrap``
    (period per state, 0: none); the mode (MODE: 0 swing-up by :func:`energy_pumping`, as
    the input itself or through the collocated PFL; 1 the balancing law) switches to 1 when
    ``dᵀ P d < rho_in`` with the ``cyclic`` states (which the dynamics do not depend on, such
    as the Furuta arm angle) left out, and then balances about their current values; back to
    0 when ``dᵀ P d > rho_out`` (hysteresis).

    Records: rows k = 0..N of X, XH, U, Y, GH (γ̂), VR (the observer's injection force over the
    period) and MODE are written. Given one row, X, XH, U, GH, VR and MODE keep only the latest
    sample (batch rollouts, which need the score alone); Y always has N + 1 rows. A non-empty
    ``score`` is filled on the fly as :func:`score_sample` describes, for ``metric``. Returns −1,
    or the first sample whose state is not finite (rows from there on are left untouched).
    """
    W, FR = plant_in
    Cm, q_res, noise_std = sensor
    kind, feedback_estimate, Ao, Bo_u, Bo_y, xh0, om, Af, Bf, window, compensate = observer
    u_ff, x_ref, u_ref, u_min, u_max, law, Lam, Lam3, act, gamma, sup = control
    supervised, P, rho_in, rho_out, wrap, cyclic, su, su_act, su_pend = sup
    n = NX  # compile-time constants of the module
    m = NU
    ny = Y.shape[1]
    na = act.size
    nzf = 0
    for c in range(FR.shape[0]):
        if FR[c, 2] >= 0.0:
            nzf += 1
    v = np.empty(m)
    vv = np.empty(na)
    xa = np.empty(n)
    N = u_ff.shape[0] - 1
    h = ts / max(nsub, 1)
    x = np.zeros(n + nzf)
    x[:n] = x0
    xh = xh0.copy()
    xh_new = np.empty(xh.size)
    d = np.empty(n)
    u = np.empty(m)
    y_dev = np.empty(ny)
    ks = np.empty((4, n + nzf))
    xt = np.empty(n + nzf)
    ko = np.empty((4, xh.size))
    so = np.empty(xh.size)
    wm = np.empty(WM_SHAPE)
    wv = np.empty(NWV)
    fw = np.empty(3 * W.shape[1])
    Ks = np.empty((7, n + nzf))
    nq = W.shape[1]
    wk = np.empty(nq)
    zw = np.zeros(nq)
    oe = np.empty(2 * ny)
    xm = np.empty(n)
    Mb = np.empty((ny, ny))
    xf = np.zeros(Af.shape[0])
    ftmp = np.empty(Af.shape[0])
    fout = np.empty(ny)
    a0 = np.empty(ny)
    ye = np.zeros(2 * ny)  # measurement and its last-interval slope, as the observer extrapolates it
    gh = gamma.copy()
    Ms = np.empty((n // 2, n // 2))
    va = np.empty(su_act.size)
    mode = 0
    anchor = np.zeros(n)
    model_copy = kind == 2
    bare = FR.shape[0] == 0 and not model_copy
    GH[:, :] = 0.0  # rows the loop does not reach stay zero, as for loops without these signals
    VR[:, :] = 0.0
    MODE[:] = 0.0 if supervised else 1.0
    rows = X.shape[0]
    scoring = score.size > 0
    sc = SCORE_START
    hstep = ts / 4.0
    y_eq = np.empty(ny)
    linear_output(Cm, x_ref, y_eq)
    fail = -1
    for k in range(N + 1):
        if not finite_state(x):
            fail = k
            break
        r = min(k, rows - 1)
        for i in range(n):
            X[r, i] = x[i]
        if kind > 0:  # without an observer nothing in the loop reads y: it is sampled after the run
            measure(x, Cm, q_res, noise_std, seed, k, Y, k)
            for i in range(ny):
                y_dev[i] = Y[k, i] - y_eq[i]
        if model_copy:
            for i in range(ny):
                GH[r, i] = xf[2 * i]
                if compensate:
                    gh[i] = xf[2 * i]
        for i in range(n):
            e = xh[i] - x_ref[i] if model_copy else xh[i]
            d[i] = e if feedback_estimate else x[i] - x_ref[i]
            XH[r, i] = x_ref[i] + e
        swing = False
        if supervised:
            mode = supervise(d, P, rho_in, rho_out, wrap, cyclic, anchor, mode)
            MODE[r] = mode
            swing = mode == 0
        linear_feedback(u_ff, k, K, d, v)
        if swing:
            for i in range(n):
                xa[i] = (xh[i] if model_copy else x_ref[i] + xh[i]) if feedback_estimate else x[i]
            energy_pumping(xa, pc, su, su_act, su_pend, Ms, va)
            if su[5] > 0.0:  # the law commands the actuated accelerations: realize them by collocated PFL
                pfl_input(xa, va, pc, su_act, gh, v)
            else:  # the law is the input itself (e.g. volts), about the operating-point input
                for j in range(m):
                    v[j] = u_ref[j] + va[j]
        elif law == 1:
            for a in range(na):
                s = 0.0
                for i in range(n):
                    s += Lam[a, i] * d[i]
                for j in range(m):
                    s += Lam3[a, j] * v[j]
                vv[a] = s
            for i in range(n):
                xa[i] = x_ref[i] + d[i]
            pfl_input(xa, vv, pc, act, gh, v)
        saturate(v, u_min, u_max, u)
        for j in range(m):
            U[r, j] = u[j]
        if scoring:
            sc = score_sample(sc, k, ts, x, x_ref, u, wrap, metric)
        if model_copy:
            for i in range(ny):
                a0[i] = xh[n + i]
        if k == N:
            break
        if kind == 1:
            luenberger_update(Ao, Bo_u, Bo_y, xh, u, u_ref, y_dev, xh_new)
        if model_copy:
            measurement_track(Y, k, ts, window, ye)
        for i in range(nq):  # the period's disturbance, copied rather than viewed (no reference counting)
            wk[i] = W[k, i]
        if nsub > 0 and bare:
            for _ in range(nsub):
                rk4_plant(x, u, wk, p, h, ks, xt, wm, wv)
        elif nsub > 0:
            for sub in range(nsub):
                rk4_step(x, xh, u, wk, ye, sub * h, p, FR, om, True, model_copy, h, ks, xt, ko, so, wm, wv, fw, zw,
                         oe, xm)
        else:
            hstep = dopri5_interval(x, u, wk, p, FR, ts, hstep, tol[0], tol[1], Ks, xt, wm, wv, fw)
        if model_copy:
            injection_force(xh, a0, ts, om[0], Mb, VR[r])
            filter_step(xf, VR[r], Af, Bf, ftmp, fout)
    if kind == 0 and rows > N:
        for k in range(N + 1 if fail < 0 else fail):
            for i in range(n):
                xm[i] = X[k, i]
            measure(xm, Cm, q_res, noise_std, seed, k, Y, k)
    if scoring:
        score_final(sc, fail, N, ts, metric, score)
    return fail


@njit(cache=True, parallel=True, error_model="numpy")
def closed_loop_batch(X0, P, K, PC, seeds, ts, nsub, tol, plant_in, sensor, observer, control,
                      channel, band, settle_from, threshold, bound_channel, bound, OUT):
    """Rollout r of a batch uses initial state X0[r], plant parameters P[r], gain K[r] and model
    parameters PC[r] (partial feedback linearization), noise seed seeds[r]; otherwise as
    :func:`closed_loop`. Each rollout is scored on the fly into OUT[r] (:func:`score_final`) for
    state ``channel``: success means |deviation| ≤ threshold for t ≥ settle_from and
    |x[bound_channel]| ≤ bound throughout; settling is into ±band. Rollouts are independent, so
    the result does not depend on the number of threads or on the chunking.
    """
    # a parallel loop captures arrays, not tuples of them: unpack here, repack per rollout
    W, FR = plant_in
    Cm, q_res, noise_std = sensor
    kind, feedback_estimate, Ao, Bo_u, Bo_y, xh0, om, Af, Bf, window, compensate = observer
    po, oCm, Lo, So, c3, model_at, continuous = om
    u_ff, x_ref, u_ref, u_min, u_max, law, Lam, Lam3, act, gamma, sup = control
    supervised, Pv, rho_in, rho_out, wrap, cyclic, su, su_act, su_pend = sup
    R = X0.shape[0]
    N = u_ff.shape[0] - 1
    n = X0.shape[1]
    m = u_ff.shape[1]
    ny = Cm.shape[0]
    chunk = 16  # rollouts per task: the scratch records are allocated once per task, not per rollout
    for c in prange((R + chunk - 1) // chunk):
        X = np.empty((1, n))  # the score is formed on the fly: records keep only the latest sample
        XH = np.empty((1, n))
        U = np.empty((1, m))
        Y = np.empty((N + 1, ny))  # a model-copy observer reads back its measurement window
        GH = np.empty((1, ny))
        VR = np.empty((1, ny))
        MODE = np.empty(1)
        for r in range(c * chunk, min(R, (c + 1) * chunk)):
            closed_loop(X0[r], P[r], K[r], PC[r], seeds[r], ts, nsub, tol, (W, FR), (Cm, q_res, noise_std),
                        (kind, feedback_estimate, Ao, Bo_u, Bo_y, xh0, (po, oCm, Lo, So, c3, model_at, continuous),
                         Af, Bf, window, compensate),
                        (u_ff, x_ref, u_ref, u_min, u_max, law, Lam, Lam3, act, gamma,
                         (supervised, Pv, rho_in, rho_out, wrap, cyclic, su, su_act, su_pend)),
                        X, XH, U, Y, GH, VR, MODE, (channel, band, settle_from, threshold, bound_channel, bound),
                        OUT[r])


@njit(cache=True, inline="always", error_model="numpy")
def score_sample(sc, k, ts, x, x_ref, u, wrap, metric):
    """The running score ``sc = (ITAE, t·|e| of the previous sample, peak |u|, settling time, ok,
    peak |x[bound_channel]|, |e|)`` after sample k, for ``metric = (channel, band, settle_from,
    threshold, bound_channel, bound)``: e is the deviation of state ``channel`` from x_ref, taken
    modulo its ``wrap`` period when it has one; ok (1 at the start) drops to 0 once |e| >
    threshold at t ≥ settle_from; the settling time is the end of the last period with |e| > band.
    A tuple, not an array: it stays in registers through the loop."""
    itae, prev, peak, settle, ok, pb, e = sc
    channel, band, settle_from, threshold, bound_channel, bound = metric
    e = x[channel] - x_ref[channel]
    if wrap[channel] > 0.0:
        e -= wrap[channel] * math.floor(e / wrap[channel] + 0.5)
    e = abs(e)
    t = k * ts
    f = t * e
    if k > 0:
        itae += 0.5 * (f + prev) * ts
    if abs(x[bound_channel]) > pb:
        pb = abs(x[bound_channel])
    if e > band:
        settle = (k + 1) * ts
    if t >= settle_from and e > threshold:
        ok = 0.0
    for j in range(u.size):
        if abs(u[j]) > peak:
            peak = abs(u[j])
    return itae, f, peak, settle, ok, pb, e


@njit(cache=True, error_model="numpy")
def score_final(sc, fail, N, ts, metric, out):
    """``out`` = [failed sample (−1 if none), success, settling time (inf if never settled or
    failed), ITAE, peak |u|, final |e|, peak |x[bound_channel]|] from the running score
    (:func:`score_sample`); success also needs no failure and the bound kept throughout."""
    itae, prev, peak, settle, ok, pb, e = sc
    last = N if fail < 0 else fail - 1
    out[0] = fail
    out[1] = 1.0 if fail < 0 and ok > 0.5 and pb <= metric[5] else 0.0
    out[2] = np.inf if fail >= 0 or settle > last * ts else settle
    out[3] = itae
    out[4] = peak
    out[5] = e if last >= 0 else np.inf
    out[6] = pb


LANES = 16  # rollouts that closed_loop_lanes advances in lock-step (a multiple of the SIMD WIDTH)


@njit(cache=True, inline="always", error_model="numpy")
def lanes_stage(X, Kp, c, first, Xt, P, U, w, A, T, Ko, wm, wv):
    """One RK4 stage of ``LANES`` rollouts side by side (:func:`rk4_plant`'s arithmetic):
    ``Ko = f(X + c Kp)``, the angles of every lane, their sines ``WIDTH`` lanes per SIMD call,
    then every lane's right-hand side from that table."""
    L = LANES
    for j in range(NX * L):
        Xt[j] = X[j] if first else X[j] + c * Kp[j]
    for l in range(L):
        trig_args(Xt, P, A, l, l, L)
    for a in range(NANGLE):
        sincos_lanes(A, a * L, T, 2 * a * L, (2 * a + 1) * L, L)
    for l in range(L):
        rhs_table(Xt, T, l, l, L, U, w, P, Ko, wm, wv)


@njit(cache=True, inline="always", error_model="numpy")
def score_of(SC, l):
    """Lane ``l``'s running score (:func:`score_sample`) from its row of ``SC``."""
    return SC[l, 0], SC[l, 1], SC[l, 2], SC[l, 3], SC[l, 4], SC[l, 5], SC[l, 6]


@njit(cache=True, inline="always", error_model="numpy")
def store_score(SC, l, sc):
    """Write lane ``l``'s running score into its row of ``SC``."""
    SC[l, 0], SC[l, 1], SC[l, 2], SC[l, 3], SC[l, 4], SC[l, 5], SC[l, 6] = sc


@njit(cache=True, error_model="numpy")
def closed_loop_lanes(rows, X0, P, K, seeds, ts, nsub, W, sensor, observer, control, metric, OUT):
    """Rollouts ``rows`` (``LANES`` of them, repeats allowed) of a bare loop in lock-step, each
    scored into ``OUT[rows[l]]`` as :func:`closed_loop` scores it, to the last bit;
    ``observer = (kind, feedback_estimate, Ao, Bo_u, Bo_y, xh0)``, ``control = (u_ff, x_ref,
    u_ref, u_min, u_max, wrap)``, the rest as in :func:`closed_loop_batch`.

    Bare: RK4 substeps, no joint friction table, no supervisor, linear feedback, at most the
    linear observer (``kind`` 1). Per sample, each lane does what :func:`closed_loop` does;
    the plant is integrated by :func:`lanes_stage`, on states, inputs and parameters stored
    lane by lane (element i of lane l at ``l + i LANES``). A lane whose state stops being
    finite is frozen at zero state and input, so its neighbours never compute with NaN.
    """
    Cm, q_res, noise_std = sensor
    kind, feedback_estimate, Ao, Bo_u, Bo_y, xh0 = observer
    u_ff, x_ref, u_ref, u_min, u_max, wrap = control
    L = LANES
    n = NX
    m = NU
    ny = Cm.shape[0]
    nq = W.shape[1]
    N = u_ff.shape[0] - 1
    h = ts / nsub
    X = np.empty(n * L)
    PL = np.empty(P.shape[1] * L)
    XH = np.empty((L, n))
    UL = np.zeros(m * L)
    SC = np.empty((L, 7))
    fail = np.full(L, -1, np.int64)
    for l in range(L):
        for i in range(n):
            X[l + i * L] = X0[rows[l], i]
            XH[l, i] = xh0[i]
        for i in range(P.shape[1]):
            PL[l + i * L] = P[rows[l], i]
        store_score(SC, l, SCORE_START)
    x = np.empty(n)
    xh = np.empty(n)
    xh_new = np.empty(n)
    d = np.empty(n)
    v = np.empty(m)
    u = np.empty(m)
    Y = np.empty((1, ny))
    y_dev = np.empty(ny)
    y_eq = np.empty(ny)
    linear_output(Cm, x_ref, y_eq)
    wk = np.empty(nq)
    K1 = np.empty(n * L)
    K2 = np.empty(n * L)
    K3 = np.empty(n * L)
    K4 = np.empty(n * L)
    Xt = np.empty(n * L)
    A = np.empty(NANGLE * L)  # angle k of lane l at A[l + k L]
    T = np.empty(2 * NANGLE * L)  # their sines and cosines, as rhs_table reads them
    wm = np.empty(WM_SHAPE)
    wv = np.empty(NWV)
    for k in range(N + 1):
        for l in range(L):
            if fail[l] >= 0:
                continue
            for i in range(n):
                x[i] = X[l + i * L]
            if not finite_state(x):
                fail[l] = k
                for i in range(n):
                    X[l + i * L] = 0.0
                for j in range(m):
                    UL[l + j * L] = 0.0
                continue
            for i in range(n):
                xh[i] = XH[l, i]
            if kind > 0:
                measure(x, Cm, q_res, noise_std, seeds[rows[l]], k, Y, 0)
                for i in range(ny):
                    y_dev[i] = Y[0, i] - y_eq[i]
            for i in range(n):
                d[i] = xh[i] if feedback_estimate else x[i] - x_ref[i]
            linear_feedback(u_ff, k, K[rows[l]], d, v)
            saturate(v, u_min, u_max, u)
            store_score(SC, l, score_sample(score_of(SC, l), k, ts, x, x_ref, u, wrap, metric))
            for j in range(m):
                UL[l + j * L] = u[j]
            if kind == 1 and k < N:
                luenberger_update(Ao, Bo_u, Bo_y, xh, u, u_ref, y_dev, xh_new)
                for i in range(n):
                    XH[l, i] = xh[i]
        if k == N:
            break
        for i in range(nq):
            wk[i] = W[k, i]
        for _ in range(nsub):
            lanes_stage(X, K1, 0.0, True, Xt, PL, UL, wk, A, T, K1, wm, wv)
            lanes_stage(X, K1, 0.5 * h, False, Xt, PL, UL, wk, A, T, K2, wm, wv)
            lanes_stage(X, K2, 0.5 * h, False, Xt, PL, UL, wk, A, T, K3, wm, wv)
            lanes_stage(X, K3, h, False, Xt, PL, UL, wk, A, T, K4, wm, wv)
            for j in range(n * L):
                X[j] += h / 6.0 * (K1[j] + 2.0 * K2[j] + 2.0 * K3[j] + K4[j])
    for l in range(L):
        score_final(score_of(SC, l), fail[l], N, ts, metric, OUT[rows[l]])


@njit(cache=True, parallel=True, error_model="numpy")
def closed_loop_lanes_batch(X0, P, K, PC, seeds, ts, nsub, tol, plant_in, sensor, observer, control,
                            channel, band, settle_from, threshold, bound_channel, bound, OUT):
    """:func:`closed_loop_batch` for bare loops (see :func:`closed_loop_lanes`), with the same
    arguments and, rollout for rollout, the same results; ``LANES`` rollouts per task, the
    last task padded by repeating the last rollout."""
    W = plant_in[0]
    Cm, q_res, noise_std = sensor
    kind, feedback_estimate, Ao, Bo_u, Bo_y, xh0 = observer[0], observer[1], observer[2], observer[3], observer[4], \
        observer[5]
    u_ff, x_ref, u_ref, u_min, u_max = control[0], control[1], control[2], control[3], control[4]
    wrap = control[10][4]
    R = X0.shape[0]
    for c in prange((R + LANES - 1) // LANES):
        rows = np.empty(LANES, np.int64)
        for l in range(LANES):
            rows[l] = min(c * LANES + l, R - 1)
        closed_loop_lanes(rows, X0, P, K, seeds, ts, nsub, W, (Cm, q_res, noise_std),
                          (kind, feedback_estimate, Ao, Bo_u, Bo_y, xh0), (u_ff, x_ref, u_ref, u_min, u_max, wrap),
                          (channel, band, settle_from, threshold, bound_channel, bound), OUT)
