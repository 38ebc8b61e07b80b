"""A worker whose parent dies between the fork and its initializer still ends with it: the parent's
PID is recorded by the parent before the fork (qcsim.lifetime.worker_started's parent_pid), not read
by the worker after it (then it would read its new parent's PID and live on)."""

import os
import subprocess
import sys
import textwrap
import time

import pytest

PARENT = textwrap.dedent("""
    import os, sys, time
    from qcsim.lifetime import worker_started
    parent = os.getpid()
    child = os.fork()
    if child == 0:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 1)          # the test reads the parent's output to its end
        os.dup2(devnull, 2)
        time.sleep(0.5)              # the parent is gone by now: killed before the initializer ran
        worker_started({parent})     # the initializer, as the pools call it
        time.sleep(60)
        os._exit(0)
    print(child, flush=True)
    os._exit(0)                      # the parent dies at once
""")


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("recorded", [True, False])
def test_a_worker_whose_parent_died_before_its_initializer_ends(recorded):
    code = PARENT.format(parent="parent" if recorded else "")
    child = int(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout)
    # a deadline for a hang, not a speed; unrecorded, the child is checked after the kernel's signal
    # and the watcher (WATCH_PERIOD_S) would both have acted
    deadline = time.monotonic() + (10 if recorded else 1.5)
    while _alive(child) and time.monotonic() < deadline:
        time.sleep(0.05)
    try:
        assert _alive(child) is (not recorded)  # read after the fork, the parent's death goes unseen
    finally:
        if _alive(child):
            os.kill(child, 9)
