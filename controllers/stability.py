"""Stability of the sampled, delayed linear loop of Method B: the plant held over Δt (exact ZOH),
the pneumatic delay of l periods, the road observer (eq. 21-22) and the predictor (eq. 26/27).

The closed loop over one period is linear in z = [plant state, ŵ*, u_{k−l} .. u_{k−1}], so its
transition matrix is built column by column from one tick of the loop applied to unit vectors;
the loop is stable iff its spectral radius is < 1. The plant is any linear model
ẋ_p = A_p x_p + b_p u with the measured x1 = [ż1, z1, ż2, z2] = C x_p and the road at zero:
the reduced model (eq. 7 without w) or the 3-DOF linearisation of eq. 2-4.

`closed_loop` is the one builder of B's loop (qcsim.sim.linear's closed_loop_model, qcsim
frequency-response and the stability report all take it from here); `linear_controller_loop`
closes the same plant and delay line through a linear discrete controller (a plug-in's
linear_form); both, and `lq_loop_broken_at_actuator`, can also give the loop cut at the
actuator's input, whose margins qcsim.sim.linear computes.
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


def _lq_law(description: PlantDescription, g, *, T, predictor: str, observer: str):
    """Method B's controller as two functions of one period: `command(x1, w_star, queue, w)`, u of
    eq. 9 on the predicted state (eq. 26/27) with ŵ of eq. 22 (or the true road w where observer is
    "true"), and `observe(w_star, x1, applied)`, ŵ* one period on (eq. 21) with the applied force."""
    obs = road_observer.RoadObserver(description.A, description.b, description.dt_s, T)
    pred = Predictor(description.A, description.b, description.dt_s, description.delay_periods, predictor)

    def command(x1, w_star, queue, w):
        w_hat = road_observer.estimate(w_star, x1, obs.T) if observer == "on" else w
        return laws.lq(laws.sliding_variable(g, pred.predict(np.append(x1, w_hat), queue)))  # eq. 9 on x̂

    def observe(w_star, x1, applied):
        return road_observer.advance(w_star, x1, applied, obs.decay, obs.gain, obs.beta, obs.gamma)

    return command, observe


def closed_loop(A_p, b_p, C, description: PlantDescription, g, *, T, predictor: str, observer: str = "on"):
    """The loop over one period (see the module docstring): its transition matrix M, z_{k+1} = M z_k,
    and the row a with a·z_k the force applied over the period (the delayed command, or u if l = 0)."""
    return closed_loop_with_road(A_p, b_p, C, description, g, T=T, predictor=predictor, observer=observer)[:2]


def closed_loop_with_road(A_p, b_p, C, description: PlantDescription, g, *, T, predictor: str,
                          observer: str = "on", b_w=None):
    """`closed_loop`'s M and applied row, and the road's column r: z_{k+1} = M z_k + r w_k with the
    road w held over the period (zero-order hold: ẋ_p = A_p x_p + b_p u + b_w w), which the
    controller also reads where observer is "true". b_w None: the road's plant column is zero."""
    n_p, n_delay = A_p.shape[0], description.delay_periods  # n_delay: the paper's l
    Phi, Gam = zoh(A_p, b_p[:, None], description.dt_s)
    Gam_w = np.zeros(n_p) if b_w is None else zoh(A_p, np.asarray(b_w, dtype=float)[:, None], description.dt_s)[1][:, 0]
    command, observe = _lq_law(description, g, T=T, predictor=predictor, observer=observer)
    n = n_p + 1 + n_delay

    def tick(z, w=0.0):
        x_p, w_star, pending = z[:n_p], z[n_p], z[n_p + 1:]
        x1 = C @ x_p
        u = command(x1, w_star, pending, w)  # the true road is w here (zero for M's columns)
        applied = pending[0] if n_delay else u
        out = np.empty(n + 1)
        out[:n_p] = Phi @ x_p + Gam[:, 0] * applied
        if w:  # the road's column only: M's columns keep their bits
            out[:n_p] += Gam_w * w
        out[n_p] = observe(w_star, x1, applied)
        out[n_p + 1:n] = np.append(pending[1:], u) if n_delay else []
        out[n] = applied
        return out

    columns = np.column_stack([tick(e) for e in np.eye(n)])
    return columns[:n], columns[n], tick(np.zeros(n), 1.0)[:n]


def lq_loop_broken_at_actuator(A_p, b_p, C, description: PlantDescription, g, *, T, predictor: str,
                               observer: str = "on"):
    """Method B's loop cut at the actuator's input, road at zero: (A, B, C, D) of the discrete map
    from the force v entering the delay line (eq. 23) to the command u the controller issues,
    x_{k+1} = A x_k + B v_k, u_k = C x_k + D v_k, x = [plant state, the delay line's l forces, ŵ*, the
    controller's own l past commands]. The observer reads the force the delay line applies; the
    predictor the commands the controller sent (pipeline's mirrored queue): joined again (v = u)
    this is `closed_loop`."""
    n_p, n_delay = A_p.shape[0], description.delay_periods
    Phi, Gam = zoh(A_p, b_p[:, None], description.dt_s)
    command, observe = _lq_law(description, g, T=T, predictor=predictor, observer=observer)
    n = n_p + 2 * n_delay + 1

    def tick(x, v):
        x_p, line, w_star, queue = x[:n_p], x[n_p:n_p + n_delay], x[n_p + n_delay], x[n_p + n_delay + 1:]
        x1 = C @ x_p
        u = command(x1, w_star, queue, 0.0)
        applied = line[0] if n_delay else v
        out = np.empty(n + 1)
        out[:n_p] = Phi @ x_p + Gam[:, 0] * applied
        out[n_p:n_p + n_delay] = np.append(line[1:], v) if n_delay else []
        out[n_p + n_delay] = observe(w_star, x1, applied)
        out[n_p + n_delay + 1:n] = np.append(queue[1:], u) if n_delay else []
        out[n] = u
        return out

    columns = np.column_stack([tick(e, 0.0) for e in np.eye(n)])
    feed = tick(np.zeros(n), 1.0)
    return columns[:n], feed[:n, None], columns[n][None, :], feed[n:].reshape(1, 1)


def linear_controller_loop(A_p, b_p, C, b_w, dt_s: float, delay_periods: int, form, *, broken: bool = False):
    """The sampled, delayed loop of a linear discrete controller `form` = (Ac, Bc, Cc, Dc) at Δt on
    y = [z̈1, ż1, z1, ż2, z2, u_applied] (ξ[k+1] = Ac ξ + Bc y, u = Cc ξ + Dc y; the plug-in
    interface's `linear_form`), the plant ẋ_p = A_p x_p + b_p u + b_w w held over Δt, C x_p =
    [ż1, z1, ż2, z2], z̈1 = A_p[0]·x_p + b_p[0]·u_applied (the accelerometer at the sampling
    instant, with the force applied from then on), and the delay line of l periods (eq. 23).

    State z = [x_p, ξ, the l forces in the delay line, oldest first]; with l = 0 one slot holds the
    force applied last, which is what the rig reports as u_applied then (the command acts at once).
    Returns (M, applied_row, road_column) of z_{k+1} = M z_k + r w_k (`closed_loop_with_road`'s
    form), or with broken=True (A, B, C, D) from the force v entering the delay line to the
    command u (the loop cut at the actuator's input, road at zero)."""
    Ac, Bc, Cc, Dc = (np.atleast_2d(np.asarray(m, dtype=float)) for m in form)
    n_p, n_c, n_l = A_p.shape[0], Ac.shape[0], delay_periods
    Ac, Bc, Cc = Ac.reshape(n_c, n_c), Bc.reshape(n_c, 6), Cc.reshape(1, n_c)
    n_d = max(n_l, 1)
    Phi, Gam = zoh(A_p, b_p[:, None], dt_s)
    Gam_w = zoh(A_p, np.asarray(b_w, dtype=float)[:, None], dt_s)[1][:, 0]
    n = n_p + n_c + n_d
    first = n_p + n_c  # the slot of the force the rig reports as applied now
    Y = np.zeros((6, n))
    Y[0, :n_p], Y[0, first] = A_p[0], b_p[0]
    Y[1:5, :n_p] = C
    Y[5, first] = 1.0
    U = np.zeros(n)
    U[n_p:first] = Cc[0]
    U += Dc[0] @ Y  # u_k = U z_k
    V = U if broken else None  # the command; cut: the delay line takes v instead
    M = np.zeros((n, n))
    M[n_p:first] = Bc @ Y
    M[n_p:first, n_p:first] += Ac
    if n_l:
        M[first:first + n_l - 1, first + 1:first + n_l] = np.eye(n_l - 1)
        entering = np.zeros(n) if broken else U
        M[first + n_l - 1] = entering
        applied = np.eye(n)[first]
    else:
        applied = np.zeros(n) if broken else U
        M[first] = applied
    M[:n_p] = Phi @ np.eye(n_p, n) + np.outer(Gam[:, 0], applied)
    if not broken:
        road = np.zeros(n)
        road[:n_p] = Gam_w
        return M, applied, road
    B = np.zeros((n, 1))
    if n_l:
        B[first + n_l - 1, 0] = 1.0
    else:  # v acts at once and is what the rig reports as applied next
        B[:n_p, 0], B[first, 0] = Gam[:, 0], 1.0
    return M, B, V[None, :], np.zeros((1, 1))


def closed_loop_matrix(A_p, b_p, C, description: PlantDescription, g, **kwargs):
    """Transition matrix of the loop over one period (see the module docstring)."""
    return closed_loop(A_p, b_p, C, description, g, **kwargs)[0]


def loop_stability(name, A_p, b_p, C, description, g, **kwargs) -> LoopStability:
    eig = np.linalg.eigvals(closed_loop_matrix(A_p, b_p, C, description, g, **kwargs))
    return LoopStability(name, float(np.max(np.abs(eig))), eig)


def reduced_plant(description: PlantDescription):
    """The reduced model of eq. 7 with the road at zero: x_p = [ż1, z1, ż2, z2], C = I."""
    return description.A[:4, :4], description.b[:4], np.eye(4)
