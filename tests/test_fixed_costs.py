"""Issue 24's fixed costs: BLAS held to one thread inside qcsim's calls and restored after (the
user's own environment variable wins), the design cache (bit-identical, read-only, keyed by value),
and the new keys of `qcsim bench --json`. No timing is asserted."""

import dataclasses
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from threadpoolctl import threadpool_info

import qcsim
from qcsim.controllers.lq import design_lq
from qcsim.controllers.pipeline import pipeline_arrays
from qcsim.sim import design as design_mod
from qcsim.sim import threads
from qcsim.sim.config import build_config


def _blas_threads():
    return [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]


def test_limit_inside_a_call_and_restored_after(monkeypatch):
    for name in threads.USER_THREAD_VARIABLES:
        monkeypatch.delenv(name, raising=False)
    before = _blas_threads()
    with threads.single_blas_thread():
        assert set(_blas_threads()) == {1}
        with threads.single_blas_thread():  # nested: still one, and the outer block restores
            pass
        assert set(_blas_threads()) == {1}
    assert _blas_threads() == before
    qcsim.run({"run": {"method": "A", "duration_s": 0.1}})
    assert _blas_threads() == before  # an API call leaves the user's process as it found it


def test_a_blas_library_loaded_after_the_first_call_is_limited_too():
    """python-control brings a third copy of OpenBLAS: imported after qcsim's first limit (a fresh
    process, so the order is known), it is held to one thread by the next, and restored after."""
    env = {k: v for k, v in os.environ.items() if k not in threads.USER_THREAD_VARIABLES}
    code = ("import json, qcsim.sim.threads as t, threadpoolctl as c\n"
            "blas = lambda: [i['num_threads'] for i in c.threadpool_info() if i['user_api'] == 'blas']\n"
            "with t.single_blas_thread():\n"
            "    pass\n"
            "before = len(blas())\n"
            "import control\n"
            "after = blas()\n"
            "with t.single_blas_thread():\n"
            "    inside = blas()\n"
            "print(json.dumps([before, len(after), sorted(set(inside)), blas() == after]))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env).stdout
    before, after, inside, restored = json.loads(out)
    assert after > before  # the import loaded another BLAS (else this test tests nothing)
    assert inside == [1] and restored


def test_the_users_environment_variable_wins(monkeypatch):
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "3")
    before = _blas_threads()
    with threads.single_blas_thread():
        assert _blas_threads() == before
    code = ("import numpy, scipy.linalg, qcsim.sim.threads as t, threadpoolctl as c\n"
            "with t.single_blas_thread():\n"
            "    print(sorted({i['num_threads'] for i in c.threadpool_info() if i['user_api'] == 'blas'}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={**os.environ, "OPENBLAS_NUM_THREADS": "2"}).stdout
    assert out.strip() == "[2]"


def test_available_cores():
    assert 1 <= threads.available_cores() <= (os.cpu_count() or 1)


class _Clocks:
    """A wall clock and each thread's CPU clock, moved by hand (s); `current` is the thread that runs."""

    def __init__(self):
        self.wall, self.cpu, self.current = 0.0, {"loop": 0.0, "control": 0.0}, "loop"

    def run(self, wall_s, cpu_s):
        self.wall += wall_s
        self.cpu[self.current] += cpu_s


@pytest.mark.parametrize("loop_share, wait_s, work_cpu_s, pays", [
    (1.0, 1e-6, 40e-6, True),     # a core to spare: the work hidden behind the physics
    (0.95, 1e-6, 40e-6, True),    # a little of the wall time lost, as on a noisy virtual machine
    (0.84, 1e-6, 40e-6, False),   # the loop's thread kept off its core (measured beside a busy process)
    (1.0, 50e-6, 40e-6, False),   # the work done late, after the physics: the loop waited, idle
    (1.0, 720e-6, 1e-3, True)])   # a slow controller: the loop waits, but the control thread is busy
def test_the_core_watch_keeps_the_second_thread_only_where_it_pays(monkeypatch, loop_share, wait_s, work_cpu_s,
                                                                     pays):
    """Each call: 300 µs of physics in the loop's thread (at `loop_share` of a core), the control
    thread's work beside it, then the loop's wait for that work. Judged once a window, whatever
    the number of runs the window's calls came in; the time between runs does not count."""
    from qcsim.sim import overlap

    monkeypatch.setattr(overlap, "_serial_until", [0.0])
    clocks = _Clocks()
    watch = overlap.CoreWatch(wall=lambda: clocks.wall, cpu=lambda: clocks.cpu[clocks.current])
    verdicts, window = [], overlap.WINDOW_CALLS
    for run_calls in (window // 2, window - window // 2, window):  # three runs: two windows
        with watch.watching():
            for _ in range(run_calls):
                clocks.run(300e-6, 300e-6 * loop_share)  # the call's physics here
                clocks.current = "control"  # the work, timed by the other thread's clock
                watch.timed(lambda: clocks.run(0.0, work_cpu_s))()
                clocks.current = "loop"
                clocks.run(wait_s, 0.0)  # result(): waiting for the work
                verdicts.append(watch.keeps_core())
        clocks.run(1.0, 0.0)  # between runs, idle: not counted
    assert all(verdicts[:window - 1]) and all(verdicts[window:2 * window - 1])  # judged once a window
    assert verdicts[window - 1] is verdicts[-1] is pays
    possible = overlap._THREAD_CLOCK and threads.available_cores() >= 2
    assert overlap.second_thread_wanted() is (pays and possible)  # a retry waits if not
    if not pays:
        monkeypatch.setattr(overlap, "_serial_until", [0.0])  # RETRY_AFTER_S later
        assert overlap.second_thread_wanted() is possible


def test_cached_design_is_bit_identical_read_only_and_keyed_by_value():
    c = build_config({"run": {"method": "A"}})
    weights = c.control.design_weights
    cached = design_mod.cached_design(c.rig, weights, "discrete")
    fresh = design_lq(design_mod.plant_description(c.rig, weights), "discrete")
    for f in ("g", "P", "g_r", "P_r"):
        assert np.array_equal(getattr(cached, f), getattr(fresh, f))
        assert getattr(cached, f).tobytes() == getattr(fresh, f).tobytes()
        assert not getattr(cached, f).flags.writeable
    with pytest.raises(ValueError):
        cached.g[0] = 0.0
    equal = build_config({"run": {"method": "B"}})  # another object, the same values: shared
    assert equal.rig is not c.rig
    assert design_mod.cached_design(equal.rig, equal.control.design_weights, "discrete") is cached
    other = dataclasses.replace(weights, q1=weights.q1 * 2)  # a changed weight: its own design
    assert design_mod.cached_design(c.rig, other, "discrete") is not cached


def test_cached_pipeline_arrays_and_report_match_fresh_ones():
    c = build_config({"run": {"method": "A"}, "rig": {"m1_kg": 1.2345}})
    w, st = c.control.design_weights, c.control.settings
    arrays, design = design_mod.cached_pipeline_arrays(c.rig, w, "discrete", st, 1)
    fresh = pipeline_arrays(design_mod.plant_description(c.rig, w),
                            design_lq(design_mod.plant_description(c.rig, w), "discrete"), st, 1)
    for f in dataclasses.fields(fresh):
        assert getattr(arrays, f.name).tobytes() == getattr(fresh, f.name).tobytes()
        assert not getattr(arrays, f.name).flags.writeable
    report = design_mod.stability_report(c.rig, c.control)
    assert report == design_mod._stability_report(c.rig, c.control)
    report["discrete"]["g"][0] = "changed"  # a caller's copy: the next caller does not see it
    assert design_mod.stability_report(c.rig, c.control)["discrete"]["g"][0] != "changed"


# The bench's new keys (setup_seconds_per_run, python_us_per_tick, vector_env_vs_rollout, threads) are
# checked in tests/test_cli.py::test_bench_json, on the same command's output.
