"""Stability of the sampled, delayed linear loop of Method B: the plant held over Δt (exact ZOH),
the pneumatic delay of l periods, the road observer (eq. 21-22) and the predictor (eq. 26/27).

The closed loop over one period is linear in z = [plant state, ŵ*, u_{k−l} .. u_{k−1}], so its
transition matrix is built column by column from one tick of the loop applied to unit vectors;
the loop is stable iff its spectral radius is < 1. The plant is any linear model
ẋ_p = A_p x_p + b_p u with the measured x1 = [ż1, z1, ż2, z2] = C x_p and the road at zero:
the reduced model (eq. 7 without w) or the 3-DOF linearisation of eq. 2-4.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .lq import zoh
from . import laws, observer as road_observer
from .design_model import PlantDescription
from .predictor import Predictor


@dataclasses.dataclass(frozen=True)
class LoopStability:
    plant: str
    spectral_radius: float
    eigenvalues: np.ndarray

    @property
    def stable(self) -> bool:
        return self.spectral_radius < 1.0


def closed_loop(A_p, b_p, C, description: PlantDescription, g, *, T, predictor: str, observer: str = "on"):
    """The loop over one period (see the module docstring): its transition matrix M, z_{k+1} = M z_k,
    and the row a with a·z_k the force applied over the period (the delayed command, or u if l = 0)."""
    n_p, n_delay = A_p.shape[0], description.delay_periods  # n_delay: the paper's l
    Phi, Gam = zoh(A_p, b_p[:, None], description.dt_s)
    obs = road_observer.RoadObserver(description.A, description.b, description.dt_s, T)
    pred = Predictor(description.A, description.b, description.dt_s, n_delay, predictor)
    n = n_p + 1 + n_delay

    def tick(z):
        x_p, w_star, pending = z[:n_p], z[n_p], z[n_p + 1:]
        x1 = C @ x_p
        w_hat = road_observer.estimate(w_star, x1, obs.T) if observer == "on" else 0.0  # the true road is zero here
        u = laws.lq(laws.sliding_variable(g, pred.predict(np.append(x1, w_hat), pending)))  # eq. 9 on x̂
        applied = pending[0] if n_delay else u
        out = np.empty(n + 1)
        out[:n_p] = Phi @ x_p + Gam[:, 0] * applied
        out[n_p] = road_observer.advance(w_star, x1, applied, obs.decay, obs.gain, obs.beta, obs.gamma)
        out[n_p + 1:n] = np.append(pending[1:], u) if n_delay else []
        out[n] = applied
        return out

    columns = np.column_stack([tick(e) for e in np.eye(n)])
    return columns[:n], columns[n]


def closed_loop_matrix(A_p, b_p, C, description: PlantDescription, g, **kwargs):
    """Transition matrix of the loop over one period (see the module docstring)."""
    return closed_loop(A_p, b_p, C, description, g, **kwargs)[0]


def loop_stability(name, A_p, b_p, C, description, g, **kwargs) -> LoopStability:
    eig = np.linalg.eigvals(closed_loop_matrix(A_p, b_p, C, description, g, **kwargs))
    return LoopStability(name, float(np.max(np.abs(eig))), eig)


def reduced_plant(description: PlantDescription):
    """The reduced model of eq. 7 with the road at zero: x_p = [ż1, z1, ż2, z2], C = I."""
    return description.A[:4, :4], description.b[:4], np.eye(4)
