"""The shipped literature controllers (qcsim.controllers.literature) against independent answers.

- skyhook, groundhook, hybrid: the engine's command is the law sample by sample, and a short engine
  run on a sine road matches an exact sampled simulation of the linear 3-DOF rig (eq. 2-4 without
  the bump springs) written here: the rig, a sine generator (ẅ = −ω²w) and the held force as one
  LTI system discretised by the matrix exponential, with the law and the l-period delay in the loop.
  MuJoCo's RK4 at h = 0.5 ms with the road force at each step's midpoint is second order, its
  error ~ (ωh)² (tests/test_engine_vs_scipy.py): the same 0.5 % of the peak bounds it here.
- PID: its discrete law against the recurrence written as a sum (the integral) and a transfer
  function filtered by scipy.signal.lfilter (the derivative), and its anti-windup by hand.
- LQG: the Kalman gain against `control.dlqe` and scipy's DARE computed here, the regulator gain
  against `control.dlqr` and the project's own scipy LQ design (eq. 10's sampled form), and the
  closed loop's eigenvalues against the separation principle with the delay compensated.
- Every linear one: linear_form() reproduces its own __call__ on random measurements.
- Each runs through `qcsim run --controller NAME` on the paper's sine road; bad options are one line,
  exit 2.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.linalg
import scipy.signal

import qcsim
from conftest import run_cli
from qcsim.controllers.base import Measurement
from qcsim.controllers.literature import groundhook, hybrid, lqg, pid, skyhook
from qcsim.controllers.lq import design_lq, sampled_cost
from qcsim.controllers.design_model import relative_model
from qcsim.rig.equations import CostWeights, linear_3dof_matrices
from qcsim.rig.params import RigParameters
from qcsim.sim.design import plant_description

TRAJ_REL_TOL = 5e-3  # 0.5 % of the peak: MuJoCo's second-order error (ωh)², ωh = 2π·4 Hz·0.5 ms
PAPER_SINE_AMPLITUDE_M = 2.164e-3  # the paper's sine road as `qcsim reproduce` calibrates it
NAMES = ("skyhook", "groundhook", "hybrid", "pid", "lqg")
FACTORIES = {"skyhook": skyhook.Skyhook, "groundhook": groundhook.Groundhook, "hybrid": hybrid.Hybrid,
             "pid": pid.PID, "lqg": lqg.LQG}


@pytest.fixture(scope="module")
def rig():
    return RigParameters.default().replace(k1_bump_N_per_m=0.0)  # linear: the bump springs off


@pytest.fixture(scope="module")
def plant(rig):
    return plant_description(rig, CostWeights())


def _exact_linear_run(p: RigParameters, law, amplitude_m, frequency_hz, n_ticks):
    """The linear 3-DOF rig (eq. 2-4) under u[k] = law(ż1, ż2) at the samples, applied l periods
    later and held over Δt, on w = a·sin(ωt): exact at the samples (matrix exponential).
    Returns z1, ż1, z̈1 at the ticks (z̈1 with the force applied over the period that starts there)."""
    A6, b6, _ = linear_3dof_matrices(p)
    omega = 2 * np.pi * frequency_hz
    n = 9  # [ż1, z1, ż2, z2, ẇ', w', w, ẇ, u]
    big = np.zeros((n, n))
    big[:6, :6] = A6
    big[4, 6] = p.K_support_N_per_m / p.m3_kg  # the vibrator's f_e = K·w on the table m3 (eq. 4)
    big[6, 7], big[7, 6] = 1.0, -omega ** 2
    big[:6, 8] = b6
    step = scipy.linalg.expm(big * p.control_period_s)
    s = np.zeros(n)
    s[7] = amplitude_m * omega  # w = a·sin(ωt): w(0) = 0, ẇ(0) = aω
    pipe = [0.0] * p.delay_periods
    z1, v1, acc = [], [], []
    for _ in range(n_ticks):
        u = law(s[0], s[2])
        pipe.append(u)
        s[8] = pipe.pop(0)
        z1.append(s[1])
        v1.append(s[0])
        acc.append(A6[0] @ s[:6] + b6[0] * s[8])
        s = step @ s
    return np.array(z1), np.array(v1), np.array(acc)


LAWS = {  # name: (options, the law written from the module's docstring)
    "skyhook": ({"c_sky_Ns_per_m": 900.0}, lambda v1, v2: -900.0 * v1),
    "groundhook": ({"c_gnd_Ns_per_m": 80.0}, lambda v1, v2: 80.0 * v2),
    "hybrid": ({"alpha": 0.7, "c_sky_Ns_per_m": 1000.0, "c_gnd_Ns_per_m": 100.0},
               lambda v1, v2: -0.7 * 1000.0 * v1 + 0.3 * 100.0 * v2),
}


@pytest.mark.parametrize("name", list(LAWS))
def test_velocity_laws_on_the_engine_match_the_exact_linear_rig(name, rig):
    options, law = LAWS[name]
    duration_s, amplitude_m, f_hz = 2.0, 1e-3, 4.0
    result = qcsim.run({"run": {"method": name, "duration_s": duration_s},
                        "road": {"kind": "sine", "amplitude_m": amplitude_m, "frequency_hz": f_hz, "fade_in_s": 0.0},
                        "rig": {"k1_bump_N_per_m": 0.0}, "controller": {"options": options}})
    t = result.trajectory
    n = len(t["time_s"])
    # The command is the law, sample by sample (no force limit on the default rig).
    np.testing.assert_allclose(t["u_command_N"], law(t["vel_z1_m_per_s"], t["vel_z2_m_per_s"]), rtol=1e-12,
                               atol=1e-12)
    z1, v1, acc = _exact_linear_run(rig, law, amplitude_m, f_hz, n)
    for got, want in ((t["z1_m"], z1), (t["vel_z1_m_per_s"], v1), (t["acc_z1_m_per_s2"], acc)):
        assert np.max(np.abs(got - want)) < TRAJ_REL_TOL * np.max(np.abs(want))
    # the run is a real test of the law: the force matters (beside the passive rig's answer)
    _, _, passive = _exact_linear_run(rig, lambda v1, v2: 0.0, amplitude_m, f_hz, n)
    assert np.max(np.abs(acc - passive)) > 20 * TRAJ_REL_TOL * np.max(np.abs(acc))


def _m(**values) -> Measurement:
    fields = dict(t_s=0.0, acc_z1_m_per_s2=0.0, vel_z1_m_per_s=0.0, z1_m=0.0, vel_z2_m_per_s=0.0, z2_m=0.0,
                  u_applied_N=0.0, w_true_m=0.0)
    fields.update(values)
    return Measurement(**fields)


def test_pid_against_its_law_by_sums_and_lfilter(plant):
    kp, ki, kd, tau = 800.0, 3000.0, 4.0, 0.015
    c = pid.PID(plant, Kp_Ns_per_m=kp, Ki_N_per_m=ki, Kd_kg=kd, tau_d_s=tau)
    e = np.random.default_rng(5).normal(0, 0.05, 60)
    c.reset()
    got = np.array([c(_m(vel_z1_m_per_s=float(v))) for v in e])
    dt = plant.dt_s
    integral = dt * np.cumsum(e)  # backward Euler: I[k] = Δt Σ_{j<=k} e[j]
    # D(z)/E(z) = Kd (1 − z⁻¹) / ((τ + Δt) − τ z⁻¹): the derivative's backward-Euler filter
    derivative = scipy.signal.lfilter([kd, -kd], [tau + dt, -tau], e)
    np.testing.assert_allclose(got, -(kp * e + ki * integral + derivative), rtol=1e-12, atol=1e-9)
    assert c.signals() == pytest.approx((integral[-1], derivative[-1]), rel=1e-12)


def test_pid_anti_windup_stops_the_integral_at_the_limit(plant):
    import dataclasses

    limited = dataclasses.replace(plant, force_limit_N=100.0)
    c = pid.PID(limited, Kp_Ns_per_m=1000.0, Ki_N_per_m=5000.0, Kd_kg=0.0)
    c.reset()
    # e = 0.05 m/s: Kp·e = 50 N, and the integral adds 5000·0.01·0.05 = 2.5 N a tick: at the 21st tick
    # (50 + 2.5·21 > 100) the integral stops where u = −100 N: I = (100 − 50)/5000 = 0.01.
    u = [c(_m(vel_z1_m_per_s=0.05)) for _ in range(40)]
    assert u[19] == pytest.approx(-(50 + 2.5 * 20), rel=1e-12) and u[-1] == pytest.approx(-100.0, rel=1e-12)
    assert c.signals()[0] == pytest.approx(0.01, rel=1e-12)
    # when e reverses, u leaves the limit at once (no wound-up integral to unwind)
    assert c(_m(vel_z1_m_per_s=-0.05)) == pytest.approx(-(-50.0 + 5000.0 * (0.01 - 0.01 * 0.05)), rel=1e-12)
    # the proportional term alone beyond the limit: the integral does not move
    c.reset()
    assert c(_m(vel_z1_m_per_s=0.2)) == -100.0 and c.signals()[0] == 0.0


def _zoh(A, B, dt):
    n, m = A.shape[0], B.shape[1]
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = A, B
    e = scipy.linalg.expm(block * dt)
    return e[:n, :n], e[:n, n:]


def test_lqg_kalman_gain_against_dlqe_and_the_dare(plant):
    import control

    options = {"road_rate_std_m_per_s": 0.03, "force_noise_std_N": 40.0, "vel_noise_std_m_per_s": 2e-3,
               "pos_noise_std_m": 5e-6}
    c = lqg.LQG(plant, **options)
    Phi, Gam = _zoh(plant.A, plant.b[:, None], plant.dt_s)
    G = np.column_stack([_zoh(plant.A, plant.d[:, None], plant.dt_s)[1], Gam])
    QN = np.diag([0.03 ** 2, 40.0 ** 2])
    RN = np.diag([2e-3 ** 2, 5e-6 ** 2, 2e-3 ** 2, 5e-6 ** 2])
    C = np.eye(4, 5)
    L, P, _ = control.dlqe(Phi, G, C, QN, RN)
    np.testing.assert_allclose(c.L, L, rtol=1e-8, atol=1e-10 * np.abs(L).max())
    P_dare = scipy.linalg.solve_discrete_are(Phi.T, C.T, G @ QN @ G.T, RN)
    np.testing.assert_allclose(c.P, P_dare, rtol=1e-6, atol=1e-9 * np.abs(P_dare).max())
    # the filter gain M: x̂[k|k] = x̂[k|k−1] + M (y − C x̂[k|k−1]), the predictor gain Φ M
    M = P_dare @ C.T @ np.linalg.inv(C @ P_dare @ C.T + RN)
    np.testing.assert_allclose(c.M_filter, M, rtol=1e-6, atol=1e-9 * np.abs(M).max())
    np.testing.assert_allclose(Phi @ c.M_filter, c.L, rtol=1e-6, atol=1e-9 * np.abs(L).max())


def test_lqg_regulator_gain_against_dlqr_and_the_sampled_lq_design(plant):
    import control

    c = lqg.LQG(plant)
    A_r, b_r, Q_r = relative_model(plant)
    Phi_r, Gam_r = _zoh(A_r, b_r[:, None], plant.dt_s)
    Q_d, R_d, N_d = sampled_cost(A_r, b_r[:, None], Q_r, plant.r, plant.dt_s)
    K, _, _ = control.dlqr(Phi_r, Gam_r, Q_d, R_d, N_d)
    np.testing.assert_allclose(c.K, K, rtol=1e-8)
    # the project's sampled-data LQ design of eq. 10 (scipy's DARE), another path to the same gain
    np.testing.assert_allclose(c.K[0], design_lq(plant, "discrete").g_r, rtol=1e-6)
    # options reach the design: a larger r, a smaller gain
    assert np.abs(lqg.LQG(plant, r=10 * plant.r).K).max() < np.abs(c.K).max()


def _loop_matrix(plant, controller, A_p, b_p, n_delay):
    """The sampled loop of a plant (ZOH, y = [.., ż1, z1, ż2, z2, u_applied] from its first 4 states)
    and a controller's linear_form, with the l-period delay line: its transition matrix."""
    Phi, Gam = _zoh(A_p, b_p[:, None], plant.dt_s)
    Ac, Bc, Cc, Dc = controller.linear_form()
    n, nc = A_p.shape[0], Ac.shape[0]
    N = n + nc + n_delay
    T = np.zeros((N, N))
    for i, z in enumerate(np.eye(N)):
        x, xi, q = z[:n], z[n:n + nc], z[n + nc:]
        y = np.concatenate([[0.0], x[:4], [q[0]]])
        u = (Cc @ xi + Dc @ y)[0]
        T[:, i] = np.concatenate([Phi @ x + Gam[:, 0] * q[0], Ac @ xi + Bc @ y, np.append(q[1:], u)])
    return T


def test_lqg_loop_eigenvalues_are_the_separation_principles(plant):
    """On the design model (eq. 7's reduced model, the road at zero), the delayed loop's eigenvalues
    are the regulator's (Φ_r − Γ_r K, as if there were no delay), the filter's (Φ(I − MC)), and 0
    for the 2l states of the two delay lines."""
    c = lqg.LQG(plant)
    n_delay = plant.delay_periods
    T = _loop_matrix(plant, c, plant.A[:4, :4], plant.b[:4], n_delay)
    A_r, b_r, _ = relative_model(plant)
    Phi_r, Gam_r = _zoh(A_r, b_r[:, None], plant.dt_s)
    Phi, _ = _zoh(plant.A, plant.b[:, None], plant.dt_s)
    want = np.concatenate([np.linalg.eigvals(Phi_r - Gam_r @ c.K),
                           np.linalg.eigvals(Phi @ (np.eye(5) - c.M_filter @ np.eye(4, 5))),
                           np.zeros(2 * n_delay)])
    got = np.linalg.eigvals(T)
    # The zeros form nilpotent blocks of size up to 2l, which rounding moves by ~ eps^(1/2l) ≈ 0.01; the
    # eigenvalues beyond 0.1 match to 1e-6, the others are all that small.
    big = lambda ev: np.sort_complex(ev[np.abs(ev) > 0.1])  # noqa: E731
    np.testing.assert_allclose(big(got), big(want), atol=1e-6)
    assert np.sum(np.abs(got) <= 0.1) == np.sum(np.abs(want) <= 0.1) and np.max(np.abs(got[np.abs(got) <= 0.1])) < 0.05
    assert np.max(np.abs(got)) < 1
    # neglecting the delay: the same filter and gain, u acting at once in the design, unstable here
    c0 = lqg.LQG(plant, delay="neglected")
    assert np.max(np.abs(np.linalg.eigvals(_loop_matrix(plant, c0, plant.A[:4, :4], plant.b[:4], n_delay)))) > 1


@pytest.mark.parametrize("name", NAMES)
def test_linear_form_reproduces_the_controller(name, plant):
    c = FACTORIES[name](plant)
    Ac, Bc, Cc, Dc = c.linear_form()
    nc = Ac.shape[0]
    assert Bc.shape == (nc, 6) and Cc.shape == (1, nc) and Dc.shape == (1, 6)
    ys = np.random.default_rng(11).normal(0, 1, (80, 6)) * [1.0, 0.05, 1e-3, 0.1, 1e-3, 30.0]
    c.reset()
    xi = np.zeros(nc)
    for k, y in enumerate(ys):
        u = c(Measurement(0.01 * k, *y.tolist(), 0.0))
        want = (Cc @ xi + Dc @ y)[0]
        assert u == pytest.approx(want, rel=1e-9, abs=1e-9 * (1 + abs(want))), k
        xi = Ac @ xi + Bc @ y
    assert c.uses_acceleration is False and not Dc[0, 0] and not Bc[:, 0].any()  # S1 unread


def test_the_force_limit_clips(plant):
    import dataclasses

    limited = dataclasses.replace(plant, force_limit_N=10.0)
    for name in NAMES:
        c = FACTORIES[name](limited)
        c.reset()
        for v in (5.0, -5.0):
            u = c(_m(vel_z1_m_per_s=v, vel_z2_m_per_s=-v, z1_m=v / 100, z2_m=-v / 100))
            assert abs(u) <= 10.0, name
    assert skyhook.Skyhook(limited)(_m(vel_z1_m_per_s=1.0)) == -10.0


def test_each_is_an_installed_entry_point():
    from importlib.metadata import entry_points

    found = {e.name: e for e in entry_points(group="qcsim.controllers") if e.name in NAMES}
    assert sorted(found) == sorted(NAMES)
    assert all(found[name].load() is FACTORIES[name] for name in NAMES)


@pytest.mark.parametrize("name", NAMES)
def test_each_runs_through_qcsim_run_on_the_paper_sine_road(name, tmp_path):
    r = run_cli("run", "--controller", name, "--duration", "2", "--amplitude", PAPER_SINE_AMPLITUDE_M,
                "--out", "o", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    metrics = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert not metrics.get("diverged"), metrics
    assert 0 < metrics["rms"]["acc_z1"] < 3.0  # bounded: the passive rig's is 1.74 m/s² on this road


BAD = [("skyhook", "c_sky_Ns_per_m = -1"), ("groundhook", "c_gnd_Ns_per_m = \"x\""), ("hybrid", "alpha = 1.5"),
       ("pid", "tau_d_s = 0"), ("pid", "Kp = 1.0"), ("lqg", "delay = \"later\""), ("lqg", "r = -1e-8"),
       ("lqg", "Q = [[1.0]]"), ("lqg", "pos_noise_std_m = 0")]


@pytest.mark.parametrize(("name", "option"), BAD)
def test_bad_options_are_one_line_exit_2(name, option, tmp_path):
    (tmp_path / "run.toml").write_text(f'[controller]\nfactory = "{name}"\noptions = {{ {option} }}\n')
    r = run_cli("run", "--config", "run.toml", "--out", "o", cwd=tmp_path)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert option.split(" = ")[0] in r.stderr and name in r.stderr
    assert not (tmp_path / "o").exists()
