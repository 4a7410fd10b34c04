"""The experiment file's one declaration: every table and key with its type, SI unit, default and meaning.

:func:`pendulab.io.config.validate` checks files against it, ``pendulab schema experiment`` prints its
JSON Schema and docs/schema.md is generated from it (:func:`reference_page`, with the parameter and
mechanism files' declarations). The loop's blocks declare their own ``[sensors]`` and ``[actuator]``
entries (``Block.schema``), merged in here.
"""

from __future__ import annotations

from pendulab.errors import ConfigError, unknown_key_error
from pendulab.estimation.model_observer import MODEL_AT, UNCERTAINTY_ORDERS
from pendulab.io.config import FRACTION, NONNEGATIVE, NUMBER, POSITIVE, SEED, SPREAD, Key, Mapping, Rule, markdown, one_of
from pendulab.params import GENERIC, declaration
from pendulab.sim.blocks import REGISTRY
from pendulab.systems import get_system
from pendulab.systems.mechanism import MECHANISM

MATRIX = (str, NUMBER, list)  # "100*diag(25, 25, 1, 1)", a number (times I), or nested lists
PER_CHANNEL = (NUMBER, list)  # one value for every channel, or one per channel

MODEL = {
    "name": Key(str, "a system's name (`pendulab models`), the path of a mechanism file, or a printed linear model"),
    "parameter_set": Key(str, "a shipped parameter set's name, or the path of a parameter file (default: the "
                         "system's first set)"),
    "variant": Key(str, "model variant (default: the parameter set's own)"),
    "inductance": Key(bool, "keep the DC motor's current as a state (armature inductance L)", "", False),
    "perturbation": Key(NUMBER, "simulate a plant whose masses, inertias and friction are drawn in ±perturbation "
                        "(relative; lengths kept) while every design uses the nominal set", "", rule=SPREAD),
    "perturbation_seed": Key(int, "seed of the perturbation's draw", "", 0, rule=SEED),
    "parameters": Key(Mapping(NUMBER), "values that replace the set's, name = number in SI units (only names the "
                      "model's equations use)"),
}

SIMULATION = {
    "duration": Key(NUMBER, "length of the run", "s", 5.0),
    "sample_rate": Key(NUMBER, "rate of the sampled loop (sensors, observer, controller)", "Hz", 1000.0),
    "substeps": Key(int, "integrator steps of the plant per sample", "", 1),
    "initial_state": Key(list, "the plant's initial state x0 (angles in angle_unit; default: zeros)", "SI or deg"),
    "angle_unit": Key(str, "unit of the angles in initial_state and observer.initial_estimate: 'rad' or 'deg'", "",
                      "rad"),
    "record_every": Key(int, "keep every n-th sample in the result (the run itself is unchanged)", "", 1),
    "seed": Key(int, "seed of the sensor noise (default: a fresh seed, recorded in the result)", rule=SEED),
}

DESIGN = {
    "at": Key((str, list), "operating point of the linear design: a named equilibrium or a state vector (rad)", "",
              "upright"),
    "model": Key(str, "design on another model (e.g. a printed linear model) than the simulated one"),
}

CONTROLLER = {
    "type": Key(str, "'lqr', 'dlqr' (the continuous cost on the ZOH model at the sample rate), 'place', 'pfl' (partial "
                "feedback linearization around the LQR gain) or 'none'", "", "none"),
    "Q": Key(MATRIX, "LQR state weight: an expression such as '100*diag(25, 25, 1, 1)', a number or a matrix", "",
             1.0),
    "R": Key(MATRIX, "LQR input weight", "", 1.0),
    "poles": Key(list, "closed-loop poles of a 'place' design", "rad/s"),
    "delay_aware": Key(bool, "a 'dlqr' design on the state augmented with the actuator.delay_samples commands in "
                       "flight (it feeds them back too)", "", False),
}

OBSERVER = {
    "type": Key(str, "'luenberger', 'nonlinear-luenberger', 'sliding-mode' or 'none'", "", "none"),
    "poles": Key(list, "observer poles (Luenberger designs)", "rad/s"),
    "discrete": Key(bool, "design the Luenberger gain on the sampled model", "", False),
    "predict": Key(bool, "Luenberger: predict across the measurement delay (sensors.delay_samples) with the inputs "
                   "applied since, so the estimate is of the state now", "", False),
    "initial_estimate": Key(list, "the observer's initial estimate (angles in simulation.angle_unit; default: the "
                            "measured positions, zero rates)", "SI or deg"),
    "feedback": Key(str, "what the controller feeds back: 'estimate' or 'state' (the plant's true state; default: "
                    "'estimate' with an observer)"),
    "pole": Key(NUMBER, "sliding-mode: double error pole that sets C1 and C2", "rad/s"),
    "C1": Key(MATRIX, "sliding-mode: gain on the output error (instead of pole)"),
    "C2": Key(MATRIX, "sliding-mode: gain on the integral of the output error (instead of pole)"),
    "C3": Key(MATRIX, "sliding-mode: switching gain, above the uncertainty bound (thesis B eq. 42)"),
    "wc": Key(NUMBER, "sliding-mode: cut-off of the uncertainty filter (0: no uncertainty estimate)", "rad/s", 0.0),
    "mu": Key(PER_CHANNEL, "sliding-mode: the uncertainty bound μ per joint for the Theorem 1 check of C3 (thesis B; "
              "a warning when C3 is below it; default: no check)"),
    "model_at": Key(str, "where the model copy evaluates M, C, G: 'estimate', 'measured' or 'plant'", "",
                    "estimate", rule=one_of(*MODEL_AT)),
    "continuous": Key(bool, "integrate the model copy with the plant's stages (an analog observer)", "", False),
    "window": Key(int, "sliding-mode: samples averaged by the uncertainty estimate", "", 1),
    "uncertainty_order": Key(str, "sliding-mode: low-pass the force −M̂ C3 sign(e1) ('multiply-then-filter') or "
                             "C3 sign(e1), then × −M̂ ('filter-then-multiply', thesis B eq. 50)", "",
                             "multiply-then-filter", rule=one_of(*UNCERTAINTY_ORDERS)),
    "model_friction": Key(bool, "the observer's model copy includes the plant's friction", "", True),
    "compensate": Key(bool, "PFL: cancel the observer's uncertainty estimate", "", False),
}

EXPECT = {
    "final_deviation_below": Key(NUMBER, "check: final |position − operating point|, every coordinate", "rad or m"),
    "max_input_below": Key(NUMBER, "check: largest |u| over the run", "input units"),
    "estimation_error_below": Key(NUMBER, "check: final |x − x̂| (or after estimation_error_after)", "SI"),
    "estimation_error_after": Key(NUMBER, "start of the window of estimation_error_below", "s"),
    "gamma_nrmse_below": Key(NUMBER, "check: NRMSE of the uncertainty estimate against the induced [uncertainty]"),
    "gamma_from": Key(NUMBER, "start of the window of gamma_nrmse_below", "s", 0.0),
    "identified_within": Key(NUMBER, "check: relative error of the [identify] fit against the simulated friction"),
    "settle_channel": Key(str, "state of the settled_by check (default: the last measured coordinate)"),
    "settle_band_deg": Key(NUMBER, "band of the settled_by check", "deg", 2.0),
    "settled_by": Key(NUMBER, "check: time settle_channel enters and stays within ±settle_band_deg", "s"),
    "bound_channel": Key(str, "signal of the bound_below check (default: the first measured coordinate)"),
    "bound_below": Key(NUMBER, "check: largest |bound_channel| over the run", "SI"),
    "on_time_above": Key(NUMBER, "check of `pendulab rig run` (real time): the fraction of samples answered before "
                         "their deadline, neither late nor lost (default 0.99)", "", rule=FRACTION),
}

SWING_UP = {
    "kE": Key(NUMBER, "energy-pumping gain", "", rule=POSITIVE),
    "limit": Key(NUMBER, "the swing-up's own input limit", "input units", rule=POSITIVE),
    "kp": Key(NUMBER, "arm-centring proportional gain", "", 0.0, rule=NONNEGATIVE),
    "kd": Key(NUMBER, "arm-centring derivative gain", "", 0.0, rule=NONNEGATIVE),
    "pfl": Key(bool, "pump energy through partial feedback linearization", "", False),
    "actuated": Key((str, list), "the joint(s) that pump (default: the first position)"),
    "pendulum": Key(str, "the joint whose energy is pumped (default: the first position not actuated)"),
    "target": Key((NUMBER, list), "where kp holds each actuated joint (default 0; a pendubot's shoulder: upright)",
                  "rad or m"),
    "energy": Key(str, "what the law regulates: 'unactuated' (the model's energy less the arm's own kinetic "
                  "energy), 'pendulum' (the pendulum's alone, the actuated joints held still: a cart, a wheel) or "
                  "'total' (the model's: an acrobot, a pendubot)", "", "unactuated",
                  rule=one_of("unactuated", "pendulum", "total")),
    "rho": Key(NUMBER, "hand-over level of the LQR's Lyapunov function x'Sx (default: estimated region of "
               "attraction)", rule=POSITIVE),
    "hysteresis": Key(NUMBER, "the supervisor hands back when x'Sx exceeds hysteresis·rho", "", 2.0,
                      rule=Rule(lambda v: v >= 1, ">= 1 (rho_out = hysteresis · rho_in)")),
    "roa_samples": Key(int, "rollouts of the region-of-attraction estimate", "", 64,
                       rule=Rule(lambda v: v >= 1, "a whole number >= 1")),
    "roa_seed": Key(int, "seed of the region-of-attraction estimate", "", 0, rule=SEED),
    "roa_margin": Key(NUMBER, "fraction of the estimated region used for the hand-over", "", 0.8, rule=FRACTION),
}

UNCERTAINTY = {
    "amplitude": Key(PER_CHANNEL, "amplitude of the induced uncertainty γ(t) per joint (thesis B §3.4)", "N m", 0.0),
    "frequency": Key(NUMBER, "frequency of γ(t) = amplitude sin(2π frequency t)", "Hz", 1.0),
}

EXCITATION = {
    "type": Key(str, "open-loop input signal: 'chirp' (a swept sine) or 'prbs' (random ±amplitude steps)", "",
                "chirp", rule=one_of("chirp", "prbs")),
    "amplitude": Key(PER_CHANNEL, "amplitude per input", "input units"),
    "f0": Key(NUMBER, "chirp: start frequency", "Hz"),
    "f1": Key(NUMBER, "chirp: end frequency", "Hz"),
    "hold": Key(NUMBER, "prbs: time between possible switches", "s", rule=POSITIVE),
    "seed": Key(int, "prbs: seed of the sequence (each input its own: seed + input index)", "", 0, rule=SEED),
    "t0": Key(NUMBER, "start time", "s"),
    "t1": Key(NUMBER, "end time", "s"),
    "method": Key(str, "frequency sweep: 'linear', 'quadratic', 'logarithmic' or 'hyperbolic' (scipy chirp)", "",
                  "linear"),
}

IDENTIFY = {
    "model": Key(str, "friction model fitted from the recorded run: 'coulomb-viscous' or 'dahl'", "",
                 "coulomb-viscous"),
    "bounded": Key(bool, "bounded least squares (parameters >= 0)", "", False),
    "window": Key(list, "[t_start, t_end] of the fit (default: the whole run)", "s"),
    "smooth": Key(NUMBER, "cut-off of the speed estimate's smoothing", "rad/s", 400.0),
    "min_speed": Key(NUMBER, "samples slower than this are left out of a Coulomb fit", "rad/s", 0.05),
}

DISTURBANCE = {
    "t": Key(NUMBER, "time of the impulse (applied over one sample)", "s"),
    "joint": Key(str, "the coordinate it acts on"),
    "impulse": Key(NUMBER, "impulse of the generalized force", "N m s"),
}

MONTECARLO = {
    "n": Key(int, "rollouts", "", 100),
    "seed": Key(int, "seed of the draws", "", 0, rule=SEED),
    "spread": Key(NUMBER, "relative spread of the drawn parameters, U(1 − spread, 1 + spread)", "", 0.2),
    "vary": Key(list, "the units of the parameters that are drawn (default: 'kg' and 'kg m^2': masses and "
                "inertias)"),
    "channel": Key(str, "the state whose settling decides success (default: the last measured coordinate)"),
    "threshold_deg": Key(NUMBER, "a rollout fails when |channel| leaves this band after settle_from", "deg", 2.0),
    "settle_from": Key(NUMBER, "start of the success window (default: half the run)", "s"),
    "band_deg": Key(NUMBER, "settling band of the ITAE and settling-time metrics", "deg", 1.0),
    "worst": Key(int, "worst rollouts replayed and saved in full", "", 3),
    "chunk": Key(int, "rollouts per task", "", 250),
}

TUNE = {
    "n": Key(int, "ensemble size of every evaluation", "", 32),
    "seed": Key(int, "seed of the ensemble (default: [montecarlo] seed)", rule=SEED),
    "spread": Key(NUMBER, "relative spread of the ensemble (default: [montecarlo] spread)"),
    "iterations": Key(int, "trials of the search (ensemble evaluations)", "", 60),
    "quantile": Key(NUMBER, "objective: this quantile of the ITAE instead of its mean, in (0, 1]"),
    "q_bounds": Key(list, "[low, high] of log10 of each Q entry", "", [-3.0, 6.0]),
    "r_bounds": Key(list, "[low, high] of log10 of each R entry", "", [-3.0, 3.0]),
}


def _with_blocks(table: str, own: dict) -> dict:
    merged = dict(own)
    for block in REGISTRY:  # each block declares the experiment-file entries that configure it
        merged.update(block.schema.get(table, {}))
    return merged


EXPERIMENT = {
    "name": Key(str, "the experiment's name (default: the file's)"),
    "description": Key(str, "what it shows (listed by `pendulab experiments`)"),
    "source": Key(str, "where it comes from (a thesis section, a paper)"),
    "model": Key(MODEL, "the plant: a system and its parameter set (required)"),
    "simulation": Key(SIMULATION, "the run: duration, rate, initial state (required)"),
    "design": Key(DESIGN, "where the linear designs linearize"),
    "controller": Key(CONTROLLER, "the balancing controller"),
    "observer": Key(OBSERVER, "the state observer"),
    "actuator": Key(_with_blocks("actuator", {}), "the actuator's blocks: saturation, input delay, PWM, dead zone, "
                    "current limit"),
    "sensors": Key(_with_blocks("sensors", {}), "the sensors' blocks: encoders, missed counts, noise, measurement "
                   "delay"),
    "link": Key(_with_blocks("link", {}), "the host ↔ board link: lost commands and the board's watchdog"),
    "expect": Key(EXPECT, "the checks the run must pass"),
    "swing_up": Key(SWING_UP, "energy swing-up under a supervisor that hands over to the controller"),
    "uncertainty": Key(UNCERTAINTY, "an induced uncertainty γ(t) on the joints (thesis B §3.4)"),
    "excitation": Key(EXCITATION, "an open-loop input added to the controller's"),
    "friction": Key(Mapping(dict), "joint friction per coordinate, e.g. q1 = { model = 'dahl', sigma0 = 1.0, fc = 0.03 } "
                    "(docs/observers.md)"),
    "identify": Key(IDENTIFY, "friction identification from the recorded run (needs a sliding-mode observer)"),
    "disturbance": Key([DISTURBANCE], "impulsive generalized forces, one [[disturbance]] table each"),
    "montecarlo": Key(MONTECARLO, "defaults of `pendulab montecarlo`"),
    "tune": Key(TUNE, "defaults of `pendulab tune`"),
}


def entry(name: str, where: str) -> tuple[str, str, object]:
    """``(table, key, type)`` of the experiment-file entry ``table.key``, or of a bare ``key`` when one table
    alone has it; an unknown one is a ConfigError that starts with ``where`` and suggests the nearest."""
    tables = {t: k.type for t, k in EXPERIMENT.items() if isinstance(k.type, dict)}
    if "." in name:
        table, key = name.split(".", 1)
        if table not in tables:
            raise unknown_key_error(ConfigError, where, table, list(tables))
    else:
        owners = [t for t, keys in tables.items() if name in keys]
        if len(owners) != 1:
            raise ConfigError(f"{where}: {name!r} is in " + (f"the tables {owners}: name one, e.g. "
                              f"{owners[0]}.{name}" if owners else "no table of the experiment"))
        table, key = owners[0], name
    if key not in tables[table]:
        raise unknown_key_error(ConfigError, f"{where} in [{table}]", key, list(tables[table]))
    return table, key, tables[table][key].type


FORMATS = ("experiment", "parameters", "mechanism")


def file_format(kind: str, model: str | None = None) -> tuple[str, dict, str]:
    """``(title, declaration, description)`` of one of :data:`FORMATS` (``parameters``: of the system ``model``,
    with its parameters by name, or of any system)."""
    if kind == "experiment":
        return "pendulab experiment file", EXPERIMENT, "An experiment: plant, design, loop and checks (docs/schema.md)."
    if kind == "mechanism":
        return "pendulab mechanism file", MECHANISM, "An open-chain mechanism (docs/mechanisms.md)."
    if model is None:
        return "pendulab parameter file", GENERIC, "A parameter set: value, unit and source per parameter."
    return f"pendulab parameter file of {model}", declaration(get_system(model)), \
        f"A parameter set of {model}: value, unit and source per parameter."


def reference_page() -> str:
    """docs/schema.md: every table and key of the three file formats."""
    parts = ["# File formats\n\n"
             "Every table and key of pendulab's TOML files, with its type, SI unit, default and meaning. This page "
             "is generated from the declarations the files are checked against (`pendulab.experiment.schema`, "
             "`pendulab.params`, `pendulab.systems.mechanism`); `pendulab schema experiment|parameters|mechanism` "
             "prints each as a JSON Schema, for editors that check TOML against one: with taplo or VS Code's Even "
             "Better TOML, write `pendulab schema experiment > experiment.schema.json` and start the file with "
             "`#:schema ./experiment.schema.json`. A default left empty means the key is required, or computed "
             "as its meaning says.\n"]
    for kind, heading in (("experiment", "Experiment files"), ("parameters", "Parameter files"),
                          ("mechanism", "Mechanism files")):
        title, decl, doc = file_format(kind)
        extra = (" `pendulab schema parameters --model SYSTEM` adds each parameter of SYSTEM by name, with its unit."
                 if kind == "parameters" else "")
        parts.append(f"## {heading}\n\n{doc}{extra}\n\n" + markdown(decl))
    return "\n".join(parts)
