"""The loop's blocks, registered in chain order: the one place where a block is added.

Sensors: :mod:`.quantizer` (encoders), :mod:`.missed_counts`, :mod:`.noise`, :mod:`.delay` (one block, on the
measurement here and on the input below), :mod:`.lowpass` (the board's filter); observers:
:mod:`.luenberger`, :mod:`.luenberger_predictor` (across a measurement delay), :mod:`.model_copy`
(sliding-mode, nonlinear Luenberger); supervisor:
:mod:`.swing_up`; controllers: :mod:`.state_feedback`, :mod:`.delayed_feedback`, :mod:`.pfl`; actuators:
:mod:`.saturation`, the input's :mod:`.delay`, :mod:`.link` (lost commands, watchdog), :mod:`.pwm` (supply, duty
resolution), :mod:`.deadband`, :mod:`.current_limit`; :mod:`.disturbance`; :mod:`.user` (a user's own controller or observer);
an exported C controller in the loop: :mod:`.foreign`; the contract they keep: :mod:`.base`.

Within a role, blocks run in the order they are listed here (measurements are quantized,
then counts are missed, then noise is added, then delayed, then the board filters them; inputs are saturated, delayed, lost on
the link, turned into a duty cycle, cut by the dead zone and by the bridge's current limit). A new block is one
module (its parameters, state, compiled hooks, reference hooks, ``simulate`` keyword and
experiment-file entries; see :mod:`pendulab.sim.blocks.base`) and one line below.
"""

from pendulab.sim.blocks.base import Block, Context, LoopParams, kernel
from pendulab.sim.blocks.current_limit import CurrentLimit
from pendulab.sim.blocks.deadband import Deadband
from pendulab.sim.blocks.delay import InputDelay, MeasurementDelay
from pendulab.sim.blocks.delayed_feedback import DelayedFeedback
from pendulab.sim.blocks.disturbance import Disturbance
from pendulab.sim.blocks.foreign import Foreign
from pendulab.sim.blocks.link import Link, LinkBlock
from pendulab.sim.blocks.lowpass import Lowpass
from pendulab.sim.blocks.luenberger import Luenberger
from pendulab.sim.blocks.luenberger_predictor import LuenbergerPredictor
from pendulab.sim.blocks.missed_counts import MissedCounts
from pendulab.sim.blocks.model_copy import ModelCopy
from pendulab.sim.blocks.noise import Noise
from pendulab.sim.blocks.pfl import Pfl
from pendulab.sim.blocks.pwm import Pwm
from pendulab.sim.blocks.quantizer import Encoder, Quantizer
from pendulab.sim.blocks.saturation import Saturation
from pendulab.sim.blocks.state_feedback import StateFeedback
from pendulab.sim.blocks.swing_up import SwingUp
from pendulab.sim.blocks.user import UserController, UserControllerBlock, UserObserver, UserObserverBlock

REGISTRY: tuple[type[Block], ...] = (
    Quantizer,
    MissedCounts,
    Noise,
    MeasurementDelay,
    Lowpass,
    Luenberger,
    LuenbergerPredictor,
    ModelCopy,
    UserObserverBlock,
    Foreign,
    SwingUp,
    StateFeedback,
    DelayedFeedback,
    Pfl,
    UserControllerBlock,
    Saturation,
    InputDelay,
    LinkBlock,
    Pwm,
    Deadband,
    CurrentLimit,
    Disturbance,
)

__all__ = ["REGISTRY", "Block", "Context", "LoopParams", "kernel", "Encoder", "Link", "UserController", "UserObserver"]
