"""The same seed gives the same numbers, bit for bit; another seed gives others."""

import numpy as np

from conftest import VelocityFeedback
from qcsim.rig.params import RigParameters
from qcsim.rig.simulators import MujocoPlant
from qcsim.rig.roads import Iso8608Road, RandomRoad
from qcsim.sim.simulation import SensorNoise, simulate


def _run(seed, noise_seed):
    plant = MujocoPlant(RigParameters.default(), RandomRoad(rms_m=2e-3, seed=seed))
    tr = simulate(plant, VelocityFeedback(), duration_s=3.0,
                  noise=SensorNoise(pos_m=1e-5, vel_m_per_s=1e-4, acc_m_per_s2=1e-2, seed=noise_seed))
    return np.column_stack(list(tr.columns.values()))


def test_same_seed_same_bits():
    a, b = _run(7, 1), _run(7, 1)
    assert a.tobytes() == b.tobytes()
    assert not np.array_equal(a, _run(8, 1))
    assert not np.array_equal(a, _run(7, 2))  # the noise seed matters too


def test_roads_are_deterministic_for_a_seed():
    t = np.linspace(0, 10, 1001)
    assert RandomRoad(seed=3)(t).tobytes() == RandomRoad(seed=3)(t).tobytes()
    assert Iso8608Road(seed=3)(t).tobytes() == Iso8608Road(seed=3)(t).tobytes()
    assert not np.array_equal(RandomRoad(seed=3)(t), RandomRoad(seed=4)(t))
