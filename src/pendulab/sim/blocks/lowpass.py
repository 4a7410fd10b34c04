"""Sensor block on the board: a first-order low-pass filter on the measurement.

``ŷ_k = a y_k + b ŷ_{k−1}`` per channel with ``b = exp(−2π f_c ts)``, ``a = 1 − b`` (the
sampled RC filter, unit gain at DC, cut-off ``f_c`` Hz), from ``ŷ_0 = y_0``: no start-up
transient. It runs after the rig's sensors (quantization, noise, delay) and before the
observer, and it is part of the controller (``placement = "board"``): the C export and a host
run it on the readings they receive. ``Z`` holds ``ŷ``.
"""

from __future__ import annotations

import typing

import numpy as np

from pendulab.errors import ConfigError
from pendulab.io.config import Key
from pendulab.sim.blocks.base import Block, kernel, per_channel, record

if typing.TYPE_CHECKING:  # names of the generated module the kernels run in (pendulab.mechanics.generated)
    from pendulab.mechanics.generated import NY


class LowpassParams(typing.NamedTuple):
    a: np.ndarray  # per channel: 1 − exp(−2π f_c ts); 1 for an unfiltered channel
    b: np.ndarray  # exp(−2π f_c ts); 0 for an unfiltered channel, which then passes exactly


@kernel
def lowpass_measurement(P, Z, k, y):
    """``y ← ŷ_k = a y_k + b ŷ_{k−1}``, from ``ŷ_0 = y_0``."""
    for i in range(NY):
        if k == 0:
            Z[i] = y[i]
        else:
            Z[i] = P.a[i] * y[i] + P.b[i] * Z[i]
        y[i] = Z[i]


class Lowpass(Block):
    key = "lowpass"
    role = "sensor"
    placement = "board"
    title = "low-pass filter of the measurement"
    keyword = "lowpass_hz"
    keyword_doc = ("ArrayLike | None",
                   "Cut-off (Hz) of the board's first-order low-pass filter on the measurement, per output (0: "
                   "unfiltered); the result's y is the reading before it.")
    schema = {"sensors": {"lowpass_hz": Key((float, list), "cut-off of a first-order low-pass filter the controller "
                                           "applies to the measurement, one value for every channel or one per "
                                           "channel (0: that channel unfiltered)", "Hz", 0.0)}}
    hooks = {"sample": lowpass_measurement}

    @classmethod
    def build(cls, lowpass_hz, ctx):
        f = per_channel(lowpass_hz, ctx.ny, "sensors.lowpass_hz")
        nyquist = 0.5 / ctx.dt
        if not np.all(np.isfinite(f)) or np.any(f < 0) or np.any(f >= nyquist):
            raise ConfigError(f"sensors.lowpass_hz = {np.asarray(lowpass_hz).tolist()}: each must be 0 (unfiltered) or "
                              f"in (0, {nyquist:g}) Hz, below the Nyquist frequency of the sample rate")
        if not np.any(f > 0):
            return None
        x = 2.0 * np.pi * f * ctx.dt
        params = record(LowpassParams, a=np.where(f > 0, -np.expm1(-x), 1.0), b=np.where(f > 0, np.exp(-x), 0.0))
        return cls(params, state=np.zeros(ctx.ny), meta={"lowpass_hz": f.tolist()})

    @classmethod
    def from_config(cls, cfg):
        return cfg.get("sensors", {}).get("lowpass_hz")
