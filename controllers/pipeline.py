"""The control pipeline of Methods A, B and D for N ≥ 1 rigs at once, as arrays (one row per rig),
and the single-run controllers that are this pipeline with N = 1.

One tick: x1 → ŵ (eq. 22, or the true road) → x̂ d ahead (eq. 26/27) → s = gᵀx̂ (eq. 11) →
u_E (eq. 12) → the law of each rig's method (controllers.laws) → u; then the observer advances
(eq. 21) with the force actually applied, and u enters the mirrored delay line (eq. 23).
Every reduction is an elementwise product summed along the last axis, so each rig's result is
the same floating-point computation whatever N is: a batch of N equals N single runs bit for bit.
One rig runs the same arithmetic as generated code on Python floats (controllers.unrolled), with the
same bits at a tenth of the cost of numpy calls on arrays of one row.
"""

from __future__ import annotations

import contextlib
import dataclasses

import numpy as np

from . import laws, observer
from .base import Measurement
from .delay import DelayLine
from .design_model import PlantDescription, bump_force
from .lq import LQDesign
from .predictor import Predictor
from .rowwise import SEQUENTIAL_TERMS
from .unrolled import one_rig_pipeline

# The pipeline's own signals, recorded beside the plant's (SI units in the names).
SIGNALS = ("w_hat_m", "s", "u_E_N", "xhat_vel_z1_m_per_s", "xhat_z1_m", "xhat_vel_z2_m_per_s", "xhat_z2_m",
           "xhat_w_m")


@dataclasses.dataclass
class PipelineArrays:
    """Per-rig constants (first axis N). Units as in the module docstring; limit is inf if none."""

    g: np.ndarray          # (N, 5) sliding surface / LQ gain
    h: np.ndarray          # (N, 5) Aᵀg
    gb: np.ndarray         # (N,) gᵀb
    q_bump: np.ndarray     # (N,) −g1/m1 + g3/m2
    k_bump: np.ndarray     # (N,) k1'
    gap: np.ndarray        # (N,) a
    T: np.ndarray          # (N, 4)
    decay: np.ndarray      # (N,) e^{−αΔt}
    gain: np.ndarray       # (N,) (1 − e^{−αΔt})/α
    beta: np.ndarray       # (N, 4)
    gamma: np.ndarray      # (N,)
    S: np.ndarray          # (N, 5, 5) predictor state map
    P: np.ndarray          # (N, 5, l) predictor input map
    limit: np.ndarray      # (N,)
    method: np.ndarray     # (N,) law codes (controllers.laws)
    us_star: np.ndarray
    epsilon: np.ndarray
    switch_gain: np.ndarray
    boundary: np.ndarray
    observer_on: np.ndarray  # (N,) bool

    @classmethod
    def stack(cls, rows: list[PipelineArrays]) -> PipelineArrays:
        return cls(**{f.name: np.concatenate([getattr(r, f.name) for r in rows]) for f in dataclasses.fields(cls)})


def pipeline_arrays(plant: PlantDescription, design: LQDesign, settings: laws.ControlSettings,
                    law: int) -> PipelineArrays:
    """The per-rig constants of one pipeline (N = 1); `law` its code (controllers.laws)."""
    road_observer = observer.RoadObserver(plant.A, plant.b, plant.dt_s, settings.T)
    predictor = Predictor(plant.A, plant.b, plant.dt_s, plant.delay_periods, settings.predictor)
    g = np.asarray(design.g, dtype=float)
    def one(v):
        return np.array([v], dtype=float)
    return PipelineArrays(
        g=g[None], h=(plant.A.T @ g)[None], gb=one(g @ plant.b),
        q_bump=one(-g[0] / plant.m1_kg + g[2] / plant.m2_kg), k_bump=one(plant.k_bump_N_per_m), gap=one(plant.gap_m),
        T=road_observer.T[None].astype(float), decay=one(road_observer.decay), gain=one(road_observer.gain),
        beta=np.asarray(road_observer.beta, dtype=float)[None], gamma=one(road_observer.gamma),
        S=predictor.state_map[None], P=predictor.input_map[None],
        limit=one(np.inf if plant.force_limit_N is None else plant.force_limit_N),
        method=np.array([law]), us_star=one(settings.us_star), epsilon=one(settings.epsilon_N),
        switch_gain=one(settings.switch_gain_N), boundary=one(settings.boundary_layer),
        observer_on=np.array([settings.observer == "on"]))


def _matvec(m, v):
    return (m * v[:, None, :]).sum(-1)


class Pipeline:
    """N control pipelines (see the module docstring). signals: (N, 8), named by SIGNALS."""

    def __init__(self, arrays: PipelineArrays, periods: int):
        self.c = arrays
        self.n = len(arrays.gb)
        self.delay = DelayLine(self.n, periods, arrays.limit)
        self.w_star = np.zeros(self.n)
        self.signals = np.zeros((self.n, len(SIGNALS)))
        # One rig as generated float code when its sums stay exact (controllers.unrolled, rowwise):
        # its constants must be finite numbers to be written into that code.
        self._block_one = None
        if self.n == 1 and max(5, periods) <= SEQUENTIAL_TERMS:
            with contextlib.suppress(ValueError):
                self._block_one = one_rig_pipeline(arrays, periods)

    def reset(self) -> None:
        self.delay.reset()
        self.w_star[:] = 0.0
        self.signals[:] = 0.0
        # the one rig's delay line, oldest first, its commands clipped as DelayLine.pending clips them
        self._pending = [0.0] * self.delay.periods
        self._w_star_one = 0.0

    def step(self, x1, w_true, u_applied):
        """x1 (N, 4) = [ż1, z1, ż2, z2]; w_true, u_applied (N,). Returns the commands u (N,).

        A rig whose run has diverged may feed non-finite values: its rows compute on them without
        warnings (the caller never uses them), and every other row is unaffected."""
        if self._block_one is not None:
            u, signals = self._run_one([x1[0].tolist()], [float(w_true[0])], [float(u_applied[0])])
            self.signals[0] = signals[0]
            return np.array(u)
        with np.errstate(all="ignore"):
            return self._step(x1, w_true, u_applied)

    def step_block(self, x1, w_true, u_applied):
        """`step` for m ticks in turn: x1 (N, m, 4), w_true and u_applied (N, m). Returns the
        commands (N, m) and the signals (N, m, 8) of each tick; `signals` is the last tick's."""
        n, m = w_true.shape
        if self._block_one is not None:
            u, signals = self._run_one(x1[0].tolist(), w_true[0].tolist(), u_applied[0].tolist())
            u, signals = np.array([u]), np.array([signals])
        else:
            u, signals = np.empty((n, m)), np.empty((n, m, len(SIGNALS)))
            with np.errstate(all="ignore"):
                for j in range(m):
                    u[:, j] = self._step(x1[:, j], w_true[:, j], u_applied[:, j])
                    signals[:, j] = self.signals
        self.signals = signals[:, -1].copy()
        return u, signals

    def _run_one(self, x1_rows, roads, applied):
        """Ticks in turn for the one rig (controllers.unrolled: `_step`'s arithmetic on Python floats,
        the same bits). Returns the commands and the signals' tuples, lists of one per tick."""
        u, signals, self._pending, self._w_star_one = self._block_one(x1_rows, roads, applied, self._pending,
                                                                      self._w_star_one)
        return u, signals

    def _step(self, x1, w_true, u_applied):
        c = self.c
        w_hat = np.where(c.observer_on, observer.estimate(self.w_star, x1, c.T), w_true)
        x = np.concatenate([x1, w_hat[:, None]], axis=1)
        x_hat = _matvec(c.S, x) + _matvec(c.P, self.delay.pending())
        s = laws.sliding_variable(c.g, x_hat)
        linear = (c.h * x_hat).sum(-1)
        u_E = laws.equivalent_control(linear, c.q_bump, bump_force(x_hat[:, 1] - x_hat[:, 3], c.k_bump, c.gap), c.gb)
        u = laws.command(c.method, laws.sliding_mode(u_E, s, c.us_star, c.epsilon), s,
                         laws.conventional_sliding_mode(linear, c.gb, s, c.switch_gain, c.boundary))
        self.delay.push(u)
        self.w_star = observer.advance(self.w_star, x1, u_applied, c.decay, c.gain, c.beta, c.gamma)
        self.signals = np.concatenate([np.stack([w_hat, s, u_E], axis=1), x_hat], axis=1)
        return u


class _StatePipeline:
    """One rig's controller (the `controllers.base` interface): `Pipeline` with N = 1."""

    signal_names = SIGNALS
    law = laws.PASSIVE

    def __init__(self, plant: PlantDescription, design: LQDesign,
                 settings: laws.ControlSettings = laws.ControlSettings()):
        if settings.observer not in ("on", "true"):
            raise ValueError(f"observer={settings.observer!r} is invalid: on or true")
        self.plant, self.design, self.settings = plant, design, settings
        self.g = design.g
        self.arrays = pipeline_arrays(plant, design, settings, self.law)
        self._pipeline = Pipeline(self.arrays, plant.delay_periods)

    def reset(self) -> None:
        self._pipeline.reset()

    def __call__(self, m: Measurement) -> float:
        x1 = np.array([[m.vel_z1_m_per_s, m.z1_m, m.vel_z2_m_per_s, m.z2_m]])
        u = self._pipeline.step(x1, np.array([m.w_true_m]), np.array([m.u_applied_N]))
        return float(u[0])

    def signals(self) -> tuple:
        return tuple(float(v) for v in self._pipeline.signals[0])


class LQController(_StatePipeline):
    """Method B: u = −gᵀx̂ (eq. 9)."""

    law = laws.LQ


class SlidingModeController(_StatePipeline):
    """Method A: u_s = −u_s*(|u_E| + ε)·sign(s) (eq. 14 on x̂, eq. 24), s = gᵀx̂ (eq. 11)."""

    law = laws.SLIDING_MODE


class ConventionalSlidingModeController(_StatePipeline):
    """Method D: u = u_E,lin − k_sw·s/(|s| + δ) (controllers.laws)."""

    law = laws.CONVENTIONAL_SLIDING_MODE
