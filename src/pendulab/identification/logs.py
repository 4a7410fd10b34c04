"""A model against a recorded run: validation (the model replays the run's input) and identification of the
parameters a thesis had to assume (bounded least squares on the replay's error).

**Validation** (:func:`validate`): the model is simulated from the run's initial state (recorded positions,
rates from a local quadratic fit of the first samples) with the recorded input held over each sample
period, and each measured channel is compared as MATLAB's ``compare`` does: the fit
``100 (1 − ‖y − ŷ‖ / ‖y − mean(y)‖)`` %, with the largest deviation and when it happens. With ``horizon``
the replay restarts from the record every ``horizon`` seconds (a prediction over that horizon: an unstable
plant, balanced in the record, diverges in a free replay). A log that logs the motor current ``i`` (A) is
compared on it too, ``i = (V − ke q̇)/R`` of the replay.

**Identification** (:func:`identify`): the named parameters minimize the replay's error over every channel
(each scaled by its spread), positive (fitted as the logarithm of each value over the set's: a weakly felt one
cannot stick at a bound of 0), by SciPy's ``least_squares``; the Jacobian at the optimum gives 95 % intervals
and the correlation matrix, widened where the residuals are correlated over time (Newey–West), which the
least-squares intervals take for white noise. A parameter the record does not determine (its interval
wider than its value) is refused: on a Furuta pendulum without inductance the arm's viscous friction d1,
the motor's bm and the back-EMF through ``km ke/R`` act only as their sum, and only a logged current
separates ke; a record that nothing excites determines nothing.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pendulab.errors import ConfigError, PendulabError, SimulationError
from pendulab.identification.excitation import prbs

CONFIDENCE = 1.959963984540054  # two-sided 95 % of the normal distribution


@dataclass(frozen=True)
class Record:
    """A recorded run: uniform instants ``t`` (s), measured positions ``y`` (one column per measured output),
    inputs ``u``, when logged the motor current ``i`` (A), and ``missing``: the samples whose measurement was
    lost (their ``y`` is the last one held; fits and initial states leave them out)."""

    t: np.ndarray
    y: np.ndarray
    u: np.ndarray
    outputs: tuple[str, ...]
    current: np.ndarray | None = None
    missing: np.ndarray | None = None

    @property
    def kept(self) -> np.ndarray:
        """The samples that were measured."""
        return np.ones(self.t.size, bool) if self.missing is None else ~self.missing

    def __post_init__(self):
        dt = np.diff(self.t)
        if not np.allclose(dt, dt[0], rtol=1e-6, atol=0):
            k = int(np.argmax(np.abs(dt - dt[0])))
            raise ConfigError(f"t, row {k + 1}: step {dt[k]:.6g} s differs from the first {dt[0]:.6g} s: the replay "
                              "needs uniformly sampled records")

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0])


def read_record(path, plant, inputs=None, outputs=None, current: str | None = None) -> Record:
    """A :class:`Record` from a CSV log: ``t``, the input columns (default: the model's input names, or
    ``<input>_applied`` where the log has them, as ``rig_log.csv`` does), the measured positions (default:
    ``<name>_meas``, else ``<name>``, of the model's measured outputs) and an optional current. A sample whose
    measurement was lost (``lost`` = 1 in a rig log, or an empty cell) is kept as missing, its last measurement
    held; one whose input or time is missing is an error."""
    from pendulab.io.records import check_record, measured_columns, read_columns  # deferred: with the record

    cols = read_columns(path, ("t",))
    if inputs is None:
        applied = [f"{n}_applied" for n in plant.input_names]
        inputs = tuple(applied if all(a in cols for a in applied) else plant.input_names)
    inputs = tuple(inputs)
    names = tuple(outputs) if outputs else tuple(measured_columns(cols, plant.output_names))
    absent = [n for n in (*names, *inputs) if n not in cols]
    if absent:
        raise ConfigError(f"{path}: missing column(s) {absent}; the header is {list(cols)}")
    y = np.column_stack([cols[n] for n in names])
    missing = ~np.all(np.isfinite(y), axis=1) | (cols["lost"] != 0 if "lost" in cols else False)
    if missing.all():
        raise ConfigError(f"{path}: every sample of {list(names)} is missing")
    first = int(np.argmax(~missing))
    for k in range(y.shape[0]):  # a missing sample holds the last measurement (before the first: the first)
        if missing[k]:
            y[k] = y[k - 1] if k > first else y[first]
    t, y, u = check_record(cols["t"], y, np.column_stack([cols[n] for n in inputs]),
                           names=(f"outputs {list(names)}", f"inputs {list(inputs)}"), where=str(path))
    names = tuple(n.removesuffix("_meas") for n in names) if not outputs else names
    if len(names) != len(plant.output_names):
        raise ConfigError(f"--outputs {list(names)}: {plant.name} measures {len(plant.output_names)} channels "
                          f"{list(plant.output_names)}")
    i = None
    if current:
        cols = read_columns(path, ("t", current))
        i = check_record(cols["t"], cols[current][:, None], names=(f"current {current!r}",), where=str(path))[1][:, 0]
    return Record(t, y, u, names, i, missing if missing.any() else None)


def step_log(plant, path, duration: float = 8.0, dt: float = 1e-3, amplitude: float = 3.0, hold: int = 100,
             angle_noise: float = 1e-4, current_noise: float = 5e-3, seed: int = 1) -> Path:
    """A log as a rig would record it, for trying :func:`validate` and :func:`identify` without one: ``plant``
    from rest, driven by ±``amplitude`` (V) random steps held ``hold`` samples; the angles with ``angle_noise``
    (rad) and the motor current ``i`` (A, with ``current_noise``) in a CSV of columns ``t, V, <q>_meas, i``."""
    from pendulab.io.outputs import atomic_write  # deferred: with the file
    from pendulab.sim import simulate  # deferred: the simulation loads Numba

    t = np.arange(int(round(duration / dt)) + 1) * dt
    rng = np.random.default_rng(seed)
    V = amplitude * np.repeat(rng.choice([-1.0, 1.0], size=t.size // hold + 1), hold)[: t.size] * (t > 0.05)
    r = simulate(plant, np.zeros(plant.nx), duration=duration, dt=dt, u_ff=V[:, None], name="log")
    y = r.y + rng.normal(0, angle_noise, r.y.shape)
    i = _current(plant, Record(t, r.y, r.u, plant.output_names), r.x) + rng.normal(0, current_noise, t.size)
    header = ",".join(["t [s]", "V [V]", *[f"{n}_meas [rad]" for n in plant.output_names], "i [A]"])
    atomic_write(Path(path), lambda f: np.savetxt(f, np.column_stack([t, r.u[:, 0], y, i]), delimiter=",",
                                                   header=header, comments="", fmt="%.12g"))
    return Path(path)


def initial_state(plant, record: Record, start: int = 0) -> np.ndarray:
    """Positions at sample ``start``; rates from a quadratic fit of the 11 samples from there (the measured ones)."""
    window = np.arange(start, min(start + 11, record.t.size))
    window = window[record.kept[window]]
    if window.size < 3:
        raise ConfigError("the record needs at least 3 measured samples from its start to estimate the initial rates")
    tt = record.t[window] - record.t[start]
    rates = np.polyfit(tt, record.y[window], 2)[1]
    x0 = np.zeros(plant.nx)
    nq = plant.C.shape[0]
    measured = [int(np.argmax(row)) for row in plant.C]
    x0[measured] = record.y[start]
    x0[[m + nq for m in measured]] = rates
    return x0


AUTO_HORIZON = 0.2  # s: validate's restart interval when a free replay of the log cannot follow it


def observer_states(plant, record: Record) -> np.ndarray | None:
    """The model's own estimate of the state at every sample: a nonlinear Luenberger observer (the model's copy,
    poles about twice its fastest linear mode, at the named equilibrium nearest the log) run over the record. None
    when the model has no named equilibrium or the observer does not follow the log."""
    from pendulab.analysis.linearize import linearize  # deferred: with the replay
    from pendulab.estimation.model_observer import nonlinear_luenberger  # deferred: with the replay
    from pendulab.sim.replay import observe  # deferred: with the replay

    if not getattr(plant, "equilibria", None):
        return None
    measured = [int(np.argmax(row)) for row in plant.C]
    y = record.y[record.kept]

    def distance(x_eq):
        d = y - x_eq[measured]
        return float(np.abs(np.angle(np.exp(1j * d))).mean())  # angles wrap

    at = min(plant.equilibria, key=lambda name: distance(plant.equilibria[name]))
    try:
        lin = linearize(plant, at)
        fastest = float(np.abs(np.linalg.eigvals(lin.A)).max())
        base = float(np.clip(2.0 * fastest, 10.0, 0.2 / record.dt))  # fast enough, slow enough for encoder noise
        poles = [-base * (1 + 0.125 * k) for k in range(plant.nx)]
        xhat = observe(nonlinear_luenberger(plant, lin, poles), record.t, record.y, record.u).xhat
    except (PendulabError, np.linalg.LinAlgError):
        return None
    return xhat if np.all(np.isfinite(xhat)) else None


def replay(plant, record: Record, horizon: float | None = None, x0=None, starts=None) -> tuple[np.ndarray, np.ndarray]:
    """``(ŷ, x)``: the model's outputs and states at the record's instants, the record's input held per period;
    restarted from the record every ``horizon`` s (None: one free replay, from ``x0`` if given), at the state
    ``starts`` gives for each sample (an estimate; default: positions and rates fitted from the samples)."""
    from pendulab.sim import simulate  # deferred: the simulation loads Numba

    N = record.t.size
    step = N if horizon is None else max(1, int(round(horizon / record.dt)))
    yh, xs = np.empty_like(record.y), np.empty((N, plant.nx))
    for a in range(0, N - 1, step):
        b = min(a + step, N - 1)
        if a == 0 and x0 is not None:
            start = x0
        elif starts is not None:
            start = starts[a]
        else:
            start = initial_state(plant, record, a)
        res = simulate(plant, start, duration=(b - a) * record.dt, dt=record.dt,
                       u_ff=record.u[a:b + 1], name="replay")
        yh[a:b + 1], xs[a:b + 1] = res.y, res.x
    return yh, xs


def fit_percent(y: np.ndarray, yhat: np.ndarray, kept=None) -> np.ndarray:
    """MATLAB ``compare``'s fit per channel: ``100 (1 − ‖y − ŷ‖ / ‖y − mean(y)‖)`` %, over the ``kept`` samples."""
    if kept is not None:
        y, yhat = y[kept], yhat[kept]
    spread = np.linalg.norm(y - y.mean(axis=0), axis=0)
    return 100.0 * (1.0 - np.linalg.norm(y - yhat, axis=0) / np.where(spread > 0, spread, np.inf))


def _current(plant, record: Record, x: np.ndarray) -> np.ndarray:
    """The motor current the replay draws, ``(V − ke q̇)/R`` (no inductance)."""
    v = plant.params.values
    j = plant.input_names.index("V")
    joint = int(np.argmax(np.abs(plant.compiled.input_matrix(np.zeros(plant.nx), plant.p)[:, j])))
    return (record.u[:, j] - v["ke"] * x[:, plant.C.shape[0] + joint]) / v["R"]


@dataclass
class Validation:
    """Per channel: fit (%), largest |deviation| and its time; the record and the replay."""

    channels: tuple[str, ...]
    fit: np.ndarray
    max_deviation: np.ndarray
    at: np.ndarray
    t: np.ndarray
    y: np.ndarray
    yhat: np.ndarray
    model: str
    horizon: float | None = None
    skipped: int = 0  # samples left out: their measurement was lost
    starts: str = "fitted"  # where the restarts begin: "fitted" (positions, rates from a fit) or "observer"
    why: str = ""  # why the horizon is what it is, when validate chose it

    def passed(self, min_fit: float) -> bool:
        return bool(np.all(self.fit >= min_fit))

    def as_dict(self, min_fit: float | None = None) -> dict:
        d = {"model": self.model, "samples": int(self.t.size), "skipped_samples": self.skipped, "horizon_s": self.horizon,
             "restart_states": self.starts, **({"horizon_reason": self.why} if self.why else {}),
             "channels": {c: {"fit_percent": float(f), "max_deviation": float(m), "at_s": float(a)}
                          for c, f, m, a in zip(self.channels, self.fit, self.max_deviation, self.at)}}
        if min_fit is not None:
            d.update(min_fit_percent=min_fit, passed=self.passed(min_fit))
        return d


def validate(plant, record: Record, horizon: float | None = None, x0=None, estimate: bool = False,
             auto: bool = False, starts=None) -> Validation:
    """The model replaying the record (see the module doc). ``estimate``: restarts begin at the model's own
    observer's estimate (:func:`observer_states`, or ``starts`` if it was computed already) instead of
    positions and fitted rates. ``auto`` (with no
    ``horizon``): a free replay that leaves the admissible states or cannot follow the log (a fit below
    −100 %: the motion is unstable open loop, a balancing run) becomes predictions over :data:`AUTO_HORIZON`."""
    if auto and horizon is None:
        try:
            free = validate(plant, record, None, x0)
            if free.fit.min() >= -100.0:
                return free
        except SimulationError:
            pass
        v = validate(plant, record, AUTO_HORIZON, None, estimate=True, starts=starts)
        v.why = (f"a free replay cannot follow this log (unstable open loop: a balancing run?); predictions over "
                 f"{AUTO_HORIZON:g} s")
        return v
    if not (estimate and horizon is not None):
        starts = None
    elif starts is None:
        starts = observer_states(plant, record)
    try:
        yh, x = replay(plant, record, horizon, x0, starts)
    except SimulationError as e:
        raise SimulationError(f"validate: the replay of {plant.describe()} left the admissible states ({e}); "
                              "try --horizon") from e
    y, names = record.y, list(record.outputs)
    if record.current is not None:
        y, yh, names = np.column_stack([y, record.current]), np.column_stack([yh, _current(plant, record, x)]), \
            names + ["i"]
    kept = record.kept & np.all(np.isfinite(yh), axis=1)  # measured, and predicted
    dev = np.where(kept[:, None], np.abs(y - yh), 0.0)
    k = np.argmax(dev, axis=0)
    return Validation(tuple(names), fit_percent(y, yh, kept), dev.max(axis=0), record.t[k], record.t, y, yh,
                      plant.describe(), horizon, int((~record.kept).sum()), "observer" if starts is not None else
                      "fitted")


HORIZONS = (0.05, 0.1, 0.2, 0.5)  # s: the horizons validate reports its fits over, besides its own


def fits_by_horizon(plant, record: Record, horizons=HORIZONS, starts=None) -> dict:
    """The fit per channel of predictions over each horizon (from the model's own estimate, ``starts`` if
    computed already), and of the free replay (``"free"``; NaN where a replay leaves the admissible states):
    how far ahead the model predicts."""
    starts = observer_states(plant, record) if starts is None else starts
    out = {}
    for h in (*horizons, None):
        try:
            v = validate(plant, record, h, estimate=True, starts=starts)
            out["free" if h is None else f"{h:g}"] = dict(zip(v.channels, map(float, v.fit)))
        except SimulationError:
            names = (*record.outputs, *(("i",) if record.current is not None else ()))
            out["free" if h is None else f"{h:g}"] = dict.fromkeys(names, float("nan"))
    return out


@dataclass
class Identified:
    """Fitted values with 95 % intervals, their correlation, and the fit before and after."""

    names: tuple[str, ...]
    values: np.ndarray
    ci95: np.ndarray
    correlation: np.ndarray
    nominal: np.ndarray
    fit_before: Validation
    fit_after: Validation
    notes: list = field(default_factory=list)
    warnings: list = field(default_factory=list)  # why the values may not be what the log says (--strict: exit 1)

    def as_dict(self) -> dict:
        return {"parameters": {n: {"value": float(v), "ci95": float(c), "nominal": float(p)}
                               for n, v, c, p in zip(self.names, self.values, self.ci95, self.nominal)},
                "correlation": self.correlation.tolist(), "fit_before": self.fit_before.as_dict(),
                "fit_after": self.fit_after.as_dict(), "notes": self.notes, "warnings": self.warnings}


def identify(plant, record: Record, names=("Jm", "bm", "d1", "d2", "ke"), horizon: float = 0.25) -> Identified:
    """Bounded least squares of ``names`` on the replay's error: first on replays restarted every ``horizon`` s
    (a smooth cost from any start), then on the free replay with the initial state fitted too (the record's
    noisy estimate of it biases a long replay), each channel weighted by its own residual noise; intervals from
    the last Jacobian."""
    from scipy.optimize import least_squares  # deferred: SciPy submodules load on use

    ps = plant.params
    _check_names(plant, names)
    if not np.any(np.ptp(record.u, axis=0) > 1e-9 * max(1.0, float(np.abs(record.u).max()))):
        raise ConfigError(f"the record's input {list(plant.input_names)} never changes: nothing excites the dynamics "
                          "to identify")
    nominal = np.array([ps.values[n] for n in names])
    scale = np.where(nominal > 0, nominal, 1e-6)
    y = record.y if record.current is None else np.column_stack([record.y, record.current])
    kept = record.kept[:, None]
    spread = np.maximum(np.std(y[record.kept], axis=0), 1e-12)
    x0 = initial_state(plant, record)
    estimates = observer_states(plant, record)  # the coarse fit's restarts: rates from quantized angles mislead it
    nq = plant.C.shape[0]
    measured = [int(np.argmax(row)) for row in plant.C]
    free = measured + [m + nq for m in measured]  # the initial positions and rates, fitted with the parameters
    p = len(names)

    def model_at(theta):
        return plant.model.plant(ps.with_values(**dict(zip(names, scale * np.exp(theta[:p])))))

    def errors(theta, h):
        start = x0.copy()
        start[free] = theta[p:] if theta.size > p else x0[free]
        try:
            return np.where(kept, validate(model_at(theta), record, h, None if h else start, estimates is not None,
                                           starts=estimates).yhat - y, 0.0)
        except (SimulationError, ConfigError):
            return np.full(y.shape, 1e3 * spread)

    def residual(theta, h, weight):
        return (errors(theta, h) / weight).ravel()

    first = least_squares(residual, np.zeros(p), diff_step=1e-4, args=(horizon, spread))
    sol = least_squares(residual, np.r_[first.x, x0[free]], diff_step=1e-4, args=(None, spread))
    # each channel weighted by its own residual noise, so the intervals use the noise the record has
    noise = np.maximum(np.sqrt(np.mean(errors(sol.x, None)[record.kept] ** 2, axis=0)), 1e-9 * spread)
    sol = least_squares(residual, sol.x, diff_step=1e-4, args=(None, noise))
    s2 = 2 * sol.cost / max(int(record.kept.sum()) * y.shape[1] - sol.x.size, 1)
    jtj = sol.jac.T @ sol.jac
    try:
        bread = np.linalg.inv(jtj)
    except np.linalg.LinAlgError:
        bread = np.full((sol.x.size, sol.x.size), np.inf)
    cov = s2 * bread[:p, :p]
    sd = np.sqrt(np.maximum(np.diag(cov), 0))
    with np.errstate(invalid="ignore"):
        widened = np.sqrt(np.maximum(np.diag(_correlated(sol.jac, sol.fun, bread, record)), 0))[:p] / sd
    widen = np.where(widened > CORRELATED, widened, 1.0)
    cov, sd = cov * np.outer(widen, widen), sd * widen
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(sd, sd)
    values = scale * np.exp(sol.x[:p])
    ci = CONFIDENCE * sd * values  # sd is of log(value): d value = value d log(value)
    loose = [k for k in range(p) if not ci[k] < abs(values[k])]
    if loose:
        k, partner, r = _least_determined(loose, corr, jtj[:p, :p] if np.isinf(bread).all() else None)
        raise ConfigError(
            f"--fit {list(names)}: the record does not determine {names[k]} (95 % interval ±{ci[k]:.3g} around "
            f"{values[k]:.3g}" + (f"; correlation {r:+.4f} with {names[partner]}" if partner is not None else "")
            + "): excite the motion more (--propose FILE writes an experiment that does), fit fewer parameters (on "
            "the Furuta pendulum d1, bm and the back-EMF km ke/R act only as their sum), or log the motor current "
            "(--current) to separate ke")
    fitted = model_at(sol.x)
    start = x0.copy()
    start[free] = sol.x[p:]
    before, after = validate(plant, record), validate(fitted, record, None, start)
    return Identified(tuple(names), values, ci, corr, nominal, before, after, fitted.params.notes(),
                      _doubts(record, before, after, dict(zip(names, widen))))


def _check_names(plant, names) -> None:
    unknown = [n for n in names if n not in plant.params.values]
    if unknown:
        raise ConfigError(f"--fit {list(names)}: {unknown} are not parameters of {plant.name} "
                          f"({list(plant.params.values)})")


def _least_determined(loose, corr, singular=None) -> tuple[int, int | None, float]:
    """``(k, partner, correlation)``: the parameter the record determines least, among the ``loose`` ones, and the
    one it moves with. ``singular``: the parameters' block of a singular JᵀJ, whose null direction names both
    (correlation ±1)."""
    if singular is not None:
        null = np.linalg.eigh(singular)[1][:, 0]
        k, partner = (int(j) for j in np.argsort(-np.abs(null))[:2]) if null.size > 1 else (int(loose[0]), None)
        return k, partner, 1.0 if partner is None else -float(np.sign(null[k] * null[partner]))
    k = loose[0]
    others = [j for j in range(corr.shape[0]) if j != k]
    partner = max(others, key=lambda j: abs(corr[k, j])) if others else None
    return k, partner, float(corr[k, partner]) if partner is not None else 1.0


CORRELATED = 1.5  # interval ratio (allowing for correlated residuals / assuming white ones) above which identify widens
CORRELATION_TIME = 0.05  # s: the lags over which identify allows residuals to be correlated


def _correlated(jac, residual, bread, record: Record) -> np.ndarray:
    """The covariance of the fitted values allowing for residuals correlated over :data:`CORRELATION_TIME`
    (Newey–West: the Jacobian's scores per sample, Bartlett weights), where the least-squares one
    ``s² (JᵀJ)⁻¹`` takes them as white noise."""
    n = record.t.size
    score = (jac * residual[:, None]).reshape(n, -1, jac.shape[1]).sum(axis=1)
    lags = max(1, int(round(CORRELATION_TIME / record.dt)))
    meat = score.T @ score
    for lag in range(1, min(lags, n - 1) + 1):
        cross = score[lag:].T @ score[:-lag]
        meat += (1.0 - lag / (lags + 1.0)) * (cross + cross.T)
    return bread @ meat @ bread


def _doubts(record: Record, before: Validation, after: Validation, widened=None) -> list[str]:
    """What makes an identification doubtful: a replay of the fitted model that does not follow the log (a fit
    ≤ 0 %), a fit that predicts the log worse than the set it started from (the log does not excite what was
    fitted, or the replay cannot follow it), residuals correlated over time
    (``widened``: the factor each interval was widened by for it), and samples the log lost (the intervals
    assume a complete record)."""
    doubts = []
    lost_track = [f"{c} {a:.1f} %" for c, a in zip(after.channels, after.fit) if not a > 0]
    if lost_track:
        doubts.append(f"the fitted model's replay does not follow the log ({', '.join(lost_track)}: worse than its "
                      "mean; a closed-loop log, balanced where the model alone is unstable?): the values say "
                      "nothing; fit an open-loop log (--propose FILE writes an experiment for one)")
    wide = {n: w for n, w in (widened or {}).items() if w > 1.0}
    if wide:
        doubts.append("the fit's residuals are correlated over time, not the white noise of encoder quantization: "
                      "the 95 % intervals are widened for it (" + ", ".join(f"{n} {w:.1f}×" for n, w in wide.items())
                      + "); the model or the logged input misses something (a PWM or a lost command the log does "
                      "not show, friction the model lacks)")
    worse = [f"{c} {b:.1f} % → {a:.1f} %" for c, b, a in zip(after.channels, before.fit, after.fit) if a < b]
    if worse:
        doubts.append(f"the fitted values predict the log worse than the set they started from ({', '.join(worse)}): "
                      "the log does not determine them; excite the motion (--propose FILE writes an open-loop "
                      "experiment that does) and fit again")
    lost = int((~record.kept).sum())
    if lost:
        doubts.append(f"the log lost {lost} of {record.t.size} measurements ({100 * lost / record.t.size:.1f} %): "
                      "they are left out, and the 95 % intervals take the rest as a complete record")
    return doubts


PROPOSAL_TEMPLATE = Path(__file__).parents[1] / "experiments" / "furuta-rig-identify.toml"
AMPLITUDES = (12.0, 8.0, 6.0, 4.0, 3.0, 2.0, 1.5, 1.0, 0.5)  # V: the PRBS levels an excitation proposal tries
SWING = np.radians(30.0)  # largest |q2| from hanging the proposal's PRBS may cause


def propose_excitation(plant, names, duration: float = 8.0, set_name: str | None = None, why: str = "") -> dict:
    """An open-loop experiment (furuta-rig-identify's, on ``plant``'s set) that excites ``names``: from hanging
    at rest, a PRBS switching every quarter period of the hanging pendulum's mode at most, of the largest of
    :data:`AMPLITUDES` whose simulated swing stays within :data:`SWING` of hanging (the model's linear range;
    the arm turns freely). ``why``: the reason, for its description."""
    from pendulab.analysis.linearize import linearize  # deferred: with the proposal
    from pendulab.io.config import read_toml  # deferred: with the proposal
    from pendulab.sim import simulate  # deferred: the simulation loads Numba

    _check_names(plant, names)
    eig = np.linalg.eigvals(linearize(plant, "hanging").A)
    omega = float(np.abs(eig.imag).max() or np.abs(eig).max())
    dt = 1e-3
    hold = max(round(np.pi / (2 * omega), 2), 5 * dt)
    t = np.arange(int(round(duration / dt)) + 1) * dt
    swing = plant.state_names.index("q2")
    for amplitude in AMPLITUDES:
        u = prbs(t, amplitude, hold, 0.05, duration)
        try:
            r = simulate(plant, np.zeros(plant.nx), duration=duration, dt=dt, u_ff=u[:, None], name="proposal")
        except SimulationError:
            continue
        peak = float(np.abs(r.x[:, swing]).max())
        if peak <= SWING:
            break
    else:
        raise ConfigError(f"--propose: no PRBS of {AMPLITUDES[-1]:g} V or more keeps {plant.describe()} within "
                          f"{np.degrees(SWING):.0f} deg of hanging; write the excitation by hand")
    cfg = read_toml(PROPOSAL_TEMPLATE)
    cfg["name"] = "furuta-identify-" + "-".join(names)
    cfg["description"] = (f"Proposed by `pendulab identify furuta` to determine {', '.join(names)}"
                          + (f" ({why})" if why else "") + f": from hanging at rest, a ±{amplitude:g} V PRBS switching "
                          f"every {hold:g} s at most (a quarter period of the hanging mode at "
                          f"{omega / (2 * np.pi):.2g} "
                          f"Hz), swinging the pendulum up to {np.degrees(peak):.0f} deg in the "
                          "model. Preview it with `pendulab simulate FILE`, record it with `pendulab rig run FILE`, "
                          "fit its rig_log.csv with `pendulab identify furuta`. The rig's hardware (PWM, encoders, "
                          "link) is furuta-rig's: change it to yours.")
    cfg["model"]["parameter_set"] = set_name or plant.params.name
    cfg["simulation"]["duration"] = float(duration)
    cfg["excitation"].update(amplitude=amplitude, hold=hold, t1=float(duration))
    cfg["expect"] = {"max_input_below": amplitude + 0.01}
    return cfg
