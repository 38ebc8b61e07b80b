"""The LQ design and its stability: the plant description the controllers are designed on (eq. 6-8),
the LQ gain (eq. 10, or its sampled-data form), the closed-loop spectral radius of the sampled,
delayed loop, and a paper method's or a user's controller built on them.

The equations' side of a run: parameters and settings in, designs and controllers out (no engine,
no files).

Setup once per design: a reproduction runs eight methods on one rig, a benchmark many controllers,
a batch hundreds of identical rigs, and each would solve the same Riccati equation, matrix
exponentials and stability loops again. `cached_design`, `cached_pipeline_arrays` and
`stability_report` keep their results for each distinct value of the settings they are computed
from (the key is the settings' exact repr: every field, floats to their last bit; never an
object's identity), a bounded number of them (least recently used dropped first). What they hand
out cannot carry one run's changes to another: the designs' and pipeline constants' arrays are
read-only, and each caller gets its own copy of a stability report.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
from typing import TYPE_CHECKING

from qcsim.controllers.methods import METHODS
from qcsim.controllers.lq import DESIGNS, design_lq
from qcsim.controllers.pipeline import pipeline_arrays
from qcsim.controllers.stability import loop_stability, reduced_plant
from qcsim.controllers.design_model import PlantDescription
from qcsim.rig.equations import CostWeights, linear_3dof_matrices, nonlinear_drift, state_matrices
from qcsim.errors import QcsimInputError

if TYPE_CHECKING:
    from qcsim.sim.config import ControlConfig


def plant_description(params, weights: CostWeights) -> PlantDescription:
    """What the controllers are designed on: eq. 6-8 from the rig's parameters."""
    A, b, d = state_matrices(params)
    return PlantDescription(A=A, b=b, d=d, F=lambda x: nonlinear_drift(x, params), Q=weights.Q(), r=weights.r,
                            dt_s=params.control_period_s, delay_periods=params.delay_periods,
                            force_limit_N=params.force_limit_N, m1_kg=params.m1_kg, m2_kg=params.m2_kg,
                            k_bump_N_per_m=params.k1_bump_N_per_m, gap_m=params.a_m)


def make_controller(method: str, params, control: ControlConfig, design=None):
    """The controller of a paper method (A, B, C, D) with its LQ design (solved here unless given),
    or of a user's factory SPEC (qcsim.sim.plugins, called with the plant description)."""
    builtin = METHODS.get(method)
    if builtin is not None and builtin.passive:
        return builtin.controller()
    description = plant_description(params, control.design_weights)
    if builtin is None:
        from qcsim.sim import plugins

        return plugins.make_controller(method, description, control.options)
    design = design or cached_design(params, control.design_weights, control.design)
    return builtin.controller(description, design, control.settings)


def solve_design(description: PlantDescription, variant: str):
    """The LQ design (eq. 10, or its sampled-data form); a rig or weights without one is bad input."""
    import numpy as np

    try:
        design = design_lq(description, variant)
    except (np.linalg.LinAlgError, ValueError) as e:
        raise QcsimInputError("rig", "these parameters and weights", f"a rig with an LQ design (eq. 10): {e}") from None
    if not np.all(np.isfinite(design.g)):
        raise QcsimInputError("rig", "these parameters and weights", "a rig with a finite LQ gain (eq. 10)")
    return design


CACHE_SIZE = 1024  # distinct designs kept (a 1000-rig batch of different masses); each is a few kB


def _read_only(value):
    """`value` with its arrays (and a dataclass's array fields) set read-only."""
    import numpy as np

    if isinstance(value, np.ndarray):
        value.setflags(write=False)
    elif dataclasses.is_dataclass(value):
        for f in dataclasses.fields(value):
            _read_only(getattr(value, f.name))
    return value


def cached_design(params, weights: CostWeights, variant: str):
    """solve_design for the rig `params` and the weights (frozen dataclasses), solved once per
    distinct value of them (module docstring); its arrays are read-only."""
    return _design_by_key(_Key((repr(params), repr(weights), variant), (params, weights, variant)))


@functools.lru_cache(maxsize=CACHE_SIZE)
def _design_by_key(key):
    params, weights, variant = key[3:]
    return _read_only(solve_design(plant_description(params, weights), variant))


class _Key(tuple):
    """A cache key: equal and hashed by its first part (the settings' reprs); the values to compute
    with follow, unseen by the comparison."""

    def __new__(cls, key, values):
        self = super().__new__(cls, key + values)
        self.n = len(key)
        return self

    def __hash__(self):
        return hash(tuple(self[:self.n]))

    def __eq__(self, other):
        return isinstance(other, _Key) and tuple(self[:self.n]) == tuple(other[:other.n])


@functools.lru_cache(maxsize=CACHE_SIZE)
def _pipeline_by_key(key):
    params, weights, variant, settings, law = key[5:]
    design = cached_design(params, weights, variant)
    return _read_only(pipeline_arrays(plant_description(params, weights), design, settings, law)), design


def cached_pipeline_arrays(params, weights: CostWeights, variant: str, settings, law: int):
    """The batch engine's per-rig constants (controllers.pipeline.pipeline_arrays, N = 1) and the
    LQ design they are built on, once per distinct rig, weights, design variant, controller
    settings and law (module docstring); every array read-only."""
    return _pipeline_by_key(_Key((repr(params), repr(weights), variant, repr(settings), law),
                                 (params, weights, variant, settings, law)))


def stability_report(params, control: ControlConfig, *, variants=DESIGNS, loops=("reduced", "3dof")) -> dict:
    """`_stability_report` (below), computed once per distinct rig and control settings: each call
    gets its own copy. Its designs are cached_design's, the ones the runs use."""
    key = (repr(params), repr(control.design_weights), repr(control.design_r), repr(control.settings),
           tuple(variants), tuple(loops))
    return copy.deepcopy(_report_by_key(_Key(key, (params, control))))


@functools.lru_cache(maxsize=CACHE_SIZE)
def _report_by_key(key):
    params, control = key[6:]
    return _stability_report(params, control, variants=key[4], loops=key[5])


def _stability_report(params, control: ControlConfig, *, variants=DESIGNS, loops=("reduced", "3dof")) -> dict:
    """Closed-loop spectral radius of the sampled, delayed LQ loop (with the configured observer
    and predictor) on the reduced model and on the 3-DOF linearisation (`loops`), for both designs
    (`variants`; a study that needs one asks for that one only), each design solved once
    (cached_design). The 3-DOF loop is the one of
    qcsim.closed_loop_model (both built by qcsim.controllers.stability.closed_loop)."""
    description = plant_description(params, control.design_weights)
    st = control.settings
    report = {"design_r": control.design_r, "observer": st.observer, "predictor": st.predictor}
    omitted = []
    if params.has_pole_friction:
        omitted.append("pole friction: Coulomb friction has no linearisation at zero velocity (it is a dead zone "
                       "of the force, not a stiffness or a damping); the radii are those of the frictionless loop")
    if params.valve_time_constant_s > 0:
        omitted.append(f"valve lag τ = {params.valve_time_constant_s:g} s: the design model and this loop apply "
                       "the delayed command at once; the radii are those without the lag")
    if omitted:
        report["not_in_the_linear_loop"] = omitted
    for variant in variants:
        design = cached_design(params, control.design_weights, variant)
        entry = {"g": design.g.tolist(), "gTb": float(design.g @ description.b),
                 "riccati_residual": design.residual}
        plants = {"reduced": lambda: reduced_plant(description), "3dof": lambda: linear_3dof_matrices(params)}
        for name in loops:
            A_p, b_p, C = plants[name]()
            loop = loop_stability(name, A_p, b_p, C, description, design.g, T=st.T, predictor=st.predictor,
                                  observer=st.observer)
            entry[name] = {"spectral_radius": loop.spectral_radius, "stable": loop.stable}
        report[variant] = entry
    return report
