"""Controller design: LQR (continuous, discrete) and pole placement (:mod:`.statefeedback`), partial
feedback linearization (:mod:`.pfl`), energy swing-up with its supervisor (:mod:`.swingup`)."""

from pendulab.control.pfl import PartialFeedbackLinearization, pfl
from pendulab.control.statefeedback import StateFeedback, dlqr, lqr, place

__all__ = ["StateFeedback", "lqr", "dlqr", "place", "PartialFeedbackLinearization", "pfl"]
