"""Actuator block: the H-bridge's supply and PWM duty resolution.

The bridge applies a duty cycle of its supply: ``duty = V / supply_voltage``, clipped to [−1, 1]
(it cannot exceed its supply), and with ``pwm_bits`` its magnitude rounded to the nearest of the
``2^bits`` steps of the PWM counter (sign and magnitude, as a direction pin and a compare
register give): the applied voltage is within ½ LSB = ``supply_voltage / 2^(bits+1)`` of the
request, and ±``supply_voltage`` exactly at full duty. Voltage inputs only.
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


class PwmParams(typing.NamedTuple):
    supply: float  # V
    steps: float  # counter steps per full duty (0: no quantization)


@kernel
def pwm(P, u):
    """``u ← supply · quantized(clip(u / supply, −1, 1))``."""
    for j in range(NU):
        duty = min(max(u[j] / P.supply, -1.0), 1.0)
        if P.steps > 0.0:
            duty = math.copysign(math.floor(abs(duty) * P.steps + 0.5) / P.steps, duty)
        u[j] = duty * P.supply


class Pwm(Block):
    key = "pwm"
    role = "actuator"
    placement = "plant"
    title = "PWM duty and supply"
    feeds_observer = True
    keyword = "pwm"
    keyword_doc = ("tuple[float, int | None] | None",
                   "(supply, bits): the bridge's supply voltage (V) and duty resolution (bits; None: an ideal "
                   "duty).")
    schema = {"actuator": {
        "supply_voltage": Key(float, "the H-bridge's supply: inputs are clipped to ±supply_voltage", "V"),
        "pwm_bits": Key(int, "resolution of the PWM duty cycle: |duty| rounded to 2^pwm_bits steps (needs "
                             "supply_voltage)", "bit"),
    }}
    hooks = {"command": pwm}

    def facts(self) -> dict:
        return {"bridge": self}

    @classmethod
    def build(cls, value, ctx):
        if value is None:
            return None
        supply, bits = value
        supply = check_number(supply, "actuator.supply_voltage", "a finite number > 0", lambda v: 0 < v < math.inf)
        if bits is not None:
            bits = check_number(bits, "actuator.pwm_bits", "a whole number in [1, 32]", lambda v: 1 <= v <= 32, whole=True)
        units = getattr(ctx.plant, "input_units", None) or ()
        if any(unit != "V" for unit in units):
            raise ConfigError(f"actuator.supply_voltage: a PWM bridge drives voltage inputs; {ctx.plant.name}'s inputs "
                              f"are in {list(units)}")
        steps = 0.0 if bits is None else float(2 ** bits)
        meta = {"supply_voltage": supply, "pwm_bits": bits, "pwm_lsb": None if bits is None else supply / steps}
        return cls(record(PwmParams, supply=supply, steps=steps), meta=meta)

    @classmethod
    def from_config(cls, cfg):
        act = cfg.get("actuator", {})
        if "pwm_bits" in act and "supply_voltage" not in act:
            raise ConfigError("actuator.pwm_bits needs actuator.supply_voltage (duty = V / supply_voltage)")
        return (act["supply_voltage"], act.get("pwm_bits")) if "supply_voltage" in act else None

    def applied(self, u: np.ndarray) -> np.ndarray:
        """The voltage (V) the bridge applies for the request ``u`` (V): what the host logs as applied."""
        P = self.params
        duty = np.clip(u / P.supply, -1.0, 1.0)
        if P.steps > 0:
            duty = np.copysign(np.floor(np.abs(duty) * P.steps + 0.5) / P.steps, duty)
        return duty * P.supply
