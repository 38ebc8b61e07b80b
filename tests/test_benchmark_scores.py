"""The benchmark's scores (rows of qcsim.sim.metrics.METRICS) against closed forms, and the two
paths (samples, running sums) against each other; the chirp road against its law."""

import math

import numpy as np
import pytest

from qcsim.errors import QcsimInputError
from qcsim.rig.params import RigParameters
from qcsim.rig.simulators import PLANT_COLUMNS
from qcsim.sim.batch import run, run_batch
from qcsim.sim.config import build_config
from qcsim.sim.metrics import METRICS, compute_metrics
from qcsim.sim.simulation import Trajectory

BY_NAME = {m.name: m for m in METRICS}


def _value(metrics, name):
    return BY_NAME[name].value(metrics)


def _trajectory(dt, n, **columns):
    t = np.arange(n) * dt
    out = {"time_s": t, **{c: np.zeros(n) for c in PLANT_COLUMNS}}
    out.update(columns)
    return Trajectory(out, False, None, "3dof")


def _tyre_force_amplitude(p: RigParameters, f_hz: float, amplitude_m: float, dof: int) -> float:
    """|k2'(z2 − w')| (3-DOF, eq. 2-4 with c3) or |k2(z2 − w)| (2-DOF, eq. 5) in the steady state of
    w = A sin ωt on the linear passive rig (no bump springs): (−ω²M + jωC + K)X = F·A."""
    w = 2 * math.pi * f_hz
    c, k1 = p.c_Ns_per_m, p.k1_N_per_m
    if dof == 3:
        k2, big_k, c3 = p.k2_tire_N_per_m, p.K_support_N_per_m, p.c3_table_Ns_per_m
        mass = np.diag([p.m1_kg, p.m2_kg, p.m3_kg])
        damping = np.array([[c, -c, 0], [-c, c, 0], [0, 0, c3]])
        stiffness = np.array([[k1, -k1, 0], [-k1, k1 + k2, -k2], [0, -k2, k2 + big_k]])
        x = np.linalg.solve(-w**2 * mass + 1j * w * damping + stiffness, np.array([0, 0, big_k * amplitude_m]))
        return abs(k2 * (x[1] - x[2]))
    k2 = p.k2_N_per_m
    mass = np.diag([p.m1_kg, p.m2_kg])
    damping = np.array([[c, -c], [-c, c]])
    stiffness = np.array([[k1, -k1], [-k1, k1 + k2]])
    x = np.linalg.solve(-w**2 * mass + 1j * w * damping + stiffness, np.array([0, k2 * amplitude_m]))
    return abs(k2 * (x[1] - amplitude_m))


@pytest.mark.parametrize("plant, duration_s, transient_s", [
    ("3dof", 20.0, 12.0), pytest.param("2dof", 12.0, 8.0, marks=pytest.mark.slow)])  # scipy's plant: 2 s
def test_dynamic_tyre_load_ratio_of_a_pure_sine_on_the_linear_passive_rig(plant, duration_s, transient_s):
    """RMS of the tyre force's variation / (m1 + m2)g = |F|/√2 / ((m1 + m2)g), |F| from the linear
    model's tyre-deflection gain. 0.3 mm at 4 Hz keeps |z1 − z2| inside the gap (linear). Tolerance
    2e-3: the window's inclusive last sample (≤ 1/800 of the mean square) plus the engine's O((ωh)²)
    ≈ 2e-4 and the transient left after the window's start (e^−9)."""
    config = build_config({"run": {"method": "C", "plant": plant, "duration_s": duration_s,
                                   "transient_s": transient_s},
                           "road": {"kind": "sine", "amplitude_m": 3e-4, "frequency_hz": 4.0}})
    m = run(config).metrics
    p = config.rig
    assert _value(m, "susp_peak_m") < p.a_m and _value(m, "bump_spring_time_fraction") == 0.0
    expected = _tyre_force_amplitude(p, 4.0, 3e-4, 3 if plant == "3dof" else 2) / math.sqrt(2) / (
        (p.m1_kg + p.m2_kg) * p.gravity_m_per_s2)
    assert _value(m, "dynamic_tyre_load_ratio") == pytest.approx(expected, rel=2e-3)


def test_tyre_force_is_the_tyre_springs_on_the_3dof_rig():
    """k2·tire_m is k2'(z2 − w'): the ratio equals the RMS of k2'(z2 − w') from the displacements."""
    config = build_config({"run": {"method": "B", "duration_s": 3.0, "transient_s": 1.0}, "road": {"kind": "random"}})
    result = run(config)
    c, p = result.trajectory.columns, result.params
    window = c["time_s"] >= 1.0 - 1e-9
    force = p.k2_tire_N_per_m * (c["z2_m"] - c["w_prime_m"])[window]
    expected = np.sqrt(np.mean(force**2)) / ((p.m1_kg + p.m2_kg) * p.gravity_m_per_s2)
    assert _value(result.metrics, "dynamic_tyre_load_ratio") == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("phase, closed_form", [(0.0, 0.5), (math.pi / 2, 1 / math.pi)])
def test_mean_power_and_energy_of_a_known_force_and_velocity(phase, closed_form):
    """u = F sin ωt, ż1 − ż2 = V sin(ωt + φ): mean |u v| = FV/2 (φ = 0, in phase), FV/π (φ = π/2);
    energy = mean power × window length. Over 50 whole periods of 4000 samples, the samples' mean is
    the integral's but for the kinks of |u v| at its zeros (O((f·Δt)²) ≈ 1e-6) and the inclusive last
    sample (≤ 1/200000): 1e-4."""
    dt, f, force, speed = 1e-4, 2.5, 40.0, 0.02
    n = 200001  # t = 0 … 20 s
    t = np.arange(n) * dt
    traj = _trajectory(dt, n, u_applied_N=force * np.sin(2 * np.pi * f * t),
                       vel_z1_m_per_s=speed * np.sin(2 * np.pi * f * t + phase), vel_z2_m_per_s=np.zeros(n))
    m = compute_metrics(traj, (0.0, 20.0), rig=RigParameters.default())
    assert _value(m, "mean_power_W") == pytest.approx(force * speed * closed_form, rel=1e-4)
    assert _value(m, "energy_J") == pytest.approx(force * speed * closed_form * 20.0, rel=1e-4)
    assert _value(m, "force_rms_N") == pytest.approx(force / math.sqrt(2), rel=1e-4)
    assert _value(m, "force_peak_N") == pytest.approx(force, rel=1e-6)


def test_bump_spring_time_fraction_and_travel_of_a_known_signal():
    """susp = B sin ωt: the time beyond ±a is 1 − (2/π)·asin(a/B) of it; RMS B/√2, peak B.
    Tolerance: a sample in 1000 per period (1e-3)."""
    p = RigParameters.default()
    dt, b = 1e-4, 3 * p.a_m
    n = 100001  # 10 s at 1 Hz: 10 periods, 10 000 samples each
    t = np.arange(n) * dt
    m = compute_metrics(_trajectory(dt, n, susp_m=b * np.sin(2 * np.pi * t)), (0.0, 10.0), rig=p)
    assert _value(m, "bump_spring_time_fraction") == pytest.approx(1 - 2 / math.pi * math.asin(1 / 3), abs=1e-3)
    assert _value(m, "susp_rms_m") == pytest.approx(b / math.sqrt(2), rel=1e-4)
    assert _value(m, "susp_peak_m") == pytest.approx(b, rel=1e-6)


def test_without_a_rig_the_scores_that_need_one_are_none():
    traj = _trajectory(0.01, 101, susp_m=np.full(101, 1e-3))
    m = compute_metrics(traj, (0.0, 1.0))
    assert _value(m, "dynamic_tyre_load_ratio") is None and _value(m, "bump_spring_time_fraction") is None
    assert _value(m, "energy_J") is None and _value(m, "susp_rms_m") == pytest.approx(1e-3)


def test_running_sums_give_the_scores_of_the_samples_to_rounding():
    """record=False (sweeps) against record=True: the means to 1e-12, peaks and the fraction exactly;
    the existing rows of METRICS unchanged by the new ones (the same values as before: rms_susp is
    susp_rms_m, rms_u force_rms_N)."""
    configs = [build_config({"run": {"method": m, "duration_s": 3.0, "transient_s": 1.0}, "road": road})
               for m in ("A", "C") for road in ({"kind": "sine", "amplitude_m": 2e-3}, {"kind": "bump"})]
    kept, summed = run_batch(configs), run_batch(configs, record=False)
    for a, b in zip(kept, summed, strict=True):
        for name in ("susp_peak_m", "force_peak_N", "bump_spring_time_fraction"):
            assert _value(a.metrics, name) == _value(b.metrics, name)
        for name in ("dynamic_tyre_load_ratio", "susp_rms_m", "force_rms_N", "mean_power_W", "energy_J"):
            assert _value(a.metrics, name) == pytest.approx(_value(b.metrics, name), rel=1e-12, abs=1e-300)
        assert _value(a.metrics, "susp_rms_m") == a.metrics["rms"]["susp"]
        assert _value(a.metrics, "force_rms_N") == a.metrics["rms"]["u"]


def test_a_diverged_run_has_no_scores():
    config = build_config({"run": {"method": "C", "duration_s": 1.0}, "road": {"kind": "sine"}})
    traj = _trajectory(0.01, 11)
    traj.diverged, traj.diverged_at_s = True, 0.1
    m = compute_metrics(traj, config.window_s, rig=config.rig)
    assert all(_value(m, name) is None for name in ("dynamic_tyre_load_ratio", "susp_peak_m", "energy_J"))


def test_chirp_road_follows_its_law():
    """scipy.signal.chirp's logarithmic sweep (an independent implementation) after the fade, to
    rounding; the instantaneous frequency (dφ/dt by central differences, O(dt²)) is f0·r^(t/T), then
    f1; the amplitude is A; w continuous at T."""
    from scipy.signal import chirp

    from qcsim.rig.roads import make_road

    road = make_road("chirp", amplitude_m=2e-3, f_start_hz=0.5, f_end_hz=15.0, sweep_s=20.0, fade_in_s=0.5)
    t = np.arange(0.0, 25.0, 1e-4)
    after = t >= 0.5
    sweep = after & (t <= 20.0)
    expected = 2e-3 * chirp(t, 0.5, 20.0, 15.0, method="logarithmic", phi=-90)
    assert np.max(np.abs(road(t)[sweep] - expected[sweep])) < 1e-12
    h = 1e-6
    inner = t[(t > 0.01) & (t < 24.99) & (np.abs(t - 20.0) > 1e-3)]
    f_numeric = (road.phase_at(inner + h) - road.phase_at(inner - h)) / (2 * h) / (2 * np.pi)
    f_closed = np.where(inner <= 20.0, 0.5 * 30.0 ** (inner / 20.0), 15.0)
    assert np.max(np.abs(f_numeric / f_closed - 1)) < 1e-6
    assert np.max(np.abs(road(t[after]))) == pytest.approx(2e-3, rel=1e-3)
    assert abs(road(20.0 + 1e-9) - road(20.0 - 1e-9)) < 1e-9
    assert road.max_frequency_hz == 15.0 and road.kinks_s() == (0.5, 20.0)


@pytest.mark.parametrize("settings, name", [({"f_end_hz": 0.4}, "road.f_end_hz"),
                                            ({"f_start_hz": -1.0}, "road.f_start_hz"),
                                            ({"sweep_s": 0.0}, "road.sweep_s"),
                                            ({"amplitude_m": 1.0}, "road.amplitude_m")])
def test_chirp_road_refuses_bad_settings(settings, name):
    from qcsim.rig.roads import make_road

    with pytest.raises(QcsimInputError) as e:
        make_road("chirp", **settings)
    assert str(e.value).startswith(name) and "\n" not in str(e.value)


def test_chirp_road_beyond_the_physics_nyquist_is_refused():
    with pytest.raises(QcsimInputError, match="road.f_end_hz"):
        build_config({"run": {"duration_s": 1.0}, "road": {"kind": "chirp", "f_end_hz": 2000.0}})
