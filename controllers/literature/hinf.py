"""An H∞ output-feedback controller of the rig (python-control's `hinfsyn`, slycot's SB10AD), on
the sensors the rig has and without road knowledge; entry point `hinf`.

Designed in discrete time at Δt, with the pneumatic delay exact. The generalized plant P_d is eq. 7
(PlantDescription.A, b, d) in the relative coordinates x_r = [ż1, z1 − z2, ż2, z2 − w] of
controllers.design_model (the road's integrator drops out: an uncontrollable pole on the stability
boundary would make the synthesis impossible), sampled with a zero-order hold (controllers.lq.zoh),
with the delay line of eq. 23 as l more states (the commands sent but not yet applied):

    x_r[k+1] = Φ x_r[k] + Γ_u q_0[k] + Γ_ζ ζ[k]      q_0: the command of tick k − l, applied now
    q[k+1]   = [q_1 .. q_{l−1}, u[k]]                ζ = ẇ, the road rate (eq. 7), held over a period
    z[k]     = [z̈1 / σ_acc, (z1 − z2) / σ_travel, u / σ_force]     the weighted performance outputs
    y[k]     = [ż1, z1 − z2, ż2] + diag(σ_vel, σ_disp, σ_vel) n     S2, S4 − S5, S3, with sensor noise n
    exogenous inputs [ζ/σ_road, n] (unit size after their scales), control input u (N).

hinfsyn is continuous-time only, so P_d is carried to the w-plane by the inverse bilinear
transform (`bilinear_inverse`), which maps the unit circle onto the imaginary axis: the H∞ norm and
stability are the same on both sides, and the continuous controller K_w, mapped back with
control.c2d(·, Δt, "tustin"), is the discrete controller K_d with the same closed-loop norm on P_d.
(A continuous design with a Padé delay, discretised afterwards, was tried first: its controller's
fast poles do not survive sampling at 100 Hz, and the sampled loop was unstable.)

Weights: constant scales, each signal measured against its allowance: body acceleration against
σ_acc = 1 m/s² (the paper's roads give about 1 m/s² passive), suspension travel against σ_travel =
10 mm (several times the bump-spring gap: travel is allowed but not free), force against σ_force =
the force limit (500 N without one), road rate against σ_road = 0.05 m/s (the paper's 1 mm, 4 Hz
sine peaks at 0.025 m/s), sensor noise σ_vel = 1e-3 m/s, σ_disp = 0.1 mm. Constant weights, not
shaping filters, because they keep the controller at the plant's order (4 + l states) and make γ
plain: the worst-case energy gain from the scaled road rate and noise to the scaled acceleration,
travel and force. The noise channels make the problem regular (D21 of full row rank), the force
weight makes D12 of full column rank.

γ: hinfsyn returns the optimum γ_opt, whose controller is singular here (SB10AD's X-Riccati
condition ~1e-15, a controller pole near infinity that Tustin maps onto z = −1). The controller is
therefore designed suboptimally for γ = (1 + gamma_margin)·γ_opt (SB10AD with job 4, margin 0.1
by default); its closed-loop norm lies between γ_opt and γ.

Each tick: y from S2-S5 (S1 and the road are never read), u = C ξ + D y, ξ ← A ξ + B y, the command
clipped to the force limit (no anti-windup: the controller's state does not know of the clip).
`linear_form()` gives K_d on the whole measurement vector (qcsim's convention).
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from ..design_model import RELATIVE, PlantDescription, relative_model
from ..lq import zoh

DEFAULT_FORCE_LIMIT_N = 500.0  # the force scale and clip of a rig without a force limit (as the Gym's action bound)
# y6 = [acc_z1, vel_z1, z1, vel_z2, z2, u_applied] (the Measurement's order) -> y = [ż1, z1 − z2, ż2].
MEASURED = np.array([
    [0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, 1.0, 0.0, -1.0, 0.0],
    [0.0, 0.0, 0.0, 1.0, 0.0, 0.0],
])
MEASURED_NAMES = ("vel_z1_m_per_s", "susp_m", "vel_z2_m_per_s")


def _positive(name: str, value, unit: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name}={value!r} is invalid: a finite number > 0 ({unit})")
    return float(value)


def generalized_plant(plant: PlantDescription, *, acc_scale_m_per_s2: float, travel_scale_m: float,
                      force_scale_N: float, road_rate_scale_m_per_s: float, velocity_noise_m_per_s: float,
                      displacement_noise_m: float):
    """The discrete generalized plant P_d (control.StateSpace at Δt) of the module docstring.

    Inputs [ζ/σ_road, n_vel_z1, n_susp, n_vel_z2, u_N]; outputs [z_acc, z_travel, z_force,
    y_vel_z1, y_susp, y_vel_z2]: the last input is the control, the last 3 outputs the measurements.
    States: x_r (4), then the l commands in the delay line, oldest first (the one applied now).
    """
    import control

    A_r, b_r, _ = relative_model(plant)
    d_r = RELATIVE @ plant.d
    dt, lag = plant.dt_s, plant.delay_periods
    Phi, Gam = zoh(A_r, np.column_stack([b_r, d_r]), dt)
    n = 4 + lag
    A = np.zeros((n, n))
    A[:4, :4] = Phi
    B2 = np.zeros((n, 1))
    D_acc = 0.0
    if lag:
        A[:4, 4] = Gam[:, 0]  # the command l periods old is the force applied over this period
        A[4:-1, 5:] = np.eye(lag - 1)
        B2[-1, 0] = 1.0
    else:
        B2[:4, 0], D_acc = Gam[:, 0], b_r[0]
    B1 = np.zeros((n, 4))
    B1[:4, 0] = Gam[:, 1] * road_rate_scale_m_per_s
    # z̈1 = A_r[0] x_r + b_r[0] u_applied (d_r[0] = 0: the road rate reaches the body through the springs only)
    C1 = np.zeros((3, n))
    C1[0, :4] = A_r[0] / acc_scale_m_per_s2
    if lag:
        C1[0, 4] = b_r[0] / acc_scale_m_per_s2
    C1[1, 1] = 1.0 / travel_scale_m
    D12 = np.array([[D_acc / acc_scale_m_per_s2], [0.0], [1.0 / force_scale_N]])
    C2 = np.zeros((3, n))
    C2[:, :3] = np.eye(3)
    D21 = np.hstack([np.zeros((3, 1)),
                     np.diag([velocity_noise_m_per_s, displacement_noise_m, velocity_noise_m_per_s])])
    D = np.block([[np.zeros((3, 4)), D12], [D21, np.zeros((3, 1))]])
    return control.ss(A, np.hstack([B1, B2]), np.vstack([C1, C2]), D, dt,
                      inputs=["road_rate", "n_vel_z1", "n_susp", "n_vel_z2", "u_N"],
                      outputs=["z_acc", "z_travel", "z_force", *MEASURED_NAMES])


def _slycot_single_threaded() -> None:
    """Run slycot's own OpenBLAS (a copy of its own, not numpy's) on one thread: its matrices here are
    ~10×10, and its threads waiting on busy cores made one design take 6 s instead of 0.4 s (measured
    on 2 shared cores). Nothing happens if the library or the symbol is not there, or if the user
    chose BLAS threads themselves (the variables qcsim.sim.threads honours, named again here: this
    layer imports nothing of qcsim's). Unlike numpy's BLAS (limited only for the time of qcsim's
    calls), this copy is slycot's alone, so one thread for good changes nothing of the user's."""
    import ctypes
    import os
    import pathlib

    if any(os.environ.get(name, "").strip() for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS",
                                                         "MKL_NUM_THREADS")):
        return

    import slycot

    for lib in (pathlib.Path(slycot.__file__).parent.parent / "slycot.libs").glob("lib*openblas*.so*"):
        try:
            blas = ctypes.CDLL(str(lib))
        except OSError:
            continue
        for name in ("scipy_openblas_set_num_threads", "openblas_set_num_threads"):
            setter = getattr(blas, name, None)
            if setter is not None:
                setter(1)
                break


def bilinear_inverse(sys_d):
    """The continuous system whose Tustin transform at sys_d.dt is sys_d (s = (2/Δt)(z − 1)/(z + 1));
    it maps the unit circle onto the imaginary axis, so H∞ norms and stability carry over both ways."""
    import control

    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys_d.A, sys_d.B, sys_d.C, sys_d.D))
    inv = np.linalg.inv(A + np.eye(A.shape[0]))  # needs no pole at z = −1
    dt = sys_d.dt
    return control.ss(2.0 / dt * inv @ (A - np.eye(A.shape[0])), 2.0 / dt * inv @ B, 2.0 * C @ inv,
                      D - C @ inv @ B)


class HInfinity:
    """factory(plant, **options) → an H∞ controller (module docstring) of the controllers.base interface.

    Options (SI units; defaults in brackets):
      acc_scale_m_per_s2 [1.0], travel_scale_m [0.01], force_scale_N [the force limit, or 500],
      road_rate_scale_m_per_s [0.05], velocity_noise_m_per_s [1e-3], displacement_noise_m [1e-4]:
        the scales (inverse weights) of the generalized plant, each > 0;
      gamma_margin [0.1]: ≥ 0; the controller is designed for γ = (1 + gamma_margin)·γ_opt, γ_opt
        being hinfsyn's optimum (0: hinfsyn's own controller).

    Attributes after the design: gamma_opt (hinfsyn's γ), gamma (the γ designed for), P_d (the
    discrete generalized plant), P_w (its bilinear image), K_w (the continuous controller of P_w),
    K_d (the discrete controller at Δt), rcond (SB10AD's condition estimates of the final design).
    """

    uses_acceleration = False  # reads S2-S5 only
    signal_names = ("hinf_u_unclipped_N",)

    def __init__(self, plant: PlantDescription, acc_scale_m_per_s2: float = 1.0, travel_scale_m: float = 0.01,
                 force_scale_N: float | None = None, road_rate_scale_m_per_s: float = 0.05,
                 velocity_noise_m_per_s: float = 1e-3, displacement_noise_m: float = 1e-4,
                 gamma_margin: float = 0.1):
        import control

        self.limit = DEFAULT_FORCE_LIMIT_N if plant.force_limit_N is None else float(plant.force_limit_N)
        scales = dict(acc_scale_m_per_s2=_positive("acc_scale_m_per_s2", acc_scale_m_per_s2, "m/s²"),
                      travel_scale_m=_positive("travel_scale_m", travel_scale_m, "m"),
                      force_scale_N=self.limit if force_scale_N is None else _positive("force_scale_N",
                                                                                        force_scale_N, "N"),
                      road_rate_scale_m_per_s=_positive("road_rate_scale_m_per_s", road_rate_scale_m_per_s, "m/s"),
                      velocity_noise_m_per_s=_positive("velocity_noise_m_per_s", velocity_noise_m_per_s, "m/s"),
                      displacement_noise_m=_positive("displacement_noise_m", displacement_noise_m, "m"))
        if isinstance(gamma_margin, bool) or not isinstance(gamma_margin, numbers.Real) or not (
                math.isfinite(gamma_margin) and 0 <= gamma_margin <= 10):
            raise ValueError(f"gamma_margin={gamma_margin!r} is invalid: a number >= 0 and <= 10")
        self.options = dict(scales, gamma_margin=float(gamma_margin))
        self.P_d = generalized_plant(plant, **scales)
        self.P_w = bilinear_inverse(self.P_d)
        _slycot_single_threaded()
        try:
            K_w, _, gamma_opt, rcond = control.hinfsyn(self.P_w, 3, 1)
            self.gamma_opt, self.gamma = float(gamma_opt), float(gamma_opt)
            if gamma_margin > 0:
                from slycot import sb10ad

                self.gamma = self.gamma_opt * (1.0 + gamma_margin)
                n, m, p = self.P_w.nstates, self.P_w.ninputs, self.P_w.noutputs
                out = sb10ad(n, m, p, 1, 3, self.gamma, self.P_w.A, self.P_w.B, self.P_w.C, self.P_w.D, job=4)
                K_w, rcond = control.ss(*out[1:5]), out[9]
        except Exception as e:  # slycot's failures (no stabilising controller, ill-posed weights)
            raise ValueError(f"these weights give no H∞ design (hinfsyn: {e})") from None
        self.K_w, self.rcond = K_w, [float(v) for v in np.ravel(rcond)]
        self.K_d = control.c2d(K_w, plant.dt_s, method="tustin")
        self._A, self._B, self._C, self._D = (np.asarray(m, dtype=float) for m in
                                              (self.K_d.A, self.K_d.B, self.K_d.C, self.K_d.D))
        self._c, self._d = self._C[0], self._D[0]  # the one output's rows, for the per-tick dot products
        self._xi = np.zeros(self._A.shape[0])
        self._u = 0.0

    def linear_form(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(Ac, Bc, Cc, Dc): the discrete controller at Δt on y = [acc_z1, vel_z1, z1, vel_z2, z2,
        u_applied] (S1 and u_applied columns zero), u the command before clipping."""
        return self._A.copy(), self._B @ MEASURED, self._C.copy(), self._D @ MEASURED

    def reset(self) -> None:
        self._xi = np.zeros(self._A.shape[0])
        self._u = 0.0

    def __call__(self, m) -> float:
        y = np.array([m.vel_z1_m_per_s, m.z1_m - m.z2_m, m.vel_z2_m_per_s])
        u = float(self._c @ self._xi + self._d @ y)
        self._xi = self._A @ self._xi + self._B @ y
        self._u = u
        return max(-self.limit, min(self.limit, u))

    def signals(self) -> tuple[float, ...]:
        return (self._u,)
