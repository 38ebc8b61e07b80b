import numpy as np
import pytest

from qcsim.params import RigParameters


@pytest.fixture
def params():
    return RigParameters()


class StepController:
    """Commands `level_N` from tick `at_tick` on (a test double for the controller interface)."""

    signal_names = ()

    def __init__(self, at_tick: int, level_N: float):
        self.at_tick, self.level_N, self.tick = at_tick, level_N, 0

    def reset(self):
        self.tick = 0

    def __call__(self, measurement):
        u = self.level_N if self.tick >= self.at_tick else 0.0
        self.tick += 1
        return u

    def signals(self):
        return ()


class SequenceController:
    """Replays a fixed sequence of commands, one per tick."""

    signal_names = ()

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
