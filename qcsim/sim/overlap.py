"""run_loop's block path with a block's ticks worked in a second thread while MuJoCo steps the
next call (MujocoRigs.overlap_block), where a core is there to spare, and the watch that takes the
loop back to the serial path when it is not.

A call of m periods b … b + m − 1 needs the commands of ticks up to b + m − 1 − l; beside it the
control thread works the ticks the call before gave and then prepares the next call (its controls),
while this thread only steps. Each tick's work is what the serial path does (run_loop's `job`), in
the same order, on the same values: the same bits, whichever path a run takes, and a run may
change paths at any call (the tests compare them).

The second thread only pays where it gets a core of its own. On a machine whose cores are busy (a
second process, a test runner's workers), three threads share two cores, MuJoCo's thread loses its
core for a sixth of the time, and the run is slower than the serial path (measured in
docs/speed.md). So the loop watches its threads (`CoreWatch`): over a window of calls, the busier
of the two (the loop's thread stepping, or the control thread working) must have run for
MIN_CORE_SHARE of the wall time; else neither had a core to itself, and the run goes on serially,
and the process tries the second thread again after RETRY_AFTER_S. Each calling thread keeps its
watch across its runs, so that short runs add up to windows.
"""

from __future__ import annotations

import collections
import contextlib
import functools
import threading
import time

import numpy as np

from qcsim.sim.threads import available_cores

WINDOW_CALLS = 200  # rollout calls a window: 4 s of simulated time, about 65 ms of wall time
# measured on 2 cores: 1.00 with a core to spare (0.92 at worst), 0.82–0.84 beside one other busy thread
MIN_CORE_SHARE = 0.9
RETRY_AFTER_S = 10.0  # wall seconds without a second thread after a run found the cores busy
_serial_until = [0.0]  # time.monotonic() before which runs take the serial path
# Runs of this process that the overlapped path could serve, by the path they took (`qcsim bench`
# reports them): "overlapped" to the end, "overlapped, then serial" (the watch found the cores
# busy), "serial" (fewer than two cores, or a run before found them busy).
PATHS_TAKEN: collections.Counter = collections.Counter()
# A share needs a thread clock that counts microseconds: clock_gettime's (Linux, macOS), not Windows'
# GetThreadTimes (15.6 ms steps).
_THREAD_CLOCK = time.get_clock_info("thread_time").implementation.startswith("clock_gettime")


def second_thread_wanted() -> bool:
    """Whether a run should try the overlapped path: two cores or more for this process, a thread
    clock to watch them with, and no run in the last RETRY_AFTER_S that found them busy."""
    return _THREAD_CLOCK and available_cores() >= 2 and time.monotonic() >= _serial_until[0]


_watches = threading.local()


def core_watch() -> CoreWatch:
    """The calling thread's CoreWatch, kept across its runs."""
    watch = getattr(_watches, "watch", None)
    if watch is None:
        watch = _watches.watch = CoreWatch()
    return watch


class CoreWatch:
    """Whether the overlapped path is paying, judged once every WINDOW_CALLS calls (`keeps_core`),
    counting only the time inside overlapped loops (`watching`): the loop's thread's CPU time while
    it steps, the control thread's CPU time in its work (`timed`), and the wall time. Where one of
    them ran for MIN_CORE_SHARE of the wall time, that thread had a core to itself and the other
    worked beside it (MuJoCo's thread with a passive controller; the control thread with a slow
    controller, MuJoCo's thread then waiting for it); where neither did, they were waiting for cores
    or for each other, and the serial path does the same work without the waits."""

    def __init__(self, wall=time.perf_counter, cpu=time.thread_time):
        self._wall, self._cpu = wall, cpu  # clocks, s: wall time, and the calling thread's CPU time
        self._calls = 0
        self._wall_s = self._loop_cpu_s = self._work_cpu_s = 0.0  # this window's, so far
        self._since = None  # (wall, cpu) when the running loop's time was last counted

    @contextlib.contextmanager
    def watching(self):
        """Around an overlapped loop: its time counts, the time between runs does not."""
        self._since = (self._wall(), self._cpu())
        try:
            yield self
        finally:
            self._count()
            self._since = None

    def _count(self) -> None:
        wall, cpu = self._wall(), self._cpu()
        self._wall_s += wall - self._since[0]
        self._loop_cpu_s += cpu - self._since[1]
        self._since = (wall, cpu)

    def timed(self, work):
        """work, with the CPU time it takes in the control thread counted."""
        def timed_work():
            start = self._cpu()
            try:
                return work()
            finally:
                self._work_cpu_s += self._cpu() - start
        return timed_work

    def keeps_core(self) -> bool:
        """After each call: False once a window fails the class docstring's test (and then no run
        tries the second thread for RETRY_AFTER_S)."""
        self._calls += 1
        if self._calls % WINDOW_CALLS:
            return True
        self._count()
        paying = max(self._loop_cpu_s, self._work_cpu_s) >= MIN_CORE_SHARE * self._wall_s
        self._wall_s = self._loop_cpu_s = self._work_cpu_s = 0.0
        if not paying:
            _serial_until[0] = time.monotonic() + RETRY_AFTER_S
        return paying


def blocks_before(plant, thread, job, ticks: int, block: int, rows, keep_rows: bool) -> tuple[bool, tuple | None]:
    """The overlapped block path for a controller that does not read the acceleration: beside the
    call of periods b … b + m − 1, the control thread writes the call before's accelerations into
    the rows, works the ticks that call gave (b − m + 1 … b: job), then prepares the next call.
    keep_rows: every tick has its row (else the one row of the running sums).
    Returns (switched, resume): whether the watch found the cores busy, and what the serial path
    goes on from, None if nothing (the run is done, or every rig's run has ended), else the ticks
    in hand: (first tick, their states, the accelerations of all but the last), not yet worked."""
    def take(first, sensor, states):
        """The ticks in hand after the call of periods first …: its accelerations into the rows (the
        job that works those ticks then writes their rows whole, all but the last's acceleration
        again), then (first tick, states, accelerations of all but the last)."""
        accs = plant.accelerations(sensor)
        if keep_rows:
            rows[:, first:first + accs.shape[1], 0] = accs
        else:
            rows[:, 0, 0] = accs[:, 0]
        return first + 1, states, accs[:, 1:]

    def work(hand, upcoming):
        """The job of the ticks in hand (hand() gives them); False once every rig's run has ended,
        else the next call (None: there is none)."""
        if not job(*hand()):
            return False
        return plant.prepare_block(*upcoming) if upcoming[1] else None

    first_hand = (0, plant.state[:, None], np.empty((plant.n, 0)))
    b, count, hand = 0, min(block, ticks), lambda: first_hand
    call = plant.prepare_block(0, count)
    with core_watch().watching() as watch:
        while call is not None:
            after = min(block, ticks - b - count)
            thread.start(watch.timed(functools.partial(work, hand, (b + count, after))))
            states, sensor = plant.run_block(call)
            call = thread.result()
            if call is False:
                return False, None  # every rig's run has ended
            hand, b, count = functools.partial(take, b, sensor, states), b + count, after
            if call is not None and not watch.keeps_core():
                return True, hand()  # the call prepared is dropped: the serial path prepares its own
    work(hand, (0, 0))  # the last call's ticks, here: no call to overlap
    return False, None


def blocks_after(plant, thread, job, ticks: int, block: int) -> tuple[bool, int | None]:
    """`blocks_before` for a controller that reads the acceleration (each tick's is its period's
    first step's sensor): beside the call of periods b … b + m − 1, the control thread works the
    ticks of the call before (b − m … b − 1: job, with their accelerations), then prepares the next
    call. Returns (switched, resume) as `blocks_before`, resume the first period for the serial
    path to step (every tick before it worked)."""
    none = np.empty((plant.n, 0))

    def work(before, upcoming):
        if before is not None:  # (first period, its state, the states after, raw sensors) of the call before
            first, start, stepped, sensor = before
            states = np.concatenate([start[:, None], stepped[:, :-1]], axis=1)
            if not job(first, states, none, plant.accelerations(sensor)):
                return False
        return plant.prepare_block(*upcoming) if upcoming[1] else None

    b, count, before = 0, min(block, ticks), None
    call = plant.prepare_block(0, count)
    with core_watch().watching() as watch:
        while call is not None:
            after = min(block, ticks - b - count)
            start = plant.state
            thread.start(watch.timed(functools.partial(work, before, (b + count, after))))
            stepped, sensor = plant.run_block(call)
            call = thread.result()
            if call is False:
                return False, None
            before, b, count = (b, start, stepped, sensor), b + count, after
            if call is not None and not watch.keeps_core():
                return True, (None if work(before, (0, 0)) is False else b)
    if work(before, (0, 0)) is not False:  # the last call's ticks, then the last tick: no period
        job(b, plant.state[:, None], none, plant.finish()[:, None])  # after it, its acceleration by a forward pass
    return False, None
