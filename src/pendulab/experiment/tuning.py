"""Tuning: numeric parameters of an experiment searched against its Monte Carlo ensemble, with Optuna.

A tuned parameter (:class:`Param`, ``--param PATH=LOW:HIGH[:log]``) is a number of the experiment file:
``swing_up.kE``, ``actuator.limit``, an entry of a list (``observer.poles[0]``) or a diagonal entry of the
LQR's weights (``controller.Q[1]``). Every trial builds the experiment with the trial's values, so that its
designs follow (the LQR gain, the observer, the swing-up's region of attraction), and runs it over the same
drawn plants (common random numbers, drawn as ``pendulab montecarlo`` draws them), in one compiled batch on
all cores or on Dask. Objectives (:data:`OBJECTIVES`):

- ``success_rate``, maximized: the fraction of rollouts that pass the ensemble's success test;
- ``itae_mean``: the mean ITAE of the metric channel plus :data:`FAILURE_PENALTY` per failed fraction;
- ``itae_qNN``, ``catch_time_qNN`` (``NN`` in 1 … 100): that quantile over the ensemble of the ITAE or of the
  time into the settling band, a failed rollout counting as +inf; while it is inf the search sees
  ``FAILURE_PENALTY × (1 + failed fraction)``.

The search is Optuna's TPE (or CMA-ES), seeded: the same seed gives the same trials; trial 0 is the file's
own values when they lie within the bounds. Without ``--param`` the parameters are the LQR's diagonal Q and R
on a log scale (``[tune] q_bounds``, ``r_bounds``, log10) and the objective ``itae_mean``: the Q/R tuning of
earlier versions, whose bounded Nelder–Mead search Optuna's replaces.
"""

from __future__ import annotations

import copy
import math
import re
import time
from dataclasses import dataclass, field

import numpy as np

from pendulab.errors import ConfigError, DesignError, PendulabError
from pendulab.experiment import montecarlo as mc, runner
from pendulab.experiment.schema import entry
from pendulab.io.outputs import recorded_interrupt

FAILURE_PENALTY = 1000.0
SAMPLERS = ("tpe", "cmaes")
_PARAM = re.compile(r"^([A-Za-z_][\w.]*?)(?:\[(\d+)\])?=([^:]+):([^:]+)(?::(log))?$")
_QUANTILE = re.compile(r"^(itae|catch_time)_q(\d{1,3})$")
MATRICES = {("controller", "Q"): "nx", ("controller", "R"): "nu"}  # path -> the size its [i] indexes the diagonal of


@dataclass(frozen=True)
class Param:
    """One tuned number: ``table.key`` or ``table.key[i]`` of the experiment file, searched in [low, high]."""

    table: str
    key: str
    index: int | None
    low: float
    high: float
    log: bool = False
    whole: bool = False  # a whole number (an integer key: searched over the integers in [low, high])

    @property
    def name(self) -> str:
        return f"{self.table}.{self.key}" + ("" if self.index is None else f"[{self.index}]")

    @classmethod
    def parse(cls, text: str) -> "Param":
        """``PATH=LOW:HIGH`` or ``PATH=LOW:HIGH:log``; a bad one is a ConfigError naming it and the rule."""
        m = _PARAM.match(text.replace(" ", ""))
        if m is None:
            raise ConfigError(f"--param {text!r}: expected TABLE.KEY=LOW:HIGH or TABLE.KEY=LOW:HIGH:log (e.g. "
                              "swing_up.kE=10:1000:log; controller.Q[1]=1:1e4:log for a diagonal entry)")
        name, index, low, high, log = m.groups()
        table, key, kind = entry(name, f"--param {text!r}")
        try:
            lo, hi = float(low), float(high)
        except ValueError:
            raise ConfigError(f"--param {text!r}: bounds {low!r} and {high!r} must be numbers") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ConfigError(f"--param {text!r}: bounds must be finite with low < high")
        if log and lo <= 0:
            raise ConfigError(f"--param {text!r}: a log scale needs low > 0")
        kinds = kind if isinstance(kind, tuple) else (kind,)
        if not ({int, float, list} & set(kinds)) or (index is not None and list not in kinds) or \
                (index is None and not {int, float} & set(kinds)):
            raise ConfigError(f"--param {text!r}: [{table}] {key} is not a number" + (" list or matrix"
                                                                                     if index is not None else ""))
        if kind is int and not (lo.is_integer() and hi.is_integer()):
            raise ConfigError(f"--param {text!r}: [{table}] {key} is a whole number: give whole bounds")
        return cls(table, key, None if index is None else int(index), lo, hi, bool(log), kind is int)


def objective_of(name: str):
    """``(direction, statistic(rows) -> (value, searched))`` of objective ``name``: the value reported and the
    finite one the search sees."""
    if name == "success_rate":
        return "maximize", lambda rows: (float(_ok(rows).mean()),) * 2
    if name == "itae_mean":
        def itae_mean(rows):
            v = float(rows[:, mc.COLUMNS.index("itae")].mean() + FAILURE_PENALTY * (1.0 - _ok(rows).mean()))
            return v, v if math.isfinite(v) else FAILURE_PENALTY * 2
        return "minimize", itae_mean
    m = _QUANTILE.match(name)
    if m is None or not 1 <= int(m.group(2)) <= 100:
        raise ConfigError(f"--objective {name!r}: must be one of {', '.join(OBJECTIVES)} (itae_qNN and "
                          "catch_time_qNN take any NN from 1 to 100)")
    column, q = {"itae": "itae", "catch_time": "settling_time"}[m.group(1)], int(m.group(2)) / 100

    def quantile(rows):
        ok = _ok(rows)
        v = np.where(ok, rows[:, mc.COLUMNS.index(column)], np.inf)
        value = float(np.quantile(v, q, method="inverted_cdf"))
        return value, value if math.isfinite(value) else FAILURE_PENALTY * (2.0 - ok.mean())
    return "minimize", quantile


OBJECTIVES = ("success_rate", "itae_mean", "itae_q90", "catch_time_q90")


def _ok(rows: np.ndarray) -> np.ndarray:
    return rows[:, mc.COLUMNS.index("success")] > 0.5


@dataclass
class Trial:
    """One evaluated point: its values, the objective (reported, and as searched) and the ensemble's account."""

    number: int
    values: dict
    value: float
    searched: float
    success_rate: float
    itae_mean: float
    catch_time_median: float
    error: str = ""  # why the experiment could not be built with these values (then value is the worst)


@dataclass
class TuneResult:
    """A search's trials, its best one and the experiment file with the best values."""

    params: list
    objective: str
    direction: str
    trials: list
    best: Trial
    initial: Trial | None  # trial 0, the file's own values (None: outside the bounds)
    best_config: dict
    n: int
    seed: int
    sampler: str
    seconds: float
    interrupted: bool = False
    design: dict = field(default_factory=dict)  # the best trial's LQR (Q, R, K) when the controller is one

    def as_dict(self) -> dict:
        """``tune.json``."""
        def trial(t):
            return None if t is None else {"number": t.number, "values": t.values, "value": t.value,
                                           "success_rate": t.success_rate}

        return {"objective": self.objective, "direction": self.direction, "sampler": self.sampler,
                "params": [{"name": p.name, "low": p.low, "high": p.high, "log": p.log} for p in self.params],
                "best": trial(self.best), "initial": trial(self.initial), "cost": self.best.value,
                "initial_cost": None if self.initial is None else self.initial.value,
                "success_rate": self.best.success_rate, "evaluations": len(self.trials), "n": self.n,
                "seed": self.seed, "seconds": self.seconds, "interrupted": self.interrupted, **self.design}

    def columns(self) -> list[str]:
        return ["trial", "value", "searched", "success_rate", "itae_mean", "catch_time_median",
                *(p.name for p in self.params), "error"]

    def rows(self) -> list[list]:
        """``trials.csv``: one row per trial, in :meth:`columns` order."""
        return [[t.number, t.value, t.searched, t.success_rate, t.itae_mean, t.catch_time_median,
                 *(t.values[p.name] for p in self.params), t.error] for t in self.trials]


def default_params(cfg: dict, setup) -> list[Param]:
    """The Q/R tuning's parameters: every diagonal entry of the LQR's Q and R, log scale, within ``[tune]
    q_bounds`` and ``r_bounds`` (log10)."""
    if cfg.get("controller", {}).get("type") != "lqr":
        raise ConfigError("tune without --param tunes the LQR's Q and R: it needs controller.type = 'lqr' in the "
                          "experiment file (or give --param TABLE.KEY=LOW:HIGH)")
    t = cfg.get("tune", {})
    qb, rb = _log_bounds(t, "q_bounds", [-3.0, 6.0]), _log_bounds(t, "r_bounds", [-3.0, 3.0])
    lin = setup.design_model
    return [Param("controller", "Q", i, 10.0 ** qb[0], 10.0 ** qb[1], True) for i in range(lin.nx)] + \
           [Param("controller", "R", j, 10.0 ** rb[0], 10.0 ** rb[1], True) for j in range(lin.nu)]


def current_value(cfg: dict, p: Param, setup) -> float | None:
    """What the file (or, for an entry of Q or R, its design) gives ``p``; None when it does not give it."""
    if p.index is not None and (p.table, p.key) in MATRICES:
        M = getattr(_lqr(setup.controller), p.key, None)
        return None if M is None or p.index >= M.shape[0] else float(M[p.index, p.index])
    value = cfg.get(p.table, {}).get(p.key)
    if p.index is not None:
        return float(value[p.index]) if isinstance(value, list) and p.index < len(value) else None
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else None


def with_values(cfg: dict, params: list[Param], values: dict, setup) -> dict:
    """A copy of ``cfg`` with every parameter set to its value (a matrix entry sets the matrix in full)."""
    out = copy.deepcopy(cfg)
    for p in params:
        v = values[p.name]
        table = out.setdefault(p.table, {})
        if p.index is None:
            table[p.key] = v
        elif (p.table, p.key) in MATRICES:
            if not isinstance(table.get(p.key), list):
                table[p.key] = np.asarray(getattr(_lqr(setup.controller), p.key), float).tolist()
            table[p.key][p.index][p.index] = v
        else:
            if not isinstance(table.get(p.key), list) or p.index >= len(table[p.key]):
                raise ConfigError(f"--param {p.name}: [{p.table}] {p.key} is not a list of more than {p.index} "
                                  "values in this experiment")
            table[p.key] = list(table[p.key])
            table[p.key][p.index] = v
    return out


def tune(config, params: list[Param] | None = None, *, objective: str | None = None, trials: int | None = None,
         n: int | None = None, seed: int | None = None, sampler: str = "tpe", client=None,
         progress=None) -> TuneResult:
    """Search ``params`` (default: the LQR's Q and R, :func:`default_params`) minimizing or maximizing
    ``objective`` over ``trials`` trials of an ``n``-plant ensemble (the ``[tune]`` table gives defaults)."""
    import optuna  # deferred: loads on a tuning only

    cfg = config if isinstance(config, dict) else runner.load(config)
    t = cfg.get("tune", {})
    n = t.get("n", 32) if n is None else n
    trials = t.get("iterations", 60) if trials is None else trials
    for name, value, least in (("n", n, 1), ("trials", trials, 1)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < least:
            where = "--trials/--iterations or [tune] iterations" if name == "trials" else "--n or [tune] n"
            raise ConfigError(f"tune {name} = {value!r} ({where}): must be a whole number >= {least}")
    if sampler not in SAMPLERS:
        raise ConfigError(f"--sampler {sampler!r}: must be one of {', '.join(SAMPLERS)}")
    if objective is None:
        q = t.get("quantile")
        if q is not None and not (isinstance(q, (int, float)) and 0 < q <= 1):
            raise ConfigError(f"tune.quantile = {q!r}: must be in (0, 1]")
        objective = "itae_mean" if q is None else f"itae_q{round(100 * q)}"
    direction, statistic = objective_of(objective)
    spec = mc.spec_from_config(cfg, n=n, seed=seed if seed is not None else t.get("seed"), spread=t.get("spread"))
    setup = runner.build(cfg)
    params = params or default_params(cfg, setup)
    names = [p.name for p in params]
    if len(set(names)) != len(names):
        raise ConfigError(f"--param: {next(x for x in names if names.count(x) > 1)} is given twice")
    for p in params:
        if p.index is not None and (p.table, p.key) in MATRICES and current_value(cfg, p, setup) is None:
            M = getattr(_lqr(setup.controller), p.key, None)
            raise ConfigError(f"--param {p.name}: {cfg.get('name')} has " + (f"a {M.shape[0]} × {M.shape[1]} "
                              f"{p.key} (indices 0 to {M.shape[0] - 1})" if M is not None else f"no LQR {p.key}"))
        if p.index is not None and (p.table, p.key) not in MATRICES and current_value(cfg, p, setup) is None:
            raise ConfigError(f"--param {p.name}: [{p.table}] {p.key} is not a list of more than {p.index} values "
                              f"in {cfg.get('name')}")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    chosen = optuna.samplers.TPESampler(seed=spec.seed) if sampler == "tpe" else \
        optuna.samplers.CmaEsSampler(seed=spec.seed, warn_independent_sampling=False)
    study = optuna.create_study(direction=direction, sampler=chosen)
    distributions = {p.name: optuna.distributions.IntDistribution(int(p.low), int(p.high), log=p.log) if p.whole
                     else optuna.distributions.FloatDistribution(p.low, p.high, log=p.log) for p in params}
    own = {p.name: current_value(cfg, p, setup) for p in params}
    inside = all(v is not None and p.low <= v <= p.high for p, v in zip(params, own.values()))
    if inside:
        study.enqueue_trial(own)
    worst = 0.0 if direction == "maximize" else FAILURE_PENALTY * 2
    def evaluate(number: int, values: dict) -> Trial | None:
        """The trial of ``values`` over the ensemble; None when Ctrl-C stopped it."""
        try:
            res = mc.run(with_values(cfg, params, values, setup), spec, client=client)
        except (DesignError, ConfigError) as e:  # these values give no experiment (an LQR without a solution)
            return Trial(number, values, worst, worst, 0.0, math.nan, math.nan, str(e).splitlines()[0])
        if res.interrupted:
            return None
        value, searched = statistic(res.values)
        catch = res.column("settling_time")[res.column("success") > 0.5]
        return Trial(number, values, value, searched, float(_ok(res.values).mean()), float(res.column("itae").mean()),
                     float(np.median(catch)) if catch.size else math.inf)

    done, t0, interrupted = [], time.perf_counter(), False
    with recorded_interrupt() as stopped:  # Ctrl-C: the trial in flight is dropped, the finished ones kept
        for number in range(trials):
            trial = study.ask(distributions)
            try:
                row = evaluate(number, {p.name: (int if p.whole else float)(trial.params[p.name]) for p in params})
            except KeyboardInterrupt:
                row = None
            if row is None:
                study.tell(trial, state=optuna.trial.TrialState.FAIL)
            else:
                study.tell(trial, row.searched)
                done.append(row)
                if progress:
                    progress(number + 1, trials)
            if row is None or stopped():
                interrupted = True
                break
    if not done:
        raise PendulabError("tune: interrupted before its first trial finished; nothing to report")
    if all(t.error for t in done):
        raise ConfigError(f"tune: no trial's values gave an experiment ({len(done)} tried); the first: {done[0].error}")
    sign = -1.0 if direction == "maximize" else 1.0
    best = min(done, key=lambda x: (sign * x.searched, x.number))
    best_cfg = with_values(cfg, params, best.values, setup)
    best_cfg["description"] = (cfg.get("description", "") + f" Tuned by `pendulab tune` ({objective} "
                               f"{best.value:.6g} over {n} plants, {len(done)} trials, {sampler} seed {spec.seed}: "
                               + ", ".join(f"{k} = {v:.6g}" for k, v in best.values.items()) + ").").strip()
    return TuneResult(params, objective, direction, done, best, done[0] if inside else None, best_cfg, n,
                      spec.seed, sampler, time.perf_counter() - t0, interrupted, _design(best_cfg))


def _design(cfg: dict) -> dict:
    """The LQR of ``cfg`` (Q and R diagonals and K, for tune.json), or nothing when its controller is another."""
    if cfg.get("controller", {}).get("type") != "lqr":
        return {}
    c = _lqr(runner.build(cfg).controller)
    return {"Q_diag": np.diag(c.Q).tolist(), "R_diag": np.diag(c.R).tolist(), "K": np.asarray(c.K).tolist()}


def _lqr(controller):
    """The balancing state feedback of a controller (a supervisor's, or the controller itself)."""
    return getattr(controller, "balance", controller)


def _log_bounds(table: dict, key: str, default: list) -> list:
    """``[low, high]`` of ``[tune] key`` (log10 of the weights): two finite numbers, low < high."""
    value = table.get(key, default)
    if (not isinstance(value, list) or len(value) != 2 or any(isinstance(v, bool) or not isinstance(v, (int, float))
                                                               or not np.isfinite(v) for v in value)
            or not value[0] < value[1]):
        raise ConfigError(f"tune.{key} = {value!r}: must be [low, high], two finite numbers (log10 of the weights) "
                          "with low < high")
    return [float(v) for v in value]

