"""Sensor block: an encoder that misses counts.

An incremental encoder whose edges come too fast or too noisy for its decoder loses counts, and
a lost count is lost for good: the reading drifts from the true angle by one count each time.
At every sample, on every encoder channel that moved since the last sample, the decoder misses
one count in the direction of the motion with probability ``rate`` (the draw
:func:`pendulab.sim.kernels.uniform` of the rollout's seed, sample and channel, so a pattern is
reproducible from the seed). Runs after the quantizer, on its counts (``sensors.encoder_ppr``).
``Z = [offset per channel (rad), previous true reading per channel]``.
"""

from __future__ import annotations

import typing

import numpy as np

from pendulab.errors import ConfigError
from pendulab.io.config import Key
from pendulab.sim.blocks.base import Block, check_number, kernel, record

if typing.TYPE_CHECKING:  # names of the generated module the kernels run in (pendulab.mechanics.generated)
    from pendulab.mechanics.generated import NY
    from pendulab.sim.kernels import uniform


class MissedCountParams(typing.NamedTuple):
    q: np.ndarray  # resolution per channel (0: not an encoder)
    rate: float  # probability per sample and moving channel


@kernel
def miss_counts(P, Z, seed, k, y):
    """``y ← y + offset``; the offset loses one count against the motion with probability ``rate``."""
    for i in range(NY):
        if P.q[i] > 0.0:
            if k > 0:
                step = y[i] - Z[NY + i]
                if abs(step) > 0.5 * P.q[i] and uniform(seed, k, i) < P.rate:
                    Z[i] -= P.q[i] if step > 0.0 else -P.q[i]
            Z[NY + i] = y[i]
            y[i] += Z[i]


class MissedCounts(Block):
    key = "missed_counts"
    role = "sensor"
    placement = "plant"
    title = "missed encoder counts"
    keyword = "missed_count_rate"
    keyword_doc = ("float | None",
                   "Probability in [0, 1] that an encoder reading misses a count, per channel and sample (needs "
                   "encoder).")
    schema = {"sensors": {"missed_count_rate": Key(float, "probability per sample that a moving encoder misses one "
                                                  "count (lost for good: the reading drifts); needs encoder_ppr",
                                                  "1/sample", 0.0)}}
    hooks = {"sample": miss_counts}

    @classmethod
    def build(cls, rate, ctx):
        if rate is None or rate == 0:
            return None
        rate = check_number(rate, "sensors.missed_count_rate", "a probability in [0, 1]", lambda v: 0 <= v <= 1)
        q = ctx.notes.get("encoder_resolution")
        if q is None:
            raise ConfigError("sensors.missed_count_rate needs an encoder: give sensors.encoder_ppr")
        return cls(record(MissedCountParams, q=q, rate=rate), state=np.zeros(2 * ctx.ny),
                   meta={"missed_count_rate": float(rate)})

    @classmethod
    def from_config(cls, cfg):
        return cfg.get("sensors", {}).get("missed_count_rate")
