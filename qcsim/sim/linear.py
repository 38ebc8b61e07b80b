"""The rig's linear models as python-control objects: the one linear model of the project.

  * `rig_state_space(params, dof)`: the rig about its static equilibrium with the bump springs
    inactive (|z1 − z2| ≤ a), continuous time: the 3-DOF linearisation of eq. 2-4 (the MuJoCo rig's
    equations, the table damping c3 included) or eq. 2 and 5's 2-DOF model (the tyre and the
    support spring in series, k2 = k2'K/(k2' + K)), the one the paper designs on.
  * `sampled_loop(config)`: the sampled, delayed closed loop of a linear method over one control
    period Δt, as matrices (`SampledLoop`), and `closed_loop_state_space(config)` as a discrete
    `control.StateSpace`. `qcsim frequency-response` (qcsim.studies.frequency) and the stability
    report (qcsim.sim.design.stability_report: the same `qcsim.controllers.stability.closed_loop`)
    are computed from these.

Not in these models (as in the stability report): the bump springs, the force limit (the command
is never clipped), pole friction and the valve lag; sensor noise.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from qcsim.controllers.stability import closed_loop_with_road, linear_controller_loop, lq_loop_broken_at_actuator
from qcsim.errors import QcsimInputError
from qcsim.rig.equations import linear_3dof_matrices, state_matrices

# The measured signals in the order of the plug-in interface's y (qcsim.controllers.base.Measurement
# without t_s and w_true_m), then the suspension travel and the tyre deflection of the trajectory.
MEASURED = ("acc_z1_m_per_s2", "vel_z1_m_per_s", "z1_m", "vel_z2_m_per_s", "z2_m", "u_applied_N")
OUTPUTS = (*MEASURED, "susp_m", "tire_m")
STATES = {3: ("vel_z1_m_per_s", "z1_m", "vel_z2_m_per_s", "z2_m", "vel_w_prime_m_per_s", "w_prime_m"),
          2: ("vel_z1_m_per_s", "z1_m", "vel_z2_m_per_s", "z2_m")}
INPUTS = ("w_m", "u_N")
LINEAR_METHODS = "B, C, D (its linear part) or a plug-in controller with linear_form()"


def foh_columns(A, b, dt: float):
    """(Γ0, Γ1) of the exact first-order hold: with u varying linearly from u_k to u_k+1 over dt,
    x_k+1 = e^{A dt} x_k + Γ0 u_k + Γ1 u_k+1, Γ1 = (1/dt)∫₀^dt e^{Aτ}(dt − τ) dτ b and Γ0 + Γ1 the
    zero-order hold's ∫₀^dt e^{Aτ} dτ b (one block matrix exponential)."""
    import scipy.linalg

    n = len(A)
    block = np.zeros((n + 2, n + 2))
    block[:n, :n], block[:n, n], block[n, n + 1] = A * dt, np.asarray(b, dtype=float) * dt, 1.0
    e = scipy.linalg.expm(block)
    held, ramp = e[:n, n], e[:n, n + 1]  # ∫ e^{Aτ} dτ b and ∫ e^{A(dt−s)} (s/dt) ds b
    return held - ramp, ramp


def check_dof(dof) -> int:
    """`dof`, the whole number 2 or 3 (not a bool, not 3.0: a count, as every count of the API);
    else QcsimInputError naming it."""
    import numbers

    if isinstance(dof, bool) or not isinstance(dof, numbers.Integral) or dof not in (2, 3):
        raise QcsimInputError("dof", dof, "2 (eq. 5's model, the one the paper designs on) or 3 (eq. 2-4, the rig)")
    return int(dof)


def not_modelled(params) -> list[str]:
    """What of the rig `params` describe the linear models leave out, beyond the force limit and the
    bump springs (both inactive about the equilibrium): its pole friction, its valve lag."""
    out = []
    if params.has_pole_friction:
        out.append("pole friction (Coulomb friction has no linearisation at zero velocity)")
    if params.valve_time_constant_s > 0:
        out.append(f"the valve lag τ = {params.valve_time_constant_s:g} s (the delayed command is applied at once)")
    return out


def rig_matrices(params, dof: int = 3):
    """(A, b_w, b_u) of ẋ = A x + b_w w + b_u u, the rig about its equilibrium, bump springs inactive:
    dof=3, x = [ż1, z1, ż2, z2, ẇ', w'] (eq. 2-4; the road enters as f_e = K·w on the table m3);
    dof=2, x = [ż1, z1, ż2, z2] (eq. 2 and 5; the road through the equivalent tyre k2)."""
    if check_dof(dof) == 3:
        A, b, _ = linear_3dof_matrices(params)
        b_w = np.zeros(len(A))
        b_w[4] = params.K_support_N_per_m / params.m3_kg  # f_e = K·w on m3
        return A, b_w, b
    A5, b5, _ = state_matrices(params)
    return A5[:4, :4], A5[:4, 4].copy(), b5[:4]


def output_matrices(params, dof: int, A, b_w, b_u):
    """(C, D) of OUTPUTS then the states, against inputs (w, u): z̈1 = A[0]x + b_u[0]u, u_applied =
    u, z1 − z2, and the tyre deflection of the trajectory's tire_m: z2 − w on eq. 5's model,
    (k2'/k2)(z2 − w') on the 3-DOF rig (section 2)."""
    n, e = len(A), np.eye(len(A))
    tire = params.tire_deflection_ratio * (e[3] - e[5]) if dof == 3 else e[3]  # section 2; eq. 5: z2 − w
    extra = [i for i, name in enumerate(STATES[dof]) if name not in OUTPUTS]
    rows = [(A[0], [b_w[0], b_u[0]]), *((e[i], [0.0, 0.0]) for i in range(4)), (np.zeros(n), [0.0, 1.0]),
            (e[1] - e[3], [0.0, 0.0]), (tire, [0.0 if dof == 3 else -1.0, 0.0]), *((e[i], [0.0, 0.0]) for i in extra)]
    names = [*OUTPUTS, *(STATES[dof][i] for i in extra)]
    return np.array([r for r, _ in rows]), np.array([f for _, f in rows]), names


def rig_state_space(params, dof: int = 3):
    """The rig (rig_matrices) as a continuous `control.StateSpace`: inputs w_m (the road, m) and u_N
    (the actuator force, N; +u on m1, −u on m2); outputs OUTPUTS (acc_z1_m_per_s2, vel_z1_m_per_s,
    z1_m, vel_z2_m_per_s, z2_m, u_applied_N, susp_m, tire_m) then the states not among them."""
    import control

    dof = check_dof(dof)
    A, b_w, b_u = rig_matrices(params, dof)
    C, D, names = output_matrices(params, dof, A, b_w, b_u)
    return control.ss(A, np.column_stack([b_w, b_u]), C, D, inputs=list(INPUTS), outputs=names,
                      states=list(STATES[dof]), name=f"qcsim_rig_{dof}dof")


@dataclasses.dataclass(frozen=True)
class SampledLoop:
    """The sampled, delayed loop of a linear method over one period Δt, road w held over it:
    z[k+1] = M z[k] + road w[k]; the plant's state is z[:n_plant] (rig_matrices' x), and
    applied·z[k] the force applied over the period (after the delay, eq. 23).

    Attributes: method (its letter or SPEC), dof, dt_s; A_p, b_w, b_u (the continuous plant);
    M, road, applied; states (names of z); broken: (A, B, C, D) of the loop cut at the actuator's
    input (from the force entering the delay line to the controller's command), None for C.
    road_now, road_next: the road taken as linear between the sampling instants (first-order
    hold), z[k+1] = M z[k] + road_now w[k] + road_next w[k+1] (road_next on the plant's rows only).
    """

    method: str
    dof: int
    dt_s: float
    A_p: np.ndarray
    b_w: np.ndarray
    b_u: np.ndarray
    M: np.ndarray
    road: np.ndarray
    applied: np.ndarray
    states: tuple[str, ...]
    broken: tuple | None

    @property
    def road_now(self) -> np.ndarray:
        g0, _ = foh_columns(self.A_p, self.b_w, self.dt_s)
        out = self.road.copy()
        out[:self.n_plant] = g0  # the controller's rows (the true road's reading) stay as held
        return out

    @property
    def road_next(self) -> np.ndarray:
        out = np.zeros(len(self.M))
        out[:self.n_plant] = foh_columns(self.A_p, self.b_w, self.dt_s)[1]
        return out

    @property
    def n_plant(self) -> int:
        return len(self.A_p)

    def outputs(self, params):
        """(C, names) with y[k] = C z[k] + d_w w[k] at the sampling instants (d_w: road_feedthrough):
        OUTPUTS (the accelerometer with the force applied from that instant on), then the plant
        states not among them."""
        n, n_p = len(self.M), self.n_plant
        C_p, D_p, names = output_matrices(params, self.dof, self.A_p, self.b_w, self.b_u)
        C = np.zeros((len(names), n))
        C[:, :n_p] = C_p
        C += np.outer(D_p[:, 1], self.applied)  # the force term (z̈1, u_applied)
        return C, names

    def road_feedthrough(self, params) -> np.ndarray:
        """d_w of `outputs`: the road's direct share of each output, the tyre deflection z2 − w of
        eq. 5's model (dof=2); zero on the 3-DOF rig, where w acts through the table."""
        return output_matrices(params, self.dof, self.A_p, self.b_w, self.b_u)[1][:, 0]

    @property
    def spectral_radius(self) -> float:
        return float(np.max(np.abs(np.linalg.eigvals(self.M))))


def linear_form_of(controller, who: str):
    """A plug-in controller's `linear_form()` (the plug-in interface: discrete at Δt on the six
    measured signals), checked: (Ac, Bc, Cc, Dc) of shapes (n, n), (n, 6), (1, n), (1, 6), finite.
    Without one the method is not linear: QcsimInputError naming it."""
    form = getattr(controller, "linear_form", None)
    if not callable(form):
        raise QcsimInputError("run.method", who, f"a linear method for a linear model: {LINEAR_METHODS}")
    allowed = ("a plug-in whose linear_form() returns (Ac, Bc, Cc, Dc): finite arrays of shapes (n, n), (n, 6), "
               "(1, n), (1, 6)")
    try:
        matrices = form()
    except Exception as e:  # noqa: BLE001 - the user's code: one line naming it, as a factory that raises
        from qcsim.errors import describe_exception

        raise QcsimInputError("controller", who, f"{allowed}; it raised {describe_exception(e, 300)}") from None
    try:
        # Complex entries are refused, not cast: the cast drops their imaginary parts (a wrong model).
        if any(np.iscomplexobj(m) for m in matrices):
            raise TypeError("complex")
        Ac, Bc, Cc, Dc = (np.asarray(m, dtype=float) for m in matrices)
        n = Ac.shape[0] if Ac.ndim == 2 else -1
        ok = Ac.shape == (n, n) and Bc.shape == (n, 6) and Cc.shape == (1, n) and Dc.shape == (1, 6)
    except (TypeError, ValueError):
        ok = False
    if not ok or not all(np.all(np.isfinite(m)) for m in (Ac, Bc, Cc, Dc)):
        raise QcsimInputError("controller", who, allowed)
    return Ac, Bc, Cc, Dc


def sampled_loop(config, dof: int = 3, params=None) -> SampledLoop:
    """The sampled, delayed loop of `config`'s method on its rig (dof: rig_matrices):
      B: the LQ law (eq. 9) on the predicted state (eq. 26/27) with the configured observer
         (eq. 21-22, or the true road) and design; the stability report's loop.
      D: its linear part, the loop without its switching term: u = u_E,lin = −(gᵀb)⁻¹ gᵀA x̂, the
         equivalent control of eq. 12 on the linear design model, i.e. D run with
         switch_gain_N = 0 (a law linear in x̂, B's loop with the gain Aᵀg/(gᵀb)).
      C: the plant alone, held over Δt (no controller).
      a plug-in controller with linear_form(): its discrete controller on the six measured signals.
    A (sliding mode), a plug-in without linear_form: QcsimInputError naming the method.
    params: the rig's parameters (default config.rig)."""
    from qcsim.sim.design import make_controller, plant_description, solve_design
    from qcsim.controllers.lq import zoh
    from qcsim.controllers.methods import METHODS

    dof = check_dof(dof)
    params, method = config.rig if params is None else params, config.method
    A_p, b_w, b_u = rig_matrices(params, dof)
    C1 = np.eye(4, len(A_p))
    dt, periods = params.control_period_s, params.delay_periods
    plant_states = STATES[dof]
    if method == "C":
        Phi, Gam_w = zoh(A_p, b_w[:, None], dt)
        return SampledLoop(method, dof, dt, A_p, b_w, b_u, Phi, Gam_w[:, 0], np.zeros(len(A_p)), plant_states, None)
    if method in ("B", "D"):
        description = plant_description(params, config.control.design_weights)
        g = solve_design(description, config.control.design).g
        if method == "D":
            g = description.A.T @ g / (g @ description.b)  # u_E,lin = −(gᵀb)⁻¹ (Aᵀg)ᵀx̂: eq. 9 with this gain
        st = config.control.settings
        law = {"T": st.T, "predictor": st.predictor, "observer": st.observer}
        M, applied, road = closed_loop_with_road(A_p, b_u, C1, description, g, b_w=b_w, **law)
        broken = lq_loop_broken_at_actuator(A_p, b_u, C1, description, g, **law)
        states = (*plant_states, "w_star_m", *(f"u_pending_{i}_N" for i in range(1, periods + 1)))
        return SampledLoop(method, dof, dt, A_p, b_w, b_u, M, road, applied, states, broken)
    if method in METHODS:
        raise QcsimInputError("run.method", method, f"a linear method for a linear model: {LINEAR_METHODS} "
                                                    f"({METHODS[method].legend} switches)")
    controller = make_controller(method, params, config.control)
    form = linear_form_of(controller, method)
    M, applied, road = linear_controller_loop(A_p, b_u, C1, b_w, dt, periods, form)
    broken = linear_controller_loop(A_p, b_u, C1, b_w, dt, periods, form, broken=True)
    n_c = form[0].shape[0]
    memory = [f"u_pending_{i}_N" for i in range(1, periods + 1)] or ["u_applied_last_N"]
    states = (*plant_states, *(f"controller_{i}" for i in range(n_c)), *memory)
    return SampledLoop(method, dof, dt, A_p, b_w, b_u, M, road, applied, states, broken)


def closed_loop_state_space(config, dof: int = 3):
    """`sampled_loop(config, dof)` as a discrete `control.StateSpace` at dt = Δt, input w_m: the road
    as sampled at the instants, w[k] = w(kΔt), taken as linear in between (a first-order hold, as
    python-control's c2d(..., "foh") takes an input): exact for a road linear over each period, and
    for a sine within (ωΔt)²/12 of the engine's response (a held road would lag it by ωΔt/2).
    Written in c2d's form: the state ζ[k] = z[k] − road_next·w[k] (the plant's states less the
    hold's share of the next sample; z itself where w[k] = 0), so ζ[k+1] = M ζ[k] + (M road_next +
    road_now) w[k], y[k] = C ζ[k] + (C road_next + d_w) w[k] (d_w: the road's direct share, the
    tyre deflection z2 − w of dof=2). Outputs OUTPUTS then the plant states not
    among them, sampled at the instants (SampledLoop.outputs)."""
    import control

    loop = sampled_loop(config, dof)
    C, names = loop.outputs(config.rig)
    nxt = loop.road_next
    D = C @ nxt + loop.road_feedthrough(config.rig)
    return control.ss(loop.M, (loop.M @ nxt + loop.road_now)[:, None], C, D[:, None], loop.dt_s,
                      inputs=["w_m"], outputs=names, states=list(loop.states),
                      name=f"qcsim_loop_{_system_name(loop.method)}")


def _system_name(method: str) -> str:
    """A method's letter or SPEC as a python-control system name, which may not hold a '.' (a SPEC
    `package.module:NAME` or `path/file.py:NAME` has one): every character but letters, digits
    and _ becomes _."""
    import re

    return re.sub(r"[^A-Za-z0-9_]", "_", method)


def loop_transfer(loop: SampledLoop):
    """The loop cut at the actuator's input as a discrete `control.StateSpace`, L = −(command /
    force entering the delay line), so that the closed loop is the negative feedback of L (python-
    control's convention for margins); None for C (no loop)."""
    import control

    if loop.broken is None:
        return None
    A, B, C, D = loop.broken
    return control.ss(A, B, -C, -D, loop.dt_s, inputs=["v_N"], outputs=["minus_u_N"],
                      name=f"loop_{_system_name(loop.method)}")


def margins(loop: SampledLoop, grid_points: int = 2000) -> dict | None:
    """Gain and phase margins of `loop_transfer` L (the loop cut at the actuator's input), from
    0 Hz up to the Nyquist frequency: {"gain_margin", "gain_margin_dB", "phase_margin_deg",
    "phase_crossover_hz", "gain_crossover_hz"}, None for C (no loop), a margin None where L has no
    such crossing. As python-control's control.stability_margins defines and chooses them: the
    gain margin −1/L at the phase crossovers (L real and negative), the smallest; the phase margin
    180° + ∠L in (−180°, 180°] at the gain crossovers (|L| = 1), the one of least magnitude (a
    negative one means a phase lead of that much would reach −1; a conditionally stable loop can
    have one).

    The crossings: control.stability_margins's (its polynomial method) and the sign changes of a
    scan of `grid_points` frequencies, each solved on L(e^{jωΔt}) itself (brentq). Why not
    python-control's numbers alone: on this loop of 11 states with poles from z = 0 (the delay)
    to near z = 1 its polynomial roots are inexact, and some are none (B's default loop: a "gain
    crossover" at 45.6 Hz where |L| = 0.49); its frequency-response method misses the crossing at
    exactly 0 Hz that sets B's gain margin."""
    import control
    from scipy.optimize import brentq

    L = loop_transfer(loop)
    if L is None:
        return None
    A, B, C, D = (np.asarray(m) for m in (L.A, L.B, L.C, L.D))
    dt, nyquist = loop.dt_s, np.pi / loop.dt_s
    eye = np.eye(len(A))

    def response(w):
        z = np.exp(1j * np.atleast_1d(w) * dt)
        x = np.linalg.solve(z[:, None, None] * eye - A, np.broadcast_to(B, (len(z), *B.shape)))
        return (C @ x)[:, 0, 0] + D[0, 0]

    def gain_minus_one(w):
        return float(np.abs(response(w)[0]) - 1)

    def imaginary(w):
        return float(response(w)[0].imag)

    grid = np.linspace(0.0, nyquist, grid_points + 1)
    _, _, _, wpc, wgc, _ = (np.atleast_1d(v) for v in control.stability_margins(L, returnall=True))
    step = grid[1]
    found = {"gain": set(), "phase": set()}
    for kind, f, seeds in (("gain", gain_minus_one, wgc), ("phase", imaginary, wpc)):
        values = np.abs(response(grid)) - 1 if kind == "gain" else response(grid).imag
        brackets = [(grid[i], grid[i + 1]) for i in np.flatnonzero(np.sign(values[:-1]) * np.sign(values[1:]) < 0)]
        brackets += [(max(w - step / 50, 0.0), min(w + step / 50, nyquist)) for w in seeds if 0 <= w <= nyquist]
        for lo, hi in brackets:
            if f(lo) * f(hi) < 0:
                found[kind].add(round(brentq(f, lo, hi, xtol=1e-12), 9))
            elif f(lo) == 0:
                found[kind].add(lo)
        if kind == "phase" and values[0] == 0:  # L is real at 0 Hz (and at the Nyquist frequency)
            found[kind].add(0.0)
    gains = {w: float(-1 / response(w)[0].real) for w in found["phase"] if response(w)[0].real < 0}
    phases = {w: float((np.degrees(np.angle(response(w)[0])) + 360) % 360 - 180) for w in found["gain"]}
    gm_at = min(gains, key=gains.get) if gains else None
    pm_at = min(phases, key=lambda w: abs(phases[w])) if phases else None
    return {"gain_margin": None if gm_at is None else gains[gm_at],
            "gain_margin_dB": None if gm_at is None else float(20 * np.log10(gains[gm_at])),
            "phase_margin_deg": None if pm_at is None else phases[pm_at],
            "phase_crossover_hz": None if gm_at is None else gm_at / (2 * np.pi),
            "gain_crossover_hz": None if pm_at is None else pm_at / (2 * np.pi)}
