"""The road amplitude rule (Assumed: the paper does not print its amplitudes).

The amplitude of each road is the one at which the passive rig (Method C) has the paper's passive
body-acceleration RMS: 1.74 m/s² on the 4 Hz sine (Table 1), 1.32 m/s² on the 5 Hz random road
(Table 2). It is found by Brent's method on log(amplitude), to a relative RMS error below 1e-4.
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


def calibrate_amplitude(config: RunConfig, target_acc_rms: float, *, low_m=1e-5, high_m=2e-2,
                        rtol: float = 1e-4) -> Calibration:
    """Amplitude (sine amplitude or random RMS, m) at which Method C reaches `target_acc_rms`."""
    kind = config.road["kind"]
    field = AMPLITUDE_FIELD[kind]
    passive = dataclasses.replace(config, method="C")
    evaluations = 0

    def acc_rms(log_amplitude):
        nonlocal evaluations
        evaluations += 1
        road = {**passive.road, field: math.exp(log_amplitude)}
        return run(dataclasses.replace(passive, road=road)).metrics["rms"]["acc_z1"]

    root = brentq(lambda x: acc_rms(x) / target_acc_rms - 1.0, math.log(low_m), math.log(high_m),
                  xtol=1e-6, rtol=1e-8)
    amplitude = math.exp(root)
    achieved = acc_rms(root)
    if abs(achieved / target_acc_rms - 1) > 10 * rtol:
        raise RuntimeError(f"calibration of the {kind} road missed: {achieved} against {target_acc_rms} m/s²")
    return Calibration(kind, target_acc_rms, amplitude, achieved, evaluations)
