import hashlib
import os

# One BLAS thread in each test process, set before numpy and scipy load their BLAS libraries: xdist
# runs one worker per core, so a worker's own BLAS threads can only spin against the other worker
# and MuJoCo's (on 2 busy cores the Monte Carlo stability test took 54 s instead of 3 s, its CPU
# time 19 s instead of 1.2 s). Taken back out of the environment once loaded, so the commands tests
# start as processes, and tests of thread settings, see the environment as it was; a user's own
# setting of any of these wins.
_BLAS_THREADS = ("OPENBLAS_NUM_THREADS", "GOTO_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
if not any(name in os.environ for name in _BLAS_THREADS):
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    try:
        import numpy  # noqa: F401
        import scipy.linalg  # noqa: F401
    finally:
        del os.environ["OPENBLAS_NUM_THREADS"]

import pytest  # noqa: E402

from qcsim.controllers.replay import ReplayController  # noqa: E402
from qcsim.rig.params import RigParameters  # noqa: E402


@pytest.fixture
def params():
    return RigParameters.default()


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


# Replays a fixed sequence of commands, one per tick: the controller identify replays measured
# commands with (one class, qcsim's).
SequenceController = ReplayController


class VelocityFeedback:
    """u = −gain·ż1 as measured (so sensor noise reaches the plant)."""

    signal_names = ("measured_vel_z1_m_per_s",)

    def __init__(self, gain_Ns_per_m: float = 300.0):
        self.gain, self.last = gain_Ns_per_m, 0.0

    def reset(self):
        self.last = 0.0

    def __call__(self, measurement):
        self.last = measurement.vel_z1_m_per_s
        return -self.gain * self.last

    def signals(self):
        return (self.last,)


def run_cli(*args, cwd, env=None):
    """`qcsim ARGS` in this process (fast: no interpreter start, no imports), in folder `cwd`, with
    environment `env` if given. Returns a subprocess.CompletedProcess-like result."""
    import contextlib
    import io
    import os
    import subprocess

    from qcsim.cli import main

    out, err = io.StringIO(), io.StringIO()
    old_cwd, old_env = os.getcwd(), dict(os.environ)
    try:
        os.chdir(cwd)
        if env is not None:
            os.environ.clear()
            os.environ.update(env)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main([str(a) for a in args])
    finally:
        os.chdir(old_cwd)
        if env is not None:
            os.environ.clear()
            os.environ.update(old_env)
    return subprocess.CompletedProcess(["qcsim", *args], code, out.getvalue(), err.getvalue())


def tree_snapshot(root):
    """Everything under `root`, hidden files too, never following a link: relative path -> SHA-256
    of a file's bytes, "->target" for a symbolic link, None for a folder, "special" for a FIFO.
    Hostile cases compare it before and after, so a write anywhere (through a link into a folder
    beside the target, too) shows up as a difference."""
    out = {}
    for folder, dirs, files in os.walk(root):
        for name in dirs + files:
            path = os.path.join(folder, name)
            key = os.path.relpath(path, root)
            if os.path.islink(path):
                out[key] = "->" + os.readlink(path)
            elif os.path.isdir(path):
                out[key] = None
            elif not os.path.isfile(path):  # a FIFO or a socket: opening it could block
                out[key] = "special"
            else:
                with open(path, "rb") as f:
                    out[key] = hashlib.sha256(f.read()).hexdigest()
    return out
