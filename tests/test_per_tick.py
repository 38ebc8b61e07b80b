"""The loop's block path (MujocoRigs.block, run_loop): m control periods per rollout call after the
ticks whose states the call before gave, bit for bit the loop done tick by tick. Every test here
runs on each of its paths (the `path` fixture): serial; overlapped (qcsim.sim.overlap: the ticks
worked in the control thread while the next call steps); and overlapped until the watch finds the
cores busy after three calls of two periods (the serial path then takes over mid-way through one of
its own calls of four: two periods first)."""

import math
import threading

import numpy as np
import pytest

from qcsim.rig import simulators
from qcsim.rig.model import build_model
from qcsim.sim.batch import run, run_batch, run_configs
from qcsim.sim.config import build_config

PATHS = ("serial", "overlapped", "switched after 3 calls")


@pytest.fixture(autouse=True, params=PATHS)
def path(request, monkeypatch):
    from qcsim.sim import overlap

    monkeypatch.setattr(overlap, "_serial_until", [0.0])
    monkeypatch.setattr(overlap, "_watches", threading.local())  # each test's runs on a watch of their own
    monkeypatch.setattr(overlap, "second_thread_wanted", lambda: request.param != "serial")
    if request.param == "overlapped":
        monkeypatch.setattr(overlap.CoreWatch, "keeps_core", lambda self: True)
    elif request.param != "serial":  # every window found busy: the loop leaves the overlap at its first
        monkeypatch.setattr(overlap, "WINDOW_CALLS", int(request.param.split()[2]))
        monkeypatch.setattr(overlap, "MIN_CORE_SHARE", math.inf)
    return request.param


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


def test_the_default_rig_steps_four_periods_a_call_and_other_rigs_as_their_delay_allows():
    def block(**rig):
        return simulators.MujocoRigs([_config(rig=rig).rig], [_config().make_road()]).block

    assert block() == 4  # l = 4: m <= l
    assert block(delay_s=0.03) == 2 and block(delay_s=0.02) == 2  # l = 3 (3 does not divide 1000), l = 2
    assert block(delay_s=0.01) == 0 and block(delay_s=0.0) == 0  # l = 1, 0: one period a call
    assert block(delay_s=0.05) == 5 and block(delay_s=0.09) == 8  # l = 5, l = 9 (9 does not divide 1000)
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


class _UsersPassive:
    """A user's controller that does not read the acceleration, counting its calls: `at(calls)`
    commands (0 N)."""

    signal_names = ()
    uses_acceleration = False

    def __init__(self, plant):
        self.calls = 0

    def reset(self):
        self.calls = 0

    def __call__(self, measurement):
        self.calls += 1
        return self.at(self.calls)

    def at(self, calls):
        return 0.0

    def signals(self):
        return ()


class _Noting(_UsersPassive):
    """Method C, noting the thread of each call."""

    threads: list = []

    def at(self, calls):
        _Noting.threads.append(threading.current_thread().name)
        return 0.0


def test_a_users_controller_runs_where_its_path_puts_it(path):
    """Serial: every tick in the caller's thread. Overlapped (calls of two periods): beside call k
    the control thread works the ticks call k − 1 gave, so all but the last call's two ticks and
    the last tick there; switched after w calls: the ticks of the first w calls there, the rest here."""
    import qcsim

    config = qcsim.config({"run": {"duration_s": 1.0, "transient_s": 0.5}}, controller=_Noting)
    _Noting.threads = []
    result = run(config)
    there = {"serial": 0, "overlapped": 99}[path] if "switched" not in path else 2 * int(path.split()[2]) - 1
    assert _Noting.threads == ["qcsim-control"] * there + [threading.current_thread().name] * (101 - there)
    _same(result, _in_turn([config])[0])


def _bits(a):
    """An array's floats as integers (−0.0 is not 0.0), every NaN as one value."""
    a = np.asarray(a, dtype=float)
    return np.where(np.isnan(a), -1, a.view(np.int64))


@pytest.mark.parametrize("method, rig, controller", [
    ("A", {}, {}), ("B", {"force_limit_N": 30.0}, {}), ("D", {}, {}), ("D", {}, {"boundary_layer": 0.05}),
    ("A", {"delay_s": 0.0}, {"observer": "true"}), ("A", {"delay_s": 0.01}, {"predictor": "rectangle"}),
    ("B", {"delay_s": 0.07}, {}), ("C", {}, {})])
def test_the_one_rig_pipeline_is_the_array_pipeline_bit_for_bit(method, rig, controller):
    """controllers.unrolled (one rig, generated float code) against the array pipeline of N = 2
    (numpy: the batch's path) on the same inputs, tick after tick: every command and signal the
    same bits, on inputs that cross the bump gap both ways, make s exactly 0 (all zero), reach
    the force limit, and carry NaN and infinities."""
    from qcsim.controllers.pipeline import Pipeline, PipelineArrays
    from qcsim.sim.batch import _arrays

    config = build_config({"run": {"method": method}, "rig": rig, "controller": controller})
    arrays, _ = _arrays(config, config.rig)
    periods = config.rig.delay_periods
    one, two = Pipeline(arrays, periods), Pipeline(PipelineArrays.stack([arrays, arrays]), periods)
    assert one._block_one is not None and two._block_one is None
    one.reset()
    two.reset()
    rng = np.random.default_rng(5)
    x1 = rng.normal(size=(1, 60, 4)) * [0.3, 0.02, 0.5, 0.01]  # z1 − z2 beyond ±a = 15 mm at times
    x1[0, :3] = 0.0  # s = 0 exactly at the first tick
    w, applied = rng.normal(size=(1, 60)) * 2e-3, rng.normal(size=(1, 60)) * 50.0
    x1[0, 50, 1], x1[0, 53, 2], w[0, 55], applied[0, 57] = np.nan, np.inf, -np.inf, np.nan
    for first in range(0, 60, 4):  # blocks of four ticks, as the block path calls it, then one tick
        ticks = slice(first, first + 4)
        u1, s1 = one.step_block(x1[:, ticks], w[:, ticks], applied[:, ticks])
        u2, s2 = two.step_block(np.repeat(x1[:, ticks], 2, 0), np.repeat(w[:, ticks], 2, 0),
                                np.repeat(applied[:, ticks], 2, 0))
        np.testing.assert_array_equal(_bits(u1), _bits(u2[:1]))
        np.testing.assert_array_equal(_bits(s1), _bits(s2[:1]))
    u1 = one.step(x1[:, 0], w[:, 0], applied[:, 0])
    u2 = two.step(np.repeat(x1[:, 0], 2, 0), np.repeat(w[:, 0], 2), np.repeat(applied[:, 0], 2))
    np.testing.assert_array_equal(_bits(u1), _bits(u2[:1]))
    np.testing.assert_array_equal(_bits(one.signals), _bits(two.signals[:1]))


class _Fails:
    """A user's controller that commands 1e11 N (beyond what MuJoCo takes) or raises at a given tick
    (mid-block: the block path steps 4 periods a call), else a small force."""

    signal_names = ("n_calls",)
    uses_acceleration = False

    def __init__(self, plant, at: int = 6, how: str = "huge"):
        self.at, self.how = at, how

    def reset(self):
        self.calls = 0

    def __call__(self, m):
        self.calls += 1
        if self.calls - 1 == self.at:
            if self.how == "raise":
                raise RuntimeError("tick reached")
            return 1e11
        return 5.0 * m.vel_z1_m_per_s

    def signals(self):
        return (float(self.calls),)


def test_commands_that_end_runs_within_a_quiet_block_end_them_at_the_tick_of_tick_by_tick():
    """A user's controller whose command is beyond 1e10 N, or which raises, in the middle of a
    block, for one rig and for three in a batch (the others go on): the same ends, times, reasons
    and samples as the loop done tick by tick."""
    import functools

    import qcsim

    settings = {"run": {"duration_s": 0.2, "transient_s": 0.0}, "road": {"kind": "sine", "amplitude_m": 2e-3}}
    configs = [qcsim.config(settings, controller=functools.partial(_Fails, at=at, how=how))
               for at, how in ((6, "huge"), (7, "raise"), (1000, "huge"), (5, "raise"), (8, "huge"))]
    # blocks of ticks 1-4, 5-8, ...: ticks 6 and 7 mid-block, 5 a block's first, 8 its last
    for group in (configs[:1], configs[1:2], configs[3:4], configs[4:], configs):
        reference = _in_turn(group)
        got = run_batch(group)
        for result, ref in zip(got, reference, strict=True):
            assert result.trajectory.diverged_at_s == ref.trajectory.diverged_at_s
            assert result.trajectory.diverged_reason == ref.trajectory.diverged_reason
            _same(result, ref)
    ended = run_batch(configs[:2])
    assert [r.trajectory.diverged_at_s for r in ended] == [0.06, 0.07]
    assert "1e+11" in ended[0].trajectory.diverged_reason and "tick reached" in ended[1].trajectory.diverged_reason
    assert ended[0].trajectory.columns["n_calls"][-1] == 6.0  # one call a tick up to its last sample


def test_the_physics_trace_on_the_block_path_is_the_tick_by_tick_trace():
    """trace_physics on the block path (the reproduction's figures) keeps the same physics steps,
    bit for bit, as one period a call, for runs that end mid-block too (a 2.5 mm limit)."""
    roads = [{"kind": "sine", "amplitude_m": 3e-3}, {"kind": "random", "rms_m": 1e-3, "seed": 4}]
    configs = [_config("A", 2.0, road=road) for road in roads]
    plant = simulators.MujocoRigs(None, [c.make_road() for c in configs], models=[build_model(c.rig) for c in configs])
    assert plant.block == 4
    plant.trace_physics((0.5, 1.5))
    blocked = run_configs(configs, plant, divergence_limit_m=2.5e-3)
    reference = simulators.MujocoRigs(None, [c.make_road() for c in configs],
                                      models=[build_model(c.rig) for c in configs], step_ahead=False)
    reference.trace_physics((0.5, 1.5))
    in_turn = run_configs(configs, reference, divergence_limit_m=2.5e-3)
    ends = [r.trajectory.diverged_at_s for r in blocked]
    assert ends[0] < 0.5 < ends[1] < 1.5  # one run ends before the span, the other within it
    assert blocked[0].trajectory.physics is None and in_turn[0].trajectory.physics is None
    for result, ref in zip(blocked, in_turn, strict=True):
        _same(result, ref)
    for name in ("time_s", "acc_z1_m_per_s2"):
        np.testing.assert_array_equal(blocked[1].trajectory.physics[name], in_turn[1].trajectory.physics[name])


class _FailsReadingAcceleration(_Fails):
    """_Fails, reading the body acceleration (so its periods are stepped before its ticks are worked)."""

    signal_names = ("n_calls", "acc_seen")
    uses_acceleration = True

    def __call__(self, m):
        self.acc = m.acc_z1_m_per_s2
        return super().__call__(m) + 0.01 * m.acc_z1_m_per_s2

    def signals(self):
        return (float(self.calls), float(self.acc))


def test_a_controller_that_reads_the_acceleration_takes_blocks_bit_for_bit():
    """A user's controller that reads the acceleration: blocks of four periods stepped before their
    ticks, each tick's acceleration in its sample; the same samples, commands, ends and reasons as
    one period a call, for a huge command and an exception mid-block, a 2.5 mm displacement limit
    passed mid-block, and the recording's running sums."""
    import functools

    import qcsim

    settings = {"run": {"duration_s": 0.6, "transient_s": 0.0}, "road": {"kind": "sine", "amplitude_m": 2e-3}}
    configs = [qcsim.config(settings, controller=functools.partial(_FailsReadingAcceleration, at=at, how=how))
               for at, how in ((6, "huge"), (7, "raise"), (1000, "huge"))]
    plant = simulators.MujocoRigs(None, [c.make_road() for c in configs], models=[build_model(c.rig) for c in configs])
    assert plant.block == 4
    for record in (True, False):
        for limit in (1.0, 2.5e-3):
            got = run_configs(configs, plant, record=record, divergence_limit_m=limit)
            reference = _in_turn(configs, record=record, divergence_limit_m=limit)
            for result, ref in zip(got, reference, strict=True):
                assert result.metrics == ref.metrics
                if record:
                    _same(result, ref)
    assert [r.trajectory.diverged_at_s for r in run_configs(configs, plant, divergence_limit_m=2.5e-3)] == \
        [0.06, 0.07, 0.51]  # the last mid-block (ticks 49-52)
    seen = run(configs[2]).trajectory.columns
    np.testing.assert_array_equal(seen["acc_seen"], seen["acc_z1_m_per_s2"])  # each tick's own acceleration
    for k2, at in ((1e8, 0.02), (1e9, 0.01)):  # one rig's MuJoCo warning, placed at its tick
        config = qcsim.config({**settings, "rig": {"k2_tire_N_per_m": k2}},
                              controller=functools.partial(_FailsReadingAcceleration, at=1000))
        result, ref = run(config), _in_turn([config])[0]
        assert result.trajectory.diverged_at_s == ref.trajectory.diverged_at_s == at
        assert result.trajectory.diverged_reason == ref.trajectory.diverged_reason


@pytest.mark.parametrize("delay_s, block", [(0.02, 2), (0.05, 5), (0.09, 8)])
def test_other_delays_step_their_own_blocks_bit_for_bit(delay_s, block):
    """l = 2, 5 and 9 step 2, 5 and 8 periods a call (the largest divisors of 1000 up to l): Method A,
    B with a force limit, and a rig passing a 2.5 mm limit mid-block, as one period a call."""
    rig = {"delay_s": delay_s}
    configs = [_config("A", 1.0, rig=rig), _config("B", 1.0, rig={**rig, "force_limit_N": 30.0}),
               _config("A", 1.0, rig=rig, road={"kind": "sine", "amplitude_m": 3e-3})]
    plant = simulators.MujocoRigs(None, [c.make_road() for c in configs], models=[build_model(c.rig) for c in configs])
    assert plant.block == block
    got = run_configs(configs, plant, divergence_limit_m=2.5e-3)
    for result, ref in zip(got, _in_turn(configs, divergence_limit_m=2.5e-3), strict=True):
        _same(result, ref)
        assert result.trajectory.diverged_at_s == ref.trajectory.diverged_at_s
    assert any(r.trajectory.diverged for r in got)


class _RoadThatBreaks:
    """A user's road (no qcsim road class): a 3 mm, 4 Hz sine that is NaN at the control ticks
    (t = kΔt) from `at_s` on; the vibrator, driven at the physics steps' midpoints, never sees it."""

    def __init__(self, at_s):
        self.at_s = at_s

    def __call__(self, t_s):
        t = np.asarray(t_s, dtype=float)
        on_tick = np.abs(t / 0.01 - np.round(t / 0.01)) < 1e-6
        return np.where((t >= self.at_s) & on_tick, np.nan, 3e-3 * np.sin(2 * np.pi * 4.0 * t))


def _plant(configs, roads=None, **kw):
    return simulators.MujocoRigs(None, roads or [c.make_road() for c in configs],
                                 models=[build_model(c.rig) for c in configs], **kw)


def test_blocks_the_quick_check_refuses_give_the_bits_of_the_quiet_path():
    """MujocoRigs.quiet_block decides from the states alone; where it cannot vouch for a row (a
    displacement limit so large that z1 − z2 could overflow, a road that stops being finite) the
    loop takes its tick-by-tick checks: the same samples, ends and reasons as the loop done tick by
    tick, and without a divergence the same bits as the quiet path's."""
    configs = [_config("A", 1.0, road={"kind": "sine", "amplitude_m": 2e-3}), _config("B", 1.0)]
    quiet = [run(c) for c in configs]
    huge = run_configs(configs, _plant(configs), divergence_limit_m=1e308)
    plant = _plant(configs)
    plant.reset(10)
    plant.start_blocks(1e308)
    assert not plant.quiet_block(plant.state[:, None], 0)  # the limit itself sends the loop tick by tick
    for result, ref in zip(huge, quiet, strict=True):
        _same(result, ref)
    for at_s, tick in ((0.3, 30), (0.33, 33)):  # NaN from within a block (ticks 29-32), from a block's first
        broken = [_config("A", 1.0, road={"kind": "sine", "amplitude_m": 3e-3})] * 2
        roads = [_RoadThatBreaks(at_s), _RoadThatBreaks(10.0)]
        got = run_configs(broken, _plant(broken, roads))
        reference = run_configs(broken, _plant(broken, roads, step_ahead=False))
        assert got[0].trajectory.diverged_at_s == reference[0].trajectory.diverged_at_s == tick * 0.01
        assert got[0].trajectory.diverged_reason == reference[0].trajectory.diverged_reason
        assert "NaN" in got[0].trajectory.diverged_reason and not got[1].trajectory.diverged
        for result, ref in zip(got, reference, strict=True):
            _same(result, ref)


class _Overflows(_UsersPassive):
    """np.exp overflows at the 30th call (tick 29); 0 N throughout."""

    def at(self, calls):
        return min(float(np.exp(1000.0 if calls == 30 else 0.0)), 0.0)


def test_the_callers_numpy_error_settings_hold_on_every_path():
    """np.errstate is the caller's wherever the ticks are worked (each job runs in a copy of the
    caller's context): an overflow that the caller made an error ends the run at its tick."""
    import qcsim

    config = qcsim.config({"run": {"duration_s": 1.0, "transient_s": 0.5}}, controller=_Overflows)
    with np.errstate(over="raise"):
        result = run(config)
    assert result.trajectory.diverged_at_s == 0.29 and "FloatingPointError" in result.trajectory.diverged_reason
    with np.errstate(over="ignore"):
        assert not run(config).trajectory.diverged


class _Interrupts(_UsersPassive):
    """Ctrl-C from inside the controller at its 50th call, then 0.3 s in C code (sleep), where Python
    cannot stop it."""

    def at(self, calls):
        import _thread
        import time

        if calls == 50:
            _thread.interrupt_main()
            time.sleep(0.3)
        return 0.0


def test_rigs_reused_after_an_interrupted_run_give_the_runs_bits():
    """An interrupted run's controller may still be running (in the control thread, in C code):
    the rigs' next reset waits for it, so it cannot write into the next run."""
    import qcsim

    interrupted = qcsim.config({"run": {"duration_s": 2.0, "transient_s": 0.5}}, controller=_Interrupts)
    again = [_config("A", 2.0)]
    plant = simulators.MujocoRigs(None, [again[0].make_road()], models=[build_model(again[0].rig)])
    with pytest.raises(KeyboardInterrupt):
        run_configs([interrupted], plant)
    _same(run_configs(again, plant)[0], _in_turn(again)[0])
