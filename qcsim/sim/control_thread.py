"""The loop's second thread: it does a tick's work (or a block's) while the loop's own thread
steps MuJoCo, whose rollout releases Python's lock (qcsim.sim.simulation.run_loop,
qcsim.sim.overlap)."""

from __future__ import annotations

import contextvars
import functools
import threading


class ControlThread:
    """A second thread that does a tick's work (its row, checks and commands) while this one steps
    the period's physics, or a block's ticks while this one steps the next call (qcsim.sim.overlap).

    MuJoCo's rollout releases Python's lock, so with the pneumatic delay (the period's force was
    commanded l ticks ago: MujocoRigs.can_step_ahead) physics and control overlap on two cores.
    The hand-off is two locks used as binary semaphores; the worker wakes while the physics runs,
    so its wake-up costs the loop little. result() re-raises the job's exception, whatever it is
    (SystemExit and GeneratorExit too). Waiting for a result is no poll: a signal interrupts the
    lock's wait (Ctrl-C, SIGTERM as qcsim.cli turns it into KeyboardInterrupt), and close() then
    does not wait for a job that never returns (a user's controller in an endless loop).

    Each job runs in a copy of the context of the thread that started it (contextvars): numpy's
    error settings (np.seterr, np.errstate), decimal's context and the like are the caller's, as
    they are on the serial path.
    """

    def __init__(self):
        self._go, self._done, ready = threading.Lock(), threading.Lock(), threading.Lock()
        for lock in (self._go, self._done, ready):
            lock.acquire()
        self._job = self._result = self._error = None
        self._busy = False  # a job started and its result not yet taken
        self._closed = False
        self._thread = threading.Thread(target=self._serve, args=(ready,), name="qcsim-control", daemon=True)
        self._thread.start()
        ready.acquire()  # the worker is inside _serve's try: a stop from close() goes off there, not in threading's

    def _serve(self, ready) -> None:
        try:
            ready.release()
            while True:
                self._go.acquire()
                job = self._job  # read once: close() may clear it meanwhile
                if job is None:
                    # close() sent any _Abandoned before releasing _go: one not yet raised goes off
                    # here, so none can go off after this function, in threading's code.
                    _take_pending()
                    return
                try:
                    self._result = job()
                except BaseException as e:  # noqa: BLE001 - handed to the loop's thread by result()
                    self._error = e
                self._done.release()
        except _Abandoned:  # close() stopped it between jobs: nobody waits for it
            return

    def start(self, job) -> None:
        self._job = functools.partial(contextvars.copy_context().run, job)
        self._busy = True
        self._go.release()

    def result(self):
        self._done.acquire()
        self._busy = False
        if self._error is not None:
            error, self._error = self._error, None
            raise error
        return self._result

    def close(self) -> threading.Thread | None:
        """End the worker: at once if it is idle (joined; returns None). If the loop was interrupted
        while a job ran, nobody waits for it: an _Abandoned raised in the worker stops the job where
        Python can (a pure-Python endless loop ends, and no longer competes for Python's lock while
        the process exits or a session goes on; qcsim's handlers of a user's code pass it on, as
        they pass on Ctrl-C); a job that ignores it, or sits in C code, finishes, or not, on its own.
        The worker then ends without a word. Returns that worker's thread: its job may still write
        into what it was given (MujocoRigs.outlived_by)."""
        if self._closed:  # once: a second stop could reach a worker that took the first
            return self._thread if self._busy and self._thread.is_alive() else None
        self._closed = True
        if not self._busy:
            self._job = None
            self._go.release()
            self._thread.join()
            return None
        try:
            # The stop first: a worker just given its job by start() may not have read it yet, and
            # must not find no job, end, and take the stop in threading's code.
            _raise_in(self._thread, _Abandoned)
        finally:  # a second Ctrl-C here still frees the worker, which then takes the stop
            self._job = None
            try:  # noqa: SIM105 - no Python call (contextlib.suppress's) between the stop and the release
                self._go.release()  # the worker takes it after its job, sees no job and ends
            except RuntimeError:  # not yet taken for the job: it is there already
                pass
        return self._thread


class _Abandoned(KeyboardInterrupt):
    """Raised in a control thread nobody waits for any more (ControlThread.close): an interruption,
    so that every handler that lets Ctrl-C through a user's code (PerRigControllers, the plug-in
    loaders) lets it through too, and the job stops at once, not at its next rig's controller."""


def _raise_in(thread: threading.Thread, error) -> None:
    """Have `thread` raise `error` at its next Python instruction: CPython's asynchronous exceptions;
    elsewhere nothing. The thread must take it (`_take_pending`): CPython flags the whole interpreter
    until it is raised, and dropping it (SetAsyncExc with NULL) raises that flag again with nothing
    to take it, for good. On Python 3.11 every profiled or traced call (cProfile, pdb, coverage)
    then hung, once a run had closed its control thread. While an abandoned job sits in C code the
    flag stands, so on 3.11 a profiled call waits until that C call returns."""
    try:
        import ctypes

        ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(thread.ident), ctypes.py_object(error))
    except (ImportError, AttributeError):
        pass


def _take_pending() -> None:
    """Let an _Abandoned sent to this thread and not yet raised go off now, and drop it: a Python
    call checks for one on entry."""
    try:  # noqa: SIM105 - not contextlib.suppress: its __enter__, a Python call, would take it outside
        _checkpoint()
    except _Abandoned:
        pass


def _checkpoint() -> None:
    """A Python frame to enter (`_take_pending`)."""
