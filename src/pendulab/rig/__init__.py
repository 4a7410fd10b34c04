"""The way onto a real rig: the board ↔ host protocol (:mod:`.protocol`, specified in docs/protocol.md), the
digital twin served as a board (:mod:`.board`, ``pendulab rig emulate``), the host's loop (:mod:`.host`,
``pendulab rig run``; :class:`HostLoop`) and the board's firmware against the simulated plant in lock step
(:mod:`.hil`, ``pendulab rig hil``)."""

from pendulab.rig.host import HostLoop

__all__ = ["HostLoop"]
