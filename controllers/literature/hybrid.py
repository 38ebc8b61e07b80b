"""Hybrid skyhook-groundhook (Ahmadian's hybrid, after Karnopp): a blend of the two dampers,

    u = −α·c_sky·ż1 + (1 − α)·c_gnd·ż2      (N; ż1, ż2 from S2 and S3),

+u on the body m1, −u on the wheel m2 (eq. 2-3), clipped to the force limit if the rig has one.
α = 1 is the skyhook, α = 0 the groundhook.

Tuning (defaults alpha = 0.85, c_sky_Ns_per_m = 1500.0, c_gnd_Ns_per_m =
50.0): a scan of α in (0.7, 0.85, 1), c_sky in (1250, 1500) and c_gnd in (50, 300)
N s/m, runs of 15 s on the paper's roads as `qcsim reproduce` calibrates them (sine 2.16 mm at 4 Hz;
random 0.79 mm RMS, 5 Hz, seed 0), RMS over 5-15 s, beside the spectral radius of the sampled,
delayed loop on the linear 3-DOF rig (eq. 2-4 without the bump springs). The groundhook share only
costs body acceleration on this rig (the scan's best is α = 1, the skyhook; α = 0.7 with c_gnd = 300
is unstable, spectral radius 1.003). The defaults keep a small groundhook share at the skyhook's
margin: z̈1 RMS 1.168 m/s² on the sine road, 0.448 on the random road, spectral radius 0.985.
"""

from __future__ import annotations

from ._options import check_names, real, takes
from ._velocity import VelocityFeedback

DEFAULT_ALPHA = 0.85
DEFAULT_C_SKY_NS_PER_M = 1500.0
DEFAULT_C_GND_NS_PER_M = 50.0
OPTIONS = ("alpha", "c_sky_Ns_per_m", "c_gnd_Ns_per_m")


@takes(alpha=DEFAULT_ALPHA, c_sky_Ns_per_m=DEFAULT_C_SKY_NS_PER_M, c_gnd_Ns_per_m=DEFAULT_C_GND_NS_PER_M)
def Hybrid(plant, **options) -> VelocityFeedback:
    """The hybrid u = −α·c_sky·ż1 + (1 − α)·c_gnd·ż2 on `plant` (module docstring). Options: alpha (in
    [0, 1]), c_sky_Ns_per_m and c_gnd_Ns_per_m (N s/m, finite, >= 0)."""
    check_names(options, OPTIONS, "hybrid")
    alpha = real("alpha", options.get("alpha", DEFAULT_ALPHA), "a number in [0, 1]", lambda v: 0 <= v <= 1)
    c_sky = real("c_sky_Ns_per_m", options.get("c_sky_Ns_per_m", DEFAULT_C_SKY_NS_PER_M),
                 "a finite number >= 0 (N s/m)", lambda v: v >= 0)
    c_gnd = real("c_gnd_Ns_per_m", options.get("c_gnd_Ns_per_m", DEFAULT_C_GND_NS_PER_M),
                 "a finite number >= 0 (N s/m)", lambda v: v >= 0)
    return VelocityFeedback(plant, alpha * c_sky, (1 - alpha) * c_gnd)
