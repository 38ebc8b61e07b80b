"""Plants the control loop can drive: the 3-DOF rig in MuJoCo, and the analytic models in scipy.

A plant advances one control period Δt at a time with a commanded force u, applies it after the
pneumatic delay d = l·Δt through a `DelayLine` (zero-order hold), and reports its signals at the
sampling instants. Signals (`PLANT_COLUMNS`, SI units in the names):
  acc_z1 (S1, gravity removed), vel_z1, z1, vel_z2, z2, road w, suspension displacement z1 − z2,
  tire deflection z2 − w of eq. 5 (on the 3-DOF rig (k2'/k2)(z2 − w'), section 2),
  u applied (after the delay, from t_i on), and w' (the vibrator table; on 2-DOF it equals w).
"""

from __future__ import annotations

import mujoco
import numpy as np

from qcsim.controllers.delay import DelayLine
from qcsim.rig import analytic
from qcsim.errors import QcsimInputError
from qcsim.rig.model import RIG_XML, build_model, read_parameters
from qcsim.rig.params import RigParameters

# MuJoCo's default warning handler prints and appends to MUJOCO_LOG.TXT in the working folder: a
# file qcsim did not ask for, in the user's folder. qcsim keeps the text instead; every warning
# still fails its run (MujocoPlant.engine_warning reads the model data's warning counters).
ENGINE_MESSAGES: list[str] = []
_WARNINGS = [0]  # warnings MuJoCo has raised in this process (it calls the handler on a type's first)


def _keep_warning(text: str) -> None:
    ENGINE_MESSAGES[:] = [*ENGINE_MESSAGES[-9:], text]
    _WARNINGS[0] += 1


mujoco.set_mju_user_warning(_keep_warning)

# The vibrator force is generated this many control periods at a time (10 s at Δt = 0.01 s), by
# single runs and batches alike (so both compute the same bits), which bounds its memory.
ROAD_BLOCK_PERIODS = 1000


def vibrator_forces(road, params: RigParameters, first_period: int, n_periods: int) -> np.ndarray:
    """f_e = K·w at the midpoints of the physics steps of control periods [first, first + n), N."""
    steps = params.steps_per_control
    start = first_period * steps
    index = np.arange(start, start + n_periods * steps)
    return params.K_support_N_per_m * road((index + 0.5) * params.timestep_s)


PLANT_COLUMNS = ("acc_z1_m_per_s2", "vel_z1_m_per_s", "z1_m", "vel_z2_m_per_s", "z2_m", "road_w_m",
                 "susp_m", "tire_m", "u_applied_N", "w_prime_m")
COL = {name: i for i, name in enumerate(PLANT_COLUMNS)}


class MujocoPlant:
    """The 3-DOF rig of `models/quarter_car.xml`, stepped by MuJoCo.

    The vibrator force f_e = K·w is set every physics step from the road at the step's midpoint
    (second-order accurate for a force held over the step). The pneumatic actuator's ctrl holds
    the delayed force over each control period.
    """

    dof = 3
    name = "3dof"

    def __init__(self, params: RigParameters, road, *, xml_path=RIG_XML):
        self.model = build_model(params, xml_path=xml_path)
        self.params = read_parameters(self.model)
        self.road = road
        self.data = mujoco.MjData(self.model)
        self.delay = DelayLine(1, self.params.delay_periods, self.params.force_limit_N)
        self._warnings_at_reset = -1  # until reset(): engine_warning() reads the data's counters
        obj = mujoco.mjtObj
        self._vib = mujoco.mj_name2id(self.model, obj.mjOBJ_ACTUATOR, "vibrator")
        self._pneu = mujoco.mj_name2id(self.model, obj.mjOBJ_ACTUATOR, "pneumatic")
        adr = lambda s: int(self.model.sensor_adr[mujoco.mj_name2id(self.model, obj.mjOBJ_SENSOR, s)])
        self._acc = adr("S1_body_accelerometer") + 2  # z component
        self._sensor = [adr(s) for s in ("S2_body_velocity", "S4_body_position", "S3_wheel_velocity",
                                         "S5_wheel_position", "S6_table_position", "pneumatic_force")]
        self._forces = np.zeros(0)
        self._road_at_ticks = np.zeros(1)
        self._n_periods = 0
        self._tick = 0

    def reset(self, n_periods: int) -> None:
        """Back to rest at t = 0, for a run of `n_periods` control periods (forces come per block)."""
        p = self.params
        mujoco.mj_resetData(self.model, self.data)
        self._warnings_at_reset = _WARNINGS[0]
        self.delay.reset()
        self._n_periods = n_periods
        self._forces = np.zeros(0)
        self._road_at_ticks = self.road(np.arange(n_periods + 1) * p.control_period_s)
        self._tick = 0

    def advance(self, u_command_N: float) -> None:
        m, d = self.model, self.data
        d.ctrl[self._pneu] = self.delay.push(np.array([u_command_N]))[0]
        steps = self.params.steps_per_control
        offset = self._tick % ROAD_BLOCK_PERIODS
        if offset == 0:
            n = min(ROAD_BLOCK_PERIODS, self._n_periods - self._tick)
            self._forces = vibrator_forces(self.road, self.params, self._tick, n)
        ctrl, vib, step = d.ctrl, self._vib, mujoco.mj_step
        for f in self._forces[offset * steps:(offset + 1) * steps]:
            ctrl[vib] = f
            step(m, d)
        self._tick += 1

    def engine_warning(self) -> str | None:
        """The first MuJoCo warning raised so far in this run, or None. Any warning fails the run:
        MuJoCo answers a bad state by resetting it and a bad control by discarding it, silently."""
        if _WARNINGS[0] == self._warnings_at_reset:
            return None  # the common case, checked every tick: no warning anywhere since the reset
        w = self.data.warning
        for k in range(int(mujoco.mjtWarning.mjNWARNING)):
            if w[k].number > 0:
                text = f": {ENGINE_MESSAGES[-1]}" if ENGINE_MESSAGES else ""
                return f"MuJoCo warning {mujoco.mjtWarning(k).name} (info {w[k].lastinfo}){text}"
        return None

    def sample(self) -> np.ndarray:
        m, d, p = self.model, self.data, self.params
        d.ctrl[self._pneu] = self.delay.upcoming()[0]
        mujoco.mj_forward(m, d)  # the sensors of this state (mj_step leaves pre-step values)
        s = d.sensordata
        v1, z1, v2, z2, wp, u = (s[i] for i in self._sensor)
        w = float(self._road_at_ticks[self._tick])
        return np.array([s[self._acc] - p.gravity_m_per_s2, v1, z1, v2, z2, w, z1 - z2,
                         p.tire_deflection_ratio * (z2 - wp), u, wp])


class ScipyPlant:
    """The analytic rig (scipy, `qcsim.rig.analytic`): 2-DOF reduced (eq. 2, 5) or 3-DOF (eq. 2-4)."""

    def __init__(self, params: RigParameters, road, *, dof: int = 2):
        if dof not in (2, 3):
            raise QcsimInputError("dof", dof, "2 or 3")
        self.params, self.road, self.dof = params, road, dof
        self.name = f"{dof}dof" if dof == 2 else "3dof-scipy"
        self.delay = DelayLine(1, params.delay_periods, params.force_limit_N)
        self._y = np.zeros(2 * dof)
        self._tick = 0

    def engine_warning(self) -> str | None:
        return None  # scipy raises instead (qcsim.rig.analytic.integrate_interval)

    def reset(self, n_periods: int) -> None:
        self._y = np.zeros(2 * self.dof)
        self._tick = 0
        self.delay.reset()

    def advance(self, u_command_N: float) -> None:
        applied = float(self.delay.push(np.array([u_command_N]))[0])
        dt = self.params.control_period_s
        t0 = self._tick * dt
        self._y = analytic.integrate_interval(self.dof, self._y, t0, t0 + dt, self.params, self.road, applied)
        self._tick += 1

    def sample(self) -> np.ndarray:
        p, y = self.params, self._y
        t = self._tick * p.control_period_s
        u = float(self.delay.upcoming()[0])
        w = float(self.road(t))
        acc = analytic.RHS[self.dof](t, y, p, lambda _t: w, u)[1]
        z1, v1, z2, v2 = y[:4]
        if self.dof == 3:
            wp = y[4]
            tire = p.tire_deflection_ratio * (z2 - wp)
        else:
            wp, tire = w, z2 - w
        return np.array([acc, v1, z1, v2, z2, w, z1 - z2, tire, u, wp])


def make_plant(kind: str, params: RigParameters, road):
    """The plant a run names (`run.plant`): `3dof`, the MuJoCo rig; `2dof`, the reduced analytic
    model of eq. 2 and 5. (The analytic 3-DOF model, ScipyPlant(dof=3), is the tests' and the
    benchmark's independent answer, not a plant to run on.)"""
    if kind == "3dof":
        return MujocoPlant(params, road)
    if kind == "2dof":
        return ScipyPlant(params, road, dof=2)
    raise QcsimInputError("run.plant", kind, "one of 3dof, 2dof")
