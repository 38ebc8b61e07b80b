"""Batch runs equal single runs bit for bit, on mixed methods, rig parameters and roads.

Bits are compared after adding +0.0, which turns −0.0 into +0.0 and changes nothing else: a single
run records u_applied from MuJoCo's actuator-force sensor, the batch from its delay line, and the
two may differ in the sign of a zero force."""

import numpy as np
import pytest

from qcsim.sim.batch import run_batch
from qcsim.sim.config import build_config
from qcsim.errors import QcsimInputError
from qcsim.sim.batch import run

NOISE = {"pos_m": 1e-5, "vel_m_per_s": 1e-4, "acc_m_per_s2": 1e-2, "force_N": 0.5, "seed": 3}
# (method, road, rig, controller, sensor noise)
MIXED = [("A", {"kind": "sine", "amplitude_m": 2e-3}, {}, {}, NOISE),
         ("B", {"kind": "random", "rms_m": 1e-3, "seed": 2}, {"m1_kg": 40.0},
          {"design": "continuous", "design_r": 3e-6}, {}),
         ("C", {"kind": "sine", "amplitude_m": 3e-3}, {"k1_N_per_m": 17000.0}, {}, {}),
         ("D", {"kind": "random", "rms_m": 1e-3, "seed": 5}, {"m2_kg": 12.0, "force_limit_N": 30.0}, {},
          {"vel_m_per_s": 2e-4, "seed": 7}),
         # A direct sum per component.
         ("A", {"kind": "iso8608", "road_class": "B", "speed_m_per_s": 12.0, "n_components": 250},
          {"c3_table_Ns_per_m": 20.0},
          {"us_star": 1.3, "T": [0.0, 0.0, 0.02, 0.0], "predictor": "rectangle"}, {}),
         ("B", {"kind": "sine", "amplitude_m": 1e-3}, {}, {"observer": "true", "design_r": 1e-6}, {**NOISE, "seed": 4})]


def _configs(duration_s=3.0):
    return [build_config({"run": {"method": m, "duration_s": duration_s, "transient_s": 1.0}, "road": road,
                          "rig": rig, "controller": ctl, "noise": noise}) for m, road, rig, ctl, noise in MIXED]


@pytest.mark.slow
@pytest.mark.parametrize("nthread", [0, 2])
def test_batch_equals_single_runs_bit_for_bit(nthread):
    configs = _configs()
    batch = run_batch(configs, nthread=nthread, stability=True)
    for config, b in zip(configs, batch, strict=True):
        single = run(config)
        assert b.trajectory.columns.keys() == single.trajectory.columns.keys()
        for name, values in single.trajectory.columns.items():
            assert (values + 0.0).tobytes() == (b.trajectory.columns[name] + 0.0).tobytes(), (config.method, name)
        assert b.metrics == single.metrics and b.stability == single.stability


def test_divergence_in_a_batch_matches_the_single_run():
    configs = [build_config({"run": {"method": "B", "duration_s": 2.0, "transient_s": 1.0},
                             "controller": {"design": "continuous"}}),  # eq. 10 as printed: diverges
               build_config({"run": {"method": "C", "duration_s": 2.0, "transient_s": 1.0}})]
    batch = run_batch(configs)
    single = run(configs[0])
    assert batch[0].metrics["diverged"] and batch[0].metrics["diverged_at_s"] == single.metrics["diverged_at_s"]
    np.testing.assert_array_equal(batch[0].trajectory.columns["z1_m"], single.trajectory.columns["z1_m"])
    assert not batch[1].metrics["diverged"] and batch[1].metrics == run(configs[1]).metrics


def test_mixed_timing_is_a_clear_error():
    a = build_config({"run": {"duration_s": 2.0, "transient_s": 1.0}})
    b = build_config({"run": {"duration_s": 3.0, "transient_s": 1.0}})
    with pytest.raises(QcsimInputError, match="one duration"):
        run_batch([a, b])


def test_metrics_only_batches_match_single_runs_to_rounding():
    """record=False keeps running sums instead of samples: the same metrics to ~1e-15 relative (the
    sums accumulate tick by tick, numpy's mean pairwise), and the same divergence times."""
    configs = _configs() + [build_config({"run": {"method": "B", "duration_s": 3.0, "transient_s": 1.0},
                                          "controller": {"design": "continuous"}})]  # diverges
    for config, b in zip(configs, run_batch(configs, nthread=2, record=False), strict=True):
        single = run(config).metrics
        assert b.trajectory.columns == {} and b.psd == ()
        assert b.metrics["diverged"] == single["diverged"] and b.metrics["diverged_at_s"] == single["diverged_at_s"]
        if single["diverged"]:
            assert b.metrics["J"] is None
            continue
        assert b.metrics["J"] == pytest.approx(single["J"], rel=1e-12)
        for key, value in single["rms"].items():
            assert b.metrics["rms"][key] == pytest.approx(value, rel=1e-12, abs=1e-300), key


def test_long_runs_cross_road_blocks_identically():
    """12 s crosses a 10 s road block (and a block of noise draws): batch and single runs still
    agree bit for bit; the noise does change the run."""
    road = {"kind": "random", "rms_m": 1e-3, "seed": 9}
    config = build_config({"run": {"method": "A", "duration_s": 12.0, "transient_s": 1.0}, "road": road,
                           "noise": NOISE})
    quiet = build_config({"run": {"method": "A", "duration_s": 12.0, "transient_s": 1.0}, "road": road})
    b, b_quiet = run_batch([config, quiet])
    single = run(config)
    for name, values in single.trajectory.columns.items():
        assert (values + 0.0).tobytes() == (b.trajectory.columns[name] + 0.0).tobytes(), name
    assert not np.array_equal(b.trajectory.columns["u_command_N"], b_quiet.trajectory.columns["u_command_N"])
    quiet_single = run(quiet).trajectory.columns["u_command_N"]
    assert (quiet_single + 0.0).tobytes() == (b_quiet.trajectory.columns["u_command_N"] + 0.0).tobytes()


def test_physics_trace_is_the_engines_own_steps_and_changes_no_bit():
    """Fig. 2/5 draw z̈1 at every physics step: those values, at the sampling instants, are the
    sampled z̈1 bit for bit, between them they are resolved at h, and tracing changes no bit of a run
    (mixed A/C: C alone would step open loop, chunks of periods per call)."""
    configs = _configs(2.0)[:3]
    plain = run_batch(configs)
    traced = run_batch(configs, physics_span_s=(0.5, 1.5))
    for a, b in zip(plain, traced, strict=True):
        for name, column in a.trajectory.columns.items():
            np.testing.assert_array_equal(column, b.trajectory.columns[name], err_msg=name)
        trace = b.trajectory.physics
        h, dt = b.params.timestep_s, b.params.control_period_s
        steps = round(dt / h)
        assert trace["time_s"][0] == pytest.approx(0.5) and trace["time_s"][-1] == pytest.approx(1.5 - h)
        np.testing.assert_allclose(np.diff(trace["time_s"]), h, rtol=1e-9)
        at_samples = b.trajectory.columns["acc_z1_m_per_s2"][50:150]
        np.testing.assert_array_equal(trace["acc_z1_m_per_s2"][::steps], at_samples)
        assert a.trajectory.physics is None
    passive = run_batch([build_config({"run": {"method": "C", "duration_s": 2.0}})], physics_span_s=(0.5, 1.5))[0]
    np.testing.assert_array_equal(passive.trajectory.physics["acc_z1_m_per_s2"][::steps],
                                  passive.trajectory.columns["acc_z1_m_per_s2"][50:150])


def test_time_response_draws_the_physics_steps_where_traced():
    from qcsim.outputs.figures import time_response

    result = run_batch([build_config({"run": {"method": "A", "duration_s": 2.0}})], physics_span_s=(1.0, 2.0))[0]
    fig = time_response({"A": result}, span_s=(1.0, 2.0))
    line = fig.axes[0].lines[0]
    assert len(line.get_xdata()) == len(result.trajectory.physics["time_s"]) > 5 * 100
    assert "every physics step" in fig.axes[0].get_xlabel()
    result.trajectory.physics = None
    fig = time_response({"A": result}, span_s=(1.0, 2.0))
    assert len(fig.axes[0].lines[0].get_xdata()) == 101 and "every sample" in fig.axes[0].get_xlabel()


@pytest.mark.parametrize("rigs", [1, 4])
def test_open_loop_chunks_equal_the_tick_by_tick_loop(rigs):
    """Passive batches step a chunk of periods per rollout call with no Python per tick
    (MujocoRigs.sample_chunk): rows, running sums, divergence ticks and reasons, and the physics
    trace equal the tick-by-tick loop's, bit for bit. A displacement limit of 2.5 mm makes the
    larger roads' rigs 'diverge' mid-chunk, at different ticks."""
    from qcsim.rig.model import build_model
    from qcsim.rig.simulators import MujocoRigs
    from qcsim.sim.batch import run_configs

    roads = [{"kind": "sine", "amplitude_m": 3e-3}, {"kind": "sine", "amplitude_m": 1e-3},
             {"kind": "random", "rms_m": 2.5e-3, "seed": 4}, {"kind": "bump", "height_m": 4e-3}]
    configs = [build_config({"run": {"method": "C", "duration_s": 3.0, "transient_s": 1.0}, "road": road})
               for road in roads[:rigs]]
    for record in (True, False):
        out = {}
        for open_loop in (True, False):
            plant = MujocoRigs(None, [c.make_road() for c in configs], models=[build_model(c.rig) for c in configs],
                               open_loop=open_loop)
            assert (plant.chunk > 1) == open_loop
            plant.trace_physics((0.5, 2.5))
            out[open_loop] = run_configs(configs, plant, record=record, divergence_limit_m=2.5e-3)
        for chunked, ticked in zip(out[True], out[False], strict=True):
            assert chunked.metrics == ticked.metrics
            for name, column in ticked.trajectory.columns.items():
                np.testing.assert_array_equal(chunked.trajectory.columns[name], column, err_msg=name)
            if record and ticked.trajectory.physics is None:
                assert chunked.trajectory.physics is None  # a run that ended before the span
            elif record:
                for name in ("time_s", "acc_z1_m_per_s2"):
                    np.testing.assert_array_equal(chunked.trajectory.physics[name], ticked.trajectory.physics[name])
        diverged = [r.metrics["diverged_at_s"] for r in out[True]]
        assert diverged[0] is not None and (rigs == 1 or diverged[1] is None)
        assert len({d for d in diverged if d is not None}) == (1 if rigs == 1 else 3)  # at distinct ticks


class _ThreadRecorder:
    """Method B's law in a user's controller that notes which thread computes each command."""

    signal_names = ()
    threads: list = []

    def __init__(self, plant):
        from qcsim.controllers.lq import design_lq
        from qcsim.controllers.pipeline import LQController

        self.inner = LQController(plant, design_lq(plant, "discrete"))

    def reset(self):
        self.inner.reset()

    def __call__(self, measurement):
        import threading

        _ThreadRecorder.threads.append(threading.current_thread().name)
        return self.inner(measurement)

    def signals(self):
        return ()


def test_the_loop_computes_each_tick_while_the_physics_steps_and_changes_no_bit(monkeypatch):
    """Where the block path cannot serve (a valve lag here), the loop steps each period while a
    second thread does the tick's work (its row, checks and commands: MujocoRigs.step_ahead); on the
    default rig a controller that reads the acceleration takes the overlapped block path (with a
    core to spare, as here: qcsim.sim.overlap), the ticks of each call of two periods worked in the
    second thread while the next call steps. The work runs where it should (with a valve lag all
    but the last tick, which has no period after it, in the second thread; overlapped, all but the
    last call's two ticks and the last tick), and every run equals the same run done in turn, bit
    for bit: a user's controller (which reads the acceleration, sampled first) on both rigs, Method B
    through a valve lag, Method A with sensor noise; one rig at a time and as a batch."""
    import threading

    from qcsim.sim import overlap

    monkeypatch.setattr(overlap, "second_thread_wanted", lambda: True)
    monkeypatch.setattr(overlap.CoreWatch, "keeps_core", lambda self: True)

    import qcsim
    from qcsim.rig import simulators
    from qcsim.rig.model import build_model
    from qcsim.sim.batch import run_configs

    settings = {"run": {"duration_s": 1.0, "transient_s": 0.5}, "road": {"kind": "random", "rms_m": 1e-3, "seed": 2}}
    lagged = {**settings, "rig": {"valve_time_constant_s": 0.005}}
    configs = [qcsim.config(settings, controller=_ThreadRecorder),
               build_config({**lagged, "run": {**settings["run"], "method": "B"}}),
               build_config({**settings, "run": {**settings["run"], "method": "A"}, "noise": NOISE}),
               qcsim.config(lagged, controller=_ThreadRecorder)]
    _ThreadRecorder.threads = []
    in_turn = [run_configs([c], simulators.MujocoRigs(None, [c.make_road()], models=[build_model(c.rig)],
                                                      step_ahead=False))[0] for c in configs]
    assert set(_ThreadRecorder.threads) == {"MainThread"}
    here = threading.current_thread().name
    single = []
    for config, threads in zip(configs, (["qcsim-control"] * 98 + [here] * 3, None, None,
                                         ["qcsim-control"] * 100 + [here]), strict=True):
        _ThreadRecorder.threads = []
        single.append(run(config))
        if threads is not None:
            assert _ThreadRecorder.threads == threads
    batch = run_batch(configs[1:3]) + run_batch(configs[:1] * 2) + run_batch(configs[3:] * 2)
    for result, reference in zip(single + batch, in_turn + in_turn[1:3] + in_turn[:1] * 2 + in_turn[3:] * 2,
                                 strict=True):
        for name, column in reference.trajectory.columns.items():
            np.testing.assert_array_equal(result.trajectory.columns[name] + 0.0, column + 0.0, err_msg=name)


def test_rigs_on_one_road_build_it_once_and_equal_single_runs_bit_for_bit(monkeypatch):
    """A batch builds each distinct road once (its ticks' w and each block of vibrator forces) and
    hands it to every rig on it; a rig on the same road with another K gets forces of its own."""
    from qcsim.rig.roads import RandomRoad

    road = {"kind": "random", "rms_m": 1e-3, "seed": 2}
    configs = [build_config({"run": {"method": m, "duration_s": 2.0, "transient_s": 1.0}, "road": r, "rig": rig})
               for m, r, rig in (("A", road, {}), ("B", road, {}), ("C", road, {}), ("D", {**road, "seed": 3}, {}),
                                 ("B", road, {"K_support_N_per_m": 9e4}))]
    singles = [run(c) for c in configs]
    calls = []
    real = RandomRoad.__call__
    monkeypatch.setattr(RandomRoad, "__call__", lambda self, t: calls.append(self.seed) or real(self, t))
    batch = run_batch(configs, nthread=2)
    assert sorted(calls) == [2, 2, 2, 2, 3, 3]  # w at the ticks and one block of forces, per (road, K)
    for single, result in zip(singles, batch, strict=True):
        for name, values in single.trajectory.columns.items():
            assert (values + 0.0).tobytes() == (result.trajectory.columns[name] + 0.0).tobytes(), name
        assert result.metrics == single.metrics
