"""Users' controllers that try to take qcsim down or fool it (qcsim.sim.plugins, PerRigControllers):
whatever their code does (sys.exit(), GeneratorExit, values that are not numbers, signal names
that would overwrite the rig's columns, an exception whose str() raises, a loop that never
returns) the outcome is one line naming the SPEC and the documented exit code: 2 with nothing
written if it fails before the run, 1 with the run's files written if it fails during it, 130
within a second on Ctrl-C or SIGTERM."""

import json
import os
import select
import signal
import subprocess
import sys
import threading
import textwrap
import time

import numpy as np
import pytest

import qcsim
from conftest import run_cli, tree_snapshot

ARGS = ["run", "--duration", "0.5", "--road", "random", "--amplitude", "1e-3"]

HOSTILE = textwrap.dedent('''
    import math
    import sys

    import numpy as np


    class Base:
        signal_names = ()

        def __init__(self, plant, **options):
            self.options = options

        def reset(self):
            pass

        def __call__(self, m):
            return -800.0 * m.vel_z1_m_per_s

        def signals(self):
            return ()


    # Before the run: import, factory, interface.
    def exits_in_factory(plant):
        sys.exit(0)

    def generator_exit_in_factory(plant):
        raise GeneratorExit

    class Unprintable(Exception):
        def __str__(self):
            raise RuntimeError("no str")

    def unprintable_in_factory(plant):
        raise Unprintable

    def lines_in_factory(plant):
        raise ValueError("first line\\nsecond line\\n\\nthird")

    class ClashZ1(Base):
        signal_names = ("z1_m",)

    class ClashCommand(Base):
        signal_names = ("u_command_N",)

    class ClashTime(Base):
        signal_names = ["time_s"]

    class Twice(Base):
        signal_names = ("s_m", "s_m")

    class Letters(Base):
        signal_names = "abc"

    class EmptyName(Base):
        signal_names = ("",)

    class NumberName(Base):
        signal_names = (3,)

    class CommaName(Base):
        signal_names = ("a,b",)

    class ZeroForAcceleration(Base):
        uses_acceleration = 0

    class NamesRaise(Base):
        @property
        def signal_names(self):
            raise SystemExit(4)


    # During the run.
    class ExitsAt(Base):
        def __call__(self, m):
            if m.t_s >= 0.2:
                sys.exit(0)
            return 0.0

    class ExitsInReset(Base):
        def reset(self):
            sys.exit(3)

    class RaisesInReset(Base):
        def reset(self):
            raise RuntimeError("no reset")

    class GeneratorExitAt(Base):
        def __call__(self, m):
            if m.t_s >= 0.1:
                raise GeneratorExit
            return 0.0

    class Text(Base):
        def __call__(self, m):
            return "250"

    class Boolean(Base):
        def __call__(self, m):
            return True

    class Nothing(Base):
        def __call__(self, m):
            return None

    class Complex(Base):
        def __call__(self, m):
            return 1 + 0j

    class UnprintableAt(Base):
        def __call__(self, m):
            raise Unprintable

    class Lines(Base):
        def __call__(self, m):
            raise ValueError("first line\\nsecond line")

    class TooFewSignals(Base):
        signal_names = ("a_m", "b_m")
        def signals(self):
            return (1.0,)

    class TooManySignals(Base):
        signal_names = ("a_m",)
        def signals(self):
            return np.ones(3)

    class GeneratorSignals(Base):
        signal_names = ("a_m",)
        def signals(self):
            return (x for x in [1.0])

    class TextSignals(Base):
        signal_names = ("a_m",)
        def signals(self):
            return ["1.5"]

    class NoneSignals(Base):
        signal_names = ("a_m",)
        def signals(self):
            return [None]

    class FailsInResetIf(Base):
        def reset(self):
            if self.options.get("fail"):
                raise RuntimeError("rig-specific reset bug")

    class Interrupts(Base):
        def __call__(self, m):
            if m.t_s >= 0.1:
                raise KeyboardInterrupt
            return 0.0


    # Real numbers of other types: accepted, read as float(value).
    class Numpy32(Base):
        def __call__(self, m):
            return np.float32(-800.0 * m.vel_z1_m_per_s)

    class Float32AsFloat(Base):
        def __call__(self, m):
            return float(np.float32(-800.0 * m.vel_z1_m_per_s))

    class ZeroD(Base):
        signal_names = ("v_m_per_s", "k_count")
        def __call__(self, m):
            self.v = m.vel_z1_m_per_s
            return np.array(-800.0 * m.vel_z1_m_per_s)
        def signals(self):
            return [np.float64(self.v), 3]

    class Whole(Base):
        def __call__(self, m):
            return 0 if m.t_s < 0.2 else np.int64(5)

    class WholeAsFloat(Base):
        def __call__(self, m):
            return 0.0 if m.t_s < 0.2 else 5.0

    class Mutates(Base):
        def __call__(self, m):
            object.__setattr__(m, "z1_m", 99.0)  # its own copy: the rig's data stay
            return -800.0 * m.vel_z1_m_per_s
''')


@pytest.fixture
def work(tmp_path):
    (tmp_path / "hostile.py").write_text(HOSTILE)
    return tmp_path


@pytest.mark.parametrize("name, words", [
    ("exits_in_factory", "it raised SystemExit: 0"),
    ("generator_exit_in_factory", "it raised GeneratorExit"),
    ("unprintable_in_factory", "it raised Unprintable: <unprintable>"),
    ("lines_in_factory", "ValueError: first line second line third"),
    ("ClashZ1", "z1_m is one of the rig's own columns"),
    ("ClashCommand", "u_command_N is one of the rig's own columns"),
    ("ClashTime", "time_s is one of the rig's own columns"),
    ("Twice", "s_m given twice"),
    ("Letters", "signal_names is a tuple or list of names (got str)"),
    ("EmptyName", "'' is empty"),
    ("NumberName", "3 (int) is not text"),
    ("CommaName", "'a,b' has a comma"),
    ("ZeroForAcceleration", "uses_acceleration is True or False (got int)"),
    ("NamesRaise", "reading them raised SystemExit: 4"),
])
def test_a_controller_failing_before_the_run_is_exit_2_and_nothing_written(work, name, words):
    before = tree_snapshot(work)
    proc = run_cli(*ARGS, "--controller", f"hostile.py:{name}", "--out", "out", cwd=work)
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert f"hostile.py:{name}" in proc.stderr and words in proc.stderr, proc.stderr
    assert tree_snapshot(work) == before


def test_sys_exit_at_import_is_exit_2_naming_the_spec(work):
    (work / "quits.py").write_text("import sys\nsys.exit(0)\n")
    before = tree_snapshot(work)
    proc = run_cli(*ARGS, "--controller", "quits.py:X", "--out", "out", cwd=work)
    assert proc.returncode == 2 and "quits.py:X" in proc.stderr and "SystemExit: 0" in proc.stderr, proc.stderr
    assert tree_snapshot(work) == before  # no __pycache__ beside the user's file either


@pytest.mark.parametrize("name, at_s, words", [
    ("ExitsAt", 0.2, "raised SystemExit: 0"),
    ("ExitsInReset", 0.0, "reset() raised SystemExit: 3"),
    ("RaisesInReset", 0.0, "reset() raised RuntimeError: no reset"),
    ("GeneratorExitAt", 0.1, "raised GeneratorExit"),
    ("Text", 0.0, "returned str '250', not a real number"),
    ("Boolean", 0.0, "returned bool True, not a real number"),
    ("Nothing", 0.0, "returned NoneType None, not a real number"),
    ("Complex", 0.0, "returned complex (1+0j), not a real number"),
    ("UnprintableAt", 0.0, "raised Unprintable: <unprintable>"),
    ("Lines", 0.0, "raised ValueError: first line second line"),
    ("TooFewSignals", 0.0, "signals() returned 1 values"),
    ("TooManySignals", 0.0, "signals() returned 3 values"),
    ("GeneratorSignals", 0.0, "signals() returned generator"),
    ("TextSignals", 0.0, "signals() returned a value str '1.5'"),
    ("NoneSignals", 0.0, "signals() returned a value NoneType None"),
])
def test_a_controller_failing_during_the_run_ends_it_with_files_written_exit_1(work, name, at_s, words):
    proc = run_cli(*ARGS, "--controller", f"hostile.py:{name}", "--out", "out", cwd=work)
    assert proc.returncode == 1, (proc.returncode, proc.stderr)
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert f"hostile.py:{name}" in proc.stderr and words in proc.stderr, proc.stderr
    metrics = json.loads((work / "out" / "metrics.json").read_text())
    assert metrics["diverged"] and metrics["diverged_at_s"] == pytest.approx(at_s)
    assert words in metrics["diverged_reason"] and f"hostile.py:{name}" in metrics["diverged_reason"]
    assert (work / "out" / "trajectory.csv").is_file() and (work / "out" / "settings.toml").is_file()


def test_a_reset_failing_in_a_batch_ends_only_that_rig(work):
    spec = f"{work / 'hostile.py'}:FailsInResetIf"
    base = {"run": {"duration_s": 0.5, "method": spec}, "road": {"kind": "random", "rms_m": 1e-3}}
    results = qcsim.run_batch([base, {**base, "controller": {"options": {"fail": True}}}, base])
    assert [r.diverged for r in results] == [False, True, False]
    assert results[1].metrics["diverged_at_s"] == 0.0
    assert "reset() raised RuntimeError: rig-specific reset bug" in results[1].metrics["diverged_reason"]
    assert spec in results[1].metrics["diverged_reason"]
    assert np.array_equal(results[0].trajectory["u_command_N"], results[2].trajectory["u_command_N"])


@pytest.mark.parametrize("name, twin", [("Numpy32", "Float32AsFloat"), ("ZeroD", "Base"), ("Whole", "WholeAsFloat"),
                                        ("Mutates", "Base")])
def test_real_numbers_of_any_type_are_float_of_them_bit_for_bit(work, name, twin):
    runs = {n: qcsim.run({"run": {"duration_s": 0.5}, "road": {"kind": "random", "rms_m": 1e-3}},
                         controller=f"{work / 'hostile.py'}:{n}") for n in (name, twin)}
    assert not runs[name].diverged
    for column in ("u_command_N", "z1_m", "acc_z1_m_per_s2"):
        assert np.array_equal(runs[name].trajectory[column], runs[twin].trajectory[column]), column
    if name == "ZeroD":
        signals = runs[name].trajectory
        assert np.array_equal(signals["v_m_per_s"][1:], signals["vel_z1_m_per_s"][1:])
        assert np.all(signals["k_count"] == 3.0)


def test_a_keyboard_interrupt_from_a_controller_is_ctrl_c(work):
    before = tree_snapshot(work)
    proc = run_cli(*ARGS, "--controller", "hostile.py:Interrupts", "--out", "out", cwd=work)
    assert proc.returncode == 130 and "interrupted" in proc.stderr, proc.stderr
    assert tree_snapshot(work) == before


def test_the_control_thread_hands_back_every_exception():
    from qcsim.sim.control_thread import ControlThread

    thread = ControlThread()
    for error in (SystemExit(5), GeneratorExit(), ValueError("x")):
        def job(error=error):
            raise error

        thread.start(job)
        with pytest.raises(type(error)):
            thread.result()
    thread.start(lambda: 42)
    assert thread.result() == 42
    thread.close()
    assert not thread._thread.is_alive()


def test_close_stops_a_job_that_never_returns_and_does_not_wait_for_it():
    from qcsim.sim.control_thread import ControlThread

    def endless():
        while True:
            pass

    thread = ControlThread()
    thread.start(endless)
    closer = threading.Thread(target=thread.close)  # as the loop's cleanup does after Ctrl-C
    closer.start()
    closer.join(timeout=10)  # a deadline for a hang (close waiting on the endless job), not a speed
    assert not closer.is_alive()
    thread._thread.join(timeout=5)  # stopped by close(), it ends by itself
    assert not thread._thread.is_alive()


def test_a_second_ctrl_c_inside_close_still_ends_the_worker(monkeypatch):
    """Ctrl-C arriving inside close(), just after the stop went to a worker whose job had finished:
    the worker must still be freed, take the stop and end (it once waited for good, the stop untaken,
    so that the interpreter stayed flagged: see the profiler test below). And the stop goes to a
    worker before its job is cleared, so one just given its job cannot find none, end, and take
    the stop in threading's own code."""
    from qcsim.sim import control_thread

    seen = []
    real = control_thread._raise_in

    def stop_then_ctrl_c(thread, error):
        seen.append(worker._job is not None)
        real(thread, error)
        raise KeyboardInterrupt

    monkeypatch.setattr(control_thread, "_raise_in", stop_then_ctrl_c)
    worker = control_thread.ControlThread()
    worker.start(lambda: 1)
    time.sleep(0.05)  # the job is done, its result not taken: the worker waits for its next one
    with pytest.raises(KeyboardInterrupt):
        worker.close()
    worker._thread.join(timeout=5)  # a deadline for a hang, not a speed
    assert not worker._thread.is_alive() and seen == [True]
    assert worker.close() is None  # a second close sends nothing


def test_an_edited_file_runs_its_new_code_and_a_registered_factory_stays(tmp_path):
    from qcsim.sim import plugins

    file = tmp_path / "mine.py"
    source = ("class Constant:\n    signal_names = ()\n    def __init__(self, plant): pass\n    def reset(self): pass\n"
              "    def __call__(self, m): return {u}\n    def signals(self): return ()\n")
    settings = {"run": {"duration_s": 0.5}, "road": {"kind": "sine"}}
    spec = f"{file}:Constant"
    file.write_text(source.format(u="1.0"))
    assert qcsim.run(settings, controller=spec).trajectory["u_command_N"][-1] == 1.0
    assert plugins.load_factory(spec) is plugins.load_factory(spec)  # an unchanged file is not run again
    file.write_text(source.format(u="2.0"))  # the same size: only the content tells
    assert qcsim.run(settings, controller=spec).trajectory["u_command_N"][-1] == 2.0
    file.write_text("this is not Python")
    with pytest.raises(qcsim.QcsimInputError, match="a Python file that runs"):
        qcsim.run(settings, controller=spec)
    file.write_text(source.format(u="3.0"))
    assert qcsim.run(settings, controller=spec).trajectory["u_command_N"][-1] == 3.0
    assert not (tmp_path / "__pycache__").exists()

    class Registered:  # handed over as an object: its SPEC resolves to this very class
        signal_names = ()

        def __init__(self, plant):
            pass

        def reset(self):
            pass

        def __call__(self, m):
            return 4.0

        def signals(self):
            return ()

    registered = plugins.spec_of(Registered)
    assert plugins.load_factory(registered) is Registered
    assert qcsim.run(settings, controller=registered).trajectory["u_command_N"][-1] == 4.0


def test_a_sweep_whose_factory_exits_names_the_failed_rows(work):
    (work / "sweep.toml").write_text(f'[base]\nrun = {{ duration_s = 0.5 }}\n[grid]\n'
                                     f'"run.method" = ["C", "{work / "hostile.py"}:exits_in_factory"]\n')
    proc = run_cli("sweep", "--config", "sweep.toml", "--workers", "1", "--out", "sweep", cwd=work)
    assert proc.returncode == 1 and "rows failed" in proc.stderr, proc.stderr  # its batch's rows
    failures = (work / "sweep" / "failures.csv").read_text()
    assert "hostile.py:exits_in_factory" in failures and "SystemExit" in failures


def test_the_figures_draw_a_run_that_failed_at_its_first_sample(work):
    result = qcsim.run({"run": {"duration_s": 0.5}, "road": {"kind": "sine"}},
                       controller=f"{work / 'hostile.py'}:RaisesInReset")
    assert result.diverged and len(result.trajectory["time_s"]) == 0
    assert qcsim.figures.time_response({"mine": result.run}).axes  # drawn, not an IndexError


HANG = textwrap.dedent('''
    import os
    import pathlib


    class Hang:
        """Hangs in __call__ (the loop's control thread) or in reset() (the main thread)."""

        signal_names = ()

        def __init__(self, plant, where="call"):
            self.where = where

        def hang(self):
            pathlib.Path(os.environ["HANG_MARK"]).touch()
            while True:
                pass

        def reset(self):
            if self.where == "reset":
                self.hang()

        def __call__(self, m):
            if m.t_s >= 0.1:
                self.hang()
            return 0.0

        def signals(self):
            return ()
''')


@pytest.mark.slow
def test_ctrl_c_and_sigterm_end_a_controller_that_never_returns(tmp_path):
    """In subprocesses (the point is the signal): SIGINT while the controller loops in the loop's
    control thread, SIGTERM while it loops in reset() (the main thread); exit 130 within 2 s, one
    line, nothing left behind (no output folder, no temporary)."""
    work, marks = tmp_path / "work", tmp_path / "marks"
    work.mkdir()
    marks.mkdir()
    (work / "hang.py").write_text(HANG)
    (work / "reset.toml").write_text('[controller]\noptions = { where = "reset" }\n')
    before = tree_snapshot(work)
    cases = [("call", signal.SIGINT, []), ("reset", signal.SIGTERM, ["--config", "reset.toml"])]
    procs = []
    for k, (_, _, extra) in enumerate(cases):
        env = {**os.environ, "HANG_MARK": str(marks / str(k))}
        procs.append(subprocess.Popen([sys.executable, "-m", "qcsim.cli", "run", "--duration", "1", *extra,
                                       "--controller", "hang.py:Hang", "--out", f"out{k}"],
                                      cwd=work, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
    try:
        for k, ((where, sig, _), proc) in enumerate(zip(cases, procs, strict=True)):
            deadline = time.monotonic() + 60
            while not (marks / str(k)).exists() and proc.poll() is None and time.monotonic() < deadline:
                time.sleep(0.02)
            assert (marks / str(k)).exists(), proc.communicate()
            time.sleep(0.1)
            proc.send_signal(sig)
            # Handled within 2 s: the run stopped and its one line said so (the interpreter's own
            # exit after that takes what a loaded machine gives it, so it gets longer).
            ready, _, _ = select.select([proc.stderr], [], [], 2.0)
            assert ready, (where, sig, "no word 2 s after the signal")
            line = proc.stderr.readline()
            _, rest = proc.communicate(timeout=10)
            assert proc.returncode == 130, (where, sig, line + rest)
            assert "interrupted" in line and rest == "", line + rest  # one line, no traceback
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
    assert tree_snapshot(work) == before


def test_two_factories_of_one_name_keep_their_own_specs():
    from qcsim.sim import plugins

    def constant(u):
        return lambda plant: _Constant(u)  # every lambda is named "<lambda>"

    settings = {"run": {"duration_s": 0.5}, "road": {"kind": "sine"}}
    one, two = constant(1.0), constant(2.0)
    results = qcsim.run_batch([qcsim.config(settings, controller=one), qcsim.config(settings, controller=two)])
    assert [r.trajectory["u_command_N"][-1] for r in results] == [1.0, 2.0]
    assert plugins.spec_of(one) == results[0].config.method != results[1].config.method


class _Constant:
    signal_names = ()

    def __init__(self, u):
        self.u = u

    def reset(self):
        pass

    def __call__(self, m):
        return self.u

    def signals(self):
        return ()


def test_reproduce_names_a_users_controller_that_failed_and_exits_1(monkeypatch, capsys):
    """The reproduction runs on (its tables mark the run diverged); the command line says when and why."""
    import qcsim.studies.reproduce as reproduce_mod
    from qcsim.cli import main

    failed = {"diverged": True, "diverged_at_s": 1.5,
              "diverged_reason": "the controller x.py:Bad raised RuntimeError: boom"}
    summary = {"verdicts": [], "seconds": 1.0,
               "user_controllers": {"Bad": {"sine": failed, "random": {"diverged": False, "diverged_at_s": None,
                                                                        "diverged_reason": None}}}}
    monkeypatch.setattr(reproduce_mod, "reproduce", lambda *a, **k: summary)
    monkeypatch.setattr("qcsim.sim.plugins.normalise", lambda spec: spec)
    assert main(["reproduce", "--controller", "x.py:Bad", "--out", "unused"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["qcsim: controller Bad DIVERGED on the sine road at t = 1.500 s: the controller x.py:Bad raised "
                   "RuntimeError: boom"]


def test_close_stops_a_job_among_several_rigs_controllers_that_never_return():
    """The job of a batch's tick calls each rig's controller in turn, each call guarded so that a
    failure ends only its rig's run; the stop that close() sends must end the whole job, not be
    taken for the first rig's failure before the second's endless loop starts."""
    from qcsim.sim.control_thread import ControlThread
    from qcsim.sim.simulation import PerRigControllers

    class Endless:
        signal_names = ()

        def reset(self):
            pass

        def __call__(self, measurement):
            while True:
                pass

        def signals(self):
            return ()

    controllers = PerRigControllers([Endless(), Endless(), Endless()])
    thread = ControlThread()
    thread.start(lambda: controllers.command(0.0, np.zeros((3, 6)), np.zeros(3), np.ones(3, dtype=bool)))
    time.sleep(0.05)  # inside the first rig's controller
    closer = threading.Thread(target=thread.close)
    closer.start()
    closer.join(timeout=10)  # deadlines for a hang, not speeds
    assert not closer.is_alive()
    thread._thread.join(timeout=5)
    assert not thread._thread.is_alive()
    assert not controllers.errors  # stopped, not failed


def test_profilers_and_debuggers_still_work_after_control_threads_closed():
    """A closed control thread must leave no asynchronous exception flagged with nobody to take it:
    on Python 3.11 such a flag made every later profiled or traced call (cProfile, pdb, coverage)
    hang, after any run that had used the control thread. Closed idle, closed mid-job in Python,
    closed mid-job in C (a sleep) and by a whole run; then a profiled and a traced call, in a
    subprocess with a deadline (a hang fails the test instead of stalling the suite)."""
    script = textwrap.dedent("""
        import cProfile, sys, time
        from qcsim.controllers import PassiveController
        from qcsim.rig.params import RigParameters
        from qcsim.rig.roads import SineRoad
        from qcsim.rig.simulators import MujocoPlant
        from qcsim.sim.control_thread import ControlThread
        from qcsim.sim.simulation import simulate

        def endless():
            while True:
                pass

        idle = ControlThread()
        idle.close()
        for job in (endless, lambda: time.sleep(0.2)):
            busy = ControlThread()
            busy.start(job)
            time.sleep(0.05)
            busy.close()  # while the job runs, as after Ctrl-C
            busy._thread.join(timeout=10)
        simulate(MujocoPlant(RigParameters.default(), SineRoad(amplitude_m=2e-3, frequency_hz=4.0)),
                 PassiveController(), duration_s=0.5)

        def f():
            return 1

        profile = cProfile.Profile()
        profile.enable()
        f()
        profile.disable()
        sys.settrace(lambda *args: None)
        f()
        sys.settrace(None)
        print("returned")
    """)
    # a deadline for a hang, not a speed
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and proc.stdout.strip() == "returned", proc.stderr
