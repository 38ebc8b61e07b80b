"""The pneumatic delay d = l·Δt (eq. 23): exact, counted in physics steps, zero-order hold."""

import mujoco
import numpy as np
import pytest

from conftest import StepController
from qcsim.rig.params import RigParameters
from qcsim.rig.simulators import MujocoPlant, ScipyPlant
from qcsim.rig.roads import SineRoad
from qcsim.sim.simulation import simulate


@pytest.mark.parametrize("timestep_s, delay_s", [(5e-4, 0.04), (1e-3, 0.04), (5e-4, 0.02), (5e-4, 0.0)])
def test_commanded_step_reaches_the_actuator_exactly_d_later(timestep_s, delay_s):
    """Record the force MuJoCo applies during every physics step (the actuator-force sensor of each
    step every rollout call returns, in order: one period a call or several, as the loop's path
    has it); count steps from the command."""
    from mujoco import rollout

    params = RigParameters.default().replace(timestep_s=timestep_s, delay_s=delay_s)
    plant = MujocoPlant(params, SineRoad(amplitude_m=1e-3))
    sensor = mujoco.mj_name2id(plant.model, mujoco.mjtObj.mjOBJ_SENSOR, "pneumatic_force")
    adr = plant.model.sensor_adr[sensor]
    applied = []
    real_rollout = rollout.Rollout.rollout

    def recording_rollout(self, *args, sensordata, **kwargs):
        out = real_rollout(self, *args, sensordata=sensordata, **kwargs)
        applied.extend(sensordata[0, :, adr])  # the steps of this call
        return out

    command_tick = 7
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(rollout.Rollout, "rollout", recording_rollout)
        simulate(plant, StepController(command_tick, 123.0), duration_s=0.2)
    applied = np.array(applied)
    per_period = params.steps_per_control
    first = int(np.argmax(applied != 0))
    assert first - command_tick * per_period == round(delay_s / timestep_s)
    assert np.all(applied[:first] == 0) and np.all(applied[first:] == 123.0)
    # Zero-order hold: the force changes only at control instants (multiples of Δt).
    changes = np.flatnonzero(np.diff(applied)) + 1
    assert np.all(changes % per_period == 0)


@pytest.mark.parametrize("make_plant", [lambda p, r: MujocoPlant(p, r), lambda p, r: ScipyPlant(p, r, dof=2)])
def test_applied_force_is_the_command_l_periods_earlier(make_plant):
    params = RigParameters.default().replace(force_limit_N=100.0)
    rng = np.random.default_rng(5)
    commands = rng.uniform(-150, 150, 60)

    class Replay:
        signal_names = ()
        def reset(self): self.i = 0
        def __call__(self, m):
            self.i += 1
            return float(commands[self.i - 1])
        def signals(self): return ()

    tr = simulate(make_plant(params, SineRoad(amplitude_m=5e-4)), Replay(), duration_s=0.5)
    n_delay = params.delay_periods
    expected = np.clip(np.r_[np.zeros(n_delay), commands[:len(tr.time_s) - n_delay]], -100, 100)
    np.testing.assert_array_equal(tr.columns["u_applied_N"], expected)
    np.testing.assert_array_equal(tr.columns["u_command_N"], commands[:len(tr.time_s)])
