"""A controller that replays a given sequence of commands: the measured commands of a run that
`qcsim identify` fits the rig to, or a known force sequence a test drives the rig with."""

from __future__ import annotations

import numpy as np


class ReplayController:
    """Commands u_N[0], u_N[1], ... newtons, one per control period from the reset on, the last held
    once the sequence ends. It never reads its measurement (`uses_acceleration = False`: the engine
    need not compute the accelerometer before each call) and exposes no signals."""

    signal_names = ()
    uses_acceleration = False

    def __init__(self, u_N):
        self.u, self.tick = np.asarray(u_N, dtype=float), 0

    def reset(self):
        self.tick = 0

    def __call__(self, measurement):
        u = self.u[min(self.tick, len(self.u) - 1)]
        self.tick += 1
        return float(u)

    def signals(self):
        return ()
