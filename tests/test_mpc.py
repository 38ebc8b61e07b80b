"""The MPC plug-in (controllers/literature/mpc.py) against independent answers: the force limit never
exceeded on a road that saturates it, the unconstrained MPC against python-control's dlqr of the
same sampled model, one constrained QP against a dense bounded least-squares solve (scipy), the
preview reading the road ahead, and its options' errors."""

import functools

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize
import scipy.signal

import qcsim
from qcsim.controllers.design_model import RELATIVE, relative_model
from qcsim.controllers.literature.mpc import MPC
from qcsim.controllers.lq import sampled_cost
from qcsim.errors import QcsimInputError
from qcsim.rig.equations import CostWeights
from qcsim.rig.params import RigParameters
from qcsim.sim.design import plant_description

PLANT = plant_description(RigParameters.default(), CostWeights())


def sampled_model(plant):
    """Φ, Γ (u) and E (road rate) by scipy's zero-order hold, independent of controllers.lq.zoh."""
    A_r, b_r, _ = relative_model(plant)
    B = np.column_stack([b_r, RELATIVE @ plant.d])
    Phi, G, *_ = scipy.signal.cont2discrete((A_r, B, np.eye(4), np.zeros((4, 2))), plant.dt_s, method="zoh")
    return Phi, G[:, :1], G[:, 1:]


def predicted(plant, x_r, pending):
    """x_r l periods on, the pending commands applied in turn (oldest first), road held."""
    Phi, Gam, _ = sampled_model(plant)
    for u in pending:
        x_r = Phi @ x_r + Gam[:, 0] * u
    return x_r


def lq_gain(plant):
    """dlqr of the sampled model with eq. 8's sampled-data weights (cross term included)."""
    import control

    A_r, b_r, Q_r = relative_model(plant)
    Phi, Gam, _ = sampled_model(plant)
    Qd, Rd, Nd = sampled_cost(A_r, b_r[:, None], Q_r, plant.r, plant.dt_s)
    K, _, _ = control.dlqr(Phi, Gam, Qd, Rd, Nd)
    return np.asarray(K)[0]


def small_states(rng, count):
    """Relative states and pending commands whose LQ commands stay well inside 500 N."""
    x = rng.normal(size=(count, 4)) * np.array([0.02, 2e-4, 0.05, 2e-5])
    pending = rng.normal(size=(count, PLANT.delay_periods)) * 20.0
    return x, pending


@pytest.mark.parametrize(("terminal", "horizon", "tol_N"), [("lq", 5, 1e-4), ("none", 400, 1e-3)])
def test_unconstrained_mpc_is_the_lq_gain_of_the_sampled_model(terminal, horizon, tol_N):
    # With the Riccati terminal cost the MPC is LQ at any horizon; without one, in the limit of long
    # horizons (measured: 0.3 N off at 100 periods, 3e-3 N at 250, 3e-5 N at 400; the LQ loop's
    # slowest pole is |z| = 0.985). OSQP's tolerance 1e-8 on the scaled commands is 5e-6 N.
    mpc = MPC(PLANT, horizon=horizon, terminal=terminal, tolerance=1e-8)
    K = lq_gain(PLANT)
    xs, pendings = small_states(np.random.default_rng(1), 5)
    for x, pending in zip(xs, pendings, strict=True):
        expected = -K @ predicted(PLANT, x, pending)
        assert 5.0 < abs(expected) < 400.0  # inside the limit, not trivially small
        U, _, solved = mpc.solve(mpc.qp_linear_term(x, pending, np.zeros(PLANT.delay_periods + horizon)))
        assert solved
        assert U[0] == pytest.approx(expected, abs=tol_N)


def test_constrained_qp_against_a_dense_bounded_least_squares_solve():
    horizon, limit = 12, 100.0
    mpc = MPC(PLANT, horizon=horizon, terminal="lq", force_limit_N=limit, tolerance=1e-9)
    x, pending = np.array([0.3, 4e-3, -0.2, -1e-3]), np.array([80.0, -50.0, 20.0, 0.0])
    U, _, solved = mpc.solve(mpc.qp_linear_term(x, pending, np.zeros(PLANT.delay_periods + horizon)))
    assert solved
    # Independently: the stacked states as a linear map of U by forward simulation, the cost
    # Σ stage + terminal as a quadratic, and the box-constrained minimum by BVLS on its Cholesky form.
    A_r, b_r, Q_r = relative_model(PLANT)
    Phi, Gam, _ = sampled_model(PLANT)
    Qd, Rd, Nd = sampled_cost(A_r, b_r[:, None], Q_r, PLANT.r, PLANT.dt_s)
    P = scipy.linalg.solve_discrete_are(Phi, Gam, Qd, Rd, s=Nd)
    x0 = predicted(PLANT, x, pending)

    def cost(u):
        total, xj = 0.0, x0
        for uj in u:
            total += xj @ Qd @ xj + 2 * uj * (xj @ Nd[:, 0]) + Rd[0, 0] * uj * uj
            xj = Phi @ xj + Gam[:, 0] * uj
        return total + xj @ P @ xj

    c0 = cost(np.zeros(horizon))
    E = np.eye(horizon)
    g = np.array([(cost(E[i]) - cost(-E[i])) / 4 for i in range(horizon)])  # exact for a quadratic
    H = np.array([[(cost(E[i] + E[j]) - cost(E[i]) - cost(E[j]) + c0) / 2 for j in range(horizon)]
                  for i in range(horizon)])
    L = np.linalg.cholesky(H)  # cost = uᵀHu + 2gᵀu + c0 = |Lᵀu + L⁻¹g|² + const
    ref = scipy.optimize.lsq_linear(L.T, -np.linalg.solve(L, g), bounds=(-limit, limit), method="bvls",
                                    tol=1e-14).x
    assert np.sum(np.abs(ref) > limit - 1e-6) >= 2  # the bound is active: a real constrained instance
    assert np.max(np.abs(U - ref)) < 1e-3 * limit
    assert cost(U) == pytest.approx(cost(ref), rel=1e-7)


def test_never_beyond_the_force_limit_on_a_big_road():
    # A 5 mm sine at 4 Hz asks 160 N of the LQ gain (Method B); the MPC's limit is 50 N. Every QP move
    # is within the limit up to OSQP's primal tolerance (eps_abs + eps_rel = 2e-6 of the limit).
    limit, settings = 50.0, {"run": {"duration_s": 2.0}, "road": {"kind": "sine", "amplitude_m": 5e-3}}
    lq = qcsim.run({**settings, "run": {**settings["run"], "method": "B"}})
    assert np.max(np.abs(lq.trajectory["u_command_N"])) > 3 * limit
    result = qcsim.run(settings, controller=functools.partial(MPC, force_limit_N=limit))
    assert not result.metrics["diverged"]
    t = result.trajectory
    assert np.max(np.abs(t["mpc_u_qp_N"])) <= limit * (1 + 2e-6)
    assert np.max(np.abs(t["u_command_N"])) <= limit
    assert np.max(np.abs(t["u_applied_N"])) <= limit
    assert np.mean(np.abs(t["u_command_N"]) > 0.999 * limit) > 0.05  # saturated often: the bound binds
    assert t["mpc_solved"].min() == 1.0


def test_preview_reads_the_road_ahead_and_the_run_repeats():
    class TwoTones:
        def __init__(self):
            self.bandwidth_hz = 6.0

        def w_m(self, t_s):
            t = np.asarray(t_s)
            return 1e-3 * (np.sin(2 * np.pi * 2.0 * t) + np.sin(2 * np.pi * 6.0 * t))

    road = TwoTones()
    settings = {"run": {"duration_s": 2.0}, "road": {"kind": TwoTones}}
    blind = qcsim.run(settings, controller=MPC)
    seeing = qcsim.run(settings, controller=functools.partial(MPC, preview=road.w_m))
    t = seeing.trajectory
    np.testing.assert_allclose(t["mpc_w_hat_m"], t["road_w_m"], rtol=0, atol=1e-15)
    assert seeing.metrics["rms"]["acc_z1"] < 0.5 * blind.metrics["rms"]["acc_z1"]
    again = qcsim.run(settings, controller=MPC)
    assert np.array_equal(again.trajectory["u_command_N"], blind.trajectory["u_command_N"])


@pytest.mark.parametrize(("options", "names"), [
    ({"horizon": 0}, "horizon=0"), ({"horizon": 2.5}, "horizon=2.5"), ({"terminal": "x"}, "terminal='x'"),
    ({"r_per_N2": -1.0}, "r_per_N2=-1.0"), ({"force_limit_N": 0}, "force_limit_N=0"),
    ({"road": "true"}, "road='true'"), ({"observer_T": [0, 0, 0, 0]}, "observer_T="),
    ({"preview": 3}, "preview=3"), ({"tolerance": 1.0}, "tolerance=1.0"), ({"max_iter": True}, "max_iter=True"),
])
def test_bad_options_are_one_line_naming_them(options, names):
    with pytest.raises(ValueError, match=names.replace("[", r"\[")):
        MPC(PLANT, **options)
    if "preview" not in options:  # a function cannot be written in settings: the factory's own door
        with pytest.raises(QcsimInputError) as e:
            qcsim.run({"run": {"method": "mpc", "duration_s": 0.1}, "controller": {"options": options}})
        assert "\n" not in str(e.value) and names.split("=")[0] in str(e.value)
