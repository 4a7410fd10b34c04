"""Kernel source: the :func:`kernel` marker, and the kernels every generated loop shares (noise
draws, finiteness, the plant's right-hand side with joint friction, the lock-step lane stage,
the running score of batch rollouts).

Like the blocks' hooks these are :func:`kernel` source that
:mod:`pendulab.sim.assemble` copies into each generated loop module, where ``NX``, ``NU``,
``NQ`` and the plant module's functions (``rhs_ws``, ``plant_rhs``, ``component_force``, ``trig_args``, ...)
are defined. Nothing here calls back into Python: a rollout that leaves the admissible set
stops and reports the sample, so batches never raise inside their parallel loop.
"""

from __future__ import annotations

import inspect
import math
import textwrap
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # names of the generated module the kernels run in (pendulab.mechanics.generated)
    from pendulab.mechanics.generated import (
        NANGLE,
        NX,
        component_force,
        lu_factor,
        lu_solve,
        plant_rhs,
        rhs_table,
        trig_args,
    )
    from pendulab.mechanics.vecmath import sincos_lanes


def kernel(fn=None, *, inline: bool = True, allocates: bool = False):
    """Mark a function as compiled kernel source: the generator copies it into the loop module
    under ``@njit`` (``inline="always"`` unless ``inline=False``, for larger helpers that
    should be compiled once however many call sites they have). A helper that allocates its
    own scratch says ``allocates=True`` (out of line, with reference counting: the sample loop
    that calls it borrows, :mod:`pendulab.mechanics.jitflags`)."""

    def mark(f):
        f.pendulab_kernel = {"inline": inline and not allocates, "allocates": allocates}
        return f

    return mark(fn) if fn is not None else mark


def kernel_source(f, cache: bool = True, out_of_line: bool = False) -> str:
    """The ``@njit`` source of a :func:`kernel` function; ``out_of_line``: compiled on its own (cached,
    without reference counting unless it allocates), for the kernel library every loop of a plant calls
    (:func:`pendulab.sim.assemble.library`), where the optimizer inlines it again."""
    lines = textwrap.dedent(inspect.getsource(f)).splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.startswith("def "))
    if out_of_line:
        flags = "**COUNTED" if f.pendulab_kernel["allocates"] else "**BORROWED"
        return "\n".join([f'@njit(cache=True, error_model="numpy", {flags})', *lines[start:]]) + "\n"
    inline = ', inline="always"' if f.pendulab_kernel["inline"] else ""
    counted = ", **COUNTED" if f.pendulab_kernel["allocates"] else ""
    return "\n".join([f'@njit(cache={cache}{inline}, error_model="numpy"{counted})', *lines[start:]]) + "\n"


def hook_arguments(f) -> list[str]:
    """The signal names a hook takes, in order."""
    return list(inspect.signature(f).parameters)


BIG = 1.7976931348623157e308  # the largest float: |v| <= BIG is false for inf and NaN alone
SCORE_START = (0.0, 0.0, 0.0, 0.0, 1.0, 0.0, np.inf)  # the running score before sample 0 (score_sample)
LANES = 16  # rollouts a lock-step batch advances together (a multiple of the SIMD width)


@kernel(inline=False)
def _mix64(z):
    """SplitMix64 finalizer (uint64 → uint64)."""
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


@kernel
def _counter(seed, k, i):
    """The mixed counter of (seed, sample k, channel i), from which the draws below take their bits."""
    return _mix64(np.uint64(seed) * np.uint64(0x9E3779B97F4A7C15) + np.uint64(k) * np.uint64(0xD1B54A32D192ED03)
                  + np.uint64(i) * np.uint64(0x8CB92BA72F3D8DD7))


@kernel(inline=False)
def gaussian(seed, k, i):
    """Standard normal draw for (seed, sample k, channel i): counter-based, so the same in any
    process or thread and for any batch split (Box–Muller on two SplitMix64 uniforms)."""
    base = _counter(seed, k, i)
    a = _mix64(base ^ np.uint64(0x243F6A8885A308D3))
    b = _mix64(base ^ np.uint64(0x13198A2E03707344))
    u1 = (float(a >> np.uint64(11)) + 1.0) * (1.0 / 9007199254740992.0)
    u2 = float(b >> np.uint64(11)) * (1.0 / 9007199254740992.0)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


@kernel(inline=False)
def uniform(seed, k, i):
    """Uniform draw in [0, 1) for (seed, sample k, channel i), counter-based like :func:`gaussian` and
    independent of it (its own bits of the counter)."""
    return float(_mix64(_counter(seed, k, i) ^ np.uint64(0xA4093822299F31D0)) >> np.uint64(11)) * (
        1.0 / 9007199254740992.0)


@kernel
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


@kernel
def linear_output(Cm, x, y):
    """``y = Cm x``."""
    for i in range(y.size):
        s = 0.0
        for j in range(NX):
            s += Cm[i, j] * x[j]
        y[i] = s


@kernel(inline=False, allocates=True)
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


@kernel
def loop_rhs(x, u, w, p, FR, out, wm, wv, fw):
    """Plant derivative off the hot path (adaptive steps, friction, observers): out of line."""
    if FR.shape[0] == 0:
        plant_rhs(x, u, w, p, out, wm, wv)
    else:
        friction_rhs(x, u, w, p, FR, out, wm, wv, fw)


@kernel(inline=False)
def lanes_rhs(Xt, P, U, w, A, T, Ko, wm, wv):
    """The right-hand sides of ``LANES`` rollouts stored side by side (element i of lane l at
    ``l + i LANES``): every lane's angles, their sines ``WIDTH`` lanes per SIMD call, then every
    lane's derivative from that table (the arithmetic of ``rhs_ws``, lane by lane). Out of line:
    one call covers ``LANES`` right-hand sides, and the lock-step loop of each configuration does not
    compile the model's inlined code again."""
    L = LANES
    for l in range(L):
        trig_args(Xt, P, A, l, l, L)
    for a in range(NANGLE):
        sincos_lanes(A, a * L, T, 2 * a * L, (2 * a + 1) * L, L)
    for l in range(L):
        rhs_table(Xt, T, l, l, L, U, w, P, Ko, wm, wv)


@kernel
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


@kernel(inline=False)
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


@kernel
def score_of(SC, l):
    """Lane ``l``'s running score (:func:`score_sample`) from its row of ``SC``."""
    return SC[l, 0], SC[l, 1], SC[l, 2], SC[l, 3], SC[l, 4], SC[l, 5], SC[l, 6]


@kernel
def store_score(SC, l, sc):
    """Write lane ``l``'s running score into its row of ``SC``."""
    SC[l, 0], SC[l, 1], SC[l, 2], SC[l, 3], SC[l, 4], SC[l, 5], SC[l, 6] = sc


KERNELS = (_mix64, _counter, gaussian, uniform, finite_state, linear_output, friction_rhs, loop_rhs, lanes_rhs,
           score_sample, score_final, score_of, store_score)
CONSTANTS = ("BIG", "SCORE_START", "LANES")
