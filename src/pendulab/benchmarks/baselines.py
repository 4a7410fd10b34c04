"""What pendulab is compared against, on the same Furuta model and LQR gain.

- ``student``: the typical course code — SymPy-lambdified dynamics and one
  ``scipy.integrate.solve_ivp`` call per 1 kHz zero-order-hold sample, in a Python loop;
- ``python_control``: python-control's ``nlsys`` + ``input_output_response`` on the
  continuous closed loop (no sampling: its fastest honest use);
- ``mujoco``: an equivalent MJCF Furuta stepped by ``mj_step`` from a Python loop at 1 kHz
  with RK4 (optional dependency; ``None`` when MuJoCo is absent), and, open loop, by MuJoCo's
  C-level ``mujoco.rollout`` on a thread pool: what a performance-minded MuJoCo user runs for
  many drops (it records every step's state; chunks keep that buffer small); and ``fivebar-spherical``
  open loop, its loop closed by an equality constraint;
- ``drake``: the Furuta pendulum as a Drake ``MultibodyPlant`` (optional dependency), its gain from
  Drake's own ``LinearQuadraticRegulator``, the W2 loop as a Drake diagram (affine controller,
  saturation, a 1 kHz ``ZeroOrderHold``) run by Drake's ``Simulator``: the continuous plant by
  fixed-step RK3 at 1 ms (Drake has no RK4), or Drake's discrete-time plant at a 1 ms time step.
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


def mujoco_rollout(model, Q, V, duration=10.0, dt=1e-3, threads: int = 2, chunk: int = 250,
                   trajectory: bool = False) -> np.ndarray:
    """Rollouts from the rows of ``Q`` (``qpos``) and ``V`` (``qvel``) by ``mujoco.rollout`` on ``threads``
    threads, ``chunk`` per call; returns their final states ``[qpos, qvel]``, or with ``trajectory``
    (one chunk) every step's, shape ``(rollouts, steps, nq + nv)``."""
    import mujoco  # deferred: MuJoCo is an optional benchmark dependency
    from mujoco import rollout  # deferred: MuJoCo is an optional benchmark dependency

    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS  # [time, qpos, qvel] (+ activations, none here)
    nstep, n, nx = int(round(duration / dt)), len(Q), model.nq + model.nv
    data = mujoco.MjData(model)
    S0 = np.empty((n, mujoco.mj_stateSize(model, spec)))
    for i, (q, v) in enumerate(zip(Q, V)):
        data.qpos[:], data.qvel[:] = q, v
        mujoco.mj_getState(model, data, S0[i], spec)
    pool = [mujoco.MjData(model) for _ in range(threads)]
    if trajectory:
        return rollout.rollout(model, pool, S0, nstep=nstep)[0][:, :, 1:1 + nx].copy()
    buf = np.empty((min(chunk, n), nstep, S0.shape[1]))
    out = np.empty((n, nx))
    for a in range(0, n, chunk):
        b = min(a + chunk, n)
        state, _ = rollout.rollout(model, pool, S0[a:b], nstep=nstep, state=buf[: b - a])
        out[a:b] = state[:, -1, 1:1 + nx]
    return out


def mujoco_fivebar(values: dict):
    """MJCF ``fivebar-spherical``: two open chains (links 1-2 with the pendulum's two hinges, links
    5-6) whose ends an equality ``connect`` joins: MuJoCo's soft constraint (default ``solref``) where
    pendulab closes the loop exactly. Joint order ``q1, q2 − q1, q3, q4, q5, q6 − q5`` (relative hinges)."""
    import mujoco  # deferred: MuJoCo is an optional benchmark dependency

    v = values
    rr = v["r1"] ** 2 + v["r2"] ** 2
    ixx, izz = v["m3"] * (rr / 4 + v["l3"] ** 2 / 12), v["m3"] * rr / 2

    def rod(i):  # a slender link along its x axis: only its inertia about Z acts
        return f'<inertial pos="{v[f"lc{i}"]} 0 0" mass="{v[f"m{i}"]}" diaginertia="1e-12 {v[f"I{i}"]} {v[f"I{i}"]}"/>'

    xml = f"""<mujoco><option timestep="0.001" integrator="RK4" gravity="0 0 -{v['g']}"/>
<worldbody><body name="link1"><joint name="q1" type="hinge" axis="0 0 1" damping="{v['fv1']}"/>{rod(1)}
<body name="link2" pos="{v['l1']} 0 0"><joint name="q2" type="hinge" axis="0 0 1"/>{rod(2)}<site name="end2" pos="{v['l2']} 0 0"/>
<body name="pendulum" pos="{v['l2']} 0 0"><joint name="q3" type="hinge" axis="-1 0 0" damping="{v['fv3']}"/>
<joint name="q4" type="hinge" axis="0 1 0" damping="{v['fv4']}"/>
<inertial pos="0 0 {v['l3'] / 2}" mass="{v['m3']}" diaginertia="{ixx} {ixx} {izz}"/></body></body></body>
<body name="link5" pos="{-v['cx']} {-v['cy']} 0"><joint name="q5" type="hinge" axis="0 0 1" damping="{v['fv5']}"/>{rod(5)}
<body name="link6" pos="{v['l5']} 0 0"><joint name="q6" type="hinge" axis="0 0 1"/>{rod(6)}<site name="end6" pos="{v['l6']} 0 0"/>
</body></body></worldbody><equality><connect site1="end2" site2="end6"/></equality></mujoco>"""
    return mujoco.MjModel.from_xml_string(xml)


def mujoco_fivebar_state(plant, x) -> tuple[np.ndarray, np.ndarray]:
    """MuJoCo's ``(qpos, qvel)`` of pendulab's ``fivebar-spherical`` state ``x`` (η, η̇): the closed loop."""
    xq, _, _ = plant.compiled.kinematics(x, plant.p)  # q1, q2, q3, q4, q5, q6 (absolute planar), then rates
    relative = np.eye(6)
    relative[1, 0] = relative[5, 4] = -1.0  # q2 − q1, q6 − q5
    return relative @ xq[:6], relative @ xq[6:]


def mujoco_fivebar_open_loop(model, plant, x0, duration=10.0) -> tuple[np.ndarray, float]:
    """W4 open loop in MuJoCo from pendulab's state ``x0``: the final ``[η, η̇]`` and the largest
    distance (m) between the two ends the constraint joins, over every step."""
    import mujoco  # deferred: MuJoCo is an optional benchmark dependency

    qpos, qvel = mujoco_fivebar_state(plant, x0)
    states = mujoco_rollout(model, qpos[None], qvel[None], duration, threads=1, trajectory=True)[0]
    data, gap = mujoco.MjData(model), 0.0
    for s in states:
        data.qpos[:] = s[:6]
        mujoco.mj_kinematics(model, data)
        gap = max(gap, float(np.linalg.norm(data.site_xpos[0] - data.site_xpos[1])))
    eta = [0, 2, 3, 4]
    return np.concatenate([states[-1, eta], states[-1, 6:][eta]]), gap


def drake_installed() -> bool:
    import importlib.util  # deferred: only the benchmark asks

    return importlib.util.find_spec("pydrake") is not None


def _drake_voltage_plant(builder, values: dict, time_step: float):
    """Add the Drake Furuta (the MuJoCo model's bodies and joints) and a gain ``km/R`` from volts to
    torque to ``builder``; returns the plant and the gain, whose input is the voltage."""
    from pydrake.math import RigidTransform  # deferred: optional (Drake)
    from pydrake.multibody.plant import MultibodyPlant  # deferred: optional (Drake)
    from pydrake.multibody.tree import (  # deferred: optional (Drake)
        FixedOffsetFrame, RevoluteJoint, RotationalInertia, SpatialInertia)
    from pydrake.systems.primitives import Gain  # deferred: optional (Drake)

    v = values
    p = MultibodyPlant(time_step)
    arm = p.AddRigidBody("arm", SpatialInertia.MakeFromCentralInertia(
        v["m1"], [0, v["lc1"], 0], RotationalInertia(v["Iyy1"], 1e-12, v["Iyy1"])))
    pendulum = p.AddRigidBody("pendulum", SpatialInertia.MakeFromCentralInertia(
        v["m2"], [0, 0, -v["lc2"]], RotationalInertia(v["Iyy2"], v["Iyy2"], 1e-12)))
    d1 = v["d1"] + v["bm"] + v["km"] * v["ke"] / v["R"]  # the back-EMF is a viscous torque on q1
    q1 = p.AddJoint(RevoluteJoint("q1", p.world_frame(), arm.body_frame(), [0, 0, 1], d1))
    pivot = p.AddFrame(FixedOffsetFrame("pivot", arm.body_frame(), RigidTransform([0, v["l1"], 0])))
    p.AddJoint(RevoluteJoint("q2", pivot, pendulum.body_frame(), [0, 1, 0], v["d2"]))
    p.AddJointActuator("motor", q1).set_default_rotor_inertia(v["Jm"])  # gear ratio 1: Jm adds to M11
    p.mutable_gravity_field().set_gravity_vector([0, 0, -v["g"]])
    p.Finalize()
    plant, gain = builder.AddSystem(p), builder.AddSystem(Gain(v["km"] / v["R"], 1))
    builder.Connect(gain.get_output_port(), plant.get_actuation_input_port())
    return plant, gain


def drake_lqr(values: dict, x_eq, Q, R) -> np.ndarray:
    """The gain of Drake's ``LinearQuadraticRegulator`` on its plant linearized at ``x_eq`` (volts in)."""
    from pydrake.systems.controllers import LinearQuadraticRegulator  # deferred: optional (Drake)
    from pydrake.systems.framework import DiagramBuilder  # deferred: optional (Drake)

    b = DiagramBuilder()
    plant, gain = _drake_voltage_plant(b, values, 0.0)
    b.ExportInput(gain.get_input_port())
    b.ExportOutput(plant.get_state_output_port())
    system = b.Build()
    context = system.CreateDefaultContext()
    context.SetContinuousState(x_eq)
    system.get_input_port().FixValue(context, [0.0])
    return -LinearQuadraticRegulator(system, context, np.asarray(Q, float), np.asarray(R, float)).D()


def drake_loop(values: dict, K, x_ref, umax, dt=1e-3, discrete=False):
    """The W2 loop ``u = sat(−K (x − x_ref))`` as a Drake diagram sampled at ``dt``; returns the
    diagram and its plant (continuous, behind a ``ZeroOrderHold``; or discrete with time step ``dt``)."""
    from pydrake.systems.framework import DiagramBuilder  # deferred: optional (Drake)
    from pydrake.systems.primitives import AffineSystem, Saturation, ZeroOrderHold  # deferred: optional (Drake)

    K = np.atleast_2d(np.asarray(K, float))
    b = DiagramBuilder()
    plant, gain = _drake_voltage_plant(b, values, dt if discrete else 0.0)
    ctrl = b.AddSystem(AffineSystem(np.zeros((0, 0)), np.zeros((0, 4)), np.zeros(0), np.zeros((1, 0)), -K,
                                    K @ np.asarray(x_ref, float)))
    sat = b.AddSystem(Saturation([-umax], [umax]))
    b.Connect(plant.get_state_output_port(), ctrl.get_input_port())
    b.Connect(ctrl.get_output_port(), sat.get_input_port())
    if discrete:  # the discrete plant samples its input at each of its steps
        b.Connect(sat.get_output_port(), gain.get_input_port())
    else:
        hold = b.AddSystem(ZeroOrderHold(dt, 1))
        b.Connect(sat.get_output_port(), hold.get_input_port())
        b.Connect(hold.get_output_port(), gain.get_input_port())
    return b.Build(), plant


def drake_w2(loop, x0, duration=10.0, dt=1e-3, accuracy=None) -> np.ndarray:
    """Run ``drake_loop``'s diagram from ``x0`` by Drake's ``Simulator``: RK3 at fixed step ``dt``, or
    error-controlled to ``accuracy``; returns the final state ``[q, q̇]``."""
    from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator  # deferred: optional (Drake)

    diagram, plant = loop
    sim = Simulator(diagram)
    context = plant.GetMyMutableContextFromRoot(sim.get_mutable_context())
    plant.SetPositionsAndVelocities(context, np.asarray(x0, float))
    integrator = ResetIntegratorFromFlags(sim, "runge_kutta3", dt)
    if accuracy is None:
        integrator.set_fixed_step_mode(True)
    else:
        integrator.set_target_accuracy(accuracy)
    sim.Initialize()
    sim.AdvanceTo(duration)
    return plant.GetPositionsAndVelocities(context).copy()
