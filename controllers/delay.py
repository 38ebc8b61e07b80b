"""The pneumatic delay line of eq. 23, shared by the plants (which apply the delayed force) and the
controllers (whose predictor must know the commands still in the pipe)."""

from __future__ import annotations

import collections


class DelayLine:
    """The pneumatic delay of eq. 23: the force applied on [t_i, t_i+1) is the command of tick
    i − l (zero before the first command), clipped to the force limit.

    Why not MuJoCo's actuator `delay`: the engine reads the delayed control at each RK4 stage
    time, so the last stage of the step just before a switch already sees the new command
    (measured: a 10 ms pulse moves the wheel 3 % more than the exact answer). Holding the applied
    force in `ctrl` over whole control periods is exact for any integrator.
    """

    def __init__(self, periods: int, force_limit_N: float | None):
        self.periods, self.limit = periods, force_limit_N
        self.reset()

    def reset(self) -> None:
        self._queue = collections.deque([0.0] * self.periods)
        self._applied = 0.0

    def _clip(self, u: float) -> float:
        return u if self.limit is None else min(max(u, -self.limit), self.limit)

    def push(self, u_command_N: float) -> float:
        """Enter the command of this tick; return the force applied over this period."""
        self._queue.append(float(u_command_N))
        self._applied = self._clip(self._queue.popleft())
        return self._applied

    def upcoming(self) -> float:
        """The force applied from now on: already known when l ≥ 1, else the last one applied."""
        return self._clip(self._queue[0]) if self._queue else self._applied

    def pending(self) -> list[float]:
        """The l forces still to be applied, oldest first (what the predictor of eq. 27 needs)."""
        return [self._clip(u) for u in self._queue]
