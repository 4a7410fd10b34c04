"""Controller design: LQR (continuous, discrete), pole placement, partial feedback linearization."""

from pendulab.control.pfl import PartialFeedbackLinearization, pfl
from pendulab.control.statefeedback import StateFeedback, dlqr, lqr, place

__all__ = ["StateFeedback", "lqr", "dlqr", "place", "PartialFeedbackLinearization", "pfl"]
