"""Experiment files: one TOML describes plant, design, loop and the checks the run must pass.

```toml
name = "furuta-lqr"
[model]       name = "furuta", parameter_set = "unam2020"      # or a linear model name
[simulation]  duration = 5.0, sample_rate = 1000.0, substeps = 1,
              initial_state = [0, 170, 0, 0], angle_unit = "deg", seed = 1
[design]      at = "upright", model = "furuta-thesis-2.52"      # model: optional design model
[controller]  type = "lqr" | "dlqr" | "place" | "none", Q = "100*diag(25,25,1,1)", R = 1, poles = [...]
[observer]    type = "luenberger" | "none", poles = [...], discrete = false,
              initial_estimate = [...], feedback = "estimate" | "state"
[actuator]    limit = 24.0            # or u_min = [...], u_max = [...]
[sensors]     encoder_ppr = 2000, decoding = 4, noise_std = 0.0
[expect]      final_deviation_below = 0.01, max_input_below = 24.0, estimation_error_below = 1e-3
[[disturbance]] t = 3.27, joint = "q3", impulse = 0.002   # N·m·s, applied over one sample
```
``[model] perturbation = 0.2, perturbation_seed = 7`` simulates a plant whose masses,
inertias and friction are drawn ±20 % (lengths kept) while every design uses the nominal
set; ``controller.type = "pfl"`` wraps the LQR gain in partial feedback linearization.
Angles in ``initial_state``/``initial_estimate`` are degrees when ``angle_unit = "deg"``
(positions and their rates, by name); everything else is SI.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from pendulab.errors import ConfigError
from pendulab.io.config import read_toml, validate

NUM = (int, float)
VALUE = (str, int, float, list)

SCHEMA = {
    "name": str,
    "description": str,
    "source": str,
    "model": {"name": str, "parameter_set": str, "variant": str, "inductance": bool,
              "perturbation": NUM, "perturbation_seed": int},
    "simulation": {
        "duration": NUM, "sample_rate": NUM, "substeps": int, "initial_state": list,
        "angle_unit": str, "seed": int,
    },
    "design": {"at": (str, list), "model": str},
    "controller": {"type": str, "Q": VALUE, "R": VALUE, "poles": list},
    "observer": {"type": str, "poles": list, "discrete": bool, "initial_estimate": list, "feedback": str},
    "actuator": {"limit": NUM, "u_min": (list, *NUM), "u_max": (list, *NUM)},
    "sensors": {"encoder_ppr": int, "decoding": int, "noise_std": (list, *NUM)},
    "expect": {"final_deviation_below": NUM, "max_input_below": NUM, "estimation_error_below": NUM},
    "disturbance": list,
    "montecarlo": {"n": int, "seed": int, "spread": NUM, "vary": list, "channel": str, "threshold_deg": NUM,
                   "settle_from": NUM, "band_deg": NUM, "worst": int, "chunk": int},
    "tune": {"n": int, "seed": int, "spread": NUM, "iterations": int, "quantile": NUM, "q_bounds": list,
             "r_bounds": list},
}
DISTURBANCE = {"t": NUM, "joint": str, "impulse": NUM}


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

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)


def shipped_experiments() -> list[str]:
    folder = resources.files("pendulab.experiments")
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def load(path_or_name) -> dict:
    """Read and validate an experiment file, or a shipped experiment by name."""
    path = Path(path_or_name)
    if not path.exists() and str(path_or_name) in shipped_experiments():
        data = tomllib.loads(resources.files("pendulab.experiments").joinpath(f"{path_or_name}.toml").read_text())
    else:
        data = read_toml(path)
    validate(data, SCHEMA)
    for key in ("model", "simulation"):
        if key not in data:
            raise ConfigError(f"experiment lacks the [{key}] table")
    return data


def _angles_to_rad(plant, values, unit: str, field: str) -> np.ndarray:
    v = np.asarray(values, dtype=float)
    if v.shape != (plant.nx,):
        raise ConfigError(f"{field} = {list(values)}: needs {plant.nx} values {list(plant.state_names)}")
    if unit == "rad":
        return v
    if unit != "deg":
        raise ConfigError(f"simulation.angle_unit = {unit!r}: must be 'rad' or 'deg'")
    angles = set(plant.output_names)
    mask = np.array([n in angles or n.removeprefix("d") in angles for n in plant.state_names])
    return np.where(mask, np.deg2rad(v), v)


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


def build(config, name: str | None = None) -> Setup:
    """Build plant, design and loop from an experiment (file, shipped name or validated dict)."""
    from pendulab.analysis.linearize import linearize
    from pendulab.control import dlqr, lqr, pfl, place
    from pendulab.estimation import luenberger
    from pendulab.io.matrices import parse_matrix
    from pendulab.sim import Encoder

    cfg = config if isinstance(config, dict) else load(config)
    name = name or cfg.get("name", "experiment")
    m = cfg["model"]
    if "name" not in m:
        raise ConfigError("model.name is required (a system such as 'furuta' or a linear model)")
    plant = _plant(m)
    sim_plant = plant
    if "perturbation" in m:
        if not hasattr(plant, "params") or plant.params is None:
            raise ConfigError(f"model.perturbation: {m['name']} is a linear model with no parameters to vary")
        sim_plant = plant.model.plant(plant.params.perturbed(float(m["perturbation"]), m.get("perturbation_seed", 0)))
    sim = cfg["simulation"]
    dt = 1.0 / float(sim.get("sample_rate", 1000.0))
    unit = sim.get("angle_unit", "rad")
    x0 = _angles_to_rad(plant, sim.get("initial_state", [0.0] * plant.nx), unit, "simulation.initial_state")

    ctrl_cfg = cfg.get("controller", {"type": "none"})
    obs_cfg = cfg.get("observer", {"type": "none"})
    needs_design = ctrl_cfg.get("type", "none") != "none" or obs_cfg.get("type", "none") != "none"
    design_model = controller = observer = None
    if needs_design:
        d = cfg.get("design", {})
        base = plant if "model" not in d else _plant({"name": d["model"]})
        at = d.get("at", "upright")
        design_model = linearize(base, at if isinstance(at, str) else np.asarray(at, float))
    kind = ctrl_cfg.get("type", "none")
    if kind in ("lqr", "dlqr", "pfl"):
        Q = parse_matrix(ctrl_cfg.get("Q", 1.0), plant.nx, "controller.Q")
        R = parse_matrix(ctrl_cfg.get("R", 1.0), plant.nu, "controller.R")
        controller = dlqr(design_model, Q, R, dt) if kind == "dlqr" else lqr(design_model, Q, R)
        if kind == "pfl":
            controller = pfl(plant, design_model, controller)
    elif kind == "place":
        controller = place(design_model, ctrl_cfg["poles"])
    elif kind != "none":
        raise ConfigError(f"controller.type = {kind!r}: must be 'lqr', 'dlqr', 'pfl', 'place' or 'none'")
    okind = obs_cfg.get("type", "none")
    if okind == "luenberger":
        if "poles" not in obs_cfg:
            raise ConfigError("observer.poles is required for a Luenberger observer")
        observer = luenberger(design_model, obs_cfg["poles"], dt=dt if obs_cfg.get("discrete", False) else None)
    elif okind != "none":
        raise ConfigError(f"observer.type = {okind!r}: must be 'luenberger' or 'none'")

    act = cfg.get("actuator", {})
    limits = None
    if "limit" in act:
        limits = (-float(act["limit"]), float(act["limit"]))
    elif "u_min" in act or "u_max" in act:
        limits = (act.get("u_min", -np.inf), act.get("u_max", np.inf))
    sens = cfg.get("sensors", {})
    encoder = Encoder(sens["encoder_ppr"], sens.get("decoding", 4)) if "encoder_ppr" in sens else None
    xhat0 = None
    if "initial_estimate" in obs_cfg:
        xhat0 = _angles_to_rad(plant, obs_cfg["initial_estimate"], unit, "observer.initial_estimate")
    duration = float(sim.get("duration", 5.0))
    loop = dict(
        duration=duration, dt=dt, substeps=sim.get("substeps", 1), controller=controller, observer=observer,
        feedback=obs_cfg.get("feedback"), u_limits=limits, encoder=encoder, noise_std=sens.get("noise_std", 0.0),
        xhat0=xhat0, disturbance=_disturbances(cfg.get("disturbance", []), plant, duration, dt), name=name,
    )
    return Setup(name, cfg, plant, sim_plant, x0, sim.get("seed"), loop, design_model, controller, observer)


def run(config, name: str | None = None) -> ExperimentRun:
    """Build an experiment, simulate it and evaluate its ``[expect]`` checks."""
    from pendulab.sim import simulate

    setup = build(config, name)
    result = simulate(setup.sim_plant, setup.x0, seed=setup.seed, **setup.loop)
    result.meta["experiment"] = setup.config
    if setup.sim_plant is not setup.plant:
        result.meta["plant_parameters"] = setup.sim_plant.params.values
    return ExperimentRun(setup.name, result, setup.design_model, setup.controller, setup.observer,
                         _checks(setup.config.get("expect", {}), result))


def _disturbances(items: list, plant, duration: float, dt: float):
    """Impulsive generalized forces: ``impulse`` (N·m·s) spread over the sample period at ``t``."""
    if not items:
        return None
    N = int(round(duration / dt))
    W = np.zeros((N + 1, len(plant.output_names)))
    for i, item in enumerate(items):
        if not isinstance(item, dict):
            raise ConfigError(f"disturbance[{i}] = {item!r}: must be a table with t, joint, impulse")
        validate(item, DISTURBANCE, f"disturbance[{i}]")
        if item.get("joint") not in plant.output_names:
            raise ConfigError(f"disturbance[{i}].joint = {item.get('joint')!r}: must be one of {list(plant.output_names)}")
        k = int(round(float(item["t"]) / dt))
        if not 0 <= k < N:
            raise ConfigError(f"disturbance[{i}].t = {item['t']!r}: must lie within the run [0, {duration}) s")
        W[k, plant.output_names.index(item["joint"])] += float(item["impulse"]) / dt
    return W


def _plant(m: dict):
    from pendulab.systems import resolve

    options = {"inductance": True} if m.get("inductance") else {}
    return resolve(m["name"], m.get("parameter_set"), m.get("variant"), **options)


def _checks(expect: dict, result) -> list[Check]:
    checks = []
    nq = len(result.output_names)
    e = result.deviation()
    if "final_deviation_below" in expect:
        checks.append(Check("final |position deviation| (rad)", float(np.abs(e[-1, :nq]).max()),
                            float(expect["final_deviation_below"])))
    if "max_input_below" in expect:
        checks.append(Check("max |input|", float(np.abs(result.u).max()), float(expect["max_input_below"]) + 1e-9))
    if "estimation_error_below" in expect:
        if result.xhat is None:
            raise ConfigError("expect.estimation_error_below needs an observer")
        err = np.abs(result.x - result.xhat)[-1]
        checks.append(Check("final |estimation error|", float(err.max()), float(expect["estimation_error_below"])))
    return checks
