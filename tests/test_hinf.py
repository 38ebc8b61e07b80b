"""The H∞ plug-in (controllers/literature/hinf.py) against independent answers: hinfsyn's γ against
python-control's H∞ norm of the lower LFT of the generalized plant with the controller, the
sampled delayed loop's eigenvalues on the reduced and the 3-DOF linear rig (built here with scipy),
linear_form() against the controller's own steps, a short run on the paper's sine road, options."""

import warnings

import control
import numpy as np
import pytest
import scipy.signal

import qcsim
from qcsim.controllers.base import Measurement
from qcsim.controllers.literature.hinf import HInfinity
from qcsim.errors import QcsimInputError
from qcsim.rig.equations import CostWeights, linear_3dof_matrices
from qcsim.rig.params import RigParameters
from qcsim.sim.design import plant_description

PARAMS = RigParameters.default()
PLANT = plant_description(PARAMS, CostWeights())


@pytest.fixture(scope="module")
def default_design():
    return HInfinity(PLANT)


def hinf_norm(sys):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # python-control's notes on poles near the circle
        return float(control.norm(sys, p="inf", tol=1e-9))


def test_gamma_is_the_closed_loop_norm_of_the_optimal_design():
    # gamma_margin = 0: hinfsyn's own controller. With a 100 N force scale its optimum is regular, and
    # γ is the norm of F_l(P, K) on both sides of the bilinear transform (measured 1e-7 apart;
    # tolerance 1e-5, SB10AD's γ bisection and AB13DD's norm being ~1e-8 and 1e-9 accurate).
    c = HInfinity(PLANT, gamma_margin=0.0, force_scale_N=100.0)
    assert c.gamma == c.gamma_opt
    assert hinf_norm(c.P_w.lft(c.K_w, 1, 3)) == pytest.approx(c.gamma, rel=1e-5)
    assert hinf_norm(c.P_d.lft(c.K_d, 1, 3)) == pytest.approx(c.gamma, rel=1e-5)


def test_suboptimal_default_design_meets_its_gamma(default_design):
    c = default_design
    assert c.gamma == pytest.approx(1.1 * c.gamma_opt, rel=1e-12)
    achieved = hinf_norm(c.P_d.lft(c.K_d, 1, 3))
    assert c.gamma_opt * (1 - 1e-6) <= achieved <= c.gamma * (1 + 1e-6)


def sampled_loop_radius(controller, A, b, C):
    """Spectral radius of the loop: plant (A, b) sampled by scipy's ZOH at Δt, x1 = C x, the delay
    line of l periods, the controller's linear_form on y = [acc, ż1, z1, ż2, z2, u_applied]."""
    dt, lag = PLANT.dt_s, PLANT.delay_periods
    n = A.shape[0]
    Phi, Gam, *_ = scipy.signal.cont2discrete((A, b[:, None], np.eye(n), np.zeros((n, 1))), dt, method="zoh")
    Ac, Bc, Cc, Dc = controller.linear_form()
    nc = Ac.shape[0]
    # y from the state: acc = (A x + b u_applied)[0]; u_applied = the oldest command in the line.
    Cy = np.vstack([A[0], C, np.zeros(n)])
    Dy = np.concatenate([[b[0]], np.zeros(4), [1.0]])[:, None]
    size = n + lag + nc
    M = np.zeros((size, size))
    q0 = n  # the oldest queued command's index
    M[:n, :n], M[:n, q0] = Phi, Gam[:, 0]
    M[n:n + lag - 1, n + 1:n + lag] = np.eye(lag - 1)
    Yx = np.zeros((6, size))
    Yx[:, :n] = Cy
    Yx[:, q0] = Dy[:, 0]
    Yx_c = np.zeros((nc, size))
    Yx_c[:, n + lag:] = np.eye(nc)
    u_row = Cc @ Yx_c + Dc @ Yx
    M[n + lag - 1] = u_row[0]
    M[n + lag:] = Ac @ Yx_c + Bc @ Yx
    return float(np.max(np.abs(np.linalg.eigvals(M))))


def test_the_controller_stabilises_the_sampled_delayed_linear_rig(default_design):
    A, b = PLANT.A[:4, :4], PLANT.b[:4]  # eq. 7 with the road at zero
    assert PLANT.delay_periods >= 1
    assert sampled_loop_radius(default_design, A, b, np.eye(4)) < 0.99  # measured 0.985
    # The rig with its vibrator table (eq. 2-4), which the design never saw: stable still (measured
    # 0.9978; the passive rig's radius is 0.9933, so the loop damps its slowest mode less).
    A3, b3, C3 = linear_3dof_matrices(PARAMS)
    assert sampled_loop_radius(default_design, A3, b3, C3) < 0.999


def test_linear_form_is_what_the_controller_does(default_design):
    c = default_design
    Ac, Bc, Cc, Dc = c.linear_form()
    assert Bc.shape == (Ac.shape[0], 6) and Dc.shape == (1, 6)
    assert np.all(Bc[:, [0, 5]] == 0) and np.all(Dc[:, [0, 5]] == 0)  # S1 and the force are not read
    rng = np.random.default_rng(3)
    c.reset()
    xi = np.zeros(Ac.shape[0])
    for _ in range(50):
        y = rng.normal(size=6) * np.array([1.0, 0.01, 1e-3, 0.03, 1e-3, 10.0])
        c(Measurement(0.0, *y, 0.0))
        expected = (Cc @ xi + Dc @ y)[0]
        xi = Ac @ xi + Bc @ y
        assert c.signals()[0] == pytest.approx(expected, rel=1e-12, abs=1e-9)
    c.reset()


def test_a_short_run_on_the_paper_sine_road_does_not_diverge():
    result = qcsim.run({"run": {"method": "hinf", "duration_s": 3.0}, "road": {"kind": "sine"}})
    assert not result.metrics["diverged"]
    t = result.trajectory
    assert np.max(np.abs(t["susp_m"])) < 5e-3 and np.max(np.abs(t["u_command_N"])) < 500.0
    assert np.isfinite(result.metrics["rms"]["acc_z1"])


@pytest.mark.parametrize(("options", "text"), [
    ({"acc_scale_m_per_s2": 0}, "acc_scale_m_per_s2=0"), ({"travel_scale_m": -1.0}, "travel_scale_m=-1.0"),
    ({"force_scale_N": "big"}, "force_scale_N='big'"), ({"gamma_margin": -0.1}, "gamma_margin=-0.1"),
    ({"displacement_noise_m": True}, "displacement_noise_m=True"),
])
def test_bad_options_are_one_line_naming_them(options, text):
    with pytest.raises(ValueError, match=text):
        HInfinity(PLANT, **options)
    with pytest.raises(QcsimInputError) as e:
        qcsim.run({"run": {"method": "hinf", "duration_s": 0.1}, "controller": {"options": options}})
    assert "\n" not in str(e.value) and text in str(e.value)
