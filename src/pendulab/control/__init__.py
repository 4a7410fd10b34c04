"""Controller design: LQR (continuous, discrete), pole placement."""

from pendulab.control.statefeedback import StateFeedback, dlqr, lqr, place

__all__ = ["StateFeedback", "lqr", "dlqr", "place"]
