"""run_loop's block path with a block's ticks worked in a second thread while MuJoCo steps the
next call (MujocoRigs.overlap_block), where a core is there to spare, and the watch that takes the
loop back to the serial path when it is not.

A call of m periods b … b + m − 1 needs the commands of ticks up to b + m − 1 − l; beside it the
control thread works the ticks the call before gave and then prepares the next call (its controls),
while this thread only steps. Each tick's work is what the serial path does (run_loop's `job`), in
the same order, on the same values: the same bits, whichever path a run takes, and a run may
change paths at any call (the tests compare them).

The second thread only pays where it gets a core of its own. On a machine whose cores are busy (a
second process, a test runner's workers), the two threads take turns on one core and each waits
for the other, and the run is slower than the serial path (measured in docs/speed.md). So the
loop's thread watches its own CPU time against the wall time it was not waiting for the other
thread (`CoreWatch`): below MIN_CORE_SHARE over a window of calls it was kept off its core, and
the run goes on serially; the process then tries the second thread again after RETRY_AFTER_S.
"""

from __future__ import annotations

import collections
import functools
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


class CoreWatch:
    """Whether the overlapped path is paying, over windows of WINDOW_CALLS calls (`keeps_core`):
    the loop's thread ran on a core for at least MIN_CORE_SHARE of the wall time it was not waiting
    for the control thread (else something else took its core), and it waited for that thread less
    than the CPU time that thread's work took (else the work was not done beside the physics, but
    after it, late: the serial path does it without the wait)."""

    def __init__(self, wall=time.perf_counter, cpu=time.thread_time):
        self._wall, self._cpu = wall, cpu  # clocks, s: wall time, and the calling thread's CPU time
        self._calls, self._waited, self._worked = 0, 0.0, 0.0
        self._since = (wall(), cpu())

    def timed(self, work):
        """work, with the CPU time it takes (in the control thread) counted."""
        def timed_work():
            start = self._cpu()
            try:
                return work()
            finally:
                self._worked += self._cpu() - start
        return timed_work

    def result(self, thread):
        """thread.result(), the wait timed."""
        start = self._wall()
        out = thread.result()
        self._waited += self._wall() - start
        return out

    def keeps_core(self) -> bool:
        """After each call: False once a window fails the class docstring's test (and then no run
        tries the second thread for RETRY_AFTER_S)."""
        self._calls += 1
        if self._calls % WINDOW_CALLS:
            return True
        wall, cpu = self._wall(), self._cpu()
        busy = wall - self._since[0] - self._waited
        share = (cpu - self._since[1]) / busy if busy > 0 else 1.0
        paying = share >= MIN_CORE_SHARE and self._waited < self._worked
        self._since, self._waited, self._worked = (wall, cpu), 0.0, 0.0
        if not paying:
            _serial_until[0] = time.monotonic() + RETRY_AFTER_S
        return paying


def blocks_before(plant, thread, job, ticks: int, block: int, rows, keep_rows: bool):
    """The overlapped block path for a controller that does not read the acceleration: beside the
    call of periods b … b + m − 1, the control thread writes the call before's accelerations into
    the rows, works the ticks that call gave (b − m + 1 … b: job), then prepares the next call.
    keep_rows: every tick has its row (else the one row of the running sums).
    Returns None when the run is done (or every rig's run has ended); else, when the cores turned
    out busy, the ticks in hand for the serial path to go on from: (first tick, their states,
    the accelerations of all but the last), not yet worked."""
    def take(before, hand):
        """The ticks in hand after the call before (first period, raw sensors, states): its
        accelerations into the rows (the job that works those ticks then writes their rows whole,
        all but the last's acceleration again)."""
        if before is None:
            return hand
        first, sensor, states = before
        accs = plant.accelerations(sensor)
        if keep_rows:
            rows[:, first:first + accs.shape[1], 0] = accs
        else:
            rows[:, 0, 0] = accs[:, 0]
        return first + 1, states, accs[:, 1:]

    def work(before, hand, upcoming):
        """False once every rig's run has ended; else the next call (None: there is none)."""
        if not job(*take(before, hand)):
            return False
        return plant.prepare_block(*upcoming) if upcoming[1] else None

    hand = (0, plant.state[:, None], np.empty((plant.n, 0)))
    b, count, before = 0, min(block, ticks), None
    call = plant.prepare_block(0, count)
    watch = CoreWatch()
    while call is not None:
        after = min(block, ticks - b - count)
        thread.start(watch.timed(functools.partial(work, before, hand, (b + count, after))))
        states, sensor = plant.run_block(call)
        call = watch.result(thread)
        if call is False:
            return None  # every rig's run has ended
        before, b, count = (b, sensor, states), b + count, after
        if call is not None and not watch.keeps_core():
            return take(before, hand)  # the call prepared is dropped: the serial path prepares its own
    work(before, hand, (0, 0))  # the last call's ticks, here: no call to overlap
    return None


def blocks_after(plant, thread, job, ticks: int, block: int) -> int | None:
    """`blocks_before` for a controller that reads the acceleration (each tick's is its period's
    first step's sensor): beside the call of periods b … b + m − 1, the control thread works the
    ticks of the call before (b − m … b − 1: job, with their accelerations), then prepares the next
    call. Returns None when the run is done (or every rig's run has ended); else, when the cores
    turned out busy, the first period for the serial path to step (every tick before it worked)."""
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
    watch = CoreWatch()
    while call is not None:
        after = min(block, ticks - b - count)
        start = plant.state
        thread.start(watch.timed(functools.partial(work, before, (b + count, after))))
        stepped, sensor = plant.run_block(call)
        call = watch.result(thread)
        if call is False:
            return None
        before, b, count = (b, start, stepped, sensor), b + count, after
        if call is not None and not watch.keeps_core():
            return None if work(before, (0, 0)) is False else b
    if work(before, (0, 0)) is not False:  # the last call's ticks, then the last tick: no period
        job(b, plant.state[:, None], none, plant.finish()[:, None])  # after it, its acceleration by a forward pass
    return None
