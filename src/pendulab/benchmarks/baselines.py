"""What pendulab is compared against, on the same Furuta model and LQR gain.

- ``student``: the typical course code — SymPy-lambdified dynamics and one
  ``scipy.integrate.solve_ivp`` call per 1 kHz zero-order-hold sample, in a Python loop;
- ``python_control``: python-control's ``nlsys`` + ``input_output_response`` on the
  continuous closed loop (no sampling: its fastest honest use);
- ``mujoco``: an equivalent MJCF Furuta stepped by ``mj_step`` from a Python loop at 1 kHz
  with RK4 (optional dependency; ``None`` when MuJoCo is absent), and, open loop, by MuJoCo's
  C-level ``mujoco.rollout`` on a thread pool: what a performance-minded MuJoCo user runs for
  many drops (it records every step's state; chunks keep that buffer small).
"""

from __future__ import annotations

import numpy as np


def lambdified_rhs(plant):
    """``f(x, u)`` from SymPy ``lambdify`` of the symbolic model (NumPy, no code cache)."""
    import sympy as sp  # deferred: SymPy loads only when a model is derived (a cold cache)

    model = plant.model.system.build(plant.model.variant, **plant.model.options)
    values = {s: plant.params.values[str(s)] for s in model.params}
    Mf = sp.lambdify((model.q,), model.M.subs(values), "numpy")
    F = model.generalized_force().subs(values)
    Ff = sp.lambdify((model.q, model.qd, model.u), F, "numpy")
    nq = len(model.q)

    def f(x, u):
        q, qd = x[:nq], x[nq:]
        qdd = np.linalg.solve(np.asarray(Mf(q), float), np.asarray(Ff(q, qd, np.atleast_1d(u)), float).ravel())
        return np.concatenate([qd, qdd])

    return f


def student_w2(f, x0, K, x_ref, umax, duration=10.0, dt=1e-3):
    """Python loop over samples, ``solve_ivp`` over each hold period."""
    from scipy.integrate import solve_ivp  # deferred: SciPy submodules load on use

    x = np.array(x0, float)
    for k in range(int(round(duration / dt))):
        u = float(np.clip(-(K @ (x - x_ref))[0], -umax, umax))
        x = solve_ivp(lambda t, s: f(s, u), (k * dt, (k + 1) * dt), x, rtol=1e-6, atol=1e-9).y[:, -1]
    return x


def student_w1(f, x0, duration=10.0, dt=1e-3):
    from scipy.integrate import solve_ivp  # deferred: SciPy submodules load on use

    t = np.arange(int(round(duration / dt)) + 1) * dt
    return solve_ivp(lambda s, x: f(x, 0.0), (0, duration), x0, t_eval=t, rtol=1e-6, atol=1e-9).y[:, -1]


def python_control_w2(f, x0, K, x_ref, umax, duration=10.0, dt=1e-3):
    """Continuous closed loop ``ẋ = f(x, sat(−K (x − x_ref)))`` through ``nlsys``."""
    import control as ct  # deferred: python-control takes about 1 s to import

    def upd(t, x, u, params):
        return f(x, float(np.clip(-(K @ (x - x_ref))[0], -umax, umax)))

    sys = ct.nlsys(upd, None, states=len(x0), inputs=0, outputs=len(x0), name="furuta-lqr")
    T = np.arange(int(round(duration / dt)) + 1) * dt
    return ct.input_output_response(sys, T, 0, x0).states[:, -1]


def python_control_w1(f, x0, duration=10.0, dt=1e-3):
    import control as ct  # deferred: python-control takes about 1 s to import

    sys = ct.nlsys(lambda t, x, u, params: f(x, 0.0), None, states=len(x0), inputs=0, outputs=len(x0))
    T = np.arange(int(round(duration / dt)) + 1) * dt
    return ct.input_output_response(sys, T, 0, x0).states[:, -1]


def mujoco_model(values: dict):
    """MJCF Furuta equivalent to the thesis variant (arm along +y at q1 = 0, pendulum hanging at q2 = 0)."""
    try:
        import mujoco  # deferred: MuJoCo is an optional benchmark dependency
    except ImportError:
        return None
    v = values
    d1 = v["d1"] + v["bm"] + v["km"] * v["ke"] / v["R"]
    xml = f"""<mujoco><option timestep="0.001" integrator="RK4" gravity="0 0 -{v['g']}"/>
<worldbody><body name="arm"><joint name="q1" type="hinge" axis="0 0 1" damping="{d1}" armature="{v['Jm']}"/>
<inertial pos="0 {v['lc1']} 0" mass="{v['m1']}" diaginertia="{v['Iyy1']} 1e-12 {v['Iyy1']}"/>
<body name="pendulum" pos="0 {v['l1']} 0"><joint name="q2" type="hinge" axis="0 1 0" damping="{v['d2']}"/>
<inertial pos="0 0 {-v['lc2']}" mass="{v['m2']}" diaginertia="{v['Iyy2']} {v['Iyy2']} 1e-12"/>
</body></body></worldbody>
<actuator><motor joint="q1" gear="{v['km'] / v['R']}"/></actuator></mujoco>"""
    return mujoco.MjModel.from_xml_string(xml)


def mujoco_w2(model, x0, K, x_ref, umax, duration=10.0, dt=1e-3, control=True):
    """``mj_step`` loop from Python with the LQR evaluated every step (1 kHz)."""
    import mujoco  # deferred: MuJoCo is an optional benchmark dependency

    data = mujoco.MjData(model)
    data.qpos[:] = x0[:2]
    data.qvel[:] = x0[2:]
    x = np.empty(4)
    for _ in range(int(round(duration / dt))):
        if control:
            x[:2], x[2:] = data.qpos, data.qvel
            data.ctrl[0] = min(max(-(K @ (x - x_ref))[0], -umax), umax)
        mujoco.mj_step(model, data)
    return np.concatenate([data.qpos, data.qvel])


def mujoco_rollout_w1(model, X0, duration=10.0, dt=1e-3, threads: int = 2, chunk: int = 250) -> np.ndarray:
    """Open-loop drops from the rows of ``X0`` by ``mujoco.rollout`` on ``threads`` threads, ``chunk``
    rollouts per call; returns their final states ``[q, q̇]``."""
    import mujoco  # deferred: MuJoCo is an optional benchmark dependency
    from mujoco import rollout  # deferred: MuJoCo is an optional benchmark dependency

    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS  # [time, qpos, qvel]
    nstep, n = int(round(duration / dt)), len(X0)
    data = mujoco.MjData(model)
    S0 = np.empty((n, mujoco.mj_stateSize(model, spec)))
    for i, x in enumerate(X0):
        data.qpos[:], data.qvel[:] = x[:2], x[2:]
        mujoco.mj_getState(model, data, S0[i], spec)
    pool = [mujoco.MjData(model) for _ in range(threads)]
    buf = np.empty((min(chunk, n), nstep, S0.shape[1]))
    out = np.empty((n, 4))
    for a in range(0, n, chunk):
        b = min(a + chunk, n)
        state, _ = rollout.rollout(model, pool, S0[a:b], nstep=nstep, state=buf[: b - a])
        out[a:b] = state[:, -1, 1:5]
    return out
