"""A skyhook damper, written as a user's controller for qcsim (the factory interface of
`qcsim.sim.plugins`): the actuator pushes against the car body's absolute velocity,

    u = −c_sky · ż1      (N; ż1 from the body velocity sensor S2, m/s),

as if a damper c_sky hung the body from the sky (Karnopp, 1974), clipped to the rig's force
limit if it has one. It ignores the 40 ms pneumatic delay: that is the point of comparing it
with the paper's predictor-based methods.

    qcsim run --controller scripts/skyhook.py:Skyhook
    qcsim run --config run.toml      # with [controller] factory = "scripts/skyhook.py:Skyhook"
                                     #      and options = { c_sky_Ns_per_m = 800.0 }
"""

from __future__ import annotations

import math

DEFAULT_C_SKY_NS_PER_M = 1000.0


class Skyhook:
    """factory(plant, c_sky_Ns_per_m=...) → a controller of the qcsim.controllers.base interface."""

    signal_names = ()
    uses_acceleration = False  # reads ż1 only: the engine skips computing S1

    def __init__(self, plant, c_sky_Ns_per_m: float = DEFAULT_C_SKY_NS_PER_M):
        if not (isinstance(c_sky_Ns_per_m, (int, float)) and math.isfinite(c_sky_Ns_per_m) and c_sky_Ns_per_m >= 0):
            raise ValueError(f"c_sky_Ns_per_m={c_sky_Ns_per_m!r} is invalid: a finite number >= 0 (N s/m)")
        self.c_sky = float(c_sky_Ns_per_m)
        self.limit = plant.force_limit_N if plant.force_limit_N is not None else math.inf

    def reset(self) -> None:
        pass

    def __call__(self, m) -> float:
        return max(-self.limit, min(self.limit, -self.c_sky * m.vel_z1_m_per_s))

    def signals(self) -> tuple:
        return ()
