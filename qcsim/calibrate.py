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

from scipy.optimize import brentq

from qcsim.config import RunConfig
from qcsim.experiments import run

AMPLITUDE_FIELD = {"sine": "amplitude_m", "random": "rms_m"}


@dataclasses.dataclass(frozen=True)
class Calibration:
    road_kind: str
    target_acc_rms: float
    amplitude_m: float
    achieved_acc_rms: float
    evaluations: int


def calibrate_amplitude(config: RunConfig, target_acc_rms: float, *, rtol: float = 1e-4) -> Calibration:
    """Amplitude (sine amplitude or random RMS, m) at which Method C reaches `target_acc_rms`."""
    kind = config.road["kind"]
    field = AMPLITUDE_FIELD[kind]
    passive = dataclasses.replace(config, method="C")
    cache: dict[float, float] = {}

    def acc_rms(log_amplitude):
        if log_amplitude not in cache:
            road = {**passive.road, field: math.exp(log_amplitude)}
            cache[log_amplitude] = run(dataclasses.replace(passive, road=road)).metrics["rms"]["acc_z1"]
        return cache[log_amplitude]

    miss = lambda x: acc_rms(x) / target_acc_rms - 1.0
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
