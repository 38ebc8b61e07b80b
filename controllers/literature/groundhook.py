"""Active groundhook: the actuator acts as a damper from the wheel to the ground. A damper c_gnd
on the wheel pushes −c_gnd·ż2 on m2; the actuator puts −u on m2 (and +u on the body, eq. 2-3), so

    u = +c_gnd · ż2      (N; ż2 from the wheel velocity sensor S3, m/s),

clipped to the rig's force limit if it has one. It damps the wheel hop (tire deflection) at the
cost of the body: the reaction +u lands on m1.

Tuning (default c_gnd_Ns_per_m = 50.0): a scan of c_gnd over 25-250 N s/m, runs of
15 s on the paper's roads as `qcsim reproduce` calibrates them (sine 2.16 mm at 4 Hz; random 0.79 mm
RMS, 5 Hz, seed 0), RMS over 5-15 s, beside the spectral radius of the sampled, delayed loop on the
linear 3-DOF rig (eq. 2-4 without the bump springs). On this rig every gain raises the body
acceleration and, with the delay, the tire deflection too (sine road: z̈1 RMS 1.751 m/s² and tire
1.43 mm at 25 N s/m, 1.780 and 1.47 mm at 100; passive 1.742 and 1.42 mm); the loop is unstable from
150 N s/m (spectral radius 1.007). 50 N s/m is a mild, stable default (spectral radius 0.994; sine
1.761 m/s², random 1.050).
"""

from __future__ import annotations

from ._options import check_names, real, takes
from ._velocity import VelocityFeedback

DEFAULT_C_GND_NS_PER_M = 50.0
OPTIONS = ("c_gnd_Ns_per_m",)


@takes(c_gnd_Ns_per_m=DEFAULT_C_GND_NS_PER_M)
def Groundhook(plant, **options) -> VelocityFeedback:
    """The groundhook u = +c_gnd·ż2 on `plant` (module docstring). Options: c_gnd_Ns_per_m (N s/m,
    finite, >= 0; default 50.0)."""
    check_names(options, OPTIONS, "groundhook")
    c_gnd = real("c_gnd_Ns_per_m", options.get("c_gnd_Ns_per_m", DEFAULT_C_GND_NS_PER_M),
                 "a finite number >= 0 (N s/m)", lambda v: v >= 0)
    return VelocityFeedback(plant, 0.0, c_gnd)
