"""LQ designs (eq. 8-10) in relative coordinates, continuous as printed and sampled-data.

Both return an `LQDesign`: the 5-state gain g (u = −gᵀx, eq. 9) and P (eq. 10, 5×5), built from
the 4-state relative design by g = g_r M and P = Mᵀ P_r M (design fact 1).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.linalg import expm, solve_continuous_are, solve_discrete_are

from .design_model import RELATIVE, PlantDescription, relative_model

DESIGNS = ("continuous", "discrete")


@dataclasses.dataclass(frozen=True)
class LQDesign:
    """variant: "continuous" or "discrete"; g (5,), P (5, 5); g_r (4,), P_r (4, 4) relative;
    residual: the relative Riccati residual norm over the norm of its largest term."""

    variant: str
    g: np.ndarray
    P: np.ndarray
    g_r: np.ndarray
    P_r: np.ndarray
    residual: float


def zoh(A, B, dt):
    """Exact zero-order-hold discretisation: Φ = e^{AΔt}, Γ = ∫₀^Δt e^{As} ds B."""
    n, m = A.shape[0], B.shape[1]
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = A, B
    e = expm(block * dt)
    return e[:n, :n], e[:n, n:]


def sampled_cost(A, B, Q, r, dt):
    """The continuous cost ∫(xᵀQx + r u²) over one period with u held, as discrete weights
    (Q_d, R_d, N_d) by Van Loan's method: Σ x_kᵀQ_d x_k + 2x_kᵀN_d u_k + u_kᵀR_d u_k."""
    n, m = A.shape[0], B.shape[1]
    Ab = np.zeros((n + m, n + m))
    Ab[:n, :n], Ab[:n, n:] = A, B
    Qb = np.zeros((n + m, n + m))
    Qb[:n, :n], Qb[n:, n:] = Q, r * np.eye(m)
    big = np.zeros((2 * (n + m), 2 * (n + m)))
    k = n + m
    big[:k, :k], big[:k, k:], big[k:, k:] = -Ab.T, Qb, Ab
    e = expm(big * dt)
    phi = e[k:, k:]
    W = phi.T @ e[:k, k:]
    W = 0.5 * (W + W.T)
    return W[:n, :n], W[n:, n:], W[:n, n:]


def design_lq(plant: PlantDescription, variant: str) -> LQDesign:
    """Solve eq. 10 (continuous) or its sampled-data counterpart at Δt (discrete) with eq. 8's weights."""
    A_r, b_r, Q_r = relative_model(plant)
    B = b_r[:, None]
    r = plant.r
    if variant == "continuous":
        P_r = solve_continuous_are(A_r, B, Q_r, np.array([[r]]))
        g_r = (B.T @ P_r / r).ravel()
        terms = [P_r @ A_r, A_r.T @ P_r, P_r @ B @ B.T @ P_r / r, Q_r]
        res = P_r @ A_r + A_r.T @ P_r - P_r @ B @ B.T @ P_r / r + Q_r
    elif variant == "discrete":
        Phi, Gam = zoh(A_r, B, plant.dt_s)
        Qd, Rd, Nd = sampled_cost(A_r, B, Q_r, r, plant.dt_s)
        P_r = solve_discrete_are(Phi, Gam, Qd, Rd, s=Nd)
        S = Rd + Gam.T @ P_r @ Gam
        g_r = np.linalg.solve(S, Gam.T @ P_r @ Phi + Nd.T).ravel()
        cross = Phi.T @ P_r @ Gam + Nd
        terms = [Phi.T @ P_r @ Phi, P_r, cross @ np.linalg.solve(S, cross.T), Qd]
        res = Phi.T @ P_r @ Phi - P_r - cross @ np.linalg.solve(S, cross.T) + Qd
    else:
        raise ValueError(f"design={variant!r} is invalid: one of {', '.join(DESIGNS)}")
    residual = float(np.linalg.norm(res) / max(np.linalg.norm(t) for t in terms))
    M = RELATIVE
    return LQDesign(variant, g_r @ M, M.T @ P_r @ M, g_r, P_r, residual)
