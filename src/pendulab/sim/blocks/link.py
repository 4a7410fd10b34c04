"""Actuator block: the link between host and board, which drops commands, and the board's watchdog.

The host sends one command per sample; the link loses it with probability that makes
``drop_rate`` of all commands lost, in bursts of ``burst_length`` consecutive samples (a burst
starts after a received sample with probability ``drop_rate / (burst_length (1 − drop_rate))``,
drawn by :func:`pendulab.sim.kernels.uniform` from the rollout's seed and the sample, so a drop
pattern is reproducible from the seed). A lost measurement leaves the host nothing to answer,
so it shows here as a lost command too. On a lost command the board holds the last one it
received (``on_drop = "hold"``) or applies 0 V (``"zero"``). After ``watchdog_samples``
consecutive samples without a command the board applies 0 V and latches a fault for the rest of
the run (0: no watchdog). Records ``LINK``: per sample, whether the command arrived and the fault.
``Z = [samples left in the burst, samples without a command, fault, the held command (NU)]``.
"""

from __future__ import annotations

import typing
from dataclasses import dataclass

import numpy as np

from pendulab.errors import ConfigError
from pendulab.io.config import Key
from pendulab.sim.blocks.base import Block, Record, check_number, kernel, record

if typing.TYPE_CHECKING:  # names of the generated module the kernels run in (pendulab.mechanics.generated)
    from pendulab.mechanics.generated import NU
    from pendulab.sim.kernels import uniform

STREAM = 1 << 20  # the channel index of the link's draws (sensor channels draw 0 .. NY − 1)


@dataclass(frozen=True)
class Link:
    """Host ↔ board link: ``drop_rate`` (fraction of commands lost), ``burst_length`` (samples per
    loss), ``watchdog_samples`` (0: none) and ``on_drop`` ('hold' or 'zero')."""

    drop_rate: float = 0.0
    burst_length: int = 1
    watchdog_samples: int = 0
    on_drop: str = "hold"

    def __post_init__(self):
        check_number(self.drop_rate, "link.drop_rate", "a fraction in [0, 1)", lambda v: 0 <= v < 1)
        for name, low in (("burst_length", 1), ("watchdog_samples", 0)):
            check_number(getattr(self, name), f"link.{name}", f"a whole number >= {low}", lambda v: v >= low, whole=True)
        if self.on_drop not in ("hold", "zero"):
            raise ConfigError(f"link.on_drop = {self.on_drop!r}: must be 'hold' or 'zero'")

    @property
    def burst_start(self) -> float:
        """Probability that a burst starts after a received sample."""
        return self.drop_rate / (self.burst_length * (1.0 - self.drop_rate))


class LinkParams(typing.NamedTuple):
    start: float  # probability that a burst starts
    burst: int  # samples per burst
    watchdog: int  # samples without a command before the fault (0: none)
    zero: bool  # a lost command applies 0 (else the last one received)


@kernel
def link_receive(P, Z, seed, k, r, u, LINK, arrived):
    """The board's side of sample ``k``: ``u`` if it ``arrived`` and the link does not lose it, else the held
    command (or 0); 0 after the watchdog's fault. Returns whether the command was lost."""
    lost = not arrived
    if Z[0] > 0.0:
        lost = True
        Z[0] -= 1.0
    elif uniform(seed, k, STREAM) < P.start:
        lost = True
        Z[0] = P.burst - 1.0
    if lost:
        Z[1] += 1.0
        for j in range(NU):
            u[j] = 0.0 if P.zero else Z[3 + j]
    else:
        Z[1] = 0.0
        for j in range(NU):
            Z[3 + j] = u[j]
    if P.watchdog > 0 and Z[1] >= P.watchdog:
        Z[2] = 1.0
    if Z[2] > 0.0:
        for j in range(NU):
            u[j] = 0.0
    LINK[r, 0] = 0.0 if lost else 1.0
    LINK[r, 1] = Z[2]
    return lost


@kernel
def link_command(P, Z, seed, k, r, u, LINK):
    """The command the board applies, of a host that sends one at every sample (:func:`link_receive`)."""
    link_receive(P, Z, seed, k, r, u, LINK, True)


class LinkBlock(Block):
    key = "link"
    role = "actuator"
    placement = "plant"
    title = "the host ↔ board link"
    keyword = "link"
    keyword_doc = ("Link | None",
                   "The host-board link: commands lost in bursts, the board's watchdog (pendulab.sim.Link).")
    schema = {"link": {
        "drop_rate": Key(float, "fraction of the host's commands the link loses", "", 0.0),
        "burst_length": Key(int, "consecutive samples each loss lasts", "samples", 1),
        "watchdog_samples": Key(int, "samples without a command after which the board applies 0 V and latches a "
                                     "fault (0: no watchdog)", "samples", 0),
        "on_drop": Key(str, "what the board applies when a command is lost: 'hold' (the last one received) or "
                            "'zero'", "", "hold"),
    }}
    hooks = {"command": link_command}
    helpers = (link_receive,)
    receive = staticmethod(link_receive)  # the kernel a twin board calls with ``arrived``: a command may not come
    records = {"LINK": Record(2, "link", ("link_received", "link_fault"))}  # per sample: a command received
    # (1/0), the watchdog's fault (1/0)

    def facts(self) -> dict:
        return {"link": self}

    @classmethod
    def build(cls, link, ctx):
        if link is None:
            return None
        if not isinstance(link, Link):
            raise ConfigError(f"link = {link!r}: must be pendulab.sim.Link(drop_rate, burst_length, ...)")
        if link.drop_rate == 0 and link.watchdog_samples == 0:
            return None
        params = record(LinkParams, start=link.burst_start, burst=link.burst_length, watchdog=link.watchdog_samples,
                        zero=link.on_drop == "zero")
        return cls(params, state=np.concatenate([np.zeros(3), ctx.u_ref]), meta={"link": link.__dict__.copy()})

    @classmethod
    def from_config(cls, cfg):
        return Link(**cfg["link"]) if "link" in cfg else None
