"""State estimation: Luenberger observers (:mod:`.luenberger`), model-copy observers, sliding-mode and
nonlinear Luenberger (:mod:`.model_observer`) with the sliding-mode design rules (:mod:`.sliding_mode`),
and the Butterworth filters of the uncertainty estimate (:mod:`.filters`)."""

from pendulab.estimation.luenberger import LuenbergerObserver, luenberger

__all__ = ["LuenbergerObserver", "luenberger"]
