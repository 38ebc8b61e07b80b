"""Physical and timing parameters of the rig (paper, section 6), as one frozen dataclass.

The MJCF (`models/quarter_car.xml`) is the one source of the values: `RigParameters.default()`
reads them from the compiled model (`qcsim.rig.model.read_parameters`), and a user's settings are
overrides on it (`.replace(...)`), written back through `mujoco.MjSpec` (`qcsim.rig.model.build_model`).
No number of the rig is written in Python.
"""

from __future__ import annotations

import dataclasses

from qcsim.errors import QcsimInputError, require_finite


# Plausible ranges (low, high, unit) for a laboratory quarter-car rig, wide enough for any real one:
# beyond them the engine or the LQ design fails or loses all precision, so they are refused up front.
PLAUSIBLE = {
    "m1_kg": (1e-3, 1e5, "kg"), "m2_kg": (1e-3, 1e5, "kg"), "m3_kg": (1e-3, 1e5, "kg"),
    "c_Ns_per_m": (0.0, 1e7, "N s/m"), "k1_N_per_m": (1.0, 1e9, "N/m"), "k1_bump_N_per_m": (0.0, 1e9, "N/m"),
    "k2_tire_N_per_m": (1.0, 1e9, "N/m"), "K_support_N_per_m": (1.0, 1e9, "N/m"), "a_m": (0.0, 0.5, "m"),
    "c3_table_Ns_per_m": (0.0, 1e7, "N s/m"), "gravity_m_per_s2": (0.0, 100.0, "m/s²"),
    "timestep_s": (1e-6, 0.01, "s"), "control_period_s": (1e-6, 1.0, "s"), "delay_s": (0.0, 1.0, "s"),
    "pole_friction_z1_N": (0.0, 1e5, "N"), "pole_friction_z2_N": (0.0, 1e5, "N"),
    "valve_time_constant_s": (0.0, 10.0, "s"),
}
# The stability analysis is a matrix of (states + delay periods) squared; the road forces of one
# block are ROAD_BLOCK_PERIODS × steps per control period: both stay small within these bounds.
MAX_DELAY_PERIODS = 100
MAX_STEPS_PER_CONTROL = 1000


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
      k2_tire_N_per_m: tire spring k2' (eq. 3-4).
      K_support_N_per_m: support spring K under m3 (eq. 4).
      a_m: bump-spring gap a (eq. 1).
      c3_table_Ns_per_m: damping of the vibrator table m3 to ground. Eq. 4 has none; the MJCF's
        value is Assumed, and models/README.md says why.
      gravity_m_per_s2: gravitational acceleration (carried by the spring preloads).
      timestep_s: physics timestep of the engine.
      control_period_s: sampling and control period Δt (section 5).
      delay_s: pneumatic actuator delay d = l·Δt (eq. 23).
      force_limit_N: bound on |u| applied by the pneumatic actuator, or None for unbounded.
      pole_friction_z1_N, pole_friction_z2_N: Coulomb friction of the guide poles on the body and
        on the wheel (MuJoCo joint frictionloss); 0, the paper's model, folds it into c.
      valve_time_constant_s: first-order lag τ of the applied force after the delay (the
        pneumatic valve); 0, the paper's model, is none.
    """

    m1_kg: float
    m2_kg: float
    m3_kg: float
    c_Ns_per_m: float
    k1_N_per_m: float
    k1_bump_N_per_m: float
    k2_tire_N_per_m: float
    K_support_N_per_m: float
    a_m: float
    c3_table_Ns_per_m: float
    gravity_m_per_s2: float
    timestep_s: float
    control_period_s: float
    delay_s: float
    force_limit_N: float | None
    pole_friction_z1_N: float
    pole_friction_z2_N: float
    valve_time_constant_s: float

    @classmethod
    def default(cls) -> "RigParameters":
        """The rig of models/quarter_car.xml, the one source of its numbers (read once)."""
        from qcsim.rig.model import default_parameters

        return default_parameters()

    def __post_init__(self):
        for name, (low, high, unit) in PLAUSIBLE.items():
            require_finite(f"rig.{name}", getattr(self, name), f"a finite number >= {low:g} and <= {high:g} {unit}",
                           lambda v, lo=low, hi=high: lo <= v <= hi)
        if self.force_limit_N is not None:
            require_finite("rig.force_limit_N", self.force_limit_N, "a finite number > 0 and <= 1e+07 N, or none",
                           lambda v: 0 < v <= 1e7)
        steps = self.control_period_s / self.timestep_s
        if abs(steps - round(steps)) > 1e-9 * steps or round(steps) < 1:
            raise QcsimInputError("rig.control_period_s", self.control_period_s,
                                  f"must be a whole multiple of timestep_s={self.timestep_s}")
        if round(steps) > MAX_STEPS_PER_CONTROL:
            raise QcsimInputError("rig.control_period_s", self.control_period_s,
                                  f"at most {MAX_STEPS_PER_CONTROL} physics steps of timestep_s={self.timestep_s}")
        lags = self.delay_s / self.control_period_s
        if abs(lags - round(lags)) > 1e-9 * max(lags, 1.0):
            raise QcsimInputError("rig.delay_s", self.delay_s,
                                  f"must be a whole multiple of control_period_s={self.control_period_s}")
        if round(lags) > MAX_DELAY_PERIODS:
            raise QcsimInputError("rig.delay_s", self.delay_s,
                                  f"at most {MAX_DELAY_PERIODS} control periods of {self.control_period_s} s")

    # Derived quantities ---------------------------------------------------------------------

    @property
    def k2_N_per_m(self) -> float:
        """Equivalent tire stiffness k2 = k2'K / (k2' + K) (section 2, before eq. 5)."""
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
        """k2'/k2: the equivalent tire deflection is z2 − w = (k2'/k2)(z2 − w') (section 2)."""
        return self.k2_tire_N_per_m / self.k2_N_per_m

    @property
    def has_pole_friction(self) -> bool:
        return self.pole_friction_z1_N > 0 or self.pole_friction_z2_N > 0

    def replace(self, **changes) -> "RigParameters":
        """A copy with some fields changed; unknown names are a clear error."""
        known = {f.name for f in dataclasses.fields(self)}
        for name in changes:
            if name not in known:
                raise QcsimInputError("parameter", name, "one of " + ", ".join(sorted(known)))
        return dataclasses.replace(self, **changes)

