"""Actuator block: dead zone of the drive, ``u ← 0`` if ``|u| ≤ deadband`` else ``u − deadband · sign(u)``.

The voltage an H-bridge and a motor's brushes swallow before the motor sees any (units of the input,
V for a motor): the classic dead-zone nonlinearity, continuous, slope 1 outside the band.
"""

from __future__ import annotations

import math
import typing

import numpy as np

from pendulab.errors import ConfigError
from pendulab.io.config import Key
from pendulab.sim.blocks.base import Block, check_number, kernel, record

if typing.TYPE_CHECKING:  # names of the generated module the kernels run in (pendulab.mechanics.generated)
    from pendulab.mechanics.generated import NU


class DeadbandParams(typing.NamedTuple):
    width: float  # half-width of the dead zone, input units


@kernel
def dead_zone(P, u):
    """``u ← sign(u) max(|u| − width, 0)``."""
    for j in range(NU):
        u[j] = math.copysign(max(abs(u[j]) - P.width, 0.0), u[j])


class Deadband(Block):
    key = "deadband"
    role = "actuator"
    placement = "plant"
    title = "dead zone"
    keyword = "deadband"
    keyword_doc = ("float | None",
                   "Width of the drive's dead zone about zero input (input units).")
    schema = {"actuator": {"deadband": Key(float, "dead zone of the drive: inputs within ±deadband apply nothing, "
                                          "others lose deadband", "input units", 0.0)}}
    hooks = {"command": dead_zone}

    @classmethod
    def build(cls, width, ctx):
        if width is None or width == 0:
            return None
        width = check_number(width, "actuator.deadband", "a finite number >= 0", lambda v: 0 <= v < math.inf)
        if "u_limits" in ctx.notes:  # saturated first: a band as wide as the limits leaves nothing to apply
            reach = np.maximum(np.abs(ctx.notes["u_limits"][0]), np.abs(ctx.notes["u_limits"][1]))
            if np.any(width >= reach):
                raise ConfigError(f"actuator.deadband = {width:g}: must be narrower than the input limit "
                                  f"({float(np.min(reach)):g}): every saturated command would fall in the dead band")
        return cls(record(DeadbandParams, width=width), meta={"deadband": float(width)})

    @classmethod
    def from_config(cls, cfg):
        return cfg.get("actuator", {}).get("deadband")
