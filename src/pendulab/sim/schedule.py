"""The order of a sample, computed once from a block list: every back-end walks the same :class:`Schedule`.

The compiled loop and the host's step (:mod:`.assemble`), the reference loop (:mod:`.reference`) and the C export
(:mod:`pendulab.export.controller`) each read a schedule's steps, in order, and say what each step is in their
language (generated Python, NumPy, the board's step). A step is a block's hook (:class:`Hook`) or one of the
loop's own signal steps:

- the measurement: ``MEASURE`` (``y = C x``), the rig's sensors (``placement = "plant"``), ``RECORD_Y`` (the
  reading as a rig delivers it), the board's sensors (a filter);
- the decision: the observer's sample, ``DEVIATION`` (``d = e``, or ``x − x_ref``), the supervisor's sample,
  the controller's (without one, ``FEEDFORWARD``: ``v = u_ff[k]``), the observer's and the supervisor's
  command hooks;
- the actuation: ``ACTUATE`` (``u = v``), the actuators' command hooks, ``RECORD_U``;
- the period, between two samples: every block's update hook, ``INTEGRATE`` (the plant and the blocks'
  continuous states over the period), every block's after hook.

Within a phase blocks run in role order (:data:`pendulab.sim.blocks.base.ROLES`) and, within a role, in the
registry's order.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

from pendulab.sim.blocks.base import ROLES, Block

MEASURE, RECORD_Y, DEVIATION, FEEDFORWARD, ACTUATE, RECORD_U, INTEGRATE = (
    "measure", "record_y", "deviation", "feedforward", "actuate", "record_u", "integrate")


def observer_of(blocks) -> Block | None:
    """The observer among ``blocks`` (a loop has one at most), or None."""
    return next((b for b in blocks if b.role == "observer"), None)


@dataclass(frozen=True)
class Hook:
    """Block ``block``'s hook of ``phase``."""

    block: Block
    phase: str


class Schedule:
    """The steps of a sample and of the period after it, for ``blocks`` (any order: sorted here)."""

    def __init__(self, blocks):
        self.blocks = tuple(b for role in ROLES for b in blocks if b.role == role)

    def of(self, role: str, placement: str | None = None) -> list:
        return [b for b in self.blocks if b.role == role and placement in (None, b.placement)]

    @cached_property
    def observer(self) -> Block | None:
        return observer_of(self.blocks)

    @cached_property
    def measurement(self) -> tuple:
        return (MEASURE, *(Hook(b, "sample") for b in self.of("sensor", "plant")), RECORD_Y,
                *(Hook(b, "sample") for b in self.of("sensor", "board")))

    @cached_property
    def decision(self) -> tuple:
        controller = self.of("controller")
        return (*([Hook(self.observer, "sample")] if self.observer else []), DEVIATION,
                *(Hook(b, "sample") for b in self.of("supervisor")),
                Hook(controller[0], "sample") if controller else FEEDFORWARD,
                *(Hook(b, "command") for role in ("observer", "supervisor") for b in self.of(role)
                  if "command" in b.hooks))

    @cached_property
    def actuation(self) -> tuple:
        return (ACTUATE, *(Hook(b, "command") for b in self.of("actuator")), RECORD_U)

    def phase(self, phase: str) -> tuple:
        """Every block's hook of ``phase`` (``update``, ``after``), in role order."""
        return tuple(Hook(b, phase) for b in self.blocks if phase in b.hooks)

    @cached_property
    def period(self) -> tuple:
        return (*self.phase("update"), INTEGRATE, *self.phase("after"))
