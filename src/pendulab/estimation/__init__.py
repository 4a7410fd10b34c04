"""State estimation: Luenberger observers."""

from pendulab.estimation.luenberger import LuenbergerObserver, luenberger

__all__ = ["LuenbergerObserver", "luenberger"]
