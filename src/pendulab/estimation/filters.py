"""Butterworth low-pass filters as second-order sections: SciPy designs them, one stepper runs them.

:class:`Butterworth` is the digital filter (bilinear transform with the cut-off prewarped, so
its −3 dB point is exactly ``wc``) that runs at the loop's sample rate: the sliding-mode
observer's uncertainty estimate (thesis B eqs. 51–53, a second-order Butterworth per
channel), and the zero-phase smoothing of offline identification. Offline, SciPy's
``sosfilt`` filters whole records; in the compiled loop the sections run one sample at a time
in the same direct form II transposed (:func:`pendulab.sim.blocks.model_copy.sos_step`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pendulab.errors import DesignError
from pendulab.io.records import check_record


@dataclass(frozen=True)
class Butterworth:
    """Butterworth low-pass of ``order`` with cut-off ``wc`` (rad/s), one per column of the signal."""

    wc: float
    order: int = 2

    def __post_init__(self):
        if not (np.isfinite(self.wc) and self.wc > 0):
            raise DesignError(f"wc = {self.wc!r}: the cut-off must be a finite number > 0 rad/s")
        if isinstance(self.order, bool) or not isinstance(self.order, int) or self.order < 1:
            raise DesignError(f"order = {self.order!r}: must be a whole number >= 1")

    def sos(self, dt: float) -> np.ndarray:
        """Second-order sections ``[b0, b1, b2, 1, a1, a2]`` at sample period ``dt``; refuses a
        cut-off at or above the Nyquist rate π/dt."""
        from scipy.signal import butter  # deferred: SciPy submodules load on use

        if not self.wc < np.pi / dt:
            raise DesignError(f"wc = {self.wc} rad/s: must be below the Nyquist rate pi/dt = {np.pi / dt:.4g} rad/s "
                              f"of the sample period dt = {dt} s")
        return np.ascontiguousarray(butter(self.order, self.wc / (2 * np.pi), fs=1.0 / dt, output="sos"))

    def filter(self, t, u, zero_phase: bool = False) -> np.ndarray:
        """Filter the samples ``u`` (rows at the uniformly spaced times ``t``) causally, or forward
        and then backward (``zero_phase``: no delay, squared magnitude; for offline
        identification, where the thesis shifted the filtered signals by hand)."""
        from scipy.signal import sosfilt  # deferred: SciPy submodules load on use

        t, u = check_record(t, u)
        sos = self.sos(float(t[1] - t[0]))
        y = sosfilt(sos, u, axis=0)
        return sosfilt(sos, y[::-1], axis=0)[::-1].copy() if zero_phase else y
