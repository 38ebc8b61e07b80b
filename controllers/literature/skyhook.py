"""Active skyhook (Karnopp, 1974): the actuator acts as a damper from the car body to the sky,

    u = −c_sky · ż1      (N; ż1 from the body velocity sensor S2, m/s),

+u on the body m1 and −u on the wheel m2 (eq. 2-3), clipped to the rig's force limit if it has
one. The rig's own passive damper c stays in parallel. The 40 ms pneumatic delay is ignored:
the law is what the literature states, with no predictor.

Tuning (default c_sky_Ns_per_m = 1250.0): a scan of c_sky over 0-1625 N s/m in steps
of 125, runs of 15 s on the paper's roads as `qcsim reproduce` calibrates them (sine 2.16 mm at 4
Hz; random 0.79 mm RMS, 5 Hz, seed 0), RMS over 5-15 s, beside the spectral radius of the sampled,
delayed loop on the linear 3-DOF rig (eq. 2-4 without the bump springs). With the 40 ms delay the
skyhook worsens the sine road's body acceleration for 125-1000 N s/m (z̈1 RMS 3.74 m/s² at 500;
passive 1.74) and improves it above as the loop nears instability: 1.19 m/s² at 1250 (spectral
radius 0.982), 0.88 at 1500 (0.990), 0.78 at 1625 (0.998); 1750 is unstable (1.005). 1250 N s/m is
the best gain with a spectral radius of at most 0.985; it gives 0.444 m/s² on the random road
(passive 0.878).
"""

from __future__ import annotations

from ._options import check_names, real, takes
from ._velocity import VelocityFeedback

DEFAULT_C_SKY_NS_PER_M = 1250.0
OPTIONS = ("c_sky_Ns_per_m",)


@takes(c_sky_Ns_per_m=DEFAULT_C_SKY_NS_PER_M)
def Skyhook(plant, **options) -> VelocityFeedback:
    """The skyhook u = −c_sky·ż1 on `plant` (module docstring). Options: c_sky_Ns_per_m (N s/m, finite,
    >= 0; default 1250.0)."""
    check_names(options, OPTIONS, "skyhook")
    c_sky = real("c_sky_Ns_per_m", options.get("c_sky_Ns_per_m", DEFAULT_C_SKY_NS_PER_M),
                 "a finite number >= 0 (N s/m)", lambda v: v >= 0)
    return VelocityFeedback(plant, c_sky, 0.0)
