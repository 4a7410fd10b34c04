"""The way onto a real rig: the board ↔ host protocol (:mod:`.protocol`, specified in docs/protocol.md)."""
