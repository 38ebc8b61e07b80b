"""The loop's block path (MujocoRigs.block, run_loop): m control periods per rollout call while the
other thread works the ticks of the call before, bit for bit the loop done tick by tick."""

import threading

import numpy as np
import pytest

from qcsim.rig import simulators
from qcsim.rig.model import build_model
from qcsim.sim.batch import run, run_batch, run_configs
from qcsim.sim.config import build_config

NOISE = {"acc_m_per_s2": 0.05, "vel_m_per_s": 1e-3, "pos_m": 1e-4, "force_N": 0.5, "seed": 3}


def _config(method="A", duration_s=1.0, road=None, **extra):
    return build_config({"run": {"method": method, "duration_s": duration_s, "transient_s": 0.0},
                         "road": road or {"kind": "random", "rms_m": 1e-3, "seed": 2}, **extra})


def _in_turn(configs, record=True, nthread=0, **kw):
    """The same runs, one period per rollout call and each tick in turn (no step-ahead, no blocks)."""
    plant = simulators.MujocoRigs(None, [c.make_road() for c in configs], models=[build_model(c.rig) for c in configs],
                                  nthread=nthread, step_ahead=False)
    return run_configs(configs, plant, record=record, **kw)


def _same(result, reference):
    assert result.metrics == reference.metrics
    assert result.trajectory.columns.keys() == reference.trajectory.columns.keys()
    for name, column in reference.trajectory.columns.items():
        np.testing.assert_array_equal(result.trajectory.columns[name], column, err_msg=name)


def test_the_default_rig_steps_two_periods_a_call_and_other_rigs_as_their_delay_allows():
    def block(**rig):
        return simulators.MujocoRigs([_config(rig=rig).rig], [_config().make_road()]).block

    assert block() == 2  # l = 4: 2m <= l + 1
    assert block(delay_s=0.02) == 0 and block(delay_s=0.01) == 0  # l = 2, 1: one period a call
    assert block(delay_s=0.05) == 2 and block(delay_s=0.09) == 5  # l = 5 (3 does not divide 1000), l = 9
    assert block(valve_time_constant_s=0.005) == 0 and block(pole_friction_z1_N=3.0) == 0


@pytest.mark.parametrize("duration_s", [1.0, 0.07])  # an even and an odd number of ticks (a short last call)
def test_block_stepping_equals_tick_by_tick_bit_for_bit(duration_s):
    configs = [_config("A", duration_s, noise=NOISE), _config("B", duration_s, rig={"force_limit_N": 30.0}),
               _config("D", duration_s, road={"kind": "sine", "amplitude_m": 2e-3}), _config("C", duration_s)]
    reference = [_in_turn([c])[0] for c in configs]
    for config, ref in zip(configs, reference, strict=True):
        _same(run(config), ref)
    for nthread in (0, 2):
        for result, ref in zip(run_batch(configs, nthread=nthread), reference, strict=True):
            _same(result, ref)
        sums = run_batch(configs, nthread=nthread, record=False)
        assert [r.metrics for r in sums] == [r.metrics for r in _in_turn(configs, record=False, nthread=nthread)]


def test_runs_that_end_within_a_block_end_at_the_tick_of_tick_by_tick():
    """Rigs whose displacement passes the limit at different ticks (mid-call among them), and one
    rig's MuJoCo warning (read from its own data's counters) in the first or second period of a call."""
    roads = [{"kind": "sine", "amplitude_m": 3e-3}, {"kind": "sine", "amplitude_m": 1e-3},
             {"kind": "random", "rms_m": 2.5e-3, "seed": 4}]
    configs = [_config("A", 2.0, road=road) for road in roads]
    reference = _in_turn(configs, divergence_limit_m=2.5e-3)
    plant = simulators.MujocoRigs(None, [c.make_road() for c in configs], models=[build_model(c.rig) for c in configs])
    for record in (True, False):
        for result, ref in zip(run_configs(configs, plant, record=record, divergence_limit_m=2.5e-3),
                               _in_turn(configs, record=record, divergence_limit_m=2.5e-3), strict=True):
            assert result.metrics == ref.metrics
    assert len({r.metrics["diverged_at_s"] for r in reference}) == 3
    for k2, at in ((1e8, 0.02), (1e9, 0.01)):  # the warning in period 1, then in period 0, of the first call
        config = _config("A", 0.5, road={"kind": "sine", "amplitude_m": 2e-3}, rig={"k2_tire_N_per_m": k2})
        result, ref = run(config), _in_turn([config])[0]
        assert result.trajectory.diverged_at_s == ref.trajectory.diverged_at_s == at
        assert result.trajectory.diverged_reason == ref.trajectory.diverged_reason
        assert "MuJoCo warning" in result.trajectory.diverged_reason


class _Noting:
    """Method C in a user's controller that does not read the acceleration, noting its thread."""

    signal_names = ()
    uses_acceleration = False
    threads: list = []

    def __init__(self, plant):
        pass

    def reset(self):
        pass

    def __call__(self, measurement):
        _Noting.threads.append(threading.current_thread().name)
        return 0.0

    def signals(self):
        return ()


def test_a_users_controller_runs_in_the_guarded_thread_on_the_block_path():
    import qcsim

    config = qcsim.config({"run": {"duration_s": 1.0, "transient_s": 0.5}}, controller=_Noting)
    _Noting.threads = []
    result = run(config)
    assert _Noting.threads == ["qcsim-control"] * 101  # every tick, the last too
    _same(result, _in_turn([config])[0])
