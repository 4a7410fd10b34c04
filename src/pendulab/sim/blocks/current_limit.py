"""Actuator block: the H-bridge's current limit on a DC motor.

The motor (:class:`pendulab.actuators.DCMotor`, without inductance) draws ``i = (V − ke q̇)/R``;
a bridge that limits ``|i| ≤ current_limit`` chops its output, so the voltage the motor sees is
held within ``ke q̇ ± R current_limit``, with the rollout's own ``R`` and ``ke`` and the motor
joint's speed at the sample instant (between samples the speed, hence the current, moves on:
the limit holds at the samples). The MC33926 limits at about 5 A peak (2.5 A continuous).
"""

from __future__ import annotations

import math
import typing

import numpy as np

from pendulab.errors import ConfigError
from pendulab.io.config import Key
from pendulab.sim.blocks.base import Block, check_number, kernel, record


class CurrentLimitParams(typing.NamedTuple):
    limit: float  # A
    input: int  # the motor's input
    speed: int  # the motor joint's rate in x
    iR: int  # R in p
    ike: int  # ke in p


@kernel
def limit_current(P, p, x, u):
    """``V ← clip(V, ke q̇ − R i_max, ke q̇ + R i_max)``."""
    emf = p[P.ike] * x[P.speed]
    span = p[P.iR] * P.limit
    u[P.input] = min(max(u[P.input], emf - span), emf + span)


class CurrentLimit(Block):
    key = "current_limit"
    role = "actuator"
    placement = "plant"
    title = "bridge current limit"
    keyword = "current_limit"
    keyword_doc = ("float | None",
                   "The bridge's current limit (A) on a DC-motor model's voltage input.")
    schema = {"actuator": {"current_limit": Key(float, "the H-bridge's current limit on the DC motor: the motor "
                                                "voltage is held within ke q̇ ± R current_limit", "A")}}
    hooks = {"command": limit_current}

    @classmethod
    def build(cls, limit, ctx):
        if limit is None:
            return None
        limit = check_number(limit, "actuator.current_limit", "a finite number > 0 A", lambda v: 0 < v < math.inf)
        plant = ctx.plant
        names = getattr(getattr(plant, "compiled", None), "param_names", ())
        if not {"R", "ke"} <= set(names) or "V" not in plant.input_names:
            raise ConfigError(f"actuator.current_limit: {plant.name} has no DC motor (its voltage input V, R and ke)")
        if "i_V" in plant.state_names:
            raise ConfigError("actuator.current_limit: the motor's current is a state here (model.inductance = true); "
                              "the limit is for the motor without inductance")
        j = plant.input_names.index("V")
        column = plant.compiled.input_matrix(np.zeros(plant.nx), plant.p)[:, j]
        params = record(CurrentLimitParams, limit=limit, input=j, speed=ctx.nq + int(np.argmax(np.abs(column))),
                        iR=names.index("R"), ike=names.index("ke"))
        return cls(params, meta={"current_limit": float(limit)})

    @classmethod
    def from_config(cls, cfg):
        return cfg.get("actuator", {}).get("current_limit")
