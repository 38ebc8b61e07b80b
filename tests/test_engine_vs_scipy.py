"""MuJoCo's 3-DOF rig against the analytic equations (2)-(4) in scipy, and the reduced model (2), (5).

Tolerances: MuJoCo steps RK4 at h = 0.5 ms with the road force held over each step at its
midpoint, a second-order scheme, so its error scales as (ωh)². The stiffest case is the tire
deflection under a force switching every 10 ms on the undamped table of eq. 4 (c3 = 0), which
rings the m3 mode (≈ 44 Hz, ωh ≈ 0.14), the reason the default step is 0.5 ms (1 ms costs about
20 times more error there). The runs are 4 s: they cross the bump-spring gap many times (asserted).
Bounds: 0.1 % on RMS, 0.5 % of the peak on trajectories; scipy's DOP853 at rtol 1e-10 is exact
by comparison.
"""

import numpy as np
import pytest

from conftest import SequenceController
from qcsim.controllers import PassiveController
from qcsim.sim.metrics import compute_metrics
from qcsim.rig.simulators import MujocoPlant, ScipyPlant
from qcsim.rig.roads import RandomRoad, SineRoad
from qcsim.sim.simulation import simulate

RMS_REL_TOL = 1e-3
TRAJ_REL_TOL = 5e-3
DURATION_S = 4.0
WINDOW_S = (1.0, DURATION_S)


def _force_sequence(seed, n):
    """A random piecewise-constant actuator command (±60 N), to exercise the actuator and delay."""
    return 60.0 * np.random.default_rng(seed).uniform(-1, 1, n + 1)


# (road, force seed or None for passive, table damping c3 in N s/m: the default 47.8, or eq. 4's 0,
# the lightly damped table mode that is the integrator's hardest case)
CASES = {
    "sine-passive": (SineRoad(amplitude_m=3e-3, frequency_hz=4.0), None, 47.8),
    "random-passive": (RandomRoad(rms_m=2e-3, bandwidth_hz=5.0, seed=3), None, 47.8),
    "sine-forced-undamped-table": (SineRoad(amplitude_m=2e-3, frequency_hz=4.0), 11, 0.0),
    "sine-forced": (SineRoad(amplitude_m=2e-3, frequency_hz=4.0), 12, 47.8),
}


@pytest.mark.slow
@pytest.mark.parametrize("case", list(CASES))
def test_mujoco_rig_matches_scipy_3dof(case, params):
    road, force_seed, c3 = CASES[case]
    params = params.replace(c3_table_Ns_per_m=c3)
    n = round(DURATION_S / params.control_period_s)
    make = (lambda: PassiveController()) if force_seed is None else \
        (lambda: SequenceController(_force_sequence(force_seed, n)))
    engine = simulate(MujocoPlant(params, road), make(), duration_s=DURATION_S)
    exact = simulate(ScipyPlant(params, road, dof=3), make(), duration_s=DURATION_S)
    # The runs must cross the bump-spring gap, or eq. 1's nonlinearity goes untested.
    assert np.max(np.abs(exact.columns["susp_m"])) > 1.5 * params.a_m

    for name in ("z1_m", "z2_m", "vel_z1_m_per_s", "acc_z1_m_per_s2", "susp_m", "tire_m", "u_applied_N"):
        ref = exact.columns[name]
        scale = max(np.max(np.abs(ref)), 1e-12)
        err = np.max(np.abs(engine.columns[name] - ref)) / scale
        assert err < TRAJ_REL_TOL, (name, err)

    m_engine = compute_metrics(engine, WINDOW_S)
    m_exact = compute_metrics(exact, WINDOW_S)
    for key, value in m_exact["rms"].items():
        if value == 0:
            assert m_engine["rms"][key] == 0
            continue
        rel = abs(m_engine["rms"][key] / value - 1)
        print(f"{case} rms {key}: relative difference {rel:.2e}")
        assert rel < RMS_REL_TOL, (key, rel)
    assert m_engine["J"] == pytest.approx(m_exact["J"], rel=2 * RMS_REL_TOL)


def _linear_3dof_response(params, freq_hz):
    """Complex amplitudes of z1 and z1 − z2 per unit road amplitude, from eq. 2-4 without k1'
    (with the table damping c3 on m3)."""
    p = params
    m = np.diag([p.m1_kg, p.m2_kg, p.m3_kg])
    c = p.c_Ns_per_m * np.array([[1, -1, 0], [-1, 1, 0], [0, 0, 0]]) + np.diag([0, 0, p.c3_table_Ns_per_m])
    k = np.array([[p.k1_N_per_m, -p.k1_N_per_m, 0],
                  [-p.k1_N_per_m, p.k1_N_per_m + p.k2_tire_N_per_m, -p.k2_tire_N_per_m],
                  [0, -p.k2_tire_N_per_m, p.k2_tire_N_per_m + p.K_support_N_per_m]])
    force = np.array([0, 0, p.K_support_N_per_m])  # f_e = K·w
    omega = 2 * np.pi * freq_hz
    z = np.linalg.solve(-omega ** 2 * m + 1j * omega * c + k, force)
    return z[0], z[0] - z[1]


def _fit_phasor(t, x, freq_hz):
    """Least-squares a·sin + b·cos fit: the complex amplitude with w = sin(ωt) as reference."""
    omega = 2 * np.pi * freq_hz
    basis = np.column_stack([np.sin(omega * t), np.cos(omega * t)])
    (s, c), *_ = np.linalg.lstsq(basis, x, rcond=None)
    return s + 1j * c


FREQUENCIES_HZ = [0.5, 1.0, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0, 16.0, 20.0]


@pytest.mark.slow
def test_linear_regime_frequency_response_matches_transfer_function(params):
    # 0.5 % on amplitude, 0.005 rad on phase; the held road costs (ωh)²/24 ≈ 2e-4 at 20 Hz. After a
    # 2 s fade and 6 s to settle, the last 8 s measured 1.9e-4 and 1.3e-4 rad at worst (24 s runs: 1.6e-4).
    from qcsim.sim.batch import run_batch
    from qcsim.sim.config import build_config

    amplitude = 0.1e-3
    # Every frequency one rig of one batch: the same engine as a single run, bit for bit (test_batch).
    configs = [build_config({"run": {"method": "C", "duration_s": 16.0},
                             "road": {"kind": "sine", "amplitude_m": amplitude, "frequency_hz": f, "fade_in_s": 2.0}})
               for f in FREQUENCIES_HZ]
    for f, result in zip(FREQUENCIES_HZ, run_batch(configs, nthread=2), strict=True):
        tr = result.trajectory
        assert np.max(np.abs(tr.columns["susp_m"])) < params.a_m  # linear regime
        t = tr.time_s
        steady = t >= 16.0 - 8.0  # whole periods of every frequency listed
        for name, expected in zip(("z1_m", "susp_m"), _linear_3dof_response(params, f), strict=True):
            got = _fit_phasor(t[steady], tr.columns[name][steady], f) / amplitude
            amp_err = abs(abs(got) / abs(expected) - 1)
            phase_err = abs(np.angle(got / expected))
            print(f"{f:5.1f} Hz {name}: |H| {abs(expected):.4g}, amplitude error {amp_err:.1e}, "
                  f"phase error {phase_err:.1e} rad")
            assert amp_err < 5e-3, (f, name, amp_err)
            assert phase_err < 5e-3, (f, name, phase_err)


@pytest.mark.slow
def test_reduced_2dof_model_against_3dof_rig(params):
    """m3's effect: the reduced model (eq. 5) neglects m3's inertia (table mode f3 ≈ 44 Hz): about
    1-2 % on every RMS row, on the sine and the random road. Bounded at 5 %; it must not vanish
    either (that would mean the two plants are secretly the same)."""
    for road in (SineRoad(amplitude_m=2e-3, frequency_hz=4.0), RandomRoad(rms_m=2e-3, seed=1)):
        full = compute_metrics(simulate(MujocoPlant(params, road), PassiveController(), duration_s=DURATION_S),
                               WINDOW_S)
        reduced = compute_metrics(simulate(ScipyPlant(params, road, dof=2), PassiveController(),
                                           duration_s=DURATION_S), WINDOW_S)
        for key in ("acc_z1", "vel_z1", "z1", "susp", "tire"):
            rel = abs(reduced["rms"][key] / full["rms"][key] - 1)
            print(f"{road.kind} {key}: 2-DOF vs 3-DOF relative difference {rel:.2e}")
            assert 1e-3 < rel < 5e-2, (road.kind, key, rel)


def test_interval_road_stands_in_for_the_road_to_rounding():
    """The analytic model's per-interval Chebyshev stand-in (qcsim.rig.analytic.interval_road) agrees with
    the road to 1e-12 of its peak on every smooth road up to the controller's Nyquist frequency, and
    is the road itself wherever the road is not smooth (a fade's end inside, a bump, a CSV road)."""
    from qcsim.rig.analytic import interval_road
    from qcsim.rig.roads import BumpRoad, Iso8608Road

    smooth = [RandomRoad(rms_m=2e-3, seed=3), SineRoad(amplitude_m=3e-3), SineRoad(frequency_hz=49.0, fade_in_s=0.0),
              Iso8608Road(road_class="C", speed_m_per_s=10.0)]
    for road in smooth:
        peak = np.max(np.abs(road(np.linspace(0, 6, 6001))))
        for t0 in np.arange(0.5, 6.0, 0.37).round(2):
            w = interval_road(road, float(t0), float(t0) + 0.01)
            t = np.linspace(t0, t0 + 0.01, 23)
            err = max(abs(w(float(x)) - float(road(np.float64(x)))) for x in t)
            assert err <= 1e-12 * peak, (road, t0, err)
    for road, t0 in ((SineRoad(fade_in_s=0.505), 0.5), (BumpRoad(), 1.0), (SineRoad(frequency_hz=200.0), 2.0)):
        w = interval_road(road, t0, t0 + 0.01)
        x = t0 + 0.0071
        assert w(x) == float(road(np.float64(x)))  # the road itself, evaluated exactly
