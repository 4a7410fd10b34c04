"""Energy swing-up, a supervisor that hands over to the balancing loop, and its region of attraction.

Swing-up (Åström & Furuta 2000, "Swinging up a pendulum by energy control", Automatica 36;
Furuta et al. 1991): with ``E`` the energy of the pendulum — the model's energy less the
arm's own kinetic energy ``½ Ja q̇1²``, so that the pendulum's motion carried by the arm
counts — and ``b = M12(q)`` its inertial coupling to the arm, ``dE/dt = −b q̇2 q̈1`` up to
Coriolis terms. The command

    v = sat_v_max( kE (E − E0) sign(b q̇2) − kp (q1 − target) − kd q̇1 )

drives ``E`` to ``E0``, the energy of the upright rest, while ``kp``, ``kd`` keep the arm
near zero (the arm-angle term of Åström & Furuta §5). Written against the voltage input
(``pfl = False``, default): ``v`` is the motor voltage about the operating point (V,
``kE`` in V/J), then saturated at the actuator limit (±24 V). With ``pfl = True`` it is an
arm acceleration (rad/s²) realized by the model's collocated partial feedback
linearization (Spong 1994). On the thesis F rig the pendulum is heavy against the arm and
the motor weak, and cancelling the pendulum's reaction takes most of the ±24 V, so the
voltage form is the one that swings up. The pendulum-frame energy (arm rates set to zero)
does not work either: the arm recoils, and that energy reads high at the bottom of every
swing.

Supervisor: balance when the state enters the estimated region of attraction of the
balancing loop (:mod:`pendulab.analysis.roa`), ``dᵀ P d < ρ_in`` (``P`` the LQR's Riccati
solution, ``d`` the deviation from upright with angles wrapped), back to swing-up when
``dᵀ P d > ρ_out = h ρ_in``. The loop runs them as the swing-up block
(:mod:`pendulab.sim.blocks.swing_up`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pendulab.errors import DesignError


@dataclass(frozen=True)
class EnergySwingUp:
    """Gains of the energy swing-up; ``E0`` (J) is the upright energy of the model ``p``."""

    p: np.ndarray
    kE: float  # command per joule of energy error (V/J; rad/(s² J) with pfl)
    E0: float  # J
    a_max: float  # command limit (V; rad/s² with pfl)
    kp: float  # per rad of arm angle
    kd: float  # per rad/s of arm rate
    actuated: np.ndarray
    pendulum: int
    pfl: bool = False  # True: the command is an arm acceleration realized by collocated PFL
    Ja: float = 0.0  # the arm's own inertia about its axis (kg m²), excluded from E
    energy_of: str = "unactuated"  # "pendulum": E of the pendulum alone, the actuated joints held still; "total"
    free: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # actuated joints the dynamics ignore
    target: np.ndarray = field(default_factory=lambda: np.zeros(0))  # where kp holds each actuated joint (rad, m)

    def cyclic(self, nx: int) -> np.ndarray:
        """1 on the actuated positions the dynamics do not depend on (the Furuta arm angle, a cart's position, a
        wheel's angle): the balancing loop takes over wherever they are."""
        c = np.zeros(nx)
        c[self.free] = 1.0
        return c

    def energy(self, plant, x) -> float:
        """The energy the law regulates (J): ``plant``'s energy less the arm's own kinetic energy
        (``energy_of = "unactuated"``), or the pendulum's alone, ``½ M_pp q̇_p² + V(q)`` with ``M_pp`` its
        inertia at ``q`` (``"pendulum"``, Åström & Furuta's: no kinetic energy of the actuated joints' motion,
        nor of its coupling to the pendulum's)."""
        x = np.asarray(x, float)
        nq = plant.nx // 2
        if self.energy_of == "pendulum":
            rest = np.concatenate([x[:nq], np.zeros(x.size - nq)])
            M = plant.compiled.mass(x, plant.p)
            return plant.energy(rest) + 0.5 * M[self.pendulum, self.pendulum] * x[nq + self.pendulum] ** 2
        return plant.energy(x) - 0.5 * self.Ja * float(np.sum(x[nq + self.actuated] ** 2))

    def params(self) -> np.ndarray:
        """The law's numbers as the loop's block holds them: ``[kE, E0, a_max, kp, kd]``."""
        return np.array([self.kE, self.E0, self.a_max, self.kp, self.kd], float)

    def as_dict(self) -> dict:
        return {"kE": self.kE, "E0": self.E0, "limit": self.a_max, "kp": self.kp, "kd": self.kd, "pfl": self.pfl,
                "Ja": self.Ja, "energy": self.energy_of, "target": self.target.tolist()}


def energy_swing_up(plant, *, kE: float, limit: float, kp: float = 0.0, kd: float = 0.0, at: str = "upright",
                    actuated=None, pendulum: str | None = None, pfl: bool = False,
                    arm_inertia: float | None = None, energy: str = "unactuated", target=None) -> EnergySwingUp:
    """Swing-up for ``plant``: the ``actuated`` positions (a name or a list; default the first)
    pump the energy of the ``pendulum`` joint (default: the second position, or the first
    unactuated one).

    ``energy``: what the law regulates to the upright's (:meth:`EnergySwingUp.energy`): ``"unactuated"``, the
    model's energy less the arm's own kinetic energy, with ``arm_inertia`` defaulting to the system's own
    (``System.arm_inertia(params)``, Furuta: ``m1 lc1² + Iyy1 + Jm``); ``"pendulum"``, the pendulum's alone,
    which needs no arm inertia (a cart, a wheel); or ``"total"``, the model's energy (Spong's, for two links
    that both swing: the acrobot, the pendubot). ``kp`` pulls each actuated joint to its ``target`` (default 0:
    the arm centred; a pendubot's shoulder, upright)."""
    if energy not in ENERGIES:
        raise DesignError(f"swing_up.energy = {energy!r}: must be one of {', '.join(map(repr, ENERGIES))}")
    if not hasattr(plant, "compiled") or plant.nx != 2 * len(plant.output_names):
        raise DesignError(f"energy swing-up needs a mechanical model with state [q, q̇]: {plant.name} does not qualify")
    names = list(plant.output_names)
    act_names = [names[0]] if actuated is None else ([actuated] if isinstance(actuated, str) else list(actuated))
    for a in act_names + ([pendulum] if pendulum else []):
        if a not in names:
            raise DesignError(f"swing-up joint {a!r}: must be one of {names}")
    act = [names.index(a) for a in act_names]
    target = np.zeros(len(act)) if target is None else np.array(target, float, ndmin=1)
    if target.shape != (len(act),) or not np.all(np.isfinite(target)):
        raise DesignError(f"swing_up.target = {target.tolist()}: needs one finite value per actuated joint "
                          f"({', '.join(act_names)})")
    pend = names.index(pendulum) if pendulum else next(i for i in range(len(names)) if i not in act)
    a_max = limit
    for field_name, value in (("kE", kE), ("limit", limit)):
        if not value > 0:
            raise DesignError(f"swing-up {field_name} = {value!r}: must be > 0")
    for field_name, value in (("kp", kp), ("kd", kd)):
        if not value >= 0:
            raise DesignError(f"swing-up {field_name} = {value!r}: must be >= 0")
    if energy == "total":
        arm_inertia = 0.0
    if arm_inertia is None and energy == "unactuated":
        rule = getattr(plant.model.system, "arm_inertia", None)
        if rule is None:
            raise DesignError(f"energy swing-up: {plant.name} defines no arm inertia to leave out of its energy; "
                              "regulate the pendulum's own (swing_up.energy = 'pendulum')")
        arm_inertia = rule(plant.params.values)
    x_up, _ = plant.equilibrium(at)
    return EnergySwingUp(np.asarray(plant.p, float), float(kE), plant.energy(x_up), float(a_max), float(kp),
                         float(kd), np.array(act, np.int64), int(pend), bool(pfl), float(arm_inertia or 0.0), energy,
                         np.array([j for j in act if _ignored(plant, j)], np.int64), target)


ENERGIES = ("unactuated", "pendulum", "total")


def _ignored(plant, j: int, tries: int = 8) -> bool:
    """Whether ``plant``'s dynamics do not depend on position ``j``: its state derivative, at states drawn
    about hanging with random inputs, does not change when ``q_j`` moves by a radian (a metre)."""
    rng = np.random.default_rng(0)
    for _ in range(tries):
        x, u = rng.normal(0.0, 1.0, plant.nx), rng.normal(0.0, 1.0, plant.nu)
        moved = x.copy()
        moved[j] += 1.0
        a, b = plant.rhs(x, u), plant.rhs(moved, u)
        if not np.allclose(a, b, rtol=1e-12, atol=1e-12 * (1.0 + np.abs(a).max())):
            return False
    return True


@dataclass(frozen=True)
class Supervisor:
    """Swing-up until the state is inside ``dᵀ P d < rho_in``, then ``balance``; hysteresis ``rho_out``."""

    swing: EnergySwingUp
    balance: object  # StateFeedback or PartialFeedbackLinearization
    P: np.ndarray
    rho_in: float
    rho_out: float
    wrap: np.ndarray  # period per state (2π for angles that may wind), 0 otherwise
    cyclic: np.ndarray  # 1 for states the dynamics do not depend on (re-anchored at hand-over)
    roa: object = field(default=None, compare=False)

    @property
    def x_eq(self):
        return self.balance.x_eq

    @property
    def u_eq(self):
        return self.balance.u_eq

    def as_dict(self) -> dict:
        return {"type": "supervisor", "balance": self.balance.as_dict(), "swing_up": self.swing.as_dict(),
                "rho_in": self.rho_in, "rho_out": self.rho_out}


def supervisor(swing: EnergySwingUp, balance, rho: float, *, hysteresis: float = 2.0, P=None, wrap=None,
               cyclic=None, roa=None) -> Supervisor:
    """Hand over at ``dᵀ P d < rho`` (``P`` default: the balancing LQR's Riccati solution).

    ``wrap`` default: 2π on every position; ``cyclic`` default: the actuated positions the dynamics do not
    depend on (:meth:`EnergySwingUp.cyclic`: the Furuta arm angle, so the balancing loop takes over wherever
    the arm is and holds it there).
    """
    P = getattr(balance, "S", None) if P is None else np.asarray(P, float)
    if P is None:
        raise DesignError("supervisor: pass P (the balancing controller has no Riccati solution)")
    if not rho > 0:
        raise DesignError(f"rho = {rho!r}: the hand-over level must be > 0")
    if not hysteresis >= 1:
        raise DesignError(f"hysteresis = {hysteresis!r}: must be >= 1 (rho_out = hysteresis · rho_in)")
    nx = P.shape[0]
    wrap = np.concatenate([np.full(nx // 2, 2 * np.pi), np.zeros(nx - nx // 2)]) if wrap is None else wrap
    cyclic = swing.cyclic(nx) if cyclic is None else cyclic
    return Supervisor(swing, balance, P, float(rho), float(hysteresis * rho), np.asarray(wrap, float),
                      np.asarray(cyclic, float), roa)
