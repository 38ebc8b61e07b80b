"""Static velocity feedback u = −c1·ż1 + c2·ż2 (skyhook, groundhook and hybrid share it)."""

from __future__ import annotations

from ._options import VEL_Z1, VEL_Z2, clip, limit_of, static_form


class VelocityFeedback:
    """u = clip(−c1·ż1 + c2·ż2, ±force limit) from the velocity sensors S2 (ż1) and S3 (ż2), N.

    +u acts on the body m1 and −u on the wheel m2 (eq. 2-3). Signals: u_sky_N = −c1·ż1 and
    u_gnd_N = c2·ż2, the two terms before clipping.
    """

    signal_names = ("u_sky_N", "u_gnd_N")
    uses_acceleration = False  # S2 and S3 only: the engine skips computing S1

    def __init__(self, plant, c1_Ns_per_m: float, c2_Ns_per_m: float):
        self.c1, self.c2 = float(c1_Ns_per_m), float(c2_Ns_per_m)
        self.limit = limit_of(plant)
        self._sky = self._gnd = 0.0

    def reset(self) -> None:
        self._sky = self._gnd = 0.0

    def __call__(self, m) -> float:
        self._sky = -self.c1 * m.vel_z1_m_per_s
        self._gnd = self.c2 * m.vel_z2_m_per_s
        return clip(self._sky + self._gnd, self.limit)

    def signals(self) -> tuple[float, float]:
        return (self._sky, self._gnd)

    def linear_form(self):
        """(Ac, Bc, Cc, Dc): the static gain u = −c1·y[vel_z1] + c2·y[vel_z2] before clipping."""
        return static_form({VEL_Z1: -self.c1, VEL_Z2: self.c2})
