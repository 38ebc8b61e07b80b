"""The minimum-order road observer, eq. 19-22, discretised exactly at Δt for its scalar state.

With x1 = [ż1, z1, ż2, z2] measured and w unknown (eq. 19), w* = w − T x1 (eq. 20) obeys
  dŵ*/dt = −α ŵ* − β x1 − γ u,  α = T A12 = T3 A35,  β = T A11 + T A12 T,  γ = T b1   (eq. 21)
and ŵ = ŵ* + T x1 (eq. 22). Holding x1 and u over a period (zero-order hold) the update is exact:
  ŵ*_{k+1} = e^{−αΔt} ŵ*_k − (1 − e^{−αΔt})/α · (β x1_k + γ u_k).
The estimation error e = w − ŵ obeys ė = −α e + ζ: it decays as exp(−T3 A35 t).
"""

from __future__ import annotations

import numpy as np

from .rowwise import dot

PAPER_T = (0.0, 0.0, 0.007, 0.012)


def estimate(w_star, x1, T):
    """ŵ = ŵ* + T x1 (eq. 22), metres; x1 (..., 4), T (..., 4), w_star (...), or one rig's floats."""
    return w_star + dot(T, x1)


def advance(w_star, x1, u_applied_N, decay, gain, beta, gamma):
    """ŵ* one period on (eq. 21, exact for x1 and u held): decay·ŵ* − gain·(β x1 + γ u)."""
    return decay * w_star - gain * (dot(beta, x1) + gamma * u_applied_N)


class RoadObserver:
    """Eq. 21-22 on the linear model (A, b) at period dt_s; u is the force actually applied."""

    def __init__(self, A, b, dt_s: float, T=PAPER_T):
        T = np.asarray(T, dtype=float)
        if T.shape != (4,) or not np.all(np.isfinite(T)):
            raise ValueError(f"T={T.tolist()!r} is invalid: four finite numbers (T1, T2, T3, T4)")
        A11, A12, b1 = A[:4, :4], A[:4, 4], b[:4]
        self.T = T
        self.alpha = float(T @ A12)  # = T3·A35
        if not self.alpha > 0:
            raise ValueError(f"T3={T[2]!r} is invalid: T3·A35 must be > 0 for a stable observer (T3 > 0)")
        self.beta = T @ A11 + (T @ A12) * T
        self.gamma = float(T @ b1)
        self.decay = float(np.exp(-self.alpha * dt_s))
        self.gain = (1.0 - self.decay) / self.alpha
        self.w_star = 0.0

    def reset(self, w_initial_m: float = 0.0, x1=(0.0, 0.0, 0.0, 0.0)) -> None:
        self.w_star = w_initial_m - float(self.T @ x1)

    def estimate(self, x1) -> float:
        """ŵ = ŵ* + T x1 (eq. 22), metres."""
        return float(estimate(self.w_star, np.asarray(x1, dtype=float), self.T))

    def update(self, x1, u_applied_N: float) -> None:
        """Advance ŵ* over one period with x1 and u held (eq. 21, exact for held inputs)."""
        self.w_star = float(advance(self.w_star, np.asarray(x1, dtype=float), u_applied_N, self.decay, self.gain,
                                    self.beta, self.gamma))
