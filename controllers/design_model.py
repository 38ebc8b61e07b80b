"""The plant description the controllers are designed on: what `qcsim` hands over, nothing more.

All SI: A (1/s, 1/s²), b (1/kg), state x = [ż1, z1, ż2, z2, w] (eq. 6).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np


@dataclasses.dataclass(frozen=True)
class PlantDescription:
    """Linear model (eq. 7), the nonlinear drift F (eq. 6), weights (eq. 8) and timing (section 5).

    Attributes:
      A: (5, 5) state matrix of eq. 7.   b: (5,) input vector.   d: (5,) road-rate vector.
      F: x (5,) -> F(x) (5,), the drift of eq. 6 including the bump springs ΔF.
      Q: (5, 5) state weight of eq. 8.   r: input weight of eq. 8, 1/N².
      dt_s: control period Δt.   delay_periods: l = d/Δt.
      force_limit_N: bound on the applied |u|, or None.
      m1_kg, m2_kg, k_bump_N_per_m, gap_m: the masses and the bump springs of eq. 1, for ΔF of eq. 6
        in closed form (the batch pipeline computes gᵀF(x) = (Aᵀg)ᵀx + gᵀΔF(x) from them).
    """

    A: np.ndarray
    b: np.ndarray
    d: np.ndarray
    F: Callable[[np.ndarray], np.ndarray]
    Q: np.ndarray
    r: float
    dt_s: float
    delay_periods: int
    force_limit_N: float | None = None
    m1_kg: float = 1.0
    m2_kg: float = 1.0
    k_bump_N_per_m: float = 0.0
    gap_m: float = 0.0


# x_r = M x: the relative coordinates [ż1, z1 − z2, ż2, z2 − w] (design fact 1).
RELATIVE = np.array([
    [1.0, 0, 0, 0, 0],
    [0, 1.0, 0, -1.0, 0],
    [0, 0, 1.0, 0, 0],
    [0, 0, 0, 1.0, -1.0],
])


def relative_model(plant: PlantDescription):
    """(A_r, b_r, Q_r) with A M = M-consistent A_r: ẋ_r = A_r x_r + b_r u, xᵀQx = x_rᵀQ_r x_r.

    Forces and the cost depend only on relative displacements, so A = A_r M and Q = Mᵀ Q_r M hold
    exactly; the road w, an uncontrollable integrator in x, drops out.
    """
    M = RELATIVE
    pinv = np.linalg.pinv(M)
    A_r = M @ plant.A @ pinv
    Q_r = pinv.T @ plant.Q @ pinv
    if not (np.allclose(A_r @ M, M @ plant.A, atol=1e-9 * np.abs(plant.A).max())
            and np.allclose(M.T @ Q_r @ M, plant.Q, atol=1e-12 * np.abs(plant.Q).max())):
        raise ValueError("A or Q depends on absolute displacement: no relative-coordinate design")
    return A_r, M @ plant.b, Q_r


def bump_force(deflection_m, k_bump_N_per_m, gap_m):
    """The bump springs' part of eq. 1, in newtons: k1'(δ − a) beyond +a, k1'(δ + a) beyond −a, zero
    inside the gap. Elementwise on arrays (one row per rig); a Python float takes a scalar path with
    the same arithmetic. The whole of eq. 1 is k1·δ plus this (qcsim.rig.equations.suspension_force)."""
    if type(deflection_m) is float:
        d, kb, a = deflection_m, k_bump_N_per_m, gap_m
        return kb * (d - a) if d > a else kb * (d + a) if d < -a else 0.0
    d = deflection_m
    return np.where(d > gap_m, k_bump_N_per_m * (d - gap_m), np.where(d < -gap_m, k_bump_N_per_m * (d + gap_m), 0.0))
