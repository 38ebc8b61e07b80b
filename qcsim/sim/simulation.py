"""The closed loop: sample the sensors every Δt, call the controller, advance the plant.

One loop, as in dm_control's `rl/control.py`: sample → controller → plant.advance(Δt).
The controller sees a `Measurement` (optionally with seeded sensor noise); the recorder keeps
the true plant signals, the commanded force and the controller's own signals.
A run that blows up stops at once and is reported as diverged with the time it happened.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from qcsim.controllers.base import Measurement
from qcsim.errors import QcsimInputError, require_finite, require_seed
from qcsim.rig.simulators import COL, PLANT_COLUMNS

# A displacement beyond this (m) or a non-finite signal means the run has diverged: the rig's
# travel is a few centimetres, so a metre is far outside anything physical.
DIVERGENCE_LIMIT_M = 1.0
# MuJoCo discards (with a warning) a control beyond mjMAXVAL = 1e10; a command that large has diverged.
MAX_FORCE_N = 1e10


@dataclasses.dataclass(frozen=True)
class SensorNoise:
    """Gaussian noise added to what the controller measures (not to the recorded truth).

    Standard deviations: acceleration m/s², velocities m/s, displacements m, force N.
    """

    acc_m_per_s2: float = 0.0
    vel_m_per_s: float = 0.0
    pos_m: float = 0.0
    force_N: float = 0.0
    seed: int = 0

    def __post_init__(self):
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name == "seed":
                require_seed("noise.seed", v)
            else:
                require_finite(f"noise.{f.name}", v, "a finite standard deviation >= 0", lambda x: x >= 0)

    @property
    def active(self) -> bool:
        return any((self.acc_m_per_s2, self.vel_m_per_s, self.pos_m, self.force_N))

    def sigma(self) -> np.ndarray:
        """Per measured channel: acc, vel_z1, z1, vel_z2, z2, u_applied."""
        v, p = self.vel_m_per_s, self.pos_m
        return np.array([self.acc_m_per_s2, v, p, v, p, self.force_N])


@dataclasses.dataclass
class Trajectory:
    """Signals sampled every Δt: `columns[name]` is an (n,) array; names carry their SI unit."""

    columns: dict[str, np.ndarray]
    diverged: bool
    diverged_at_s: float | None
    plant: str
    diverged_reason: str | None = None

    @property
    def time_s(self) -> np.ndarray:
        return self.columns["time_s"]


_DISPLACEMENTS = [COL["z1_m"], COL["z2_m"], COL["w_prime_m"]]
_MEASURED = [COL[c] for c in ("acc_z1_m_per_s2", "vel_z1_m_per_s", "z1_m", "vel_z2_m_per_s", "z2_m",
                              "u_applied_N")]


def simulate(plant, controller, *, duration_s: float, noise: SensorNoise | None = None) -> Trajectory:
    """Run `controller` on `plant` for `duration_s`, from rest.

    Returns the trajectory at t = iΔt, i = 0..n (n = duration/Δt): plant signals, `u_command_N`
    (computed at t_i, applied from t_i + d), and the controller's signals.
    """
    p = plant.params
    dt = p.control_period_s
    require_finite("duration", duration_s, "a finite number of seconds > 0", lambda v: v > 0)
    n = round(duration_s / dt)
    if n < 1 or abs(n * dt - duration_s) > 1e-9 * duration_s:
        raise QcsimInputError("duration", duration_s, f"a whole multiple > 0 of the control period {dt} s")
    end = getattr(plant.road, "end_s", math.inf)
    if duration_s > end + 1e-12:
        raise QcsimInputError("duration", duration_s, f"at most the road file's length, {end} s")
    noise = noise or SensorNoise()
    rng = np.random.default_rng(noise.seed)
    sigma = noise.sigma()

    plant.reset(n)
    controller.reset()
    names = tuple(controller.signal_names)
    rows = np.zeros((n + 1, len(PLANT_COLUMNS)))
    u_cmd = np.zeros(n + 1)
    extra = np.zeros((n + 1, len(names)))
    diverged_at = reason = None
    last = n
    for i in range(n + 1):
        sample = plant.sample()
        t = i * dt
        reason = divergence_reason(sample, plant.engine_warning())
        if reason is not None:
            diverged_at, last = t, i - 1
            break
        rows[i] = sample
        measured = sample[_MEASURED]
        if noise.active:
            measured = measured + sigma * rng.standard_normal(len(sigma))
        u = float(controller(Measurement(t, *measured, sample[COL["road_w_m"]])))
        if not math.isfinite(u) or abs(u) > MAX_FORCE_N:
            diverged_at, last, reason = t, i - 1, f"the controller commanded u = {u:g} N (not finite, or beyond 1e10 N)"
            break
        u_cmd[i] = u
        extra[i] = controller.signals()
        if i < n:
            plant.advance(u)

    keep = slice(0, last + 1)
    columns = {"time_s": np.arange(last + 1) * dt}
    columns.update({name: rows[keep, j] for j, name in enumerate(PLANT_COLUMNS)})
    columns["u_command_N"] = u_cmd[keep]
    columns.update({name: extra[keep, j] for j, name in enumerate(names)})
    return Trajectory(columns, diverged_at is not None, diverged_at, plant.name, reason)


def divergence_reason(sample, engine_warning: str | None = None) -> str | None:
    """Why a sampled row (PLANT_COLUMNS) ends the run, or None: a MuJoCo warning, a non-finite
    signal, or a displacement beyond DIVERGENCE_LIMIT_M."""
    if engine_warning is not None:
        return engine_warning
    if not np.all(np.isfinite(sample)):
        return "a signal became NaN or infinite"
    if np.max(np.abs(sample[_DISPLACEMENTS])) > DIVERGENCE_LIMIT_M:
        return f"a displacement beyond {DIVERGENCE_LIMIT_M} m"
    return None
