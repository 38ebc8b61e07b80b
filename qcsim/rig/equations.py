"""The paper's equations of the rig, in numpy: eq. 1 (bump springs), 6-7 (A, b, d, F, ΔF), 8 (Q, r).

State vector (eq. 6): x = [ż1, z1, ż2, z2, w], metres and metres per second, displacements
measured from the static equilibrium. These are the plant description the controllers use.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from qcsim.controllers.design_model import bump_force
from qcsim.rig.params import RigParameters


def suspension_force(deflection_m, params: RigParameters):
    """Restoring force f(z1 − z2) of the suspension, eq. 1, in newtons.

    k1·δ inside the gap |δ| ≤ a; beyond it the bump springs k1' add k1'(δ ∓ a).
    Works elementwise on arrays; a Python float takes a scalar path with the same arithmetic
    (the analytic model calls it about a hundred times a control period).
    """
    delta = deflection_m if type(deflection_m) is float else np.asarray(deflection_m, dtype=float)
    return params.k1_N_per_m * delta + bump_force(delta, params.k1_bump_N_per_m, params.a_m)


def state_matrices(params: RigParameters):
    """A (5×5), b (5,) and d (5,) of the linear state equation, eq. 6-7.

    A omits the bump springs (ΔF of eq. 6); b carries +u on m1 and −u on m2; d feeds ẇ = ζ.
    """
    m1, m2, c, k1, k2 = params.m1_kg, params.m2_kg, params.c_Ns_per_m, params.k1_N_per_m, params.k2_N_per_m
    A = np.array([
        [-c / m1, -k1 / m1, c / m1, k1 / m1, 0.0],
        [1.0, 0.0, 0.0, 0.0, 0.0],
        [c / m2, k1 / m2, -c / m2, -(k1 + k2) / m2, k2 / m2],
        [0.0, 0.0, 1.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, 0.0, 0.0],
    ])
    b = np.array([1.0 / m1, 0.0, -1.0 / m2, 0.0, 0.0])
    d = np.array([0.0, 0.0, 0.0, 0.0, 1.0])
    return A, b, d


def linear_3dof_matrices(params: RigParameters):
    """The 3-DOF rig (eq. 2-4, with the table damping c3) without the bump springs, road at zero: ẋ = A x + b u with
    x = [ż1, z1, ż2, z2, ẇ', w']; also C with x1 = [ż1, z1, ż2, z2] = C x."""
    p = params
    m1, m2, m3, c, k1 = p.m1_kg, p.m2_kg, p.m3_kg, p.c_Ns_per_m, p.k1_N_per_m
    kt, K = p.k2_tire_N_per_m, p.K_support_N_per_m
    A = np.array([
        [-c / m1, -k1 / m1, c / m1, k1 / m1, 0, 0],
        [1, 0, 0, 0, 0, 0],
        [c / m2, k1 / m2, -c / m2, -(k1 + kt) / m2, 0, kt / m2],
        [0, 0, 1, 0, 0, 0],
        [0, 0, 0, kt / m3, -p.c3_table_Ns_per_m / m3, -(kt + K) / m3],
        [0, 0, 0, 0, 1, 0],
    ], dtype=float)
    b = np.array([1 / m1, 0, -1 / m2, 0, 0, 0])
    C = np.eye(4, 6)
    return A, b, C


def nonlinear_drift(x, params: RigParameters):
    """F(x) of eq. 6, the drift of the exact nonlinear reduced model (bump springs included).

    x has shape (5,) or (..., 5); the result has the same shape.
    """
    x = np.asarray(x, dtype=float)
    dz1, z1, dz2, z2, w = np.moveaxis(x, -1, 0)
    m1, m2, c, k2 = params.m1_kg, params.m2_kg, params.c_Ns_per_m, params.k2_N_per_m
    f = suspension_force(z1 - z2, params)
    damping = c * (dz1 - dz2)
    return np.stack([
        (-damping - f) / m1,
        dz1,
        (damping + f - k2 * (z2 - w)) / m2,
        dz2,
        np.zeros_like(w),
    ], axis=-1)


def linearisation_error(x, params: RigParameters):
    """ΔF(x) = F(x) − A x of eq. 6: the bump-spring force, zero while |z1 − z2| ≤ a."""
    A, _, _ = state_matrices(params)
    return nonlinear_drift(x, params) - np.asarray(x, dtype=float) @ A.T


@dataclasses.dataclass(frozen=True)
class CostWeights:
    """Weights of the performance index J, eq. 8 (paper, section 6 values as defaults).

    q1 on ż1² (s²/m²), q2 on (z1 − z2)² (1/m²), q3 on ż2² (s²/m²), q4 on (z2 − w)² (1/m²),
    r on u² (1/N²); J itself is dimensionless.
    """

    q1: float = 1.0
    q2: float = 0.1
    q3: float = 0.01
    q4: float = 0.1
    r: float = 1e-8

    def Q(self) -> np.ndarray:
        """Q of eq. 8, such that xᵀQx = q1ż1² + q2(z1 − z2)² + q3ż2² + q4(z2 − w)²."""
        q1, q2, q3, q4 = self.q1, self.q2, self.q3, self.q4
        return np.array([
            [q1, 0, 0, 0, 0],
            [0, q2, 0, -q2, 0],
            [0, 0, q3, 0, 0],
            [0, -q2, 0, q2 + q4, -q4],
            [0, 0, 0, -q4, q4],
        ], dtype=float)


def cost_integrand(vel_z1, susp, vel_z2, tire, u, weights: CostWeights):
    """The integrand of J, eq. 8: q1ż1² + q2(z1 − z2)² + q3ż2² + q4(z2 − w)² + r u² (elementwise)."""
    w = weights
    return (w.q1 * np.square(vel_z1) + w.q2 * np.square(susp) + w.q3 * np.square(vel_z2)
            + w.q4 * np.square(tire) + w.r * np.square(u))


def performance_index(vel_z1, susp, vel_z2, tire, u, weights: CostWeights):
    """J of eq. 8 as the sample mean of its integrand (cost_integrand) over the samples given."""
    return float(np.mean(cost_integrand(vel_z1, susp, vel_z2, tire, u, weights)))
