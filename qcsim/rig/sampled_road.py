"""A road given by its samples: the measured road displacement of a run, replayed between them.

`qcsim identify` replays a measured run on the rig: the road w is known only at the control
instants t = iΔt, and the engine needs it at every physics step's midpoint (the vibrator force
f_e = K·w of eq. 4), so it is interpolated by a cubic spline through the samples (its error is of
order (ωΔt)⁴: 4e-4 relative at 5 Hz with Δt = 0.01 s).
"""

from __future__ import annotations

import numpy as np


class SampledRoad:
    """The road w(t) in metres through samples `w_m` at times `t_s` (seconds, increasing): a cubic
    spline (module docstring). Called with an array of times, it returns w there, m; `end_s` is
    the last sample's time."""

    kind = "measured"

    def __init__(self, t_s, w_m):
        from scipy.interpolate import CubicSpline

        t_s = np.asarray(t_s, dtype=float)
        self._spline = CubicSpline(t_s, np.asarray(w_m, dtype=float))
        self.end_s = float(t_s[-1])
        # A user road's protocol (qcsim.sim.user_code): the samples hold nothing above their Nyquist frequency.
        self.bandwidth_hz = 0.5 / float(t_s[1] - t_s[0])

    def __call__(self, t_s):
        return self._spline(np.asarray(t_s, dtype=float))

    def w_m(self, t_s):
        """The road displacement at `t_s` (seconds), metres: what a user's road gives the batch engine."""
        return self(t_s)
