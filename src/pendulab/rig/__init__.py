"""The way onto a real rig: the board ↔ host protocol (:mod:`.protocol`, specified in docs/protocol.md), the
digital twin served as a board (:mod:`.board`, ``pendulab rig emulate``) and the host's loop (:mod:`.host`,
``pendulab rig run``; :class:`HostLoop`)."""

from pendulab.rig.host import HostLoop

__all__ = ["HostLoop"]
