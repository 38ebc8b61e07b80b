"""Physical and timing parameters of the rig (paper, section 6), as one frozen dataclass.

The MJCF (`models/quarter_car.xml`) is the one source of the physical values: `qcsim.model`
reads them back from the compiled `MjModel` into `RigParameters`. Overrides go the other way,
through `mujoco.MjSpec` (see `qcsim.model.build_model`).
"""

from __future__ import annotations

import dataclasses

from qcsim.errors import QcsimInputError, require_finite


@dataclasses.dataclass(frozen=True)
class RigParameters:
    """The quarter-car rig of Fig. 1, SI units throughout.

    Attributes:
      m1_kg: car body mass m1.
      m2_kg: wheel mass m2.
      m3_kg: vibrator table mass m3 (eq. 4).
      c_Ns_per_m: suspension damping c (eq. 2).
      k1_N_per_m: suspension spring k1 (eq. 1).
      k1_bump_N_per_m: bump springs k1', active beyond the gap (eq. 1).
      k2_tire_N_per_m: tyre spring k2' (eq. 3-4).
      K_support_N_per_m: support spring K under m3 (eq. 4).
      a_m: bump-spring gap a (eq. 1).
      c3_table_Ns_per_m: damping of the vibrator table m3 to ground. Eq. 4 has none; Assumed
        47.8, 3 % of critical for m3 on k2' + K. Without it the 45.7 Hz table mode has a damping
        ratio of 0.0012 and the printed LQ gain destabilises it (models/README.md).
      gravity_m_per_s2: gravitational acceleration (carried by the spring preloads).
      timestep_s: physics timestep of the engine.
      control_period_s: sampling and control period Δt (section 5).
      delay_s: pneumatic actuator delay d = l·Δt (eq. 23).
      force_limit_N: bound on |u| applied by the pneumatic actuator, or None for unbounded.
    """

    m1_kg: float = 44.3
    m2_kg: float = 11.41
    m3_kg: float = 2.88
    c_Ns_per_m: float = 100.0
    k1_N_per_m: float = 15e3
    k1_bump_N_per_m: float = 20e3
    k2_tire_N_per_m: float = 120e3
    K_support_N_per_m: float = 100e3
    a_m: float = 1.4e-3
    c3_table_Ns_per_m: float = 47.8
    gravity_m_per_s2: float = 9.81
    timestep_s: float = 5e-4
    control_period_s: float = 0.01
    delay_s: float = 0.04
    force_limit_N: float | None = None

    def __post_init__(self):
        for name in ("m1_kg", "m2_kg", "m3_kg", "k1_N_per_m", "k2_tire_N_per_m",
                     "K_support_N_per_m", "timestep_s", "control_period_s"):
            require_finite(name, getattr(self, name), "a finite number > 0", lambda v: v > 0)
        for name in ("c_Ns_per_m", "k1_bump_N_per_m", "a_m", "c3_table_Ns_per_m", "gravity_m_per_s2", "delay_s"):
            require_finite(name, getattr(self, name), "a finite number >= 0", lambda v: v >= 0)
        if self.force_limit_N is not None:
            require_finite("force_limit_N", self.force_limit_N, "a finite number > 0, or None",
                     lambda v: v > 0)
        steps = self.control_period_s / self.timestep_s
        if abs(steps - round(steps)) > 1e-9 * steps:
            raise QcsimInputError("control_period_s", self.control_period_s,
                                  f"must be a whole multiple of timestep_s={self.timestep_s}")
        lags = self.delay_s / self.control_period_s
        if abs(lags - round(lags)) > 1e-9 * max(lags, 1.0):
            raise QcsimInputError("delay_s", self.delay_s,
                                  f"must be a whole multiple of control_period_s={self.control_period_s}")

    # Derived quantities ---------------------------------------------------------------------

    @property
    def k2_N_per_m(self) -> float:
        """Equivalent tyre stiffness k2 = k2'K / (k2' + K) (section 2, before eq. 5)."""
        return self.k2_tire_N_per_m * self.K_support_N_per_m / (self.k2_tire_N_per_m + self.K_support_N_per_m)

    @property
    def steps_per_control(self) -> int:
        """Physics steps in one control period Δt."""
        return round(self.control_period_s / self.timestep_s)

    @property
    def delay_periods(self) -> int:
        """l = d / Δt, the delay in control periods (eq. 27)."""
        return round(self.delay_s / self.control_period_s)

    @property
    def tire_deflection_ratio(self) -> float:
        """k2'/k2: the equivalent tyre deflection is z2 − w = (k2'/k2)(z2 − w') (section 2)."""
        return self.k2_tire_N_per_m / self.k2_N_per_m

    def replace(self, **changes) -> "RigParameters":
        """A copy with some fields changed; unknown names are a clear error."""
        known = {f.name for f in dataclasses.fields(self)}
        for name in changes:
            if name not in known:
                raise QcsimInputError("parameter", name, "one of " + ", ".join(sorted(known)))
        return dataclasses.replace(self, **changes)

