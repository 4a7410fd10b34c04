"""DC-motor characterization from the two bench tests of thesis F §3.2.1.

- Locked rotor (Table 3.2): with the shaft held, ``V = R i`` ⇒ armature resistance R (Ω).
- Static deflection (Table 3.3): a pendulum of known ``m g l`` on the shaft settles at φ
  with ``m g l sin φ = (km/R) V`` (F eq. 3.1) ⇒ torque-per-volt ``km/R`` (N·m/V).

Three ways to fit them (:data:`METHODS`): through the origin (the physics has no offset:
pendulab's own), affine, and the thesis's: the regressions that reproduce F's printed R and km/R
from the tables as closely as the printed digits allow (current on voltage with an intercept,
``R = 1/slope``; torque on voltage with an intercept). ``ke`` is not measured by the thesis: it is
derived from the nameplate rated point (Table 3.1: 24 V, 0.648 A, 3506 rpm) as
``ke = (V − R i)/ω``.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources

import numpy as np

from pendulab.errors import ConfigError
from pendulab.io.records import parse_columns

RATED_VOLTAGE = 24.0  # V, F Table 3.1
RATED_CURRENT = 0.648  # A, F Table 3.1
RATED_SPEED = 3506.0 * 2.0 * np.pi / 60.0  # rad/s, F Table 3.1


@dataclass(frozen=True)
class LineFit:
    """Least-squares line ``y = slope x (+ intercept)`` with standard errors and a 95 % interval."""

    slope: float
    slope_stderr: float
    intercept: float
    r_squared: float
    n: int
    dof: int  # residual degrees of freedom

    @property
    def slope_ci95(self) -> tuple[float, float]:
        """Student-t 95 % interval of the slope (computed on use: SciPy's special functions take a
        noticeable part of a second to import, which a parameter set read from these fits need not pay)."""
        from scipy.special import stdtrit  # deferred: SciPy submodules load on use

        t = stdtrit(self.dof, 0.975)
        return float(self.slope - t * self.slope_stderr), float(self.slope + t * self.slope_stderr)

    @classmethod
    def fit(cls, x: np.ndarray, y: np.ndarray, through_origin: bool = True) -> "LineFit":
        x, y = np.asarray(x, float), np.asarray(y, float)
        Phi = x[:, None] if through_origin else np.column_stack([x, np.ones_like(x)])
        theta, *_ = np.linalg.lstsq(Phi, y, rcond=None)
        resid = y - Phi @ theta
        dof = len(y) - Phi.shape[1]
        s2 = resid @ resid / dof if dof > 0 else np.nan  # no residual freedom: the error is undefined, not 0
        cov = s2 * np.linalg.inv(Phi.T @ Phi)
        ss_tot = (y**2).sum() if through_origin else ((y - y.mean()) ** 2).sum()
        return cls(float(theta[0]), float(np.sqrt(cov[0, 0])), 0.0 if through_origin else float(theta[1]),
                   float(1 - resid @ resid / ss_tot), len(y), dof)


METHODS = {
    "origin": "V = R i and tau = (km/R) V, through the origin (the physics has no offset)",
    "affine": "V = R i + c and tau = (km/R) V + c",
    "thesis": "i = V/R + c (the current regressed on the voltage, R = 1/slope) and tau = (km/R) V + c: "
              "the regressions that reproduce thesis F's printed R and km/R from its tables",
}


def read_table(name: str) -> dict[str, np.ndarray]:
    """A shipped CSV table (comment lines start with ``#``) as named columns."""
    return parse_columns(resources.files("pendulab.data").joinpath(name).read_text().splitlines(), name)


@dataclass(frozen=True)
class MotorCharacterization:
    """Results of both tests; ``resistance`` fits ``V = R i``, ``torque_per_volt`` fits τ = (km/R) V."""

    resistance: LineFit
    torque_per_volt: LineFit
    resistance_affine: LineFit
    torque_per_volt_affine: LineFit
    conductance_affine: LineFit  # i = V/R + c: the thesis's regression (slope 1/R)
    locked_current: np.ndarray
    locked_voltage: np.ndarray
    static_voltage: np.ndarray
    static_angle_deg: np.ndarray
    static_torque: np.ndarray

    @property
    def R(self) -> float:
        return self.resistance.slope

    @property
    def km(self) -> float:
        return self.torque_per_volt.slope * self.R

    @property
    def ke(self) -> float:
        return (RATED_VOLTAGE - self.R * RATED_CURRENT) / RATED_SPEED

    @property
    def mgl(self) -> float:
        """Gravity moment of the test pendulum, mean of ``τg / sin φ`` over Table 3.3 (N·m)."""
        return float(np.mean(self.static_torque / np.sin(np.deg2rad(self.static_angle_deg))))

    def _fits(self, method: str) -> tuple[LineFit, LineFit]:
        """The fits of R (or of 1/R, ``thesis``) and of km/R by ``method``."""
        if method == "thesis":
            return self.conductance_affine, self.torque_per_volt_affine
        return ((self.resistance, self.torque_per_volt) if method == "origin" else
                (self.resistance_affine, self.torque_per_volt_affine))

    def estimates(self, method: str) -> dict:
        """R (Ω), km/R (N·m/V) and km (N·m/A) by one of :data:`METHODS`, with 95 % intervals of R and km/R."""
        r, tv = self._fits(method)
        lo, hi = r.slope_ci95
        est = self.parameters(method)
        return {"R": est["R"], "R_ci95": [1.0 / hi, 1.0 / lo] if method == "thesis" else [lo, hi],
                "km_over_R": tv.slope, "km_over_R_ci95": list(tv.slope_ci95), "km": est["km"]}

    def parameters(self, method: str = "origin") -> dict[str, float]:
        """Values used by parameter sets that say ``from = "motor-characterization"`` (and ``method``): R, km,
        ke from the rated point with that R, m g l."""
        r, tv = self._fits(method)
        R = 1.0 / r.slope if method == "thesis" else r.slope
        ke = (RATED_VOLTAGE - R * RATED_CURRENT) / RATED_SPEED
        return {"R": R, "km": R * tv.slope, "ke": ke, "mgl": self.mgl}


def _checked(table: dict, columns: tuple, what: str) -> dict:
    """``table`` if its ``columns`` are there, finite, not constant, and at least 3 rows long (an intercept and
    a slope leave the fit one degree of freedom for its interval)."""
    for c in columns:
        if c not in table:
            raise ConfigError(f"{what}: no column {c!r} (it needs {', '.join(columns)})")
        v = np.asarray(table[c], float)
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            raise ConfigError(f"{what}: row {bad[0] + 1}, column {c!r} = {v[bad[0]]}: must be a finite number")
        if np.unique(v).size < 2:  # every column is a regressor of one of the fits
            raise ConfigError(f"{what}: column {c!r} takes the one value {v[0]:g}: a regression needs it to vary")
    if len(table[columns[0]]) < 3:
        raise ConfigError(f"{what}: {len(table[columns[0]])} rows: a regression with an intercept needs at least 3")
    return table


def characterize(locked_rotor: dict | None = None, static: dict | None = None) -> MotorCharacterization:
    """Fit R and km/R from the locked-rotor and static-deflection tables (default: thesis F's)."""
    lr = _checked(locked_rotor or read_table("motor_locked_rotor.csv"), ("voltage_V", "current_A"), "locked-rotor table")
    st = _checked(static or read_table("motor_static_deflection.csv"), ("voltage_V", "torque_Nm"),
                  "static-deflection table")
    return MotorCharacterization(
        resistance=LineFit.fit(lr["current_A"], lr["voltage_V"]),
        torque_per_volt=LineFit.fit(st["voltage_V"], st["torque_Nm"]),
        resistance_affine=LineFit.fit(lr["current_A"], lr["voltage_V"], through_origin=False),
        torque_per_volt_affine=LineFit.fit(st["voltage_V"], st["torque_Nm"], through_origin=False),
        conductance_affine=LineFit.fit(lr["voltage_V"], lr["current_A"], through_origin=False),
        locked_current=lr["current_A"], locked_voltage=lr["voltage_V"], static_voltage=st["voltage_V"],
        static_angle_deg=st.get("angle_deg", np.full(st["voltage_V"].size, np.nan)), static_torque=st["torque_Nm"],
    )
