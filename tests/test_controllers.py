"""Controllers: LQ designs (eq. 8-10) against python-control, observer (eq. 21-22), predictor
(eq. 26-27), the sliding condition (eq. 17-18), Method A's bound, and the stability report."""

import control
import numpy as np
import pytest

from qcsim.controllers.base import Measurement
from qcsim.controllers.laws import ControlSettings
from qcsim.controllers.pipeline import LQController, SlidingModeController
from qcsim.controllers.lq import design_lq, sampled_cost, zoh
from qcsim.controllers.observer import PAPER_T, RoadObserver
from qcsim.controllers.design_model import RELATIVE, relative_model
from qcsim.controllers.predictor import Predictor
from qcsim.controllers.stability import loop_stability, reduced_plant
from qcsim.rig.equations import CostWeights, linear_3dof_matrices
from qcsim.sim.design import plant_description
from qcsim.rig.params import RigParameters

PARAMS = RigParameters.default()


@pytest.fixture
def paper_plant():
    return plant_description(PARAMS, CostWeights())


@pytest.mark.parametrize("variant", ["continuous", "discrete"])
def test_riccati_residual_and_python_control(paper_plant, variant):
    design = design_lq(paper_plant, variant)
    assert design.residual < 1e-9
    A_r, b_r, Q_r = relative_model(paper_plant)
    B = b_r[:, None]
    if variant == "continuous":
        K, _, _ = control.lqr(A_r, B, Q_r, np.array([[paper_plant.r]]))
    else:
        Phi, Gam = zoh(A_r, B, paper_plant.dt_s)
        Qd, Rd, Nd = sampled_cost(A_r, B, Q_r, paper_plant.r, paper_plant.dt_s)
        K, _, _ = control.dlqr(Phi, Gam, Qd, Rd, Nd)
    np.testing.assert_allclose(design.g_r, np.ravel(K), rtol=1e-6)
    # The 5-state gain reproduces the 4-state one under x_r = M x, and P = Mᵀ P_r M.
    x = np.random.default_rng(1).normal(size=5)
    assert design.g @ x == pytest.approx(design.g_r @ (RELATIVE @ x), rel=1e-12)
    assert x @ design.P @ x == pytest.approx((RELATIVE @ x) @ design.P_r @ (RELATIVE @ x), rel=1e-12)


def test_continuous_gain_matches_design_fact_1(paper_plant):
    g = design_lq(paper_plant, "continuous").g
    np.testing.assert_allclose(g, [9965, 329.7, -277.7, -51267, 50938], rtol=2e-4)
    assert g @ paper_plant.b == pytest.approx(249.3, rel=1e-3)


def _measure(t, x1, u=0.0, w=0.0):
    return Measurement(t, 0.0, x1[0], x1[1], x1[2], x1[3], u, w)


def test_observer_error_decays_as_exp_minus_T3_A35_t(paper_plant):
    obs = RoadObserver(paper_plant.A, paper_plant.b, paper_plant.dt_s, PAPER_T)
    assert obs.alpha == pytest.approx(0.007 * PARAMS.k2_N_per_m / PARAMS.m2_kg, rel=1e-12)
    # Rig at rest on a road held at w = 2 mm: x1 is the static solution z1 = z2 = w.
    w = 2e-3
    x1 = np.array([0.0, w, 0.0, w])
    obs.reset(0.0, x1)
    errors = []
    for _ in range(20):
        errors.append(w - obs.estimate(x1))
        obs.update(x1, 0.0)
    expected = w * np.exp(-obs.alpha * paper_plant.dt_s * np.arange(20))
    np.testing.assert_allclose(errors, expected, rtol=1e-9)


def test_observer_on_a_sine_road_is_the_first_order_filter(paper_plant):
    """ŵ = α/(s + α) w for a road the model explains exactly, its inputs held over Δt (a half-period
    lag e^{−jωΔt/2}, 31 mrad at 1 Hz): amplitude within 1 %, phase within 10 mrad."""
    from qcsim.rig.analytic import simulate_open_loop
    from qcsim.rig.roads import SineRoad

    f = 1.0
    road = SineRoad(amplitude_m=1e-3, frequency_hz=f, fade_in_s=0.0)
    t, y = simulate_open_loop(2, PARAMS, road, 0.0, 12.0)   # the reduced model the observer assumes
    x1 = np.column_stack([y[:, 1], y[:, 0], y[:, 3], y[:, 2]])
    obs = RoadObserver(paper_plant.A, paper_plant.b, paper_plant.dt_s, PAPER_T)
    est = []
    for row in x1:
        est.append(obs.estimate(row))
        obs.update(row, 0.0)
    est = np.array(est)
    steady = t >= 6.0
    basis = np.column_stack([np.sin(2 * np.pi * f * t[steady]), np.cos(2 * np.pi * f * t[steady])])
    (s, c), *_ = np.linalg.lstsq(basis, est[steady], rcond=None)
    got = (s + 1j * c) / 1e-3
    omega = 2 * np.pi * f
    expected = obs.alpha / (1j * omega + obs.alpha) * np.exp(-0.5j * omega * paper_plant.dt_s)
    assert abs(got) / abs(expected) == pytest.approx(1.0, abs=0.01)
    assert np.angle(got / expected) == pytest.approx(0.0, abs=0.01)


def test_exact_predictor_is_the_state_l_steps_ahead(paper_plant):
    A, b, dt, n_delay = paper_plant.A, paper_plant.b, paper_plant.dt_s, paper_plant.delay_periods
    Phi, Gam = zoh(A, b[:, None], dt)
    rng = np.random.default_rng(2)
    x0, pending = rng.normal(size=5) * 1e-3, rng.normal(size=n_delay) * 50
    x = x0.copy()
    for u in pending:
        x = Phi @ x + Gam[:, 0] * u
    exact = Predictor(A, b, dt, n_delay, "exact").predict(x0, pending)
    assert np.max(np.abs(exact - x)) < 1e-9 * max(1.0, np.max(np.abs(x)))
    rect = Predictor(A, b, dt, n_delay, "rectangle").predict(x0, pending)
    print(f"eq. 27 (rectangle) vs exact: relative error {np.linalg.norm(rect - x) / np.linalg.norm(x):.2e}")
    assert not np.allclose(rect, x)


def test_sliding_condition_on_the_nominal_linear_plant(paper_plant):
    """With |u_E| large, s·ṡ < 0 under Method A's law (eq. 17-18, ζ = 0, no delay)."""
    g = design_lq(paper_plant, "continuous").g
    gb = g @ paper_plant.b
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(500):
        x = rng.normal(size=5) * np.array([0.05, 1e-3, 0.2, 1e-3, 1e-3])
        s = g @ x
        u_E = -(g @ paper_plant.F(x)) / gb
        if abs(u_E) < 10.0:
            continue
        u = -1.01 * (abs(u_E) + 0.01) * np.sign(s)
        s_dot = g @ (paper_plant.F(x) + paper_plant.b * u)
        assert s * s_dot < 0
        checked += 1
    assert checked > 100


def test_method_A_bound_and_delay():
    """|u| ≤ u_s*(|u_E| + ε) every tick, and u is applied exactly d after it is computed."""
    from qcsim.sim.config import ControlConfig
    from qcsim.sim.design import make_controller
    from qcsim.rig.simulators import MujocoPlant
    from qcsim.rig.roads import SineRoad
    from qcsim.sim.simulation import simulate

    controller = make_controller("A", PARAMS, ControlConfig())
    tr = simulate(MujocoPlant(PARAMS, SineRoad(amplitude_m=2e-3)), controller, duration_s=5.0)
    assert not tr.diverged
    u, u_E = tr.columns["u_command_N"], tr.columns["u_E_N"]
    assert np.all(np.abs(u) <= 1.01 * (np.abs(u_E) + 0.01) * (1 + 1e-12))
    n_delay = PARAMS.delay_periods
    np.testing.assert_array_equal(tr.columns["u_applied_N"][n_delay:], u[:-n_delay])


def test_stability_report_flags_the_printed_continuous_design(paper_plant):
    g = design_lq(paper_plant, "continuous").g  # r = 1e-8 as printed
    report = loop_stability("reduced", *reduced_plant(paper_plant), paper_plant, g, T=PAPER_T, predictor="exact")
    assert not report.stable and report.spectral_radius > 1.4
    g = design_lq(paper_plant, "discrete").g  # the sampled-data design at the same r
    for name, (A_p, b_p, C) in (("reduced", reduced_plant(paper_plant)), ("3dof", linear_3dof_matrices(PARAMS))):
        assert loop_stability(name, A_p, b_p, C, paper_plant, g, T=PAPER_T, predictor="exact").stable


def test_table_damping_is_what_makes_the_printed_sampled_design_stable():
    """m3's 45.7 Hz mode is what the printed r = 1e-8 destabilises: on eq. 4's undamped table
    (c3 = 0, damping ratio 0.0012) the sampled-data design's 3-DOF loop is unstable (1.030); with
    the Assumed 3 % (c3 = 47.8 N s/m, the default) the table mode no longer limits it and the
    3-DOF loop's radius is the reduced model's (0.985), which has no m3."""
    from qcsim.sim.config import ControlConfig
    from qcsim.sim.design import stability_report

    assert PARAMS.c3_table_Ns_per_m == 47.8
    damped = stability_report(PARAMS, ControlConfig())["discrete"]
    undamped = stability_report(PARAMS.replace(c3_table_Ns_per_m=0.0), ControlConfig())["discrete"]
    print(f"3-DOF spectral radius: c3 = 0: {undamped['3dof']['spectral_radius']:.4f}, "
          f"c3 = 47.8: {damped['3dof']['spectral_radius']:.4f}; reduced {damped['reduced']['spectral_radius']:.4f}")
    assert not undamped["3dof"]["stable"] and undamped["reduced"]["stable"]
    assert damped["3dof"]["spectral_radius"] == pytest.approx(damped["reduced"]["spectral_radius"], abs=1e-4)
    assert damped["3dof"]["spectral_radius"] < 0.99


@pytest.mark.slow
def test_default_loop_is_stable_across_the_monte_carlo_parameter_box():
    """The defaults must survive the ±20 % rigs of scripts/monte_carlo.toml: the 64 corners of the
    box of m1, m2, k1, k1', k2', K and 300 seeded draws inside it, each with its own design, have a
    stable 3-DOF loop. At 2 % table damping (31.8 N s/m) some do not (the reason for 3 %)."""
    import itertools

    from qcsim.sim.config import ControlConfig
    from qcsim.sim.design import stability_report

    names = ("m1_kg", "m2_kg", "k1_N_per_m", "k1_bump_N_per_m", "k2_tire_N_per_m", "K_support_N_per_m")
    factors = list(itertools.product((0.8, 1.2), repeat=len(names)))
    factors += list(np.random.default_rng(2001).uniform(0.8, 1.2, (300, len(names))))

    def radii(base):
        return np.array([stability_report(base.replace(**{n: getattr(base, n) * f
                                                           for n, f in zip(names, fs, strict=True)}),
                                          ControlConfig(), variants=("discrete",), loops=("3dof",))
                         ["discrete"]["3dof"]["spectral_radius"] for fs in factors])

    default = radii(PARAMS)
    two_percent = radii(PARAMS.replace(c3_table_Ns_per_m=31.8))
    print(f"worst 3-DOF spectral radius over {len(factors)} rigs: 3 % {default.max():.4f}, "
          f"2 % {two_percent.max():.4f} ({np.sum(two_percent >= 1)} unstable)")
    assert default.max() < 0.995
    assert two_percent.max() > 1.0


def test_sliding_surface_zeros():
    """The sliding dynamics (eigenvalues of A_r − b_r k_E, k_E the equivalent-control gain) are the
    zeros of u → s = gᵀx, computed independently as the finite generalised eigenvalues of the
    Rosenbrock pencil ([A b; gᵀ 0], [I 0; 0 0]) by scipy: the continuous design's are stable,
    the sampled-data design's (the default, r = 1e-8) have one at +2.27 rad/s (controllers/laws.py)."""
    from scipy.linalg import eigvals

    plant = plant_description(PARAMS, CostWeights())
    A_r, b_r, _ = relative_model(plant)
    def order(z):
        return z[np.lexsort((z.imag, np.round(z.real, 6)))]  # conjugate pairs in a fixed order
    for variant, stable in (("continuous", True), ("discrete", False)):
        g = design_lq(plant, variant).g_r
        k_E = (g @ A_r) / (g @ b_r)
        ev = np.linalg.eigvals(A_r - np.outer(b_r, k_E))
        ev = order(ev[np.abs(ev) > 1e-6])  # drop the s-direction's zero eigenvalue
        pencil = np.block([[A_r, b_r[:, None]], [g[None, :], np.zeros((1, 1))]])
        zeros = eigvals(pencil, np.diag([1.0, 1.0, 1.0, 1.0, 0.0]))
        zeros = order(zeros[np.isfinite(zeros)])
        np.testing.assert_allclose(ev, zeros, rtol=1e-6)
        print(f"{variant}: sliding-dynamics eigenvalues {np.round(ev, 3)} rad/s")
        assert (np.max(ev.real) < 0) == stable, (variant, ev)
    assert np.max(ev.real) == pytest.approx(2.27, abs=0.01)


def test_lq_controller_is_minus_g_x_hat(paper_plant):
    design = design_lq(paper_plant, "discrete")
    ctl = LQController(paper_plant, design, ControlSettings(observer="true", predictor="off"))
    ctl.reset()
    x1 = np.array([0.01, 1e-3, -0.02, 5e-4])
    u = ctl(_measure(0.0, x1, w=2e-4))
    assert u == pytest.approx(-design.g @ np.append(x1, 2e-4), rel=1e-12)
    sm = SlidingModeController(paper_plant, design, ControlSettings(observer="true", predictor="off"))
    sm.reset()
    u = sm(_measure(0.0, x1, w=2e-4))
    w_hat, s, u_E = sm.signals()[:3]
    assert u == pytest.approx(-1.01 * (abs(u_E) + 0.01) * np.sign(s), rel=1e-12)


def test_default_design_is_the_printed_r_with_the_sampled_data_design():
    """Defaults: r = 1e-8 as printed, the sampled-data design (Assumed), stable on the reduced and
    3-DOF loops; eq. 10's continuous design at the same r is unstable on both (its pole near
    −233 rad/s cannot be sampled at 0.01 s)."""
    from qcsim.sim.config import ControlConfig
    from qcsim.sim.design import stability_report

    default = ControlConfig()
    assert default.design == "discrete" and default.design_r == default.weights.r == 1e-8
    report = stability_report(PARAMS, default)
    assert report["discrete"]["3dof"]["stable"] and report["discrete"]["reduced"]["stable"]
    for model in ("reduced", "3dof"):
        assert report["continuous"][model]["spectral_radius"] > 1.5, model


def test_the_loops_measurement_is_the_dataclass_built_the_usual_way():
    """qcsim.controllers.base.measurement_of (what the loop hands each user's controller, made without the
    frozen dataclass's __init__) is equal to Measurement(...), field for field, frozen, and
    replaceable like any Measurement."""
    import dataclasses

    from qcsim.controllers.base import measurement_of

    values = (0.25, -1.5, 0.01, 2e-3, -0.02, 1e-3, 12.5, 4e-4)
    made = measurement_of(*values)
    assert made == Measurement(*values) and hash(made) == hash(Measurement(*values))
    assert vars(made) == {f.name: v for f, v in zip(dataclasses.fields(Measurement), values, strict=True)}
    with pytest.raises(dataclasses.FrozenInstanceError):
        made.z1_m = 0.0
    assert dataclasses.replace(made, z1_m=0.0).z1_m == 0.0
