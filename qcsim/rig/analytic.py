"""The analytic rig in scipy: the 3-DOF equations (2)-(4) and the reduced 2-DOF equations (2), (5).

Both use the piecewise suspension spring of eq. 1 and displacements from static equilibrium (the
spring preloads cancel gravity exactly, so gravity does not appear). They are the independent
answer the MuJoCo engine is tested against, and the 2-DOF one is also a plant (`--plant 2dof`).

State layouts:
  3-DOF: y = [z1, ż1, z2, ż2, w', ẇ']   (m, m/s)
  2-DOF: y = [z1, ż1, z2, ż2]            (m, m/s)
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from qcsim.rig.equations import suspension_force
from qcsim.rig.params import RigParameters

# DOP853 at these tolerances is ~1e-10 relative on this rig: far below MuJoCo's O(h²) error.
RTOL, ATOL = 1e-10, 1e-13


def rhs_3dof(t, y, params: RigParameters, road, u_N: float):
    """dy/dt of eq. 2-4: m1z̈1 = −c(ż1−ż2) − f + u; m2z̈2 = c(ż1−ż2) + f − k2'(z2−w') − u;
    m3ẅ' = −k2'(w'−z2) − Kw' − c3ẇ' + f_e with f_e = K·w(t) (c3 = 0 in eq. 4, the default)."""
    z1, v1, z2, v2, wp, vp = y.tolist()  # plain floats: the scalar path of eq. 1, and faster
    p = params
    f = suspension_force(z1 - z2, p)
    damp = p.c_Ns_per_m * (v1 - v2)
    tire = p.k2_tire_N_per_m * (z2 - wp)
    f_e = p.K_support_N_per_m * road(t)
    return np.array([
        v1, (-damp - f + u_N) / p.m1_kg,
        v2, (damp + f - tire - u_N) / p.m2_kg,
        vp, (tire - p.K_support_N_per_m * wp - p.c3_table_Ns_per_m * vp + f_e) / p.m3_kg,
    ])


def rhs_2dof(t, y, params: RigParameters, road, u_N: float):
    """dy/dt of eq. 2 and 5 (m3 neglected): m2z̈2 = c(ż1−ż2) + f − k2(z2 − w) − u."""
    z1, v1, z2, v2 = y.tolist()
    p = params
    f = suspension_force(z1 - z2, p)
    damp = p.c_Ns_per_m * (v1 - v2)
    return np.array([
        v1, (-damp - f + u_N) / p.m1_kg,
        v2, (damp + f - p.k2_N_per_m * (z2 - road(t)) - u_N) / p.m2_kg,
    ])


RHS = {3: rhs_3dof, 2: rhs_2dof}


def integrate_interval(dof: int, y0, t0: float, t1: float, params: RigParameters, road, u_N: float):
    """Integrate one interval with a constant actuator force; returns y(t1)."""
    sol = solve_ivp(RHS[dof], (t0, t1), y0, method="DOP853", rtol=RTOL, atol=ATOL,
                    args=(params, interval_road(road, t0, t1), u_N))
    if not sol.success:
        raise RuntimeError(f"scipy integration failed on [{t0}, {t1}] s: {sol.message}")
    return sol.y[:, -1]


def simulate_open_loop(dof: int, params: RigParameters, road, u_applied_N, duration_s: float):
    """The analytic rig driven by `road` and a force held constant over each control period.

    Args:
      dof: 3 (eq. 2-4) or 2 (eq. 2, 5).
      u_applied_N: (n,) force applied on [iΔt, (i+1)Δt), newtons, n = duration / Δt.
    Returns:
      t (n+1,) seconds and y (n+1, 2·dof) at the control instants iΔt.
    """
    dt = params.control_period_s
    n = round(duration_s / dt)
    u = np.broadcast_to(np.asarray(u_applied_N, dtype=float), (n,))
    y = np.zeros((n + 1, 2 * dof))
    for i in range(n):
        y[i + 1] = integrate_interval(dof, y[i], i * dt, (i + 1) * dt, params, road, float(u[i]))
    return np.arange(n + 1) * dt, y


# A road smooth on an interval and slower than this many radians over it is replaced there by its
# Chebyshev interpolant (CHEB_NODES points): the error bound (ωΔt/2)^n / (n! 2^(n-1)) is 2e-15
# relative at ωΔt = π, a road at the controller's Nyquist frequency. That keeps the integrator's
# road calls (about 150 an interval) from summing a 1000-component multisine each time.
CHEB_NODES = 16
CHEB_MAX_RADIANS = np.pi


def interval_road(road, t0: float, t1: float):
    """w(t) for scalar t in [t0, t1]: the road itself, or its Chebyshev interpolant there."""
    f = getattr(road, "max_frequency_hz", None)
    smooth = getattr(road, "smooth_on", lambda a, b: False)(t0, t1)
    if not smooth or f is None or 2 * np.pi * f * (t1 - t0) > CHEB_MAX_RADIANS:
        return lambda t: float(road(np.float64(t)))
    cheb = np.polynomial.Chebyshev.interpolate(road, CHEB_NODES - 1, domain=[t0, t1])
    coef = [float(c) for c in cheb.coef]
    mid, half = 0.5 * (t0 + t1), 0.5 * (t1 - t0)

    def w(t):  # Clenshaw's recurrence in plain floats
        x = (t - mid) / half
        b1 = b2 = 0.0
        for c in reversed(coef[1:]):
            b1, b2 = 2.0 * x * b1 - b2 + c, b1
        return x * b1 - b2 + coef[0]

    return w
