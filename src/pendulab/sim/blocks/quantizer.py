"""Sensor block: quantization of the measurement, as an incremental encoder reads a position.

``y ← q · floor(y / q + ½)`` per channel: the reading rounded to the nearest count, ``q`` the
resolution in the units of ``y`` (rad for an encoder: ``2π / (ppr · decoding)``). A rotary encoder
reads angles: channels that measure anything else (a cart's position, m) have ``q = 0`` and pass
unchanged.
"""

from __future__ import annotations

import math
import typing
from dataclasses import dataclass

import numpy as np

from pendulab.errors import ConfigError
from pendulab.io.config import Key, Rule
from pendulab.sim.blocks.base import Block, check_number, kernel, record

if typing.TYPE_CHECKING:  # names of the generated module the kernels run in (pendulab.mechanics.generated)
    from pendulab.mechanics.generated import NY


PPR = Rule(lambda v: v >= 1, "a whole number >= 1")
DECODING = Rule(lambda v: v in (1, 2, 4), "1, 2 or 4 (quadrature counts x1, x2 or x4)")


@dataclass(frozen=True)
class Encoder:
    """Quadrature encoder: ``ppr`` pulses per revolution, ×``decoding`` edge counting.

    Resolution ``2π / (ppr · decoding)`` rad; readings are rounded to the nearest count.
    """

    ppr: int = 2000
    decoding: int = 4

    def __post_init__(self):
        check_number(self.ppr, "encoder ppr", PPR.text, PPR.ok, whole=True)
        check_number(self.decoding, "encoder decoding", DECODING.text, DECODING.ok, whole=True)

    @property
    def resolution(self) -> float:
        return 2.0 * np.pi / (self.ppr * self.decoding)


class QuantizerParams(typing.NamedTuple):
    q: np.ndarray  # resolution per channel (0: not quantized)


@kernel
def quantize(P, y):
    """``y ← q round(y / q)`` where ``q > 0``."""
    for i in range(NY):
        if P.q[i] > 0.0:
            y[i] = P.q[i] * math.floor(y[i] / P.q[i] + 0.5)


class Quantizer(Block):
    key = "quantizer"
    role = "sensor"
    placement = "plant"
    title = "encoder quantization"
    keyword = "encoder"
    keyword_doc = ("Encoder | None",
                   "Quantizes every measured angle to the encoder's counts (pendulab.sim.Encoder(ppr, decoding)).")
    schema = {"sensors": {
        "encoder_ppr": Key(int, "encoder pulses per revolution: angle channels are rounded to the nearest count "
                                "(no quantization without it)", "1/rev", rule=PPR),
        "decoding": Key(int, "edges counted per pulse (quadrature x4, x2 or x1)", "", 4, rule=DECODING),
    }}
    hooks = {"sample": quantize}

    def facts(self) -> dict:
        return {"encoder_resolution": self.params.q}

    @classmethod
    def build(cls, encoder, ctx):
        if encoder is None:
            return None
        if not isinstance(encoder, Encoder):
            raise ConfigError(f"encoder = {encoder!r}: must be pendulab.sim.Encoder(ppr, decoding)")
        angular = np.asarray(ctx.plant.angular, bool)
        reads_angle = [bool(np.any(row != 0) and np.all(angular[row != 0])) for row in np.asarray(ctx.C)]
        q = np.where(reads_angle, encoder.resolution, 0.0)
        ctx.notes["encoder_resolution"] = q  # per channel, for the sensors after it (missed counts)
        return cls(record(QuantizerParams, q=q), meta={"encoder_resolution": encoder.resolution})

    @classmethod
    def from_config(cls, cfg):
        sens = cfg.get("sensors", {})
        if "encoder_ppr" not in sens:
            if "decoding" in sens:
                raise ConfigError("sensors.decoding needs sensors.encoder_ppr (the pulses per revolution)")
            return None
        for key in ("encoder_ppr", "decoding"):
            if key in sens and not sens[key] >= 1:
                raise ConfigError(f"sensors.{key} = {sens[key]!r}: must be a whole number >= 1")
        return Encoder(sens["encoder_ppr"], sens.get("decoding", 4))
