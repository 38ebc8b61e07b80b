"""LQG: a Kalman filter on the measured signals and the sampled-data LQ regulator of eq. 8, the
pneumatic delay compensated by predicting the state over the commands still in the pipe.

The model (no road knowledge): eq. 7's x = [ż1, z1, ż2, z2, w] held over Δt (exact ZOH,
x[k+1] = Φ x[k] + Γ u_applied[k] + G n[k]), the road w a random walk driven by its rate
ẇ = n_w, piecewise constant over a period with standard deviation road_rate_std_m_per_s
(G's first column: ∫₀^Δt e^{As} ds·d), and a force disturbance n_f on the actuator's path of
standard deviation force_noise_std_N (G's second column: Γ). Measured: S2-S5,
y = [ż1, z1, ż2, z2] = C x (S1 is not read), with white noise of standard deviations
vel_noise_std_m_per_s (S2, S3) and pos_noise_std_m (S4, S5).

Kalman filter (`control.dlqe` on (Φ, G, C, QN, RN); P its a-priori covariance, the filter gain
M = P Cᵀ (C P Cᵀ + RN)⁻¹), at each tick k:

    x̂[k|k]   = x̂[k|k−1] + M (y[k] − C x̂[k|k−1])
    x̂[k+l|k] = Φ^l x̂[k|k] + Σ_{j<l} Φ^{l−1−j} Γ u[k−l+j]     (the l = plant.delay_periods commands
                                                               still in the pipe, eq. 23)
    u[k]     = −K M_r x̂[k+l|k]                                 (clipped to the force limit)
    x̂[k+1|k] = Φ x̂[k|k] + Γ u[k−l]

K is `control.dlqr` on the relative model x_r = M_r x = [ż1, z1 − z2, ż2, z2 − w] (the road, an
uncontrollable integrator, drops out; qcsim.controllers.design_model.relative_model) held over Δt,
with eq. 8's cost ∫(xᵀQx + r u²) dt over each period as exact discrete weights (Q_d, R_d, N_d,
Van Loan: qcsim.controllers.lq.sampled_cost). With an input delay of l whole periods, the LQ law
on the state predicted l periods ahead is the optimal one of the delay-augmented model (the cost
of the next l periods no longer depends on u[k]), and by certainty equivalence on the estimate.
The delay line stores the commands as applied (clipped), so the prediction stays right when the
force limit binds. delay = "neglected" designs and runs the same filter with l = 0 (as if u[k]
acted at once).

Options: Q (5×5, eq. 8's state weight; default plant.Q), r (1/N², default plant.r),
road_rate_std_m_per_s (default 0.05), force_noise_std_N (200.0),
vel_noise_std_m_per_s (3e-3), pos_noise_std_m (1e-6),
delay ("augmented" or "neglected").

Tuning: the noise defaults were chosen on the sampled, delayed loop of the linear 3-DOF rig (eq.
2-4, the plant the design model reduces): with the first nominal figures (1 mm/s, 10 µm, 5 N, road
rate 0.05 m/s) that loop is unstable (spectral radius 1.051: the design model lacks the table's
mode); trusting the encoders more (1 µm) and the model less (200 N, 3 mm/s) gives 0.9847, the design
model's own value. runs of 15 s on the paper's roads as `qcsim reproduce` calibrates them (sine 2.16
mm at 4 Hz; random 0.79 mm RMS, 5 Hz, seed 0), RMS over 5-15 s, with spectral radius of the sampled,
delayed loop on the linear 3-DOF rig (eq. 2-4 without the bump springs). z̈1 RMS 0.460 m/s² on the
sine road, 0.095 on the random road. delay = "neglected" is unstable there (spectral radius 1.077)
and diverges on both roads.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..design_model import RELATIVE, PlantDescription, relative_model
from ..lq import sampled_cost, zoh
from ._options import VEL_Z1, VEL_Z2, Y_FIELDS, Z1, Z2, check_names, limit_of, real, takes

DEFAULT_ROAD_RATE_STD = 0.05
DEFAULT_FORCE_NOISE_STD = 200.0
DEFAULT_VEL_NOISE_STD = 3e-3
DEFAULT_POS_NOISE_STD = 1e-6
OPTIONS = ("Q", "r", "road_rate_std_m_per_s", "force_noise_std_N", "vel_noise_std_m_per_s", "pos_noise_std_m",
           "delay")
MEASURED = (VEL_Z1, Z1, VEL_Z2, Z2)  # y's entries the filter reads: S2-S5
C_MEASURED = np.eye(4, 5)  # y_measured = [ż1, z1, ż2, z2] = C x


class LQGController:
    """The LQG of the module docstring. Attributes: Phi, Gamma, G (the model held over Δt), QN, RN
    (the noise covariances), L (`control.dlqe`'s predictor gain), P (its a-priori covariance),
    M_filter (the filter gain), K (the relative LQ gain, 1×4), Q_d, R_d, N_d (the discrete weights),
    delay_periods (l). Signals: lqg_vel_z1_m_per_s (x̂[k|k]'s ż1), lqg_w_m (its road w) and
    lqg_vel_z1_predicted_m_per_s (x̂[k+l|k]'s ż1)."""

    signal_names = ("lqg_vel_z1_m_per_s", "lqg_w_m", "lqg_vel_z1_predicted_m_per_s")
    uses_acceleration = False  # S2-S5 only

    def __init__(self, plant: PlantDescription, Q: np.ndarray, r: float, noise: dict[str, float], delay_periods: int):
        import control  # slow to import: only when an LQG is built

        dt = plant.dt_s
        self.delay_periods = n_delay = delay_periods
        self.limit = limit_of(plant)
        self.Phi, Gamma = zoh(plant.A, plant.b[:, None], dt)
        self.Gamma = Gamma[:, 0]
        G_road = zoh(plant.A, plant.d[:, None], dt)[1][:, 0]
        self.G = np.column_stack([G_road, self.Gamma])
        self.QN = np.diag([noise["road_rate_std_m_per_s"] ** 2, noise["force_noise_std_N"] ** 2])
        v, p = noise["vel_noise_std_m_per_s"] ** 2, noise["pos_noise_std_m"] ** 2
        self.RN = np.diag([v, p, v, p])
        C = C_MEASURED
        self.L, self.P, _ = control.dlqe(self.Phi, self.G, C, self.QN, self.RN)
        self.M_filter = self.P @ C.T @ np.linalg.inv(C @ self.P @ C.T + self.RN)

        A_r, b_r, Q_r = relative_model(_with_Q(plant, Q))
        Phi_r, Gamma_r = zoh(A_r, b_r[:, None], dt)
        self.Q_d, self.R_d, self.N_d = sampled_cost(A_r, b_r[:, None], Q_r, r, dt)
        self.K, _, _ = control.dlqr(Phi_r, Gamma_r, self.Q_d, self.R_d, self.N_d)
        # u[k] = Kx x̂[k|k] + Kq q: the LQ gain on the state predicted over the l pending commands q.
        self.gain = -(self.K @ RELATIVE)[0]  # (5,) on x
        powers = [np.linalg.matrix_power(self.Phi, i) for i in range(n_delay + 1)]
        self.Phi_l = powers[n_delay]
        self.Hq = (np.column_stack([powers[n_delay - 1 - j] @ self.Gamma for j in range(n_delay)]) if n_delay
                   else np.zeros((5, 0)))
        self.Kx, self.Kq = self.gain @ self.Phi_l, self.gain @ self.Hq
        self.reset()

    def reset(self) -> None:
        self.x_prior = np.zeros(5)  # x̂[k|k−1]: the rig starts at rest in equilibrium on a flat road
        self.pending = np.zeros(self.delay_periods)  # u[k−l] .. u[k−1], as applied
        self._signals = (0.0, 0.0, 0.0)

    def __call__(self, m) -> float:
        y = np.array([m.vel_z1_m_per_s, m.z1_m, m.vel_z2_m_per_s, m.z2_m])
        x = self.x_prior + self.M_filter @ (y - C_MEASURED @ self.x_prior)
        ahead = self.Phi_l @ x + self.Hq @ self.pending  # x̂[k+l|k]
        u = max(-self.limit, min(self.limit, float(self.gain @ ahead)))
        if self.delay_periods:
            applied = self.pending[0]
            self.pending[:-1] = self.pending[1:]
            self.pending[-1] = u
        else:
            applied = u
        self.x_prior = self.Phi @ x + self.Gamma * applied
        self._signals = (float(x[0]), float(x[4]), float(ahead[0]))
        return u

    def signals(self) -> tuple[float, float, float]:
        return self._signals

    def linear_form(self):
        """(Ac, Bc, Cc, Dc) before clipping: ξ[k] = [x̂[k|k−1] (5), u[k−l] .. u[k−1] (n_delay)]."""
        n_delay, n = self.delay_periods, 5
        S = np.zeros((4, len(Y_FIELDS)))
        S[range(4), MEASURED] = 1.0  # y_measured = S y
        F = np.eye(n) - self.M_filter @ C_MEASURED  # x̂[k|k] = F x̂[k|k−1] + M S y
        MS = self.M_filter @ S
        Cc = np.concatenate([self.Kx @ F, self.Kq])[None, :]
        Dc = (self.Kx @ MS)[None, :]
        Ac = np.zeros((n + n_delay, n + n_delay))
        Bc = np.zeros((n + n_delay, len(Y_FIELDS)))
        Ac[:n, :n], Bc[:n] = self.Phi @ F, self.Phi @ MS
        if n_delay:
            Ac[:n, n] = self.Gamma  # the applied force u[k−l]
            Ac[n:n + n_delay - 1, n + 1:] = np.eye(n_delay - 1)  # the pipe shifts
            Ac[n + n_delay - 1], Bc[n + n_delay - 1] = Cc[0], Dc[0]  # and takes u[k]
        else:
            Ac[:n] += np.outer(self.Gamma, Cc[0])
            Bc[:n] += np.outer(self.Gamma, Dc[0])
        return Ac, Bc, Cc, Dc


def _with_Q(plant: PlantDescription, Q: np.ndarray) -> PlantDescription:
    """`plant` with the state weight Q."""
    return dataclasses.replace(plant, Q=Q)


@takes(Q=None, r=None, road_rate_std_m_per_s=DEFAULT_ROAD_RATE_STD, force_noise_std_N=DEFAULT_FORCE_NOISE_STD,
       vel_noise_std_m_per_s=DEFAULT_VEL_NOISE_STD, pos_noise_std_m=DEFAULT_POS_NOISE_STD, delay="augmented")
def LQG(plant: PlantDescription, **options) -> LQGController:
    """The LQG of the module docstring on `plant`; options there."""
    check_names(options, OPTIONS, "lqg")
    Q = plant.Q if options.get("Q") is None else options["Q"]  # None: the plant's (eq. 8's)
    try:
        Q = np.array(Q, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"Q={Q!r} is invalid: a 5×5 symmetric positive semi-definite matrix") from None
    if (Q.shape != (5, 5) or not np.all(np.isfinite(Q)) or not np.allclose(Q, Q.T)
            or np.linalg.eigvalsh(0.5 * (Q + Q.T)).min() < -1e-12 * max(1.0, np.abs(Q).max())):
        raise ValueError(f"Q={options.get('Q')!r} is invalid: a 5×5 symmetric positive semi-definite matrix")
    try:
        relative_model(_with_Q(plant, Q))
    except ValueError:
        raise ValueError(f"Q={options.get('Q')!r} is invalid: a weight on ż1, ż2 and the relative displacements "
                         "z1 − z2, z2 − w only (eq. 8's form)") from None
    r = real("r", plant.r if options.get("r") is None else options["r"], "a finite number > 0 (1/N²)", lambda v: v > 0)
    defaults = {"road_rate_std_m_per_s": DEFAULT_ROAD_RATE_STD, "force_noise_std_N": DEFAULT_FORCE_NOISE_STD,
                "vel_noise_std_m_per_s": DEFAULT_VEL_NOISE_STD, "pos_noise_std_m": DEFAULT_POS_NOISE_STD}
    noise = {name: real(name, options.get(name, default), "a finite number > 0", lambda v: v > 0)
             for name, default in defaults.items()}
    delay = options.get("delay", "augmented")
    if delay not in ("augmented", "neglected"):
        raise ValueError(f"delay={delay!r} is invalid: \"augmented\" or \"neglected\"")
    return LQGController(plant, Q, r, noise, plant.delay_periods if delay == "augmented" else 0)
