"""Sampled-data closed-loop simulation: continuous plant, digital controller and observer.

At each sample instant ``t_k = k·dt`` the loop samples the outputs (encoder
quantization, measurement noise), forms the estimate, computes
``u = clip(u_ff(t_k) − K δx, u_min, u_max)`` and holds it (zero-order hold) while
the plant is integrated over the period with ``substeps`` RK4 steps. The whole
loop runs in the compiled kernel of the plant's generated module.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pendulab.errors import ConfigError, SimulationError


@dataclass(frozen=True)
class Encoder:
    """Quadrature encoder: ``ppr`` pulses per revolution, ×``decoding`` edge counting.

    Resolution ``2π / (ppr · decoding)`` rad; readings are rounded to the nearest count.
    """

    ppr: int = 2000
    decoding: int = 4

    @property
    def resolution(self) -> float:
        return 2.0 * np.pi / (self.ppr * self.decoding)


def _vector(value, size: int, field: str) -> np.ndarray:
    v = np.broadcast_to(np.asarray(value, float), (size,)).copy() if np.ndim(value) == 0 else np.asarray(value, float)
    if v.shape != (size,):
        raise ConfigError(f"{field} = {np.asarray(value).tolist()}: needs {size} values")
    return v


NO_SCORE = (0, 0.0, 0.0, 0.0, 0, 0.0)  # the kernel's metric tuple when a rollout is recorded, not scored


@dataclass
class Loop:
    """A prepared sampled-data loop: every array the compiled kernel takes besides the
    per-rollout values (initial state, plant parameters, gain, controller model, seed)."""

    plant: object
    t: np.ndarray
    dt: float
    substeps: int  # RK4 steps per period; 0 selects the adaptive integrator
    tol: np.ndarray  # (rtol, atol) of the adaptive integrator
    K: np.ndarray
    pc: np.ndarray
    # plant inputs besides u
    W: np.ndarray
    FR: np.ndarray  # joint friction table (pendulab.mechanics.friction)
    # sensors
    Cm: np.ndarray
    q_res: np.ndarray
    std: np.ndarray
    # observer: kind 0 none, 1 linear (deviations), 2 model copy (absolute)
    obs_kind: int
    feedback_estimate: bool
    Ao: np.ndarray
    Bo_u: np.ndarray
    Bo_y: np.ndarray
    xh0: np.ndarray
    po: np.ndarray
    Lo: np.ndarray
    So: np.ndarray
    c3: np.ndarray
    Af: np.ndarray  # sampled uncertainty low-pass
    Bf: np.ndarray
    model_at: int
    continuous: bool
    window: int
    compensate: bool
    # control
    U_ff: np.ndarray
    x_ref: np.ndarray
    u_ref: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    law: int
    Lam: np.ndarray
    Lam3: np.ndarray
    act: np.ndarray
    gamma: np.ndarray
    sup: tuple  # supervisor (pendulab.control.swingup)
    meta: dict
    output_names: tuple

    @property
    def lock_step(self) -> bool:
        """RK4 substeps, no joint friction table, no supervisor, linear feedback and at most the
        linear observer: the loops whose batches run in lock-step (``closed_loop_lanes``)."""
        return (self.substeps > 0 and self.FR.shape[0] == 0 and self.obs_kind in (0, 1) and not self.sup[0]
                and self.law == 0)

    def kernel_args(self) -> tuple:
        """``(plant_in, sensor, observer, control)`` as the compiled kernel takes them."""
        return ((self.W, self.FR), (self.Cm, self.q_res, self.std),
                (self.obs_kind, self.feedback_estimate, self.Ao, self.Bo_u, self.Bo_y, self.xh0, self.model_args(),
                 self.Af, self.Bf, self.window, self.compensate),
                (self.U_ff, self.x_ref, self.u_ref, self.lo, self.hi, self.law, self.Lam, self.Lam3, self.act,
                 self.gamma, self.sup))

    def model_args(self) -> tuple:
        """The model-copy observer's tuple ``om`` (see the kernel's ``observer_rhs``)."""
        return (self.po, self.Cm, self.Lo, self.So, self.c3, self.model_at, self.continuous)

    def run(self, x0, p, K, pc, seed, X, XH, U, Y, GH, VR, MODE) -> int:
        """One rollout into X, XH, U, Y, GH, VR, MODE; returns −1 or the first non-finite sample."""
        return self.plant.code.closed_loop(x0, p, K, pc, int(seed), self.dt, self.substeps, self.tol,
                                           *self.kernel_args(), X, XH, U, Y, GH, VR, MODE, NO_SCORE, np.empty(0))


def prepare(
    plant,
    *,
    duration: float,
    dt: float = 1e-3,
    substeps: int = 1,
    integrator: str = "rk4",
    rtol: float = 1e-8,
    atol: float = 1e-10,
    controller=None,
    observer=None,
    feedback: str | None = None,
    compensate: bool = False,
    u_limits=None,
    encoder: Encoder | None = None,
    noise_std=0.0,
    u_ff=None,
    xhat0=None,
    disturbance=None,
    friction=None,
    name: str = "simulation",
) -> Loop:
    """Validate a loop description and build its kernel arrays (see :func:`simulate`)."""
    from pendulab.control.swingup import Supervisor, no_supervisor
    from pendulab.estimation.model_observer import ModelObserver

    supervisor = controller if isinstance(controller, Supervisor) else None
    if supervisor is not None:
        controller = supervisor.balance

    if not duration > 0:
        raise ConfigError(f"duration = {duration!r}: must be > 0 s")
    if not dt > 0:
        raise ConfigError(f"dt = {dt!r}: sample period must be > 0 s")
    if int(substeps) < 1:
        raise ConfigError(f"substeps = {substeps!r}: must be an integer >= 1")
    if integrator not in ("rk4", "dopri5"):
        raise ConfigError(f"integrator = {integrator!r}: must be 'rk4' (fixed steps) or 'dopri5' (adaptive)")
    if not (rtol > 0 and atol > 0):
        raise ConfigError(f"rtol = {rtol!r}, atol = {atol!r}: tolerances must be > 0")
    nx, nu = plant.nx, plant.nu
    N = int(round(duration / dt))
    t = np.arange(N + 1) * dt
    model_obs = isinstance(observer, ModelObserver)

    ref = controller or (None if model_obs else observer)
    if ref is not None:
        x_ref, u_ref = np.asarray(ref.x_eq, float), np.asarray(ref.u_eq, float)
    else:
        x_ref, u_ref = np.zeros(nx), np.zeros(nu)
    if controller is not None and observer is not None and not model_obs:
        if not (np.allclose(controller.x_eq, observer.x_eq) and np.allclose(controller.u_eq, observer.u_eq)):
            raise ConfigError("controller and observer were designed about different operating points")
    if controller is not None and getattr(controller, "dt", None) is not None and abs(controller.dt - dt) > 1e-12 * dt:
        raise ConfigError(f"controller designed for dt = {controller.dt} s used at dt = {dt} s")

    K = np.zeros((nu, nx)) if controller is None else np.asarray(controller.K, float)
    if feedback is None:
        feedback = "estimate" if observer is not None else "state"
    if feedback not in ("state", "estimate"):
        raise ConfigError(f"feedback = {feedback!r}: must be 'state' or 'estimate'")
    if feedback == "estimate" and observer is None:
        raise ConfigError("feedback = 'estimate' needs an observer")

    if u_ff is None:
        U_ff = np.tile(u_ref, (N + 1, 1))
    elif callable(u_ff):
        U_ff = np.array([np.broadcast_to(u_ff(tk), (nu,)) for tk in t], dtype=float)
    elif np.size(u_ff) == nu:  # a constant input
        U_ff = np.tile(np.asarray(u_ff, float).reshape(nu), (N + 1, 1))
    else:
        U_ff = np.asarray(u_ff, float)
        if U_ff.size != (N + 1) * nu:
            raise ConfigError(f"u_ff has shape {U_ff.shape}: need ({N + 1}, {nu}), {nu} values or a function of t")
        U_ff = U_ff.reshape(N + 1, nu)
    lo, hi = (np.full(nu, -np.inf), np.full(nu, np.inf)) if u_limits is None else (
        _vector(u_limits[0], nu, "u_min"), _vector(u_limits[1], nu, "u_max"))
    if np.any(lo >= hi):
        raise ConfigError(f"actuator limits u_min = {lo.tolist()}, u_max = {hi.tolist()}: need u_min < u_max")

    Cm = np.asarray(plant.C if observer is None else observer.C, float)
    ny = Cm.shape[0]
    q_res = np.full(ny, encoder.resolution if encoder is not None else 0.0)
    std = _vector(noise_std, ny, "noise_std")
    if np.any(std < 0):
        raise ConfigError(f"noise_std = {std.tolist()}: must be >= 0")

    Ao, Bo_u, Bo_y = np.zeros((nx, nx)), np.zeros((nx, nu)), np.zeros((nx, ny))
    po, Lo, So, c3, model_at = np.asarray(plant.p, float), np.zeros((nx, ny)), np.zeros((nx, ny)), np.zeros(ny), 0
    obs_kind, continuous, window = 0, False, 0
    Af, Bf = np.zeros((2 * ny, 2 * ny)), np.zeros((2 * ny, ny))
    if model_obs:
        if observer.plant.name != plant.name or observer.plant.nx != nx:
            raise ConfigError(f"observer copies {observer.plant.name}, the plant is {plant.name}")
        if integrator != "rk4":
            raise ConfigError("a model-copy observer runs in the plant's RK4 stages: use integrator = 'rk4'")
        obs_kind = 2
        Af, Bf = observer.sampled_filter(dt)
        po, Cm, Lo, So, c3, model_at, continuous = observer.kernel_model()
        window = observer.window
        xh0 = observer.initial_state(x_ref if xhat0 is None else _vector(xhat0, nx, "initial_estimate"))
    elif observer is not None:
        obs_kind = 1
        Ao, Bo_u, Bo_y = observer.sampled(dt)
        xh0 = np.zeros(nx) if xhat0 is None else _vector(xhat0, nx, "initial_estimate") - x_ref
    else:
        xh0 = np.zeros(nx)
    if compensate and not (model_obs and observer.wc > 0 and getattr(controller, "law", 0) == 1):
        raise ConfigError("compensate = true needs a partial-feedback-linearization controller and a sliding-mode "
                          "observer with an uncertainty filter (wc > 0)")

    nq = len(plant.output_names)
    W = np.zeros((N + 1, nq))
    if disturbance is not None:
        if not hasattr(plant, "compiled"):
            raise ConfigError(f"{plant.name} is a linear model: generalized disturbances need a mechanical plant")
        W = np.array([np.broadcast_to(disturbance(tk), (nq,)) for tk in t], float) if callable(disturbance) \
            else np.asarray(disturbance, float).reshape(N + 1, nq)
    FR = np.zeros((0, 9))
    if friction is not None:
        if not hasattr(plant, "compiled"):
            raise ConfigError(f"{plant.name} is a linear model: joint friction needs a mechanical plant")
        FR = friction.table(list(plant.output_names))
    law = getattr(controller, "law", 0)
    gamma = np.zeros(nq)
    if law:
        Lam, Lam3, act, pc = controller.Lam, controller.Lam3, controller.actuated, controller.p
        if controller.gamma is not None:
            gamma = np.asarray(controller.gamma, float)
    else:
        Lam, Lam3, act, pc = np.zeros((0, nx)), np.zeros((0, nu)), np.zeros(0, np.int64), np.asarray(plant.p, float)
    sup = no_supervisor(nx)
    if supervisor is not None:
        if not hasattr(plant, "compiled"):
            raise ConfigError(f"{plant.name} is a linear model: swing-up needs the nonlinear model")
        if supervisor.P.shape != (nx, nx):
            raise ConfigError(f"supervisor P is {supervisor.P.shape}: {plant.name} has {nx} states")
        sup = supervisor.kernel_args()
        if not law:
            pc = supervisor.swing.p  # the swing-up's model (the nominal one), not the simulated plant's
    meta = {
        "name": name,
        "plant": plant.describe(),
        "model": plant.name,
        "parameter_set": getattr(getattr(plant, "params", None), "name", None),
        "dt": dt,
        "substeps": int(substeps),
        "integrator": integrator,
        "tolerances": [rtol, atol] if integrator == "dopri5" else None,
        "duration": float(N * dt),
        "noise_std": std.tolist(),
        "encoder_resolution": float(q_res[0]) if ny else 0.0,
        "u_min": lo.tolist(),
        "u_max": hi.tolist(),
        "feedback": feedback,
        "compensate": bool(compensate),
        "disturbance_peak": float(np.abs(W).max()) if W.size else 0.0,
        "friction": None if friction is None else friction.as_dict(),
        "x_ref": x_ref.tolist(),
        "u_ref": u_ref.tolist(),
        "wrap": supervisor.wrap.tolist() if supervisor is not None else None,
        "controller": supervisor.as_dict() if supervisor is not None else
        (None if controller is None else controller.as_dict()),
        "observer": None if observer is None else observer.as_dict(),
    }
    same_outputs = observer is None or np.array_equal(observer.C, plant.C)
    out_names = tuple(plant.output_names) if same_outputs else tuple(f"y{i + 1}" for i in range(ny))
    c = np.ascontiguousarray
    return Loop(plant, t, float(dt), int(substeps) if integrator == "rk4" else 0, np.array([rtol, atol], float), K,
                np.asarray(pc, float), W, c(FR), Cm, q_res, std, obs_kind, feedback == "estimate", c(Ao), c(Bo_u),
                c(Bo_y), c(xh0, dtype=float), c(po, dtype=float), c(Lo, dtype=float), c(So, dtype=float),
                c(c3, dtype=float), c(Af), c(Bf), int(model_at), bool(continuous), int(window), bool(compensate),
                U_ff, x_ref, u_ref, lo, hi, int(law), c(Lam), c(Lam3), act, gamma, sup, meta, out_names)


def check_seed(seed) -> int:
    """A recorded seed: the given one, or a fresh one from the operating system."""
    if seed is None:
        seed = int(np.random.SeedSequence().entropy % 2**32)
    if not 0 <= int(seed) < 2**63:
        raise ConfigError(f"seed = {seed!r}: must be an integer in [0, 2**63)")
    return int(seed)


def simulate(plant, x0, *, seed: int | None = None, **loop):
    """Simulate ``plant`` (a Plant or LinearModel) from ``x0``; ``loop`` are the keywords of
    :func:`prepare` (``duration`` required).

    Parameters
    ----------
    duration, dt
        Run length and sample period (s).
    substeps, integrator, rtol, atol
        ``integrator="rk4"``: ``substeps`` classical RK4 steps per period; ``"dopri5"``:
        adaptive Dormand–Prince 5(4) with tolerances ``rtol``, ``atol``, landing exactly on
        every sample instant.
    controller : StateFeedback, optional
        ``u = u_ff − K (x̂ − x_eq)``; without it ``u = u_ff``.
    observer : LuenbergerObserver or ModelObserver, optional
        Runs in the loop; the controller uses its estimate unless ``feedback="state"``.
        A sliding-mode observer with a filter also records the uncertainty estimate γ̂.
    compensate : bool
        Feed the sliding-mode observer's γ̂ to a partial-feedback-linearization controller
        (thesis B §5.4).
    u_limits : (u_min, u_max), optional
        Actuator saturation (e.g. ``(-24, 24)`` volts).
    encoder : Encoder, optional
        Quantizes every measured output.
    noise_std : float or array
        Standard deviation of additive Gaussian measurement noise per output, drawn by the
        compiled loop's counter-based generator from ``seed`` (recorded in the result), so a
        rollout is reproduced exactly by its seed, alone or inside a batch.
    u_ff : callable ``t -> u``, array (N+1, nu) or (nu,), optional
        Feed-forward input (absolute); default the operating-point input.
    disturbance : callable ``t -> w`` or array (N+1, nq), optional
        Generalized disturbance force on the joints (N·m), held over each period.
    friction : JointFriction, optional
        Friction components per joint (pendulab.mechanics.friction), on top of the
        parameter set's own viscous/Coulomb terms.
    """
    from pendulab.sim.result import SimulationResult

    loop = prepare(plant, **loop)
    has_obs = loop.obs_kind > 0
    x0 = _vector(x0, plant.nx, "initial_state")
    plant.check_state(x0)
    seed = check_seed(seed)
    n1, nx, nu, ny = loop.t.size, plant.nx, plant.nu, loop.Cm.shape[0]
    X, XH, U, Y = np.empty((n1, nx)), np.empty((n1, nx)), np.empty((n1, nu)), np.empty((n1, ny))
    GH, VR, MODE = np.empty((n1, ny)), np.empty((n1, ny)), np.empty(n1)
    fail = loop.run(x0, np.asarray(plant.p, float), loop.K, loop.pc, seed, X, XH, U, Y, GH, VR, MODE)
    supervised = bool(loop.sup[0])
    has_gamma = loop.obs_kind == 2 and loop.meta["observer"]["wc"] > 0
    meta = {**loop.meta, "seed": seed}
    if fail >= 0:
        partial = SimulationResult(t=loop.t[:fail], x=X[:fail], xhat=XH[:fail] if has_obs else None, u=U[:fail],
                                   y=Y[:fail], state_names=tuple(plant.state_names),
                                   input_names=tuple(plant.input_names), output_names=loop.output_names, meta=meta,
                                   gamma_hat=GH[:fail] if has_gamma else None, mode=MODE[:fail] if supervised else None)
        last = X[max(fail - 1, 0)]
        raise SimulationError(
            f"{plant.name}: simulation stopped near t = {loop.t[max(fail - 1, 0)]:.4g} s: the state became "
            f"non-finite after x = {np.round(last, 4).tolist()} (a closed chain reaching a singular or "
            f"non-closing configuration, or a diverging loop); the {fail} samples before are in .partial",
            partial)
    return SimulationResult(
        t=loop.t, x=X, xhat=XH if has_obs else None, u=U, y=Y, state_names=tuple(plant.state_names),
        input_names=tuple(plant.input_names), output_names=loop.output_names, meta=meta,
        gamma_hat=GH if has_gamma else None, injection=VR if loop.obs_kind == 2 else None,
        mode=MODE if supervised else None,
    )
