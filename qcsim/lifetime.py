"""Child processes that end with qcsim: sweep workers, the reproduction's side process, the Rerun
web viewer's server. Without this, `kill -9` of qcsim (which no handler can see) would leave them
running: a worker computing for nobody, a server still serving on its port.

Two mechanisms, because each covers what the other cannot:
  * Linux's parent-death signal (`prctl(PR_SET_PDEATHSIG)`), set in the child before it runs its
    program: the kernel signals the child the moment its parent dies; it survives `exec`, so it
    also holds for a server binary started directly;
  * for Python workers, a watcher thread that sees the parent go (its parent PID changes when it
    is re-parented) and ends the worker within `WATCH_PERIOD_S`, on any POSIX system.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import os
import signal
import sys
import threading

WATCH_PERIOD_S = 0.5
_PR_SET_PDEATHSIG = 1


def _prctl():
    if not sys.platform.startswith("linux"):
        return None
    try:
        return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True).prctl
    except (OSError, AttributeError):
        return None


_PRCTL = _prctl()  # loaded here, so that a child between fork and exec only makes the call


def signal_on_parent_death(signum: int = signal.SIGTERM) -> bool:
    """Ask the kernel to send `signum` to this process when its parent dies (Linux; elsewhere a
    no-op returning False). Fit for `subprocess.Popen(preexec_fn=...)`: one system call."""
    return _PRCTL is not None and _PRCTL(_PR_SET_PDEATHSIG, int(signum), 0, 0, 0) == 0


def end_with_parent(parent_pid: int | None = None) -> None:
    """For a worker process (an executor's initializer): end it when its parent dies, at once on
    Linux (SIGKILL from the kernel), else within WATCH_PERIOD_S (a daemon watcher thread).
    parent_pid: the parent's PID as the parent itself recorded it before starting the worker
    (`initargs=(os.getpid(),)`); read here instead, a parent killed between the fork and this line
    would go unseen (the worker would read its new parent's PID and live on)."""
    parent = os.getppid() if parent_pid is None else parent_pid
    signal_on_parent_death(signal.SIGKILL)
    if os.getppid() != parent:  # the parent died before the signal was armed
        os._exit(1)

    def watch():
        while True:
            threading.Event().wait(WATCH_PERIOD_S)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="qcsim-parent-watch", daemon=True).start()


_STOP = {signal.SIGINT, signal.SIGTERM}


@contextlib.contextmanager
def signals_held():
    """Hold Ctrl-C and SIGTERM back in this thread while it forks workers: a fork copies the mask,
    so a worker starts with them held until `worker_started` has set its own handlers (the parent's
    would raise in it), and the parent's own signal cannot land inside a fork hook, where Python
    would drop its KeyboardInterrupt. Held signals are delivered as the block ends."""
    if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "pthread_sigmask"):
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, _STOP)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def worker_started(parent_pid: int | None = None) -> None:
    """A worker process's first step (an executor's initializer, with `initargs=(os.getpid(),)`):
    Ctrl-C is the parent's to handle (it stops its workers; no traceback from each), SIGTERM ends
    the worker quietly, and the worker ends with its parent (end_with_parent). Signals held since
    the fork are let through last."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    end_with_parent(parent_pid)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, _STOP)


def close_workers(executor, *, interrupted: bool) -> None:
    """Shut down a process pool qcsim started: after Ctrl-C its workers are ended at once (running
    batches are lost either way), and it is waited for even then (the workers are gone, so it is
    quick): an executor left running is woken at exit through a pipe already closed, and Python
    prints a traceback."""
    if interrupted:
        for process in list((getattr(executor, "_processes", None) or {}).values()):
            process.terminate()
    executor.shutdown(wait=True, cancel_futures=True)
