"""Least-squares friction identification from (q̇, γ̂) records (thesis B eqs. 57–64).

- Coulomb + viscous: ``γ = fc sign(q̇) + fv q̇``, regressor ``Φ = [sign q̇, q̇]``.
- Dahl, trapezoidal discretization of ``γ̇ = σ0 q̇ − (σ0/fc) |q̇| γ``:
  ``γ_{k+1} − γ_k = T/2 [q̇_{k+1} + q̇_k, −(|q̇_{k+1}| γ_{k+1} + |q̇_k| γ_k)] · [σ0, σ0/fc]``.

Fits report standard errors, NRMSE and R²; ``bounded=True`` keeps the parameters
non-negative (``scipy.optimize.lsq_linear``: the thesis's unconstrained Dahl fit came out
negative). A singular or ill-conditioned ΦᵀΦ raises: the record lacks excitation. A fit that
runs but should not be trusted says why in :attr:`FrictionFit.warnings`: a parameter on its
bound, R² below :data:`MIN_R_SQUARED`, a condition number above :data:`WARN_CONDITION` (its
standard errors are then undefined, reported as NaN, never as 0), or a Dahl ``fc`` far above
every estimated friction force (the record never saturates, so ``fc`` is not identifiable).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pendulab.errors import ConfigError, unknown_key_error
from pendulab.estimation.filters import Butterworth
from pendulab.io.records import check_record, measured_columns, read_columns
from pendulab.sim.replay import observe

MAX_CONDITION = 1e10
WARN_CONDITION = 1e8  # of ΦᵀΦ (or JᵀJ): standard errors beyond this are not meaningful
MIN_R_SQUARED = 0.5
FC_RANGE = 100.0  # a Dahl fc above this many times the largest |γ̂| never acts within the record


@dataclass(frozen=True)
class FrictionFit:
    """Parameters by name with standard errors and fit quality."""

    model: str
    parameters: dict[str, float]
    stderr: dict[str, float]
    nrmse: float
    r_squared: float
    condition: float
    bounded: bool
    warnings: tuple[str, ...] = ()  # why the fit should not be trusted; empty when nothing is suspicious

    def as_dict(self) -> dict:
        return {"model": self.model, "parameters": self.parameters, "stderr": self.stderr, "nrmse": self.nrmse,
                "r_squared": self.r_squared, "condition": self.condition, "bounded": self.bounded,
                "warnings": list(self.warnings)}


def _checked(fit: FrictionFit, gamma, at_bound=()) -> FrictionFit:
    """``fit`` with its :attr:`~FrictionFit.warnings` (and undefined standard errors as NaN)."""
    notes = [f"{k} = {fit.parameters[k]:.3g} sits on its bound" for k in at_bound]
    stderr = dict(fit.stderr)
    if not fit.condition <= WARN_CONDITION:
        notes.append(f"ill-conditioned regressor (condition {fit.condition:.3g} > {WARN_CONDITION:.0e}): the record "
                     "does not determine every parameter; standard errors undefined")
        stderr = {k: float("nan") for k in stderr}
    stderr = {k: v if v > 0 else float("nan") for k, v in stderr.items()}  # an exact 0 is never a real error
    if not fit.r_squared >= MIN_R_SQUARED:
        notes.append(f"R² = {fit.r_squared:.3g} < {MIN_R_SQUARED}: the model explains little of the estimated friction")
    peak = float(np.max(np.abs(gamma))) if np.size(gamma) else 0.0
    if fit.model == "dahl" and not abs(fit.parameters["fc"]) <= FC_RANGE * max(peak, 1e-12):
        notes.append(f"fc = {fit.parameters['fc']:.3g} N·m is over {FC_RANGE:g} times the largest estimated friction "
                     f"({peak:.3g} N·m): the record never saturates, so fc is not identifiable")
    return FrictionFit(fit.model, fit.parameters, stderr, fit.nrmse, fit.r_squared, fit.condition, fit.bounded,
                       tuple(notes))


def _solve(Phi, y, names, bounded: bool):
    from scipy.optimize import lsq_linear  # deferred: SciPy submodules load on use

    G = Phi.T @ Phi
    cond = float(np.linalg.cond(G))
    if not np.isfinite(cond) or cond > MAX_CONDITION:
        raise ConfigError(f"regressor matrix Phi^T Phi has condition {cond:.3g} (> {MAX_CONDITION:.0e}): the record "
                          f"lacks excitation for {', '.join(names)}; move the joint in both directions over a range of speeds")
    if bounded:
        sol = lsq_linear(Phi, y, bounds=(0, np.inf))
        theta, on_bound = sol.x, tuple(n for n, a in zip(names, sol.active_mask) if a != 0)
    else:
        theta, on_bound = np.linalg.lstsq(Phi, y, rcond=None)[0], ()
    r = y - Phi @ theta
    dof = max(len(y) - len(theta), 1)
    cov = (r @ r / dof) * np.linalg.inv(G)
    nrmse = float(np.sqrt(np.mean(r**2)) / (np.ptp(y) if np.ptp(y) > 0 else 1.0))
    r2 = float(1 - (r @ r) / (((y - y.mean()) ** 2).sum() or 1.0))
    return theta, np.sqrt(np.diag(cov)), nrmse, r2, cond, on_bound


def fit_coulomb_viscous(t, qd, gamma, bounded: bool = False) -> FrictionFit:
    """``γ = fc sign(q̇) + fv q̇`` by least squares."""
    t, qd, gamma = check_record(t, qd, gamma, names=("qd", "gamma"))
    Phi = np.column_stack([np.sign(qd), qd])
    th, se, nrmse, r2, cond, on_bound = _solve(Phi, gamma, ("fc", "fv"), bounded)
    return _checked(FrictionFit("coulomb-viscous", {"fc": th[0], "fv": th[1]}, {"fc": se[0], "fv": se[1]}, nrmse, r2,
                                cond, bounded), gamma, on_bound)


def fit_dahl(t, qd, gamma, bounded: bool = False) -> FrictionFit:
    """Dahl ``σ0`` and ``fc`` from the trapezoidal regression of B eqs. 60–64 (θ = [σ0, σ0/fc])."""
    t, qd, gamma = check_record(t, qd, gamma, names=("qd", "gamma"))
    T = np.diff(t)
    Phi = np.column_stack([T / 2 * (qd[1:] + qd[:-1]), -T / 2 * (np.abs(qd[1:]) * gamma[1:] + np.abs(qd[:-1]) * gamma[:-1])])
    y = np.diff(gamma)
    th, se, nrmse, r2, cond, on_bound = _solve(Phi, y, ("sigma0", "sigma0/fc"), bounded)
    sigma0, ratio = th
    fc = sigma0 / ratio if ratio != 0 else np.inf
    # standard error of fc = σ0/ratio by first-order propagation
    fc_se = abs(fc) * np.sqrt((se[0] / sigma0) ** 2 + (se[1] / ratio) ** 2) if sigma0 and ratio else np.inf
    on_bound = tuple("fc" if n == "sigma0/fc" else n for n in on_bound)
    return _checked(FrictionFit("dahl", {"sigma0": sigma0, "fc": fc}, {"sigma0": se[0], "fc": fc_se}, nrmse, r2, cond,
                                bounded), gamma, on_bound)


def dahl_force(t, qd, sigma0: float, fc: float) -> np.ndarray:
    """Dahl friction ``σ0 z`` along a rate record, ``ż = q̇ − σ0 |q̇| z / fc`` solved exactly with
    each rate held until the next sample (z(t0) = 0)."""
    qd = np.asarray(qd, float)
    T = np.diff(t, append=t[-1])
    z = np.empty_like(qd)
    zk = 0.0
    for k in range(qd.size):
        z[k] = zk
        a = sigma0 * abs(qd[k]) / fc
        if a > 0:
            target = fc * np.sign(qd[k]) / sigma0
            zk = target + (zk - target) * np.exp(-a * T[k])
    return sigma0 * z


def fit_dahl_output_error(t, qd, gamma, start: FrictionFit, output_filter=None, mask=None) -> FrictionFit:
    """Dahl ``σ0``, ``fc`` by output error: simulate the model along the rates, pass it through
    the same ``output_filter`` as the estimate (so both are delayed and smoothed alike) and
    minimize the misfit over ``mask``, from the equation-error fit ``start``. Bounded > 0."""
    from scipy.optimize import least_squares  # deferred: SciPy submodules load on use

    t, qd, gamma = check_record(t, qd, gamma, names=("qd", "gamma"))
    mask = np.ones(t.size, bool) if mask is None else mask
    filt = output_filter or (lambda f: f)

    def residual(theta):
        return (filt(dahl_force(t, qd, theta[0], theta[1])) - gamma)[mask]

    x0 = np.array([abs(start.parameters["sigma0"]), abs(start.parameters["fc"])])
    x0 = np.where(np.isfinite(x0) & (x0 > 0), x0, [1.0, max(np.abs(gamma).max(), 1e-6)])
    sol = least_squares(residual, x0, bounds=([1e-9, 1e-9], [np.inf, np.inf]), x_scale="jac")
    r = sol.fun
    J = sol.jac
    dof = max(r.size - 2, 1)
    cov = (r @ r / dof) * np.linalg.pinv(J.T @ J)
    y = gamma[mask]
    nrmse = float(np.sqrt(np.mean(r**2)) / (np.ptp(y) if np.ptp(y) > 0 else 1.0))
    r2 = float(1 - (r @ r) / (((y - y.mean()) ** 2).sum() or 1.0))
    se = np.sqrt(np.diag(cov))
    on_bound = tuple(n for n, a in zip(("sigma0", "fc"), sol.active_mask) if a != 0)
    Js = J * sol.x  # relative sensitivities: the condition then does not depend on the parameters' units
    fit = FrictionFit("dahl", {"sigma0": float(sol.x[0]), "fc": float(sol.x[1])},
                      {"sigma0": float(se[0]), "fc": float(se[1])}, nrmse, r2, float(np.linalg.cond(Js.T @ Js)), True)
    return _checked(fit, y, on_bound)


FITS = {"coulomb-viscous": fit_coulomb_viscous, "dahl": fit_dahl}


def identify_friction(t, rates, gamma, model: str, joints, window=None, bounded: bool = False,
                      min_speed: float = 0.0) -> dict:
    """One fit per joint (columns of ``rates``, ``gamma``) over the time ``window`` [s, s].

    Coulomb + viscous fits leave out samples slower than ``min_speed`` (rad/s): a joint at
    rest holds whatever force keeps it there, not ``fc sign q̇``. Dahl fits use every sample
    of the window (the regression differences consecutive samples).
    """

    if model not in FITS:
        raise unknown_key_error(ConfigError, "friction model", model, list(FITS))
    t = np.asarray(t, float)
    rates, gamma = np.asarray(rates, float), np.asarray(gamma, float)
    check_window(window, t)
    k = np.ones(t.size, bool) if window is None else (t >= window[0]) & (t <= window[1])
    fits = {}
    for i, j in enumerate(joints):
        m = k & (np.abs(rates[:, i]) > min_speed) if model == "coulomb-viscous" else k
        if m.sum() < 3:
            raise ConfigError(f"joint {j}: only {int(m.sum())} samples in window {window} faster than "
                              f"min_speed = {min_speed} rad/s; the record lacks excitation")
        fits[j] = FITS[model](t[m], rates[m, i], gamma[m, i], bounded=bounded)
    return fits


def check_window(window, t) -> None:
    """Raise unless ``window`` (``None``, or ``(from, to)`` in s) is an interval with samples of ``t``."""
    if window is None:
        return
    a, b = (float(v) for v in window)
    if not (np.isfinite(a) and np.isfinite(b) and a < b):
        raise ConfigError(f"fit window --from {a:g} --to {b:g} s: must be finite with from < to")
    if b < t[0] or a > t[-1]:
        raise ConfigError(f"fit window [{a:g}, {b:g}] s: outside the record, which spans [{t[0]:g}, {t[-1]:g}] s")


@dataclass
class LogIdentification:
    """Friction identified from a recorded run: fits per joint and the signals they used."""

    fits: dict
    t: np.ndarray
    rates: np.ndarray  # rad/s, zero-phase differentiated positions
    gamma: np.ndarray  # N·m, zero-phase uncertainty estimate
    record: object  # ObserverRecord of the offline sliding-mode observer
    window: tuple | None = None  # the fit's time window (s)

    @property
    def in_window(self) -> np.ndarray:
        w = self.window
        return np.ones(self.t.size, bool) if w is None else (self.t >= w[0]) & (self.t <= w[1])

    def as_dict(self) -> dict:
        return {j: f.as_dict() for j, f in self.fits.items()}


def identify_from_log(observer, t, y, u, model: str, *, window=None, bounded: bool = False,
                      smooth: float = 400.0, min_speed: float = 0.05) -> LogIdentification:
    """Friction from recorded positions ``y`` and inputs ``u`` (B §4.3), offline.

    1. the positions are low-passed forward and backward at ``smooth`` rad/s (0: not at all):
       encoder quantization otherwise drives the high-gain observer's injection;
    2. the sliding-mode ``observer`` (a copy of the model without friction) runs over the
       record; its injection force, low-passed without delay, is γ̂ ≈ friction;
    3. the rates are the smoothed positions differentiated and low-passed the same way;
    4. per joint, least squares (:func:`identify_friction`); Dahl continues by output error
       (:func:`fit_dahl_output_error`) from the thesis's trapezoidal equation-error fit.
    """

    t, y, u = check_record(t, y, u, names=("positions", "inputs"))
    check_window(window, t)
    y = y.reshape(t.size, -1)
    if smooth < 0:
        raise ConfigError(f"smooth = {smooth!r}: the position pre-filter cut-off must be >= 0 rad/s (0: off)")
    ys = Butterworth(smooth).filter(t, y, zero_phase=True) if smooth > 0 else y
    record = observe(observer, t, ys, u)
    gamma = record.gamma_zero_phase()
    rates = Butterworth(observer.wc).filter(t, np.gradient(ys, t, axis=0), zero_phase=True)
    joints = observer.plant.output_names
    fits = identify_friction(t, rates, gamma, model, joints, window=window, bounded=bounded, min_speed=min_speed)
    if model == "dahl":  # the equation error regresses on the smoothed γ̂ itself: refine by output error
        lowpass = Butterworth(observer.wc)
        k = np.ones(t.size, bool) if window is None else (t >= window[0]) & (t <= window[1])
        fits = {j: fit_dahl_output_error(t, rates[:, i], gamma[:, i], fits[j], mask=k,
                                         output_filter=lambda f: lowpass.filter(t, f[:, None], zero_phase=True)[:, 0])
                for i, j in enumerate(joints)}
    return LogIdentification(fits, t, rates, gamma, record, None if window is None else tuple(window))


def friction_truth(plant, friction, model: str) -> dict:
    """The simulated plant's friction per joint in the fit's parameters: parameter-set ``fv``/``fc``
    plus library Viscous/Coulomb components, or the library's Dahl components."""
    out = {}
    for j in plant.output_names:
        comps = () if friction is None else friction.joints.get(j, ())
        if model == "coulomb-viscous":
            v = plant.params.values
            fv = v.get(f"fv{j[1:]}", 0.0) + sum(c.fv for c in comps if c.kind == "viscous")
            fc = v.get(f"fc{j[1:]}", 0.0) + sum(c.fc for c in comps if c.kind == "coulomb")
            out[j] = {"fc": fc, "fv": fv}
        else:
            dahl = [c for c in comps if c.kind == "dahl"]
            out[j] = {"sigma0": dahl[0].sigma0, "fc": dahl[0].fc} if dahl else None
    return out


def read_log(path, positions, inputs):
    """``(t, y, u)`` from a CSV log with a header: ``t``, each position (``<name>_meas`` preferred,
    as written by ``SimulationResult.save``) and each input; errors name the column and row."""
    cols = read_columns(path, ("t", *inputs))
    names = measured_columns(cols, positions)
    missing = [n for n in names if n not in cols]
    if missing:
        raise ConfigError(f"{path}: missing column(s) {missing}; the header is {list(cols)}")
    return check_record(cols["t"], np.column_stack([cols[n] for n in names]),
                        np.column_stack([cols[n] for n in inputs]),
                        names=(f"positions {names}", f"inputs {list(inputs)}"), where=str(path))
