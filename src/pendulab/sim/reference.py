"""Reference path of the sampled-data loop: the oracle the compiled loop is tested against.

The same block list as the compiled loop (:func:`pendulab.sim.loop.prepare`), walked in the
same order (:mod:`pendulab.sim.schedule`), each block running its kernels as Python (:mod:`pendulab.sim.interpreted`:
the same code, so this checks the generated loop that calls them, not the kernels themselves). Written apart, as
independent checks: the plant's joint friction (stick–slip solved with M⁻¹ itself, not the compiled loop's
elimination), the model-copy observer's NumPy methods (:attr:`~pendulab.sim.blocks.base.Block.independent`),
and the integration, by the same tableaus interpreted with NumPy
(:func:`pendulab.sim.integrators.rk_step`, :func:`~pendulab.sim.integrators.adaptive_interval`).
It is slow (Python per step) and meant for tests, for reading, and for user blocks written
in plain Python.
"""

from __future__ import annotations

import numpy as np

from pendulab.errors import SimulationError
from pendulab.mechanics.templates import friction
from pendulab.sim.integrators import adaptive_interval, rk_step
from pendulab.sim.interpreted import Hooks
from pendulab.sim.loop import check_seed, loop_signature, prepare, result_of, vector
from pendulab.sim.schedule import (ACTUATE, DEVIATION, FEEDFORWARD, INTEGRATE, MEASURE, RECORD_U, RECORD_Y, Hook,
                                   Schedule)


def plant_derivative(plant, x, u, w, FR):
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


def simulate_reference(plant, x0, *, seed=None, **loop):
    """Run the loop of :func:`pendulab.sim.simulate` in Python; returns the same SimulationResult."""
    lp = prepare(plant, **loop)
    schedule = Schedule(lp.blocks)
    blocks, observer = schedule.blocks, schedule.observer
    cont = [b for b in blocks if b.continuous.size]
    nx, ny = plant.nx, lp.L.Cm.shape[0]
    nzf = int(np.sum(lp.FR[:, 2] >= 0)) if lp.FR.size else 0
    x = np.concatenate([vector(x0, nx, "initial_state"), np.zeros(nzf)])
    plant.check_state(x[:nx])
    seed = check_seed(seed)
    N = lp.t.size - 1
    rec = lp.records(N + 1)
    for a in rec.values():
        a[:] = 0.0
    hooks = Hooks(plant, ny, blocks)
    s = hooks.signals(plant, lp.L, lp.dt, seed, rec)
    s.plant, s.K, s.pc = plant, lp.K, lp.pc
    z = {b.key: hooks.start(b) for b in blocks}
    h_try = lp.dt / 4.0

    def integrate(x, h_try):
        """The plant (and the continuous block states) over the period, at the input held."""
        u, w = s.u.copy(), s.w.copy()
        if lp.substeps == 0:
            return adaptive_interval(lambda xx: plant_derivative(plant, xx, u, w, lp.FR), x, lp.dt, h_try,
                                     *lp.tol, lp.config.tableau)
        sizes = np.cumsum([x.size] + [z[b.key].S.size for b in cont])

        def f(tau, state):
            parts = np.split(state, sizes[:-1])
            out = [plant_derivative(plant, parts[0], u, w, lp.FR)]
            for b, S in zip(cont, parts[1:]):
                out.append(np.empty(S.size))
                hooks.run(b, "derivative", z[b.key], s, S=S, xt=parts[0], tau=tau, out=out[-1])
            return np.concatenate(out)

        h = lp.dt / lp.substeps
        state = np.concatenate([x] + [z[b.key].S for b in cont])
        for sub in range(lp.substeps):
            state = rk_step(f, state, h, lp.config.tableau, sub * h)
        parts = np.split(state, sizes[:-1])
        for b, S in zip(cont, parts[1:]):
            z[b.key].S = S
        return parts[0], h_try

    fail = -1
    for k in range(N + 1):
        if not np.all(np.isfinite(x[:nx])):
            fail = k
            break
        s.k = s.r = k
        s.x = x
        rec["X"][k] = x[:nx]
        steps = (*schedule.measurement, *schedule.decision, *schedule.actuation)
        for step in steps + (() if k == N else schedule.period):
            if isinstance(step, Hook):
                hooks.run(step.block, step.phase, z[step.block.key], s)
            elif step == MEASURE:
                s.y = lp.L.Cm @ x[:nx]
            elif step == RECORD_Y:
                rec["Y"][k] = s.y
            elif step == DEVIATION:
                s.d = s.e.copy() if observer is not None and s.L.feedback_estimate else s.x[:nx] - s.L.x_ref
                if observer is not None:
                    rec["XH"][k] = s.xh
            elif step == FEEDFORWARD:
                s.v = s.L.u_ff[s.k].copy()
            elif step == ACTUATE:
                s.u = s.v.copy()
            elif step == RECORD_U:
                rec["U"][k] = s.u
            elif step == INTEGRATE:
                x, h_try = integrate(x, h_try)
    meta = {**lp.meta, "seed": seed, "reference": True}
    keep = np.minimum(np.arange(lp.recorded_times.size) * lp.record_every, N)
    rec = {name: a[keep] for name, a in rec.items()}
    rows = lp.recorded_rows(fail)
    if fail >= 0:
        raise SimulationError(f"{plant.name}: the reference loop stopped at sample {fail} (non-finite state)",
                              result_of(lp, rec, rows, meta))
    return result_of(lp, rec, rows, meta)


simulate_reference.__signature__ = loop_signature(simulate_reference)
