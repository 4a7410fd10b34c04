"""Supervisor block: energy swing-up, handing over to the balancing controller inside its region of attraction.

Design: :mod:`pendulab.control.swingup`. Before the controller (``sample``): the deviation
``d`` is wrapped by ``wrap`` (period per state, 0: none) and the ``cyclic`` states (which the
dynamics do not depend on, such as the Furuta arm angle) re-anchored; the mode switches to
1 (balance) when ``dᵀ P d < rho_in`` with the cyclic states left out, and the loop then
balances about their current values; back to 0 (swing-up) when ``dᵀ P d > rho_out``
(hysteresis). After the controller (``command``), in mode 0 the command is the energy
pumping law (Åström & Furuta 2000) at the fed-back state: the input itself about the
operating-point input, or an actuated acceleration realized by collocated PFL. ``MODE``
records the mode per sample.
"""

from __future__ import annotations

import math
import typing

import numpy as np

from pendulab.control.swingup import Supervisor
from pendulab.errors import ConfigError
from pendulab.sim.blocks.base import Block, IntArray, Record, kernel, record

if typing.TYPE_CHECKING:  # names of the generated module the kernels run in (pendulab.mechanics.generated)
    from pendulab.mechanics.generated import NU, NX, energy, mass, pfl_input


class SwingUpParams(typing.NamedTuple):
    P: np.ndarray  # hand-over metric dᵀ P d
    rho_in: float
    rho_out: float
    wrap: np.ndarray  # period per state (0: none)
    cyclic: np.ndarray  # 1 for the states re-anchored at the hand-over
    su: np.ndarray  # the law's numbers [kE, E0, v_max, kp, kd] (pendulab.control.swingup.EnergySwingUp.params)
    pfl: bool  # the law commands actuated accelerations, realized by collocated PFL (else the input itself)
    Ja: float  # the arm's own inertia about its axis (kg m²), left out of the energy
    own: bool  # the pendulum's own energy (the actuated joints held still) instead
    target: np.ndarray  # where kp holds each actuated joint
    act: IntArray  # actuated joints
    pend: int  # the pendulum joint


class SwingUpState(typing.NamedTuple):
    mode: np.ndarray  # [0 swing-up | 1 balance]
    anchor: np.ndarray  # where the cyclic states were at the hand-over
    xa: np.ndarray  # scratch: the fed-back state
    va: np.ndarray  # scratch: the pumping command
    Ms: np.ndarray  # scratch: mass matrix (NQ × NQ)
    xq: np.ndarray  # scratch: the fed-back positions at rest


@kernel(inline=False)
def energy_pumping(x, pc, su, Ja, own, act, target, pend, Mb, xq, v):
    """Actuated command ``v`` of energy swing-up (Åström & Furuta 2000) at state ``x``.

    ``su = [kE, E0, v_max, kp, kd]``: ``E`` is the energy of the unactuated bodies,
    the model's energy less the actuated link's own kinetic energy ``½ Ja q̇_act²`` (``own``: the
    pendulum's alone, ``½ M_pp q̇_p² + V(q)``, ``xq`` the positions at rest); with
    ``b = M[pend, act]`` their inertial coupling, ``dE/dt = −b q̇_pend q̈_act`` up to Coriolis
    terms, so ``v = sat_{v_max}(kE (E − E0) sign(b q̇_pend) − kp (q_act − target) − kd q̇_act)`` drives E
    to E0 while the arm terms keep ``q_act`` bounded; ``sign(0) = +1`` starts it from rest.
    """
    nq = NX // 2
    mass(x, pc, Mb)
    if own:
        for i in range(NX):
            xq[i] = x[i] if i < nq else 0.0
        E = energy(xq, pc) + 0.5 * Mb[pend, pend] * x[nq + pend] ** 2
    else:
        E = energy(x, pc)
        for a in range(act.size):
            j = act[a]
            E -= 0.5 * Ja * x[nq + j] ** 2
    for a in range(act.size):
        j = act[a]
        c = Mb[pend, j] * x[nq + pend]
        cmd = su[0] * (E - su[1]) * (1.0 if c >= 0.0 else -1.0) - su[3] * (x[j] - target[a]) - su[4] * x[nq + j]
        v[a] = min(max(cmd, -su[2]), su[2])


@kernel(inline=False)
def supervise(d, P, rho_in, rho_out, wrap, cyclic, anchor, mode):
    """Wrap ``d`` in place, re-anchor the cyclic states, switch on ``dᵀ P d`` with hysteresis;
    returns the new mode."""
    n = d.size
    for i in range(n):
        if wrap[i] > 0.0:
            d[i] -= wrap[i] * math.floor(d[i] / wrap[i] + 0.5)
        if cyclic[i] > 0.0:
            d[i] -= anchor[i]
    V = 0.0
    for i in range(n):
        for j in range(n):
            V += d[i] * P[i, j] * d[j] * (0.0 if mode == 0 and (cyclic[i] > 0.0 or cyclic[j] > 0.0) else 1.0)
    if mode == 1 and V > rho_out:
        for i in range(n):
            anchor[i] = 0.0
        return 0
    if mode == 0 and V < rho_in:
        for i in range(n):  # balance about the cyclic coordinates where they are now
            if cyclic[i] > 0.0:
                anchor[i] = d[i]
                d[i] = 0.0
        return 1
    return mode


@kernel
def swing_up_mode(P, Z, r, d, MODE):
    """The mode of this sample (``d`` wrapped and re-anchored)."""
    m = supervise(d, P.P, P.rho_in, P.rho_out, P.wrap, P.cyclic, Z.anchor, int(Z.mode[0]))
    Z.mode[0] = m
    MODE[r, 0] = m


@kernel
def swing_up_command(P, Z, L, pc, x, xh, gh, v):
    """In swing-up mode, replace ``v`` by the energy pumping law at the fed-back state."""
    if Z.mode[0] == 0.0:
        for i in range(NX):
            Z.xa[i] = xh[i] if L.feedback_estimate else x[i]
        energy_pumping(Z.xa, pc, P.su, P.Ja, P.own, P.act, P.target, P.pend, Z.Ms, Z.xq, Z.va)
        if P.pfl:  # the law commands the actuated accelerations: realize them by collocated PFL
            pfl_input(Z.xa, Z.va, pc, P.act, gh, v)
        else:  # the law is the input itself (e.g. volts), about the operating-point input
            for j in range(NU):
                v[j] = L.u_ref[j] + Z.va[j]


class SwingUp(Block):
    key = "swing_up"
    role = "supervisor"
    placement = "board"
    title = "energy swing-up supervisor"
    keyword = "controller"
    hooks = {"sample": swing_up_mode, "command": swing_up_command}
    tunable = ("P", "rho_in", "rho_out", "su", "target")
    helpers = (energy_pumping, supervise)
    records = {"MODE": Record(1, "mode", ("mode",))}  # 0 swing-up, 1 balancing

    @classmethod
    def build(cls, controller, ctx):
        if not isinstance(controller, Supervisor):
            return None
        if not hasattr(ctx.plant, "compiled"):
            raise ConfigError(f"{ctx.plant.name} is a linear model: swing-up needs the nonlinear model")
        if controller.P.shape != (ctx.nx, ctx.nx):
            raise ConfigError(f"supervisor P is {controller.P.shape}: {ctx.plant.name} has {ctx.nx} states")
        sw = controller.swing
        params = record(SwingUpParams, P=controller.P, rho_in=controller.rho_in, rho_out=controller.rho_out,
                        wrap=controller.wrap, cyclic=controller.cyclic, su=sw.params(), pfl=sw.pfl, Ja=sw.Ja, own=sw.energy_of == "pendulum", target=sw.target, act=sw.actuated,
                        pend=sw.pendulum)
        ctx.notes.setdefault("pc", sw.p)  # the swing-up's model (the nominal one), unless the balance has its own
        ctx.notes["wrap"] = np.asarray(controller.wrap, float)
        state = SwingUpState(np.zeros(1), np.zeros(ctx.nx), np.zeros(ctx.nx), np.zeros(sw.actuated.size),
                             np.zeros((ctx.nq, ctx.nq)), np.zeros(ctx.nx))
        return cls(params, state=state, meta={"supervisor": controller.as_dict()})
