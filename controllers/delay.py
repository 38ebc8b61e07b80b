"""The pneumatic delay line of eq. 23 for N ≥ 1 rigs, shared by the simulators (which apply the
delayed force) and the controllers (whose predictor must know the commands still in the pipe)."""

from __future__ import annotations

import numpy as np


class DelayLine:
    """Eq. 23: the force applied on [t_i, t_i+1) is the command of tick i − l (zero before the
    first command), clipped to the force limit; one row per rig.

    Why not MuJoCo's actuator `delay`: the engine reads the delayed control at each RK4 stage
    time, so the last stage of the step just before a switch already sees the new command
    (measured: a 10 ms pulse moves the wheel 3 % more than the exact answer). Holding the applied
    force in `ctrl` over whole control periods is exact for any integrator.

    n: rigs; periods: l; limit: (n,) or scalar bound on |u| in newtons (inf or None: unbounded).
    """

    def __init__(self, n: int, periods: int, limit=None):
        self.periods = periods
        limit = np.inf if limit is None else limit
        self.limit = np.broadcast_to(np.asarray(limit, dtype=float), (n,)).copy()
        self.unbounded = bool(np.all(np.isinf(self.limit)))
        self.lower, self.upper = -self.limit[:, None], self.limit[:, None]  # bounds of (n, m) blocks
        self.queue = np.zeros((n, periods))
        self.applied = np.zeros(n)

    def reset(self) -> None:
        self.queue[:] = 0.0
        self.applied[:] = 0.0

    def _clip(self, u):
        if self.unbounded:  # np.clip to ±inf changes no value (not NaN, not −0.0): skip it on the hot path
            return u.copy()
        if u.ndim == 1:
            return np.clip(u, -self.limit, self.limit)
        return np.clip(u, -self.limit[:, None], self.limit[:, None])

    def push(self, u_command):
        """Enter this tick's commands (n,); return the forces applied over this period (n,)."""
        if self.periods == 0:
            self.applied = self._clip(np.asarray(u_command, dtype=float))
        else:
            self.applied = self._clip(self.queue[:, 0].copy())
            self.queue[:, :-1] = self.queue[:, 1:]
            self.queue[:, -1] = u_command
        return self.applied

    def upcoming(self):
        """The forces applied from now on (n,): already known when l ≥ 1, else the last applied."""
        return self._clip(self.queue[:, 0]) if self.periods else self.applied

    def pending(self):
        """The l forces still to be applied (n, l), oldest first (what the predictor of eq. 27 needs)."""
        return self._clip(self.queue)
