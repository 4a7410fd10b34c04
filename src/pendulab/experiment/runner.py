"""Experiment files: one TOML describes plant, design, loop and the checks the run must pass.

```toml
name = "furuta-lqr"
[model]       name = "furuta", parameter_set = "unam2020"      # or a linear model name; a set or "my-rig.toml"
              parameters = { m2 = 0.25 }                        # optional: values that replace the set's
[simulation]  duration = 5.0, sample_rate = 1000.0, substeps = 1,
              initial_state = [0, 170, 0, 0], angle_unit = "deg", seed = 1
[design]      at = "upright", model = "furuta-thesis-2.52"      # model: optional design model
[controller]  type = "lqr" | "dlqr" | "place" | "pfl" | "none", Q = "100*diag(25,25,1,1)", R = 1, poles = [...]
[observer]    type = "luenberger" | "nonlinear-luenberger" | "sliding-mode" | "none", poles = [...],
              discrete = false, initial_estimate = [...], feedback = "estimate" | "state"
              (sliding-mode: pole or C1, C2; C3, wc, mu, model_at, continuous, window, uncertainty_order,
               compensate)
[swing_up]    kE = 50.0, limit = 12.0, kp = 4.0, kd = 0.3   # energy swing-up under a supervisor
[actuator]    limit = 24.0, delay_samples = 0    # or u_min = [...], u_max = [...]
[sensors]     encoder_ppr = 2000, decoding = 4, noise_std = 0.0, delay_samples = 0
[friction]    q1 = { model = "dahl", sigma0 = 1.0, fc = 0.03 }   # per joint (pendulab.mechanics.friction)
[excitation]  type = "chirp", amplitude = [...], f0, f1, t0, t1   # open-loop input (or "prbs" with hold, seed)
[uncertainty] amplitude = [...], frequency = 1.0             # induced γ(t), thesis B §3.4
[identify]    model = "coulomb-viscous" | "dahl", window = [2, 8]
[expect]      final_deviation_below = 0.01, max_input_below = 24.0, estimation_error_below = 1e-3
[[disturbance]] t = 3.27, joint = "q3", impulse = 0.002   # N·m·s, applied over one sample
[montecarlo], [tune]                                       # defaults of `pendulab montecarlo` and `tune`
```
``parameter_set`` is a shipped set's name or the path of a parameter file (the format of the
shipped sets, :mod:`pendulab.params`); ``[model] parameters`` replaces single values (SI), and
only names the model's equations use. ``[model] perturbation = 0.2, perturbation_seed = 7`` simulates a plant whose masses,
inertias and friction are drawn ±20 % (lengths kept) while every design uses the nominal
set; ``controller.type = "pfl"`` wraps the LQR gain in partial feedback linearization.
Angles in ``initial_state``/``initial_estimate`` are degrees when ``angle_unit = "deg"``
(the plant's declared angles and their rates); everything else is SI. The ``[sensors]`` and
``[actuator]`` entries belong to the loop's blocks (:mod:`pendulab.sim.blocks`), which
declare them.
"""

from __future__ import annotations

import tomllib
from contextlib import nullcontext
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path

import numpy as np

from pendulab.analysis.linearize import linearize
from pendulab.analysis.roa import estimate_roa
from pendulab.control import dlqr, lqr, pfl, place
from pendulab.control.statefeedback import check_weights
from pendulab.control.swingup import Supervisor, energy_swing_up, supervisor
from pendulab.errors import ConfigError, named, unknown_key_error
from pendulab.estimation import luenberger
from pendulab.estimation.model_observer import nonlinear_luenberger, sliding_mode_observer, without_friction
from pendulab.estimation.sliding_mode import gains_from_pole
from pendulab.experiment.schema import EXPERIMENT
from pendulab.identification.excitation import chirp, prbs
from pendulab.identification.friction import friction_truth, identify_from_log
from pendulab.io.config import as_numbers, read_toml, validate
from pendulab.io.matrices import parse_matrix
from pendulab.mechanics.friction import JointFriction
from pendulab.sim import simulate
from pendulab.sim.batch import converges
from pendulab.sim.blocks import REGISTRY
from pendulab.sim.blocks.saturation import Saturation
from pendulab.sim.loop import BLOCK_KEYWORDS, sample_count
from pendulab.sim.result import settling_time
from pendulab.systems import resolve

NUM = (int, float)



@dataclass
class Check:
    """One assertion of an experiment: ``value <= limit``."""

    name: str
    value: float
    limit: float

    @property
    def passed(self) -> bool:
        return bool(np.isfinite(self.value) and self.value <= self.limit)


@dataclass
class ExperimentRun:
    """What running an experiment produced: the result, the designs, and the checks."""

    name: str
    result: object
    design_model: object = None
    controller: object = None
    observer: object = None
    checks: list[Check] = field(default_factory=list)
    identification: dict | None = None  # joint -> {"fit": FrictionFit, "truth": {...}}
    plant: object = None  # the nominal plant every design used
    warnings: list[str] = field(default_factory=list)  # legal but almost certainly wrong (design_warnings)

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)


def shipped_experiments() -> list[str]:
    folder = resources.files("pendulab.experiments")
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def load(path_or_name) -> dict:
    """Read and validate an experiment file, or a shipped experiment by name (checked by the test suite, so its
    loading imports no pydantic)."""
    path = Path(path_or_name)
    if not path.exists() and str(path_or_name) in shipped_experiments():
        data = tomllib.loads(resources.files("pendulab.experiments").joinpath(f"{path_or_name}.toml").read_text())
    else:
        data = validate(read_toml(path), EXPERIMENT)
    for key in ("model", "simulation"):
        if key not in data:
            raise ConfigError(f"experiment lacks the [{key}] table")
    return data


def _angles_to_rad(plant, values, unit: str, field: str) -> np.ndarray:
    v = as_numbers(values, field)
    if v.shape != (plant.nx,):
        raise ConfigError(f"{field} = {list(values)}: needs {plant.nx} values {list(plant.state_names)}")
    if unit == "rad":
        return v
    if unit != "deg":
        raise ConfigError(f"simulation.angle_unit = {unit!r}: must be 'rad' or 'deg'")
    return np.where(plant.angular, np.deg2rad(v), v)


@dataclass
class Setup:
    """An experiment built but not run: plants, designs, initial state and loop keywords."""

    name: str
    config: dict
    plant: object  # nominal plant: every design uses it
    sim_plant: object  # the simulated plant (perturbed when the file asks for it)
    x0: np.ndarray
    seed: int | None
    loop: dict  # keywords of pendulab.sim.simulate / prepare
    design_model: object = None
    controller: object = None
    observer: object = None

    def lasting(self, duration: float | None) -> "Setup":
        """The experiment run for ``duration`` s (None: as it is): a shorter run reads the head of its input and
        disturbance tables; a longer one than they cover is refused."""
        if duration is None:
            return self
        tables = [t for key, t in (("u_ff", "[excitation]"), ("disturbance", "[disturbance] or [uncertainty]"))
                  if self.loop.get(key) is not None]
        if tables and duration > self.loop["duration"] * (1 + 1e-9):
            raise ConfigError(f"--duration {duration:g}: longer than {self.name}'s [simulation] duration = "
                              f"{self.loop['duration']:g} s, over which its {tables[0]} is given; give --duration <= "
                              f"{self.loop['duration']:g} or a longer [simulation] duration")
        loop = {**self.loop, "duration": float(duration)}
        for key in ("u_ff", "disturbance"):
            if isinstance(loop.get(key), np.ndarray) and loop[key].ndim == 2:
                loop[key] = loop[key][: int(round(duration / loop["dt"])) + 1]
        return replace(self, loop=loop)


def build(config, name: str | None = None) -> Setup:
    """Build plant, design and loop from an experiment (file, shipped name or validated dict)."""
    cfg = config if isinstance(config, dict) else load(config)
    name = name or cfg.get("name", "experiment")
    m = cfg.get("model", {})
    if "name" not in m:
        raise ConfigError("model.name is required (a system such as 'furuta' or a linear model)")
    plant = _plant(m)
    if "parameters" in m:
        over = m["parameters"]
        bad = [k for k, v in over.items() if isinstance(v, bool) or not isinstance(v, NUM)]
        if bad:
            raise ConfigError(f"model.parameters.{bad[0]} = {over[bad[0]]!r}: must be a number")
        if not hasattr(plant, "params") or plant.params is None:
            raise ConfigError(f"model.parameters: {m['name']} is a linear model with no parameters")
        used = plant.model.compiled.param_names
        for k in over:
            if k not in used:
                raise unknown_key_error(ConfigError, f"model.parameters of {m['name']} ({plant.model.variant} variant, "
                                        "the parameters its equations use)", k, list(used))
        plant = plant.model.plant(plant.params.with_values(**{k: float(v) for k, v in over.items()}))
    sim_plant = plant
    if "perturbation" in m:
        if not hasattr(plant, "params") or plant.params is None:
            raise ConfigError(f"model.perturbation: {m['name']} is a linear model with no parameters to vary")
        sim_plant = plant.model.plant(plant.params.perturbed(float(m["perturbation"]), m.get("perturbation_seed", 0)))
    sim = cfg.get("simulation", {})
    rate, duration = float(sim.get("sample_rate", 1000.0)), float(sim.get("duration", 5.0))
    for key, value, unit in (("sample_rate", rate, "Hz"), ("duration", duration, "s")):
        if not value > 0:
            raise ConfigError(f"simulation.{key} = {sim.get(key)!r}: must be > 0 {unit}")
    dt = 1.0 / rate
    record_every = sim.get("record_every", 1)
    if record_every < 1:
        raise ConfigError(f"simulation.record_every = {record_every!r}: must be a whole number >= 1")
    sample_count(duration, dt, 4 * plant.nx + 2 * plant.nu, plant.nu + plant.nx, record_every,
                 field="simulation.duration")  # before any array of the run's length exists
    for key in ("estimation_error_after", "gamma_from"):  # a check's window must hold samples
        start = cfg.get("expect", {}).get(key)
        if start is not None and not start < duration:
            raise ConfigError(f"expect.{key} = {start!r}: must be < simulation.duration = {duration:g} s (its check's "
                              "window would hold no sample)")
    unit = sim.get("angle_unit", "rad")
    x0 = _angles_to_rad(plant, sim.get("initial_state", [0.0] * plant.nx), unit, "simulation.initial_state")

    ctrl_cfg = cfg.get("controller", {"type": "none"})
    obs_cfg = cfg.get("observer", {"type": "none"})
    needs_design = ctrl_cfg.get("type", "none") != "none" or obs_cfg.get("type", "none") in ("luenberger",
                                                                                          "nonlinear-luenberger")
    design_model = controller = observer = None
    if needs_design:
        d = cfg.get("design", {})
        base = plant if "model" not in d else _plant({"name": d["model"]}, "design.model")
        at = d.get("at", "upright")
        with named("design.at", at):
            design_model = linearize(base, at if isinstance(at, str) else as_numbers(at, "design.at"))
    kind = ctrl_cfg.get("type", "none")
    if kind in ("lqr", "dlqr", "pfl"):
        Q = parse_matrix(ctrl_cfg.get("Q", 1.0), plant.nx, "controller.Q")
        R = parse_matrix(ctrl_cfg.get("R", 1.0), plant.nu, "controller.R")
        check_weights(Q, R, plant.nx, plant.nu, names=("controller.Q", "controller.R"))
        delay = _design_delay(cfg, kind)
        with named("actuator.delay_samples", delay) if delay else nullcontext():
            controller = dlqr(design_model, Q, R, dt, delay) if kind == "dlqr" else lqr(design_model, Q, R)
        if kind == "pfl":
            controller = pfl(plant, design_model, controller)
    elif kind == "place":
        controller = place(design_model, _required(ctrl_cfg, "poles", "controller", "a place design"))
    elif kind != "none":
        raise ConfigError(f"controller.type = {kind!r}: must be 'lqr', 'dlqr', 'pfl', 'place' or 'none'")
    okind = obs_cfg.get("type", "none")
    if okind == "luenberger":
        observer = luenberger(design_model, _required(obs_cfg, "poles", "observer", "a luenberger observer"),
                              dt=dt if obs_cfg.get("discrete", False) else None)
        if obs_cfg.get("predict", False):
            observer = replace(observer, predict=True)
    elif okind == "nonlinear-luenberger":
        observer = nonlinear_luenberger(_observer_model(plant, obs_cfg), design_model,
                                        _required(obs_cfg, "poles", "observer", "a nonlinear-luenberger observer"),
                                        continuous=obs_cfg.get("continuous", False))
    elif okind == "sliding-mode":
        observer = _sliding_mode(plant, obs_cfg)
    elif okind != "none":
        raise ConfigError(f"observer.type = {okind!r}: must be 'luenberger', 'nonlinear-luenberger', "
                          "'sliding-mode' or 'none'")

    if "swing_up" in cfg:
        if controller is None:
            raise ConfigError("[swing_up] needs a balancing [controller] to hand over to")
        controller = _supervisor(cfg["swing_up"], plant, controller, dt, cfg.get("actuator", {}))

    xhat0 = None
    if "initial_estimate" in obs_cfg:
        xhat0 = _angles_to_rad(plant, obs_cfg["initial_estimate"], unit, "observer.initial_estimate")
    t = np.arange(int(round(duration / dt)) + 1) * dt
    W = _disturbances(cfg.get("disturbance", []), plant, duration, dt)
    if "uncertainty" in cfg:  # induced uncertainty γ enters as M η̈ = … − γ
        gamma = _uncertainty(cfg["uncertainty"], plant, t)
        W = -gamma if W is None else W - gamma
    offline = "identify" in cfg  # identification runs the observer over the recorded run afterwards
    loop = dict(
        duration=duration, dt=dt, substeps=sim.get("substeps", 1), controller=controller,
        observer=None if offline else observer,
        feedback=None if offline else obs_cfg.get("feedback"), compensate=obs_cfg.get("compensate", False),
        xhat0=xhat0, u_ff=_excitation(cfg["excitation"], plant, t) if "excitation" in cfg else None,
        friction=JointFriction.from_config(cfg["friction"]) if "friction" in cfg else None, name=name,
        record_every=record_every,
    )
    for block in REGISTRY:  # sensors, actuators: each block reads its own entries
        if block.keyword in BLOCK_KEYWORDS:
            value = block.from_config(cfg)
            if value is not None:
                loop[block.keyword] = value
    loop["disturbance"] = W
    return Setup(name, cfg, plant, sim_plant, x0, sim.get("seed"), loop, design_model, controller, observer)


def _design_delay(cfg: dict, kind: str) -> int:
    """The delay a discrete design accounts for: the input delay, with ``controller.delay_aware``."""
    if not cfg.get("controller", {}).get("delay_aware", False):
        return 0
    if kind != "dlqr":
        raise ConfigError(f"controller.delay_aware needs controller.type = 'dlqr' (a design at the sample rate), not {kind!r}")
    return cfg.get("actuator", {}).get("delay_samples", 0)


def run(config, name: str | None = None) -> ExperimentRun:
    """Build an experiment, simulate it and evaluate its ``[expect]`` checks."""
    return run_setup(build(config, name))


def run_setup(setup: Setup) -> ExperimentRun:
    """Simulate a built experiment (:func:`build`) and evaluate its ``[expect]`` checks."""
    result = simulate(setup.sim_plant, setup.x0, seed=setup.seed, **setup.loop)
    result.meta["experiment"] = setup.config
    if setup.sim_plant is not setup.plant:
        result.meta["plant_parameters"] = setup.sim_plant.params.values
    notes = design_warnings(setup) + _first_sample_saturation(setup, result)
    result.meta["warnings"] = notes
    ident = _identify(setup, result) if "identify" in setup.config else None
    return ExperimentRun(setup.name, result, setup.design_model, setup.controller, setup.observer,
                         _checks(setup.config.get("expect", {}), result, setup, ident), ident, setup.plant, notes)


def design_warnings(setup: Setup) -> list[str]:
    """What is legal in a built experiment but almost certainly wrong: closed-loop or observer
    poles outside the stable region (left half-plane; unit disc for discrete designs), observer
    poles slower than the closed loop's, sliding-mode gains ``C3`` below their Theorem 1 bounds."""
    notes = []
    ctrl = setup.controller.balance if isinstance(setup.controller, Supervisor) else setup.controller
    decay = {}  # slowest decay rate (1/s) of the closed loop and of the observer error

    def check(what: str, ev, dt):
        ev = np.asarray(ev, complex)
        rate = -ev.real if dt is None else -np.log(np.maximum(np.abs(ev), 1e-300)) / dt
        bad = ev[rate <= 0]
        if bad.size:
            where = "right half-plane" if dt is None else "outside the unit circle"
            notes.append(f"{what} poles {np.round(bad, 4).tolist()} are in the {where}: unstable")
        decay[what] = float(rate.min())

    if getattr(ctrl, "closed_loop_eigenvalues", None) is not None:
        check("closed-loop", ctrl.closed_loop_eigenvalues, getattr(ctrl, "dt", None))
    obs = setup.observer
    if hasattr(obs, "error_eigenvalues"):
        check("observer", obs.error_eigenvalues(), obs.dt)
    if "closed-loop" in decay and "observer" in decay and 0 < decay["observer"] < decay["closed-loop"]:
        notes.append(f"the observer error decays at {decay['observer']:.3g} 1/s, slower than the closed loop "
                     f"({decay['closed-loop']:.3g} 1/s): the controller acts on a lagging estimate")
    info = getattr(obs, "info", {}) or {}
    if "theorem1_bounds" in info:
        low = [i for i, (c3, b) in enumerate(zip(info["C3"], info["theorem1_bounds"])) if c3 <= b]
        if low:
            notes.append(f"sliding-mode C3 channels {low} are below their Theorem 1 bounds "
                         f"{[round(info['theorem1_bounds'][i], 4) for i in low]}: convergence is not guaranteed")
    return notes


def _first_sample_saturation(setup: Setup, result) -> list[str]:
    """A balancing controller (no swing-up) that saturates the actuator at its first sample."""
    if isinstance(setup.controller, Supervisor) or not result.u.shape[0]:
        return []
    lo, hi = (np.asarray(result.meta.get(k, np.full(result.u.shape[1], np.nan)), float) for k in ("u_min", "u_max"))
    u0 = result.u[0]
    hit = [f"{n} = {u0[j]:.4g} (limits [{lo[j]:.4g}, {hi[j]:.4g}])" for j, n in enumerate(result.input_names)
           if u0[j] <= lo[j] + 1e-12 or u0[j] >= hi[j] - 1e-12]
    if not hit:
        return []
    return [f"the controller saturates the actuator at the first sample: {', '.join(hit)}; the linear design's "
            "guarantees do not hold from this initial state"]


def _identify(setup: Setup, result) -> dict:
    """Friction fits per measured joint from the recorded run, B §4.3 (see ``identify_from_log``)."""
    ident = setup.config["identify"]
    obs = setup.observer
    if obs is None or getattr(obs, "wc", 0) <= 0:
        raise ConfigError("[identify] needs a sliding-mode observer with an uncertainty filter (observer.wc > 0)")
    window = ident.get("window", [result.t[0], result.t[-1]])
    if len(window) != 2 or not window[0] < window[1]:
        raise ConfigError(f"identify.window = {window!r}: must be [t_start, t_end] with t_start < t_end")
    model = ident.get("model", "coulomb-viscous")
    log = identify_from_log(obs, result.t, result.y, result.u, model, window=window,
                            bounded=ident.get("bounded", False), smooth=float(ident.get("smooth", 400.0)),
                            min_speed=float(ident.get("min_speed", 0.05)))
    truth = friction_truth(setup.sim_plant, setup.loop.get("friction"), model)
    return {j: {"fit": log.fits[j], "truth": truth.get(j), "log": log} for j in log.fits}


def _supervisor(su: dict, plant, balance, dt: float, act: dict):
    """Energy swing-up handing over to ``balance`` inside its estimated region of attraction."""
    missing = [k for k in ("kE", "limit") if k not in su]
    if missing:
        raise ConfigError(f"swing_up needs {', '.join(missing)}")
    swing = energy_swing_up(plant, kE=float(su["kE"]), limit=float(su["limit"]), kp=float(su.get("kp", 0.0)),
                            kd=float(su.get("kd", 0.0)), pfl=su.get("pfl", False),
                            energy=su.get("energy", "unactuated"), actuated=su.get("actuated"),
                            pendulum=su.get("pendulum"), target=su.get("target"))
    roa = None
    if "rho" in su:
        rho = float(su["rho"])
    else:
        limits = Saturation.from_config({"actuator": act})  # the loop's own saturation, however the file gives it
        if getattr(balance, "S", None) is None:
            raise ConfigError("swing_up without rho needs an LQR balancing controller: its Riccati solution P "
                              "measures the region of attraction")
        roa = estimate_roa(balance.S, balance.x_eq, converges(plant, balance, dt=dt, u_limits=limits),
                           cyclic=swing.cyclic(plant.nx), samples=su.get("roa_samples", 64),
                           seed=su.get("roa_seed", 0), margin=float(su.get("roa_margin", 0.8)))
        rho = roa.rho
    return supervisor(swing, balance, rho, hysteresis=float(su.get("hysteresis", 2.0)), roa=roa)


def _observer_model(plant, obs: dict):
    """The plant an observer copies: the nominal one, or without its friction (``model_friction = false``)."""
    return plant if obs.get("model_friction", True) else without_friction(plant)


def _sliding_mode(plant, obs: dict):
    nq = len(plant.output_names)
    if "pole" in obs:
        if "C1" in obs or "C2" in obs:
            raise ConfigError("observer: give either pole or C1 and C2, not both")
        C1, C2 = gains_from_pole(float(obs["pole"]), nq)
    elif "C1" in obs and "C2" in obs:
        C1, C2 = (parse_matrix(obs[k], nq, f"observer.{k}") for k in ("C1", "C2"))
    else:
        raise ConfigError("observer: a sliding-mode observer needs pole (double error pole, rad/s) or C1 and C2")
    if "C3" not in obs:
        raise ConfigError("observer.C3 is required for a sliding-mode observer (Theorem 1 bound: B eq. 42)")
    C3 = parse_matrix(obs["C3"], nq, "observer.C3")
    return sliding_mode_observer(_observer_model(plant, obs), C1, C2, C3, wc=float(obs.get("wc", 0.0)),
                                 mu=obs.get("mu"), model_at=obs.get("model_at", "estimate"),
                                 continuous=obs.get("continuous", False), window=obs.get("window", 1),
                                 uncertainty_order=obs.get("uncertainty_order", "multiply-then-filter"))


def _per_joint(value, names, field: str) -> np.ndarray:
    v = as_numbers(value, field).reshape(-1)
    if v.size == 1:
        v = np.full(len(names), v[0])
    if v.size != len(names):
        raise ConfigError(f"{field} = {np.asarray(value).tolist()}: needs one value per {list(names)}")
    return v


def _uncertainty(u: dict, plant, t) -> np.ndarray:
    """``γ_j(t) = amplitude_j sin(2π frequency t)`` (N·m), B §3.4."""
    a = _per_joint(u.get("amplitude", 0.0), plant.output_names, "uncertainty.amplitude")
    f = float(u.get("frequency", 1.0))
    if not f > 0:
        raise ConfigError(f"uncertainty.frequency = {f!r}: must be > 0 Hz")
    return np.outer(np.sin(2 * np.pi * f * t), a)


EXCITATIONS = {"chirp": ("f0", "f1", "method"), "prbs": ("hold", "seed")}  # each type's own keys


def _excitation(e: dict, plant, t) -> np.ndarray:
    """Open-loop input (absolute) per input channel over ``[t0, t1]``: a chirp (B Fig. 21) or a PRBS."""
    kind = e.get("type", "chirp")
    own = EXCITATIONS[kind]
    needs = ("amplitude", *(k for k in own if k not in ("method", "seed")), "t0", "t1")
    missing = [k for k in needs if k not in e]
    if missing:
        raise ConfigError(f"excitation needs {', '.join(missing)} for type = {kind!r}")
    other = [k for k in e if k not in own and any(k in keys for keys in EXCITATIONS.values())]
    if other:
        raise ConfigError(f"excitation.{other[0]}: a {kind!r} excitation has no {other[0]} (its own keys: "
                          f"{', '.join(own)})")
    a = _per_joint(e["amplitude"], plant.input_names, "excitation.amplitude")
    seed = int(e.get("seed", 0))

    def signal(j, aj):
        if kind == "prbs":
            return prbs(t, aj, e["hold"], e["t0"], e["t1"], seed + j)
        return chirp(t, aj, e["f0"], e["f1"], e["t0"], e["t1"], e.get("method", "linear"))

    return np.column_stack([signal(j, aj) if aj > 0 else np.zeros_like(t) for j, aj in enumerate(a)])


def _disturbances(items: list, plant, duration: float, dt: float):
    """Impulsive generalized forces: ``impulse`` (N·m·s) spread over the sample period at ``t``."""
    if not items:
        return None
    N = int(round(duration / dt))
    W = np.zeros((N + 1, len(plant.output_names)))
    for i, item in enumerate(items):
        missing = [k for k in ("t", "joint", "impulse") if k not in item]
        if missing:
            raise ConfigError(f"disturbance[{i}] needs {', '.join(missing)}")
        if item.get("joint") not in plant.output_names:
            raise ConfigError(f"disturbance[{i}].joint = {item.get('joint')!r}: must be one of {list(plant.output_names)}")
        k = int(round(float(item["t"]) / dt))
        if not 0 <= k < N:
            raise ConfigError(f"disturbance[{i}].t = {item['t']!r}: must lie within the run [0, {duration}) s")
        W[k, plant.output_names.index(item["joint"])] += float(item["impulse"]) / dt
    return W


def _required(table: dict, key: str, where: str, what: str):
    if key not in table:
        raise ConfigError(f"{where}.{key} is required for {what}")
    return table[key]


def _plant(m: dict, field: str = "model.name"):
    """The plant a ``[model]`` table names; an error names the entry it comes from."""
    options = {"inductance": True} if m.get("inductance") else {}
    return resolve(m["name"], m.get("parameter_set"), m.get("variant"), labels={
        "name": field, "parameter_set": "model.parameter_set", "variant": "model.variant",
        "inductance": "model.inductance"}, **options)


def _checks(expect: dict, result, setup: Setup, ident: dict | None) -> list[Check]:
    checks = []
    nq = len(result.output_names)
    e = result.deviation()
    if "final_deviation_below" in expect:
        unit = ", ".join(dict.fromkeys(result.units[n] or "-" for n in result.state_names[:nq]))
        checks.append(Check(f"final |position deviation| ({unit})", float(np.abs(e[-1, :nq]).max()),
                            float(expect["final_deviation_below"])))
    if "max_input_below" in expect:
        checks.append(Check("max |input|", float(np.abs(result.u).max()), float(expect["max_input_below"]) + 1e-9))
    if "estimation_error_below" in expect:
        if result.xhat is None:
            raise ConfigError("expect.estimation_error_below needs an observer")
        if "estimation_error_after" in expect:
            after = result.t >= float(expect["estimation_error_after"])
            err = np.abs(result.x - result.xhat)[after, :nq].max()
            checks.append(Check(f"max |position estimation error| for t >= {expect['estimation_error_after']} s (rad)",
                                float(err), float(expect["estimation_error_below"])))
        else:
            err = np.abs(result.x - result.xhat)[-1]
            checks.append(Check("final |estimation error|", float(err.max()), float(expect["estimation_error_below"])))
    if "gamma_nrmse_below" in expect:
        if result.gamma_hat is None or "uncertainty" not in setup.config:
            raise ConfigError("expect.gamma_nrmse_below needs [uncertainty] and a sliding-mode observer with wc > 0")
        gamma = _uncertainty(setup.config["uncertainty"], setup.plant, result.t)
        k = result.t >= float(expect.get("gamma_from", 0.0))
        for j, name in enumerate(result.output_names):
            if np.ptp(gamma[k, j]) > 0:
                nrmse = np.sqrt(np.mean((result.gamma_hat[k, j] - gamma[k, j]) ** 2)) / np.ptp(gamma[k, j])
                checks.append(Check(f"NRMSE of gamma_hat on {name}", float(nrmse), float(expect["gamma_nrmse_below"])))
    if "settled_by" in expect:
        ch = expect.get("settle_channel", result.output_names[-1])
        if ch not in result.state_names:
            raise ConfigError(f"expect.settle_channel = {ch!r}: must be one of {list(result.state_names)}")

        band = np.deg2rad(float(expect.get("settle_band_deg", 2.0)))
        ts = settling_time(result.t, result.deviation()[:, result.state_names.index(ch)], band)
        checks.append(Check(f"time {ch} enters and stays within ±{np.rad2deg(band):g}° (s)", ts, float(expect["settled_by"])))
    if "bound_below" in expect:
        ch = expect.get("bound_channel", result.output_names[0])
        if ch not in result.state_names:
            raise ConfigError(f"expect.bound_channel = {ch!r}: must be one of {list(result.state_names)}")
        checks.append(Check(f"max |{ch}|", float(np.abs(result[ch]).max()), float(expect["bound_below"])))
    if "identified_within" in expect:
        if not ident:
            raise ConfigError("expect.identified_within needs an [identify] table")
        for j, item in ident.items():
            if item["truth"] is None:
                continue
            for k, true in item["truth"].items():
                if true > 0:
                    rel = abs(item["fit"].parameters[k] - true) / true
                    checks.append(Check(f"relative error of {k} on {j}", float(rel), float(expect["identified_within"])))
    return checks
