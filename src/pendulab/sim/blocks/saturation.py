"""Actuator block: saturation, ``u ← clip(u, u_min, u_max)`` per input (units of the input, e.g. V)."""

from __future__ import annotations

import typing

import numpy as np

from pendulab.errors import ConfigError
from pendulab.io.config import Key
from pendulab.sim.blocks.base import Block, kernel, record

if typing.TYPE_CHECKING:  # names of the generated module the kernels run in (pendulab.mechanics.generated)
    from pendulab.mechanics.generated import NU


class SaturationParams(typing.NamedTuple):
    u_min: np.ndarray
    u_max: np.ndarray


@kernel
def saturate(P, u):
    """``u ← min(max(u, u_min), u_max)``."""
    for j in range(NU):
        u[j] = min(max(u[j], P.u_min[j]), P.u_max[j])


def _limits(value, size: int, field: str) -> np.ndarray:
    v = np.array(value, float, ndmin=1)
    if v.size == 1 and size != 1:
        v = np.repeat(v, size)
    if v.shape != (size,):
        raise ConfigError(f"{field} = {np.asarray(value).tolist()}: needs {size} values")
    if not (v == v).all():
        raise ConfigError(f"{field} = {v.tolist()}: must be numbers (±inf for no limit)")
    return v


class Saturation(Block):
    key = "saturation"
    role = "actuator"
    placement = "board"
    title = "input saturation"
    keyword = "u_limits"
    keyword_doc = ("tuple[ArrayLike, ArrayLike] | None",
                   "(u_min, u_max): the actuator saturation, per input or for all (e.g. (-24, 24) volts).")
    schema = {"actuator": {
        "limit": Key(float, "symmetric input limit: |u| <= limit on every input (or give u_min and u_max)",
                     "input units"),
        "u_min": Key((float, list), "lower input limit, one value or one per input (-inf: none)", "input units"),
        "u_max": Key((float, list), "upper input limit, one value or one per input (inf: none)", "input units"),
    }}
    hooks = {"command": saturate}
    tunable = ("u_min", "u_max")

    def facts(self) -> dict:
        return {"input_limits": (self.params.u_min, self.params.u_max)}

    @classmethod
    def build(cls, limits, ctx):
        if limits is None:
            return None
        lo, hi = _limits(limits[0], ctx.nu, "u_min"), _limits(limits[1], ctx.nu, "u_max")
        if np.any(lo >= hi):
            raise ConfigError(f"actuator limits u_min = {lo.tolist()}, u_max = {hi.tolist()}: need u_min < u_max")
        ctx.notes["u_limits"] = (lo, hi)  # for the actuator blocks after it (the dead band)
        return cls(record(SaturationParams, u_min=lo, u_max=hi), meta={"u_min": lo.tolist(), "u_max": hi.tolist()})

    @classmethod
    def from_config(cls, cfg):
        act = cfg.get("actuator", {})
        if "limit" in act:
            return -float(act["limit"]), float(act["limit"])
        if "u_min" in act or "u_max" in act:
            return act.get("u_min", -np.inf), act.get("u_max", np.inf)
        return None
