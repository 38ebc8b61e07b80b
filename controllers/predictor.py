"""The delay predictor, eq. 26-27: the state d = lΔt ahead from the commands already in the pipe.

At tick k the commands u_{k−l}, ..., u_{k−1} act over the next l periods (eq. 23), so
  exact (zero-order hold, eq. 26):  x̂_{k+l} = Φ^l x_k + Σ_{m=0}^{l−1} Φ^{l−1−m} Γ u_{k−l+m},
      Φ = e^{AΔt}, Γ = ∫₀^Δt e^{As} ds b;
  rectangle (eq. 27 as printed):    x̂_{k+l} = Φ(l) x_k + Σ_{m=0}^{l−1} Φ(l − m) b Δt u_{k−l+m},
      Φ(j) = e^{A jΔt};
  off: x̂ = x_k (the delay ignored).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from .lq import zoh

PREDICTORS = ("exact", "rectangle", "off")


class Predictor:
    """x̂(t + d) from x(t) and the l pending commands (oldest first)."""

    def __init__(self, A, b, dt_s: float, periods: int, variant: str = "exact"):
        if variant not in PREDICTORS:
            raise ValueError(f"predictor={variant!r} is invalid: one of {', '.join(PREDICTORS)}")
        self.variant, self.periods = variant, periods
        n = A.shape[0]
        if variant == "exact":
            Phi, Gam = zoh(A, b[:, None], dt_s)
            self.state_map = np.linalg.matrix_power(Phi, periods)
            self.input_map = np.column_stack([np.linalg.matrix_power(Phi, periods - 1 - m) @ Gam[:, 0]
                                              for m in range(periods)]) if periods else np.zeros((n, 0))
        elif variant == "rectangle":
            self.state_map = expm(A * periods * dt_s)
            self.input_map = np.column_stack([expm(A * (periods - m) * dt_s) @ b * dt_s
                                              for m in range(periods)]) if periods else np.zeros((n, 0))
        else:
            self.state_map, self.input_map = np.eye(n), np.zeros((n, periods))

    def predict(self, x, pending_N) -> np.ndarray:
        """x (n,) now; pending_N (l,) commands u_{k−l} .. u_{k−1}. Returns x̂_{k+l} (n,)."""
        return self.state_map @ x + self.input_map @ np.asarray(pending_N, dtype=float)
