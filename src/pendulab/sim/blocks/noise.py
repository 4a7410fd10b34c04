"""Sensor block: additive Gaussian measurement noise.

``y_i ← y_i + σ_i · n(seed, k, i)``, ``n`` the loop's counter-based standard normal draw
(:func:`pendulab.sim.kernels.gaussian`): the same for a rollout alone or inside a batch, in
any process or thread. ``σ`` per channel in the units of ``y``; channels with ``σ = 0``
draw nothing.
"""

from __future__ import annotations

import typing

import numpy as np

from pendulab.errors import ConfigError
from pendulab.io.config import Key
from pendulab.sim.blocks.base import Block, kernel, per_channel, record

if typing.TYPE_CHECKING:  # names of the generated module the kernels run in (pendulab.mechanics.generated)
    from pendulab.mechanics.generated import NY
    from pendulab.sim.kernels import gaussian


class NoiseParams(typing.NamedTuple):
    std: np.ndarray  # standard deviation per channel


@kernel
def add_noise(P, seed, k, y):
    """``y ← y + σ n(seed, k, ·)``."""
    for i in range(NY):
        if P.std[i] > 0.0:
            y[i] += P.std[i] * gaussian(seed, k, i)


class Noise(Block):
    key = "noise"
    role = "sensor"
    placement = "plant"
    title = "measurement noise"
    keyword = "noise_std"
    keyword_doc = ("ArrayLike | None",
                   "Standard deviation of additive Gaussian measurement noise per output, drawn by the compiled "
                   "loop's counter-based generator from seed (recorded in the result), so a rollout is reproduced "
                   "exactly by its seed, alone or inside a batch.")
    schema = {"sensors": {"noise_std": Key((float, list), "standard deviation of white Gaussian measurement noise, one "
                                          "value for every channel or one per channel", "output units", 0.0)}}
    hooks = {"sample": add_noise}

    @classmethod
    def build(cls, noise_std, ctx):
        std = per_channel(noise_std, ctx.ny, "noise_std")
        if not np.all(np.isfinite(std)) or np.any(std < 0):
            raise ConfigError(f"noise_std = {std.tolist()}: must be finite and >= 0")
        if not np.any(std > 0):
            return None
        return cls(record(NoiseParams, std=std), meta={"noise_std": std.tolist()})

    @classmethod
    def from_config(cls, cfg):
        return cfg.get("sensors", {}).get("noise_std")
