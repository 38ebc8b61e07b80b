"""Physical and timing parameters of the rig (paper, section 6), as one frozen dataclass.

The MJCF (`models/quarter_car.xml`) is the one source of the values: `RigParameters.default()`
reads them from the compiled model (`read_parameters`, here beside the class, so that the class and
the file it is read from need no second module), and a user's settings are overrides on it
(`.replace(...)`), written back through `mujoco.MjSpec` (`qcsim.rig.model.build_model`).
No number of the rig is written in Python.
"""

from __future__ import annotations

import dataclasses
import functools
import pathlib

import mujoco

from qcsim.errors import QcsimInputError, require_finite


# A wheel install carries the MJCF inside the package (pyproject maps models/ to qcsim/models);
# a source checkout or an editable install finds the repository's models/ beside qcsim/.
_PACKAGE = pathlib.Path(__file__).resolve().parent.parent
MODEL_DIR = _PACKAGE / "models" if (_PACKAGE / "models" / "quarter_car.xml").is_file() else _PACKAGE.parent / "models"
RIG_XML = MODEL_DIR / "quarter_car.xml"

# Named elements the rest of qcsim relies on.
BODIES = ("car_body", "wheel", "vibrator_table")
JOINTS = ("z1", "z2", "w_prime")
TENDONS = ("suspension", "bump_springs", "tire", "support_spring")
ACTUATORS = ("vibrator", "pneumatic")
SENSORS = ("S1_body_accelerometer", "S2_body_velocity", "S3_wheel_velocity", "S4_body_position",
           "S5_wheel_position", "S6_table_position", "pneumatic_force", "vibrator_force")
CONTROL_PERIOD = "control_period_s"
DELAY = "pneumatic_delay_s"
VALVE = "valve_time_constant_s"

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
    def default(cls) -> RigParameters:
        """The rig of models/quarter_car.xml, the one source of its numbers (read once)."""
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

    def replace(self, **changes) -> RigParameters:
        """A copy with some fields changed; unknown names are a clear error."""
        known = {f.name for f in dataclasses.fields(self)}
        for name in changes:
            if name not in known:
                raise QcsimInputError("parameter", name, "one of " + ", ".join(sorted(known)))
        return dataclasses.replace(self, **changes)


@functools.cache
def default_parameters() -> RigParameters:
    """The parameters of the rig MJCF as written (RigParameters.default())."""
    return read_parameters(mujoco.MjModel.from_xml_path(str(RIG_XML)))


def read_parameters(model: mujoco.MjModel) -> RigParameters:
    """Read the rig's parameters back from a compiled model (the MJCF is the one source)."""
    _check_names(model)
    def bid(n):
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n)
    def tid(n):
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TENDON, n)
    def jid(n):
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)
    pneumatic = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, "pneumatic")
    def numeric(n):
        return model.numeric_data[model.numeric_adr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, n)]]
    bump_low, bump_high = _bump_band_m(model)
    if abs(bump_low + bump_high) > 1e-12:
        raise QcsimInputError("bump_springs.springlength", (bump_low, bump_high),
                              "a dead band [-a, a] centred on the equilibrium")
    limited = bool(model.actuator_forcelimited[pneumatic])
    return RigParameters(
        m1_kg=float(model.body_mass[bid("car_body")]),
        m2_kg=float(model.body_mass[bid("wheel")]),
        m3_kg=float(model.body_mass[bid("vibrator_table")]),
        c_Ns_per_m=float(model.tendon_damping[tid("suspension")]),
        k1_N_per_m=float(model.tendon_stiffness[tid("suspension")]),
        k1_bump_N_per_m=float(model.tendon_stiffness[tid("bump_springs")]),
        k2_tire_N_per_m=float(model.tendon_stiffness[tid("tire")]),
        K_support_N_per_m=float(model.tendon_stiffness[tid("support_spring")]),
        a_m=float(bump_high),
        c3_table_Ns_per_m=float(model.dof_damping[model.jnt_dofadr[
            mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "w_prime")]]),
        gravity_m_per_s2=float(-model.opt.gravity[2]),
        timestep_s=float(model.opt.timestep),
        control_period_s=float(numeric(CONTROL_PERIOD)),
        delay_s=float(numeric(DELAY)),
        force_limit_N=float(model.actuator_forcerange[pneumatic][1]) if limited else None,
        pole_friction_z1_N=float(model.dof_frictionloss[model.jnt_dofadr[jid("z1")]]),
        pole_friction_z2_N=float(model.dof_frictionloss[model.jnt_dofadr[jid("z2")]]),
        valve_time_constant_s=float(numeric(VALVE)),
    )


def _bump_band_m(model: mujoco.MjModel) -> tuple[float, float]:
    """The bump springs' dead band [-a, a] of eq. 1 (their tendon's two spring lengths), m."""
    low, high = model.tendon_lengthspring[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TENDON, "bump_springs")]
    return float(low), float(high)


def _check_names(model: mujoco.MjModel):
    for kind, names in ((mujoco.mjtObj.mjOBJ_BODY, BODIES), (mujoco.mjtObj.mjOBJ_JOINT, JOINTS),
                        (mujoco.mjtObj.mjOBJ_TENDON, TENDONS), (mujoco.mjtObj.mjOBJ_ACTUATOR, ACTUATORS),
                        (mujoco.mjtObj.mjOBJ_SENSOR, SENSORS),
                        (mujoco.mjtObj.mjOBJ_NUMERIC, (CONTROL_PERIOD, DELAY, VALVE))):
        for name in names:
            if mujoco.mj_name2id(model, kind, name) < 0:
                raise QcsimInputError("model", name, f"the rig MJCF must name this {kind.name[6:].lower()}")
