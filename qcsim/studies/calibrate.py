"""The road amplitude rule (Assumed: the paper does not print its amplitudes).

The amplitude of each road is the one at which the passive rig (Method C) has the paper's passive
body-acceleration RMS: 1.74 m/s² on the 4 Hz sine (Table 1), 1.32 m/s² on the 5 Hz random road
(Table 2). It is found by Brent's method on log(amplitude), to a relative RMS error below 1e-4,
in a bracket of ±25 % around the linear guess from one run at 1 mm (the RMS is nearly
proportional to amplitude; the bump springs bend it), widened if it does not hold the root.
"""

from __future__ import annotations

import dataclasses
import math
import threading

from scipy.optimize import brentq

from qcsim.errors import QcsimInputError
from qcsim.rig.roads import ROADS
from qcsim.sim.config import RunConfig
from qcsim.sim.batch import run

# Each road kind's amplitude setting (its class's `amplitude_setting`, qcsim.rig.roads).
AMPLITUDE_FIELD = {kind: cls.amplitude_setting for kind, cls in ROADS.items() if cls.amplitude_setting}


@dataclasses.dataclass(frozen=True)
class Calibration:
    road_kind: str
    target_acc_rms: float
    amplitude_m: float
    achieved_acc_rms: float
    evaluations: int


def calibrate_amplitude(config: RunConfig, target_acc_rms: float, *, rtol: float = 1e-4, evaluate=None) -> Calibration:
    """Amplitude (sine amplitude or random RMS, m) at which Method C reaches `target_acc_rms`.

    evaluate: config -> metrics dict (default: one `qcsim.sim.batch.run`); `calibrate_amplitudes`
    passes one that batches several calibrations' runs together.
    """
    evaluate = evaluate or (lambda c: run(c).metrics)
    kind = config.road["kind"]
    field = ROADS[kind].amplitude_setting if kind in ROADS else None
    if field is None:
        raise QcsimInputError("road.kind", kind, "a road with an amplitude setting: " + ", ".join(AMPLITUDE_FIELD))
    passive = dataclasses.replace(config, method="C")
    cache: dict[float, float] = {}

    def acc_rms(log_amplitude):
        if log_amplitude not in cache:
            road = {**passive.road, field: math.exp(log_amplitude)}
            cache[log_amplitude] = evaluate(dataclasses.replace(passive, road=road))["rms"]["acc_z1"]
        return cache[log_amplitude]

    def miss(x):
        return acc_rms(x) / target_acc_rms - 1.0
    guess = math.log(1e-3) - math.log1p(miss(math.log(1e-3)))  # linear in amplitude
    low, high = guess - 0.25, guess + 0.25
    f_low, f_high = miss(low), miss(high)
    while f_low > 0:
        low -= 0.5
        f_low = miss(low)
    while f_high < 0:
        high += 0.5
        f_high = miss(high)
    # RMS ∝ amplitude near the root, so a log-amplitude step of rtol/4 is an RMS step of rtol/4.
    root = brentq(miss, low, high, xtol=rtol / 4, rtol=1e-12)
    amplitude = math.exp(root)
    achieved = acc_rms(root)
    if abs(achieved / target_acc_rms - 1) > 10 * rtol:
        raise RuntimeError(f"calibration of the {kind} road missed: {achieved} against {target_acc_rms} m/s²")
    return Calibration(kind, target_acc_rms, amplitude, achieved, len(cache))


def calibrate_amplitudes(jobs, *, nthread: int = 2, rtol: float = 1e-4) -> list[Calibration]:
    """Several calibrations [(config, target), ...] in lockstep: each runs `calibrate_amplitude` in a
    thread of its own, and the runs they ask for at the same time go into one batch (qcsim.sim.batch,
    `nthread` MuJoCo threads), run in the caller's thread. Every calibration takes the same steps, and
    the batch gives the same bits as single runs, so the amplitudes are those of calibrating one road
    at a time."""
    lockstep = Lockstep(len(jobs), nthread)
    out, errors = [None] * len(jobs), []

    def work(k, config, target):
        try:
            out[k] = calibrate_amplitude(config, target, rtol=rtol, evaluate=lambda c: lockstep.evaluate(k, c))
        except BaseException as e:  # noqa: BLE001 - handed to the caller below
            errors.append(e)
        finally:
            lockstep.leave()

    threads = [threading.Thread(target=work, args=(k, c, t), daemon=True) for k, (c, t) in enumerate(jobs)]
    for thread in threads:
        thread.start()
    try:
        lockstep.serve()
    finally:
        # A Ctrl-C lands here, in the caller's thread, between the engine's ticks. The calibrations
        # end with it before the caller goes on: a thread still inside MuJoCo while the interpreter
        # shuts down crashed the process (a segmentation fault, exit 139 instead of 130).
        lockstep.cancel()
        for thread in threads:
            thread.join()
    if errors:
        raise errors[0]
    return out


class _Cancelled(BaseException):
    """A calibration's run that will not come: the caller stopped (Ctrl-C) or failed."""


class Lockstep:
    """Runs that several threads ask for are gathered until every active thread waits, then run as
    one batch by serve(), in the thread that calls it (the others wait for their result)."""

    def __init__(self, threads: int, nthread: int):
        self.cv = threading.Condition()
        self.active, self.nthread = threads, nthread
        self.pending: dict = {}
        self.results: dict = {}
        self.cancelled = False

    def evaluate(self, key, config) -> dict:
        with self.cv:
            if self.cancelled:
                raise _Cancelled
            self.pending[key] = config
            self.cv.notify_all()
            while key not in self.results and not self.cancelled:
                self.cv.wait()
            if key not in self.results:  # its batch cut short, or never run
                raise _Cancelled
            result = self.results.pop(key)
        if isinstance(result, BaseException):
            raise result
        return result

    def leave(self) -> None:
        with self.cv:
            self.active -= 1
            self.cv.notify_all()

    def serve(self) -> None:
        """The batches, each when every active thread waits for its run, until every thread has left."""
        from qcsim.sim.batch import run_batch

        while True:
            with self.cv:
                while self.active and len(self.pending) < self.active:
                    self.cv.wait()
                if not self.active:
                    return
                keys = list(self.pending)
                configs = [self.pending.pop(k) for k in keys]
            try:
                metrics = [r.metrics for r in run_batch(configs, nthread=self.nthread)]
            except Exception as e:  # noqa: BLE001 - every waiting thread gets the error (a Ctrl-C goes up)
                metrics = [e] * len(keys)
            with self.cv:
                self.results.update(zip(keys, metrics, strict=True))
                self.cv.notify_all()

    def cancel(self) -> None:
        """Every waiting thread's run refused, and every later one: they end."""
        with self.cv:
            self.cancelled = True
            self.pending.clear()
            self.cv.notify_all()
