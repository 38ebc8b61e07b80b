"""PID on the body velocity: the actuator drives the body's absolute velocity ż1 (S2) to zero,

    u = −(Kp·e + Ki·∫e dt + Kd·ė),   e = ż1      (N; +u on the body m1, −u on the wheel m2, eq. 2-3),

discrete at the control period Δt (k counts ticks):

    I[k] = I[k−1] + Δt·e[k]                                  (backward Euler integral; ∫ż1 = z1 − z1(0))
    D[k] = τ/(τ + Δt)·D[k−1] + Kd/(τ + Δt)·(e[k] − e[k−1])   (derivative through a first-order filter
                                                              of time constant τ, backward Euler)
    u[k] = −(Kp·e[k] + Ki·I[k] + D[k]),  clipped to ±force limit,

with I[−1] = D[−1] = e[−1] = 0 after reset(). Kp alone is the skyhook damper; Ki adds a spring
from the body to the sky, Kd an inerter. Anti-windup by clamping the integral: when the
rig has a force limit and this tick's increment would push the unclipped u[k] beyond it, I[k] moves
only as far as puts u[k] on the limit (not at all if u[k] is beyond it already), so no integral winds
up while the actuator saturates. The 40 ms pneumatic delay is not compensated.

Tuning (defaults Kp_Ns_per_m = 1250.0, Ki_N_per_m = 1000.0, Kd_kg = 5.0, tau_d_s =
0.02): a scan of Kp in (1000, 1250) N s/m, Ki in (0, 1000) N/m, Kd in (5, 10) kg and τ in
(10, 20) ms, and of Ki up to 10000 and Kd up to 20 at Kp = 1250, runs of 15 s on the paper's roads
as `qcsim reproduce` calibrates them (sine 2.16 mm at 4 Hz; random 0.79 mm RMS, 5 Hz, seed 0), RMS
over 5-15 s, beside the spectral radius of the sampled, delayed loop on the linear 3-DOF rig (eq.
2-4 without the bump springs). Kd = 20 kg diverges on the sine road, Kd = 10 with τ = 10 ms too (z̈1
RMS 30.8 m/s²); Ki = 10000 diverges and Ki = 3000 worsens both roads. The defaults Kp = 1250, Ki =
1000, Kd = 5, τ = 20 ms give 1.066 m/s² on the sine road and 0.374 on the random road; the spectral
radius is 0.9856 beside the eigenvalue 1 of the conserved I − z1 (the integral of ż1 is z1 − z1(0)).
"""

from __future__ import annotations

import numpy as np

from ._options import VEL_Z1, Y_FIELDS, check_names, limit_of, real, takes

DEFAULT_KP = 1250.0
DEFAULT_KI = 1000.0
DEFAULT_KD = 5.0
DEFAULT_TAU_D_S = 0.02
OPTIONS = ("Kp_Ns_per_m", "Ki_N_per_m", "Kd_kg", "tau_d_s")


class PIDController:
    """The discrete PID of the module docstring on e = ż1. Signals: pid_integral_m (I[k] = ∫ż1 dt,
    m) and pid_derivative_N (D[k], the filtered derivative term, N)."""

    signal_names = ("pid_integral_m", "pid_derivative_N")
    uses_acceleration = False  # ė is differenced from S2: S1 is never read

    def __init__(self, plant, Kp: float, Ki: float, Kd: float, tau_d_s: float):
        self.kp, self.ki, self.kd, self.tau = Kp, Ki, Kd, tau_d_s
        self.dt = float(plant.dt_s)
        self.a = tau_d_s / (tau_d_s + self.dt)  # the derivative filter's pole
        self.b = Kd / (tau_d_s + self.dt)
        self.limit = limit_of(plant)
        self.reset()

    def reset(self) -> None:
        self.integral = self.derivative = self.e_last = 0.0

    def __call__(self, m) -> float:
        e = m.vel_z1_m_per_s
        self.derivative = self.a * self.derivative + self.b * (e - self.e_last)
        self.e_last = e
        integral = self.integral + self.dt * e
        u = -(self.kp * e + self.ki * integral + self.derivative)
        if abs(u) > self.limit and u * (-self.ki * e) > 0:  # saturated, and integrating would push further
            # the integral moves only as far as puts the unclipped u on the limit (none if already beyond)
            on_limit = (-np.copysign(self.limit, u) - self.kp * e - self.derivative) / self.ki
            integral = on_limit if min(self.integral, integral) <= on_limit <= max(self.integral, integral) \
                else self.integral
            u = -(self.kp * e + self.ki * integral + self.derivative)
        self.integral = integral
        return max(-self.limit, min(self.limit, u))

    def signals(self) -> tuple[float, float]:
        return (self.integral, self.derivative)

    def linear_form(self):
        """(Ac, Bc, Cc, Dc) before clipping (and so without anti-windup): ξ[k] = [I[k−1], D[k−1], e[k−1]],
        y[vel_z1] = e[k]."""
        a, b, dt = self.a, self.b, self.dt
        Ac = np.array([[1.0, 0, 0], [0, a, -b], [0, 0, 0]])
        Bc = np.zeros((3, len(Y_FIELDS)))
        Bc[:, VEL_Z1] = [dt, b, 1.0]
        Cc = -np.array([[self.ki, a, -b]])
        Dc = np.zeros((1, len(Y_FIELDS)))
        Dc[0, VEL_Z1] = -(self.kp + self.ki * dt + b)
        return Ac, Bc, Cc, Dc


@takes(Kp_Ns_per_m=DEFAULT_KP, Ki_N_per_m=DEFAULT_KI, Kd_kg=DEFAULT_KD, tau_d_s=DEFAULT_TAU_D_S)
def PID(plant, **options) -> PIDController:
    """The PID on ż1 of the module docstring. Options: Kp_Ns_per_m (N s/m), Ki_N_per_m (N/m), Kd_kg (kg),
    each finite and >= 0; tau_d_s (s, finite, > 0), the derivative filter's time constant."""
    check_names(options, OPTIONS, "pid")
    nonneg = "a finite number >= 0"
    kp = real("Kp_Ns_per_m", options.get("Kp_Ns_per_m", DEFAULT_KP), nonneg + " (N s/m)", lambda v: v >= 0)
    ki = real("Ki_N_per_m", options.get("Ki_N_per_m", DEFAULT_KI), nonneg + " (N/m)", lambda v: v >= 0)
    kd = real("Kd_kg", options.get("Kd_kg", DEFAULT_KD), nonneg + " (kg)", lambda v: v >= 0)
    tau = real("tau_d_s", options.get("tau_d_s", DEFAULT_TAU_D_S), "a finite number > 0 (s)", lambda v: v > 0)
    return PIDController(plant, kp, ki, kd, tau)
