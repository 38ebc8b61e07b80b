"""Methods B (LQ, eq. 9), A (the paper's sliding mode, eq. 11-14, 24) and D (conventional sliding
mode, ref. [8]), each on the predicted state x̂ = [ż1, z1, ż2, z2, ŵ] (eq. 24-27).

One pipeline per tick: measure x1 → road estimate ŵ (eq. 22, or the true road) → predict x̂ d
ahead (eq. 26/27) → control law → command, remembered for the predictor; then the observer
advances with the force actually applied.

Method D, the law chosen for "the equivalent control adds to the non-linear switching control":
  u_D = u_E,lin − k_sw · s / (|s| + δ)     (δ = 0: the pure switching term −k_sw·sign(s)),
  u_E,lin = −(gᵀb)⁻¹ gᵀA x̂, the equivalent control (eq. 12) of the linear design model.
Why the linear model for D: with F(x̂) of eq. 6, u_E cancels the bump springs k1' through a state
predicted 40 ms ahead by the linear model; added to the force directly, that delayed negative
stiffness diverged on the 3-DOF rig within 1-2 s on both roads for every k_sw and δ tried.
Method A only takes the magnitude |u_E| (sign from s), and keeps eq. 12 with F as printed.
D slides on the configured design's surface. The sampled-data design's (the default) is
non-minimum-phase: u → s has a zero at +2.27 rad/s at r = 1e-8 (the continuous design's slowest
zero is −0.03 rad/s). Ideal sliding would let that slow mode grow; on the rig the delay and the
bump springs keep it bounded (60 s runs on both roads do not diverge, but the body wanders up to
18 mm on the random road), which is part of why D loses to B.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .base import Measurement
from .batch import METHOD_CODES, BatchPipeline, PipelineArrays
from .lq import LQDesign
from .observer import PAPER_T, RoadObserver
from .design_model import PlantDescription
from .predictor import Predictor


@dataclasses.dataclass(frozen=True)
class ControlSettings:
    """Paper's section 6 values as defaults. observer: "on" (eq. 21-22) or "true" (the true road)."""

    us_star: float = 1.01
    epsilon_N: float = 0.01
    T: tuple = PAPER_T
    switch_gain_N: float = 20.0
    boundary_layer: float = 0.0
    observer: str = "on"
    predictor: str = "exact"


def pipeline_arrays(plant: PlantDescription, design: LQDesign, settings: ControlSettings, method: str) -> PipelineArrays:
    """The per-rig constants of one pipeline (N = 1) for `controllers.batch`."""
    observer = RoadObserver(plant.A, plant.b, plant.dt_s, settings.T)
    predictor = Predictor(plant.A, plant.b, plant.dt_s, plant.delay_periods, settings.predictor)
    g = np.asarray(design.g, dtype=float)
    one = lambda v: np.array([v], dtype=float)
    return PipelineArrays(
        g=g[None], h=(plant.A.T @ g)[None], gb=one(g @ plant.b),
        q_bump=one(-g[0] / plant.m1_kg + g[2] / plant.m2_kg), k_bump=one(plant.k_bump_N_per_m), gap=one(plant.gap_m),
        T=observer.T[None].astype(float), decay=one(observer.decay), gain=one(observer.gain),
        beta=np.asarray(observer.beta, dtype=float)[None], gamma=one(observer.gamma),
        S=predictor.state_map[None], P=predictor.input_map[None],
        limit=one(np.inf if plant.force_limit_N is None else plant.force_limit_N),
        method=np.array([METHOD_CODES[method]]), us_star=one(settings.us_star), epsilon=one(settings.epsilon_N),
        switch_gain=one(settings.switch_gain_N), boundary=one(settings.boundary_layer),
        observer_on=np.array([settings.observer == "on"]))


class _StatePipeline:
    """One rig's pipeline: `controllers.batch.BatchPipeline` with N = 1 (the same arithmetic)."""

    signal_names = ("w_hat_m", "s", "u_E_N", "xhat_vel_z1_m_per_s", "xhat_z1_m", "xhat_vel_z2_m_per_s",
                    "xhat_z2_m", "xhat_w_m")
    method = ""

    def __init__(self, plant: PlantDescription, design: LQDesign, settings: ControlSettings = ControlSettings()):
        if settings.observer not in ("on", "true"):
            raise ValueError(f"observer={settings.observer!r} is invalid: on or true")
        self.plant, self.design, self.settings = plant, design, settings
        self.g = design.g
        self.arrays = pipeline_arrays(plant, design, settings, self.method)
        self._batch = BatchPipeline(self.arrays, plant.delay_periods)

    def reset(self) -> None:
        self._batch.reset()

    def __call__(self, m: Measurement) -> float:
        x1 = np.array([[m.vel_z1_m_per_s, m.z1_m, m.vel_z2_m_per_s, m.z2_m]])
        u = self._batch.step(x1, np.array([m.w_true_m]), np.array([m.u_applied_N]))
        return float(u[0])

    def signals(self) -> tuple:
        return tuple(float(v) for v in self._batch.signals[0])


class LQController(_StatePipeline):
    """Method B: u = −gᵀx̂ (eq. 9)."""

    method = "B"


class SlidingModeController(_StatePipeline):
    """Method A: u_s = −u_s*(|u_E| + ε)·sign(s) (eq. 14 on x̂, eq. 24), s = gᵀx̂ (eq. 11)."""

    method = "A"


class ConventionalSlidingModeController(_StatePipeline):
    """Method D: u = u_E,lin − k_sw·s/(|s| + δ) (see the module docstring)."""

    method = "D"
