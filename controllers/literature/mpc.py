"""Model predictive control of the rig: a quadratic programme solved with OSQP each control period,
the force limit a hard constraint; entry point `mpc`.

Prediction model: eq. 7 (PlantDescription.A, b, d) in the relative coordinates x_r = [ż1, z1 − z2,
ż2, z2 − w] (controllers.design_model), sampled with a zero-order hold at Δt (controllers.lq.zoh):
x_r[j+1] = Φ x_r[j] + Γ u_applied[j] + E ζ[j], ζ the road rate held over a period. The pneumatic
delay line (eq. 23) is in it: the command of tick k is applied from tick k + l, and the l commands
already sent but not yet applied are known, so the state x_r[k+l] at which this tick's command
first acts is predicted exactly from x_r[k] and them (as eq. 26's predictor does). The decision
variables are the commands U = [u_k .. u_{k+N−1}] (horizon N), applied over ticks k+l .. k+l+N−1.

Cost: eq. 8's weights (plant.Q, plant.r) as the exact sampled-data cost of a period with u held
(controllers.lq.sampled_cost, Van Loan: Q_d, R_d and the cross term N_d), summed over the N periods
from k + l, plus a terminal cost x_r[k+l+N]ᵀ P x_r[k+l+N]: by default (`terminal = "lq"`) P solves
the discrete Riccati equation of the same sampled model, so that without the limit the MPC is the
sampled-data LQ controller on the predicted state (Method B's gain, design "discrete") whatever N;
`terminal = "none"` puts no terminal cost (the LQ gain is then the limit of long horizons).
Constraint: |u_j| ≤ force_limit_N for every j (the rig's limit; 500 N, the Gym environment's action
bound, for a rig without one). The command sent is the QP's first move, then clipped to the limit
(a change of at most OSQP's primal tolerance; the QP's own value is the signal `mpc_u_qp_N`).

The road state: w at tick k is estimated, never measured: the paper's road observer (eq. 20-22,
controllers.observer, gain T = `observer_T`, the paper's by default) from S2-S5 and the applied
force; `road = "zero"` takes w = 0. Over the horizon the road is held at that estimate (ζ = 0).
Preview (`preview`, Python only): a callable w_m(t_s) giving the road ahead, e.g. the road object's
`w_m` bound into the factory (`functools.partial(MPC, preview=road.w_m)` handed to `qcsim.run`); a
settings file cannot hold a function, so a SPEC run has no preview. With it, w now and ahead are read
from it at the ticks t_k + jΔt and ζ[j] = (w[j+1] − w[j])/Δt (exact for a road linear between ticks).

The QP (condensed: U the only variables) is built once: min ½ VᵀH V + qᵀV, −1 ≤ V ≤ 1, V = U/limit,
H scaled to unit mean diagonal; each tick only q changes (OSQP's update), and the solver is warm
started from the last solution shifted by one period. OSQP's settings: eps_abs = eps_rel =
`tolerance` (1e-6 by default, on V: 1e-6 of the limit in newtons), no polishing, and rho adapted
every 25 iterations (not by OSQP's default timing rule, so that runs repeat bit for bit).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable

import numpy as np
from scipy.linalg import solve_discrete_are

from ..design_model import RELATIVE, PlantDescription, relative_model
from ..lq import sampled_cost, zoh
from ..observer import PAPER_T, RoadObserver

DEFAULT_FORCE_LIMIT_N = 500.0  # a rig without a force limit (the Gym environment's action bound)
TERMINALS = ("lq", "none")
ROADS = ("observer", "zero")
MAX_HORIZON = 500


def _check(name: str, value, what: str, ok) -> None:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (math.isfinite(value) and ok(value)):
        raise ValueError(f"{name}={value!r} is invalid: {what}")


class PredictionModel:
    """The sampled, delayed prediction model and the condensed QP of the module docstring.

    Φ, Γ, E (x_r[j+1] = Φ x_r[j] + Γ u[j] + E ζ[j]); Q_d, R_d, N_d (the sampled cost); P (terminal);
    H (N, N) and the maps of q = F_x x_r[k+l] + F_z ζ (ζ over the horizon's N periods), in newtons:
    the cost of U is UᵀH U + 2(F_x x + F_z ζ)ᵀU + terms without U.
    """

    def __init__(self, plant: PlantDescription, horizon: int, terminal: str, r_per_N2: float):
        A_r, b_r, Q_r = relative_model(plant)
        d_r = RELATIVE @ plant.d
        dt, n = plant.dt_s, 4
        Phi, G = zoh(A_r, np.column_stack([b_r, d_r]), dt)
        self.Phi, self.Gam, self.E = Phi, G[:, :1], G[:, 1:]
        self.Qd, Rd, self.Nd = sampled_cost(A_r, b_r[:, None], Q_r, r_per_N2, dt)
        self.Rd = float(Rd[0, 0])
        self.P = (solve_discrete_are(Phi, self.Gam, self.Qd, Rd, s=self.Nd) if terminal == "lq"
                  else np.zeros((n, n)))
        N = horizon
        # X = Sx x0 + Su U + Sz ζ: the states x_r[k+l+j], j = 0..N, as (N + 1, 4, ·) blocks.
        powers = [np.eye(n)]
        for _ in range(N):
            powers.append(Phi @ powers[-1])
        Sx = np.stack(powers)
        Su, Sz = np.zeros((N + 1, n, N)), np.zeros((N + 1, n, N))
        for m in range(N):  # block j, column i holds Φ^(j−1−i) Γ: one diagonal m = j − 1 − i at a time
            Su[np.arange(m + 1, N + 1), :, np.arange(N - m)] = powers[m] @ self.Gam[:, 0]
            Sz[np.arange(m + 1, N + 1), :, np.arange(N - m)] = powers[m] @ self.E[:, 0]
        # Cost Σ_j (xᵀQ_d x + 2xᵀN_d u_j + R_d u_j²) + x_Nᵀ P x_N; Q̄ is block diagonal, so blockwise.
        weighted = np.concatenate([self.Qd @ Su[:N], (self.P @ Su[N])[None]])  # Q̄ Su, (N + 1, 4, N)
        cross = Su[:N].transpose(0, 2, 1) @ self.Nd[:, 0]  # (N, N): row j is Su_jᵀ N_d
        H = Su.reshape(-1, N).T @ weighted.reshape(-1, N) + cross.T + cross + self.Rd * np.eye(N)
        self.H = 0.5 * (H + H.T)
        # The linear term: (Su_jᵀ Q̄_j + N̄ᵀ) applied to the free response Sx x0 + Sz ζ.
        lin = weighted.reshape(-1, N).T  # (N, (N + 1)·4): Su ᵀ Q̄
        nbar = np.zeros((N, (N + 1) * n))
        nbar[np.arange(N)[:, None], np.arange(N)[:, None] * n + np.arange(n)] = self.Nd[:, 0]
        lin = lin + nbar
        self.F_x, self.F_z = lin @ Sx.reshape(-1, n), lin @ Sz.reshape(-1, N)
        self.horizon = N


class MPC:
    """factory(plant, **options) → the MPC of the module docstring (controllers.base interface).

    Options (defaults in brackets):
      horizon [20]: N, periods of commands optimised (1-500);
      terminal ["lq"]: "lq" (the sampled Riccati solution as terminal cost) or "none";
      r_per_N2 [plant.r]: the force weight r of eq. 8, 1/N², > 0;
      force_limit_N [the rig's limit, or 500]: the hard bound on |u|, N, > 0;
      road ["observer"]: "observer" (eq. 20-22) or "zero", the road estimate w at each tick;
      observer_T [the paper's T]: the observer gain (T1, T2, T3, T4) of eq. 20;
      preview [None]: a callable w_m(t_s) → road displacement (m), the road ahead (Python only);
      tolerance [1e-6]: OSQP's eps_abs and eps_rel on the scaled commands (fractions of the limit);
      max_iter [4000]: OSQP's iteration limit per tick.
    """

    signal_names = ("mpc_u_qp_N", "mpc_w_hat_m", "mpc_iterations", "mpc_solved")
    uses_acceleration = False  # reads S2-S5 and the applied force

    def __init__(self, plant: PlantDescription, horizon: int = 20, terminal: str = "lq",
                 r_per_N2: float | None = None, force_limit_N: float | None = None, road: str = "observer",
                 observer_T=PAPER_T, preview: Callable | None = None, tolerance: float = 1e-6,
                 max_iter: int = 4000):
        import osqp
        from scipy import sparse

        if isinstance(horizon, bool) or not isinstance(horizon, numbers.Integral) or not 1 <= horizon <= MAX_HORIZON:
            raise ValueError(f"horizon={horizon!r} is invalid: an integer 1-{MAX_HORIZON} (control periods)")
        if terminal not in TERMINALS:
            raise ValueError(f"terminal={terminal!r} is invalid: one of {', '.join(TERMINALS)}")
        r = plant.r if r_per_N2 is None else r_per_N2
        _check("r_per_N2", r, "a finite number > 0 (1/N²)", lambda v: v > 0)
        if force_limit_N is None:
            force_limit_N = DEFAULT_FORCE_LIMIT_N if plant.force_limit_N is None else plant.force_limit_N
        _check("force_limit_N", force_limit_N, "a finite number > 0 (N)", lambda v: v > 0)
        if road not in ROADS:
            raise ValueError(f"road={road!r} is invalid: one of {', '.join(ROADS)}")
        if preview is not None and not callable(preview):
            raise ValueError(f"preview={preview!r} is invalid: a function w_m(t_s) of the road ahead, or None")
        _check("tolerance", tolerance, "a finite number > 0 and <= 0.01", lambda v: 0 < v <= 0.01)
        if isinstance(max_iter, bool) or not isinstance(max_iter, numbers.Integral) or not max_iter >= 1:
            raise ValueError(f"max_iter={max_iter!r} is invalid: an integer >= 1")
        try:
            self.observer = RoadObserver(plant.A, plant.b, plant.dt_s, observer_T)
        except (ValueError, TypeError) as e:
            raise ValueError(f"observer_T={observer_T!r} is invalid: {e}") from None
        self.plant, self.limit, self.road, self.preview = plant, float(force_limit_N), road, preview
        self.lag, self.dt = plant.delay_periods, plant.dt_s
        self._rig_limit = math.inf if plant.force_limit_N is None else float(plant.force_limit_N)
        self.model = model = PredictionModel(plant, int(horizon), terminal, float(r))
        # The state l periods ahead from the state now and the pending commands (oldest first).
        n = 4
        self._ahead_x = np.linalg.matrix_power(model.Phi, self.lag)
        self._ahead_u = np.zeros((n, self.lag))
        self._ahead_z = np.zeros((n, self.lag))
        for m in range(self.lag):
            power = np.linalg.matrix_power(model.Phi, self.lag - 1 - m)
            self._ahead_u[:, m] = (power @ model.Gam)[:, 0]
            self._ahead_z[:, m] = (power @ model.E)[:, 0]
        # Scaled QP: U = limit·V; cost/scale so H's mean diagonal is 1 (OSQP's tolerances are absolute).
        H_v = self.limit ** 2 * model.H
        self._cost_scale = float(np.mean(np.diag(H_v)))
        self._q_scale = self.limit / self._cost_scale
        N = model.horizon
        self._solver = osqp.OSQP()
        self._solver.setup(P=sparse.triu(sparse.csc_matrix(H_v / self._cost_scale), format="csc"), q=np.zeros(N),
                           A=sparse.identity(N, format="csc"), l=-np.ones(N), u=np.ones(N), eps_abs=tolerance,
                           eps_rel=tolerance, max_iter=int(max_iter), polishing=False, adaptive_rho_interval=25,
                           verbose=False, warm_starting=True)
        self._solved = osqp.SolverStatus.OSQP_SOLVED
        self.options = dict(horizon=int(horizon), terminal=terminal, r_per_N2=float(r),
                            force_limit_N=self.limit, road=road, observer_T=list(self.observer.T),
                            tolerance=float(tolerance), max_iter=int(max_iter))
        self.reset()

    def reset(self) -> None:
        self.observer.reset()
        self._pending = np.zeros(self.lag)  # commands sent, not yet applied, oldest first
        self._warm = np.zeros(self.model.horizon)
        self._signals = (0.0, 0.0, 0.0, 1.0)

    def _road(self, t_s: float, x1) -> tuple[float, np.ndarray]:
        """(w now, ζ over the l + N periods from now), metres and m/s."""
        steps = self.lag + self.model.horizon
        if self.preview is not None:
            w = np.asarray(self.preview(t_s + self.dt * np.arange(steps + 1)), dtype=float)
            return float(w[0]), np.diff(w) / self.dt
        w_now = self.observer.estimate(x1) if self.road == "observer" else 0.0
        return w_now, np.zeros(steps)

    def qp_linear_term(self, x_now_r, pending_N, zeta) -> np.ndarray:
        """q of the unscaled QP (cost UᵀHU + 2qᵀU) at relative state x_now_r with the pending commands
        and the road rates ζ over the next l + N periods."""
        x_ahead = self._ahead_x @ x_now_r + self._ahead_u @ pending_N + self._ahead_z @ zeta[:self.lag]
        return self.model.F_x @ x_ahead + self.model.F_z @ zeta[self.lag:]

    def solve(self, q_N) -> tuple[np.ndarray, int, bool]:
        """The QP with linear term q (unscaled, newtons): (U in newtons, iterations, solved)."""
        self._solver.update(q=q_N * self._q_scale)
        self._solver.warm_start(x=self._warm)
        result = self._solver.solve(raise_error=False)  # a failed solve is reported in mpc_solved
        v = np.asarray(result.x, dtype=float)
        solved = result.info.status_val == self._solved and np.all(np.isfinite(v))
        if not np.all(np.isfinite(v)):
            v = self._warm.copy()
        self._warm = np.append(v[1:], v[-1])
        return self.limit * v, int(result.info.iter), bool(solved)

    def __call__(self, m) -> float:
        x1 = np.array([m.vel_z1_m_per_s, m.z1_m, m.vel_z2_m_per_s, m.z2_m])
        w_now, zeta = self._road(m.t_s, x1)
        x_r = np.array([x1[0], x1[1] - x1[3], x1[2], x1[3] - w_now])
        U, iterations, solved = self.solve(self.qp_linear_term(x_r, self._pending, zeta))
        u_qp = float(U[0])
        u = max(-self.limit, min(self.limit, u_qp))
        if self.lag:  # the delay line clips to the rig's own limit (controllers.delay.DelayLine)
            self._pending = np.append(self._pending[1:], max(-self._rig_limit, min(self._rig_limit, u)))
        self.observer.update(x1, m.u_applied_N)
        self._signals = (u_qp, w_now, float(iterations), 1.0 if solved else 0.0)
        return u

    def signals(self) -> tuple[float, ...]:
        return self._signals
