"""The MJCF rig: load it, apply parameter overrides through `mujoco.MjSpec`, compile it (reading the
parameters back is `qcsim.rig.params.read_parameters`, re-exported here).

The MJCF is the one source of the physical values (as in dm_control's `lqr_solver`): the
controllers' matrices come from `read_parameters(model)`, never from a second table in Python.
"""

from __future__ import annotations

import dataclasses
import functools
import pathlib

import mujoco

from qcsim.errors import QcsimInputError
# The MJCF's names and the reading of parameters from it live with RigParameters (qcsim.rig.params),
# which reads its defaults from the file: this module builds on them, and they stay importable here.
from qcsim.rig.params import (ACTUATORS, BODIES, CONTROL_PERIOD, DELAY, JOINTS, MODEL_DIR, RIG_XML,  # noqa: F401
                              SENSORS, TENDONS, VALVE, RigParameters, _bump_band_m, default_parameters,
                              read_parameters)


def load_spec(xml_path: str | pathlib.Path = RIG_XML) -> mujoco.MjSpec:
    """Parse the rig MJCF into an editable spec (a copy of the file's parse, which is kept while
    the file is unchanged: a batch compiles one model per rig, and parsing is a large part of a compile)."""
    path = pathlib.Path(xml_path)
    if not path.is_file():
        raise QcsimInputError("model", str(path), "an existing MJCF file")
    stat = path.stat()
    return _parsed(str(path.resolve()), stat.st_mtime_ns, stat.st_size).copy()


@functools.lru_cache(maxsize=8)
def _parsed(path: str, mtime_ns: int, size: int) -> mujoco.MjSpec:
    return mujoco.MjSpec.from_file(path)


def spring_preloads_m(params: RigParameters) -> dict[str, float]:
    """Rest lengths that make qpos = 0 the static equilibrium under gravity.

    Each spring carries the weight above it: k1 holds m1, k2' holds m1 + m2, K holds
    m1 + m2 + m3, so the springs' rest lengths are weight / stiffness (positive: compressed).
    """
    g = params.gravity_m_per_s2
    return {
        "suspension": params.m1_kg * g / params.k1_N_per_m,
        "tire": (params.m1_kg + params.m2_kg) * g / params.k2_tire_N_per_m,
        "support_spring": (params.m1_kg + params.m2_kg + params.m3_kg) * g / params.K_support_N_per_m,
    }


def apply_parameters(spec: mujoco.MjSpec, params: RigParameters) -> mujoco.MjSpec:
    """Write `params` into the spec in place (masses, springs, damping, gap, delay, timestep)."""
    for body, mass in zip(BODIES, (params.m1_kg, params.m2_kg, params.m3_kg), strict=True):
        _element(spec.body, body).mass = mass
    preload = spring_preloads_m(params)
    suspension = _element(spec.tendon, "suspension")
    suspension.stiffness = [params.k1_N_per_m, 0, 0]
    suspension.damping = [params.c_Ns_per_m, 0, 0]
    suspension.springlength = [preload["suspension"]] * 2
    bump = _element(spec.tendon, "bump_springs")
    bump.stiffness = [params.k1_bump_N_per_m, 0, 0]
    bump.springlength = [-params.a_m, params.a_m]
    tire = _element(spec.tendon, "tire")
    tire.stiffness = [params.k2_tire_N_per_m, 0, 0]
    tire.springlength = [preload["tire"]] * 2
    support = _element(spec.tendon, "support_spring")
    support.stiffness = [params.K_support_N_per_m, 0, 0]
    support.springlength = [preload["support_spring"]] * 2

    _element(spec.joint, "w_prime").damping = [params.c3_table_Ns_per_m, 0, 0]
    _element(spec.joint, "z1").frictionloss = params.pole_friction_z1_N
    _element(spec.joint, "z2").frictionloss = params.pole_friction_z2_N
    constraint = int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    if params.has_pole_friction:  # frictionloss is a constraint: that stage must run
        spec.option.disableflags &= ~constraint
    else:
        spec.option.disableflags |= constraint

    pneumatic = _element(spec.actuator, "pneumatic")
    if params.force_limit_N is None:
        pneumatic.forcelimited = mujoco.mjtLimited.mjLIMITED_FALSE
    else:
        pneumatic.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        pneumatic.forcerange = [-params.force_limit_N, params.force_limit_N]

    spec.option.timestep = params.timestep_s
    spec.option.gravity = [0.0, 0.0, -params.gravity_m_per_s2]
    _element(spec.numeric, CONTROL_PERIOD).data = [params.control_period_s]
    _element(spec.numeric, DELAY).data = [params.delay_s]
    _element(spec.numeric, VALVE).data = [params.valve_time_constant_s]
    return spec


def build_model(params: RigParameters | None = None, *,
                xml_path: str | pathlib.Path = RIG_XML) -> mujoco.MjModel:
    """Compile the rig with `params` (default: the file's own values, preloads recomputed)."""
    spec = load_spec(xml_path)
    if params is None:
        params = read_parameters(spec.compile())
    try:
        return apply_parameters(spec, params).compile()
    except ValueError as e:  # MuJoCo's compiler names what it could not build
        raise QcsimInputError("rig", "these parameters", f"a rig MuJoCo can compile ({e})") from None


def build_models(rigs, *, xml_path: str | pathlib.Path = RIG_XML) -> list[mujoco.MjModel]:
    """build_model for each of `rigs` (RigParameters), each distinct rig (its exact repr: every field
    to its last bit) compiled once: equal rigs share one MjModel. qcsim never writes to a compiled
    model, and rollout reads one model for many rigs as it reads one each; a sweep of controllers
    on one rig, or a vector environment of identical rigs, then compiles the rig once (0.6 ms a
    compile, against a few µs)."""
    compiled: dict[str, mujoco.MjModel] = {}
    models = []
    for params in rigs:
        key = repr(params)
        if key not in compiled:
            compiled[key] = build_model(params, xml_path=xml_path)
        models.append(compiled[key])
    return models


def _element(finder, name):
    element = finder(name)
    if element is None:
        raise QcsimInputError("model", name, "the rig MJCF must name this element")
    return element


@dataclasses.dataclass(frozen=True)
class RigGeometry:
    """Where the rig's parts sit at rest, metres, for drawing it.

    heights_m: rest heights of the car body, wheel and table centres; half_sizes_m: their box
    half sizes; pole_x_m: x of the two guide poles; pole_height_m; gap_m: the bump-spring gap a.
    """

    heights_m: tuple
    half_sizes_m: tuple
    pole_x_m: tuple
    pole_height_m: float
    gap_m: float


def rig_geometry(model: mujoco.MjModel) -> RigGeometry:
    """Read the drawing geometry from the compiled rig."""
    def body(n):
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n)
    def geom(n):
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n)
    poles = [geom("guide_pole_left"), geom("guide_pole_right")]
    return RigGeometry(
        heights_m=tuple(float(model.body_pos[body(b)][2]) for b in BODIES),
        half_sizes_m=tuple(tuple(float(v) for v in model.geom_size[geom(b)]) for b in BODIES),
        pole_x_m=tuple(float(model.geom_pos[g][0]) for g in poles),
        pole_height_m=float(model.geom_pos[poles[0]][2] + model.geom_size[poles[0]][1]),
        gap_m=_bump_band_m(model)[1],
    )
