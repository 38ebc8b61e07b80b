"""How many threads qcsim's own work gets: the cores this process may run on, and numpy's and
scipy's BLAS pool held to one thread while qcsim runs its own threads (the rollout threads, the
control thread, worker processes).

The matrices qcsim hands to BLAS are 4 × 4 to 20 × 20 (designs, predictors, stability loops):
a second BLAS thread can only lose on them, and on a machine whose cores are busy with MuJoCo's
rollout threads and the control thread, BLAS threads that spin waiting for work make a 7 × 7
`expm` or a Riccati solve 10 to 60 times slower (measured in docs/speed.md).

The rule: `single_blas_thread()` limits BLAS to one thread for the time of a call (the batch
engine's `run_batch`, so `qcsim.run` and `qcsim.run_batch` too) and restores the limits it found
afterwards, so a Python user's own numpy keeps its threads outside qcsim's calls; the command
line (qcsim.cli) enters it once for the whole command. A user who set OPENBLAS_NUM_THREADS,
OMP_NUM_THREADS or MKL_NUM_THREADS chose for themselves: then nothing is limited.
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading

# A user's own choice of BLAS threads, read by OpenBLAS, OpenMP builds and MKL at load time.
USER_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")

_lock = threading.Lock()
_controller = None
_modules_at_scan = -1  # len(sys.modules) when _controller scanned: an import since may have loaded a BLAS
_depth = 0  # calls inside the limit now (nested, or on other threads): the first limits, the last restores
_limiter = None


def available_cores() -> int:
    """The cores this process may run on (its CPU affinity where the system has one, else every core)."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def user_chose_blas_threads() -> bool:
    """True if the user set one of USER_THREAD_VARIABLES (to anything non-empty)."""
    return any(os.environ.get(name, "").strip() for name in USER_THREAD_VARIABLES)


def _threadpools():
    """threadpoolctl's view of the BLAS libraries loaded now (numpy's, scipy's, and any a later
    import brought: python-control loads a third copy of OpenBLAS), scanned again only after an
    import: its scan of the loaded libraries takes milliseconds, a limit through it microseconds."""
    global _controller, _modules_at_scan
    if _controller is None or len(sys.modules) != _modules_at_scan:
        import numpy  # noqa: F401 - their BLAS libraries loaded before the scan
        import scipy.linalg  # noqa: F401
        from threadpoolctl import ThreadpoolController

        _controller = ThreadpoolController()
        _modules_at_scan = len(sys.modules)
    return _controller


@contextlib.contextmanager
def single_blas_thread():
    """BLAS on one thread inside the block, the previous limits restored after it (the module
    docstring's rule); nothing changed if the user chose the threads themselves."""
    global _depth, _limiter
    if user_chose_blas_threads():
        yield
        return
    with _lock:
        if _depth == 0:
            _limiter = _threadpools().limit(limits=1, user_api="blas")
        _depth += 1
    try:
        yield
    finally:
        with _lock:
            _depth -= 1
            if _depth == 0:
                _limiter.restore_original_limits()
                _limiter = None

def thread_counts() -> dict:
    """What a benchmark reports: each loaded BLAS library's threads now, and the cores available."""
    from threadpoolctl import threadpool_info

    user_set = {n: os.environ[n] for n in USER_THREAD_VARIABLES if n in os.environ}
    return {"cores": available_cores(), "user_set": user_set,
            "blas": [{"library": i.get("internal_api"), "prefix": i.get("prefix"), "threads": i.get("num_threads")}
                     for i in threadpool_info() if i.get("user_api") == "blas"]}
