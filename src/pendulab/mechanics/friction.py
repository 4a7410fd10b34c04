"""Joint friction components, attachable per joint from code or from a config file.

Each component gives a friction force ``F`` (N·m on a revolute joint) that opposes the
joint's motion; the simulated plant obeys ``M q̈ = … − Σ F``. Components add up per joint
and run inside the compiled loop (state of Dahl and LuGre integrated with the plant).

=========== ====================================================================
Viscous      ``F = fv v``
Coulomb      ``F = fc sign v``; ``smooth > 0``: ``fc tanh(v / smooth)`` instead
Stiction     breakaway ``fs`` ≥ kinetic ``fc`` (Karnopp)
Stribeck     ``F = (fc + (fs − fc) exp(−|v/vs|^δ)) sign v`` (Karnopp at v ≈ 0)
Dahl         ``F = σ0 z``, ``ż = v − σ0 |v| z / fc`` (SPEC §3, B eq. 56)
LuGre        ``F = σ0 z + σ1 ż + σ2 v``, ``ż = v − σ0 |v| z / g(v)``,
             ``g = fc + (fs − fc) exp(−(v/vs)²)`` (Canudas de Wit et al. 1995)
=========== ====================================================================

Stick–slip (Karnopp 1985): inside the band ``|v| < v_stick`` an exact-sign component
applies whatever force, up to ``fs``, holds the joint, with the joints coupled through the
inertia matrix (accelerations are affine in the joint forces, so the loop solves a small
linear system for the stuck joints); the residual rate decays with ``stick_time``. A joint
stays stuck instead of chattering across ``v = 0``, and breaks away when the holding force
would exceed ``fs``.
"""

from __future__ import annotations

from dataclasses import MISSING, asdict, dataclass, fields

import numpy as np

from pendulab.errors import ConfigError, unknown_key_error
from pendulab.mechanics.templates import friction as kernel

STICK_BAND = 1e-3  # rad/s
STICK_TIME = 0.01  # s


def _positive(name: str, value: float, allow_zero: bool = False) -> None:
    if not (value >= 0 if allow_zero else value > 0) or not np.isfinite(value):
        raise ConfigError(f"{name} = {value!r}: must be {'>= 0' if allow_zero else '> 0'}")


@dataclass(frozen=True)
class Viscous:
    fv: float  # N·m·s/rad

    kind = "viscous"
    states = 0

    def row(self):
        _positive("viscous.fv", self.fv, allow_zero=True)
        return kernel.VISCOUS, [self.fv]


@dataclass(frozen=True)
class Coulomb:
    fc: float  # N·m
    smooth: float = 0.0  # rad/s; > 0 replaces sign by tanh(v / smooth)
    v_stick: float = STICK_BAND
    stick_time: float = STICK_TIME

    kind = "coulomb"
    states = 0

    def row(self):
        _positive("coulomb.fc", self.fc, allow_zero=True)
        _positive("coulomb.smooth", self.smooth, allow_zero=True)
        if self.smooth > 0:
            return kernel.SMOOTH_COULOMB, [self.fc, self.smooth]
        return Stribeck(self.fc, self.fc, 0.0, 2.0, self.v_stick, self.stick_time).row()


@dataclass(frozen=True)
class Stiction:
    fs: float  # breakaway, N·m
    fc: float  # kinetic, N·m
    v_stick: float = STICK_BAND
    stick_time: float = STICK_TIME

    kind = "stiction"
    states = 0

    def row(self):
        return Stribeck(self.fc, self.fs, 0.0, 2.0, self.v_stick, self.stick_time).row()


@dataclass(frozen=True)
class Stribeck:
    fc: float  # N·m
    fs: float  # N·m, ≥ fc
    vs: float  # Stribeck velocity, rad/s (0: kinetic level right outside the stick band)
    delta: float = 2.0
    v_stick: float = STICK_BAND
    stick_time: float = STICK_TIME

    kind = "stribeck"
    states = 0

    def row(self):
        _positive("fc", self.fc, allow_zero=True)
        _positive("vs", self.vs, allow_zero=True)
        _positive("delta", self.delta)
        _positive("v_stick", self.v_stick)
        _positive("stick_time", self.stick_time)
        if not self.fs >= self.fc:
            raise ConfigError(f"fs = {self.fs!r}: the breakaway level must be >= the kinetic level fc = {self.fc!r} N m")
        return kernel.KARNOPP, [self.fc, self.fs, self.vs, self.delta, self.v_stick, self.stick_time]


@dataclass(frozen=True)
class Dahl:
    sigma0: float  # stiffness, N·m/rad
    fc: float  # N·m

    kind = "dahl"
    states = 1

    def row(self):
        _positive("dahl.sigma0", self.sigma0)
        _positive("dahl.fc", self.fc)
        return kernel.DAHL, [self.sigma0, self.fc]


@dataclass(frozen=True)
class LuGre:
    sigma0: float  # bristle stiffness, N·m/rad
    sigma1: float  # bristle damping, N·m·s/rad
    sigma2: float  # viscous, N·m·s/rad
    fc: float
    fs: float
    vs: float  # rad/s

    kind = "lugre"
    states = 1

    def row(self):
        for f in ("sigma0", "fc", "vs"):
            _positive(f"lugre.{f}", getattr(self, f))
        for f in ("sigma1", "sigma2"):
            _positive(f"lugre.{f}", getattr(self, f), allow_zero=True)
        if not self.fs >= self.fc:
            raise ConfigError(f"lugre.fs = {self.fs!r}: must be >= fc = {self.fc!r} N m")
        return kernel.LUGRE, [self.sigma0, self.sigma1, self.sigma2, self.fc, self.fs, self.vs]


COMPONENTS = {c.kind: c for c in (Viscous, Coulomb, Stiction, Stribeck, Dahl, LuGre)}


def component(spec: dict, where: str = "friction"):
    """A component from a config table ``{model = "dahl", sigma0 = …, fc = …}``."""
    spec = dict(spec)
    kind = spec.pop("model", None)
    if kind not in COMPONENTS:
        raise unknown_key_error(ConfigError, f"{where}.model", kind, list(COMPONENTS))
    cls = COMPONENTS[kind]
    names = [f.name for f in fields(cls)]
    for key in spec:
        if key not in names:
            raise unknown_key_error(ConfigError, f"{where} ({kind})", key, names)
    missing = [f.name for f in fields(cls) if f.name not in spec and f.default is MISSING]
    if missing:
        raise ConfigError(f"{where}: {kind} friction needs {', '.join(missing)}")
    for key, value in spec.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}.{key} = {value!r}: must be a number")
    return cls(**{k: float(v) for k, v in spec.items()})


@dataclass(frozen=True)
class JointFriction:
    """Friction components by joint name; ``table(names)`` packs them for the compiled loop."""

    joints: dict  # joint name -> tuple of components

    @classmethod
    def from_config(cls, table: dict) -> "JointFriction":
        """``{"q1": {model=…}, "q5": [{model=…}, {model=…}]}`` (one table or a list per joint)."""
        joints = {}
        for joint, spec in table.items():
            specs = spec if isinstance(spec, list) else [spec]
            if not all(isinstance(s, dict) for s in specs):
                raise ConfigError(f"friction.{joint} = {spec!r}: must be a table or a list of tables with a model key")
            joints[joint] = tuple(component(s, f"friction.{joint}[{i}]") for i, s in enumerate(specs))
        return cls(joints)

    @property
    def n_states(self) -> int:
        return sum(c.states for cs in self.joints.values() for c in cs)

    def table(self, joint_names) -> np.ndarray:
        """Rows ``[kind, joint index, state slot, P0..P5]`` (see the friction template)."""
        rows, slot = [], 0
        for joint, comps in self.joints.items():
            if joint not in joint_names:
                raise unknown_key_error(ConfigError, "friction joint", joint, list(joint_names))
            for c in comps:
                kind, P = c.row()
                rows.append([kind, joint_names.index(joint), slot if c.states else -1, *P,
                             *[0.0] * (kernel.NP_FRICTION - len(P))])
                slot += c.states
        return np.array(rows, float).reshape(-1, 3 + kernel.NP_FRICTION)

    def force(self, joint_names, rates, states=None) -> np.ndarray:
        """Friction per joint (N·m) at joint rates ``rates`` (Karnopp bands give 0)."""
        Z = np.zeros(self.n_states) if states is None else np.asarray(states, float)
        return kernel.table_force(self.table(joint_names), np.asarray(rates, float), Z)

    def as_dict(self) -> dict:
        return {j: [{"model": c.kind, **asdict(c)} for c in cs] for j, cs in self.joints.items()}
