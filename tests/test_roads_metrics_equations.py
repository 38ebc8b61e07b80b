"""Roads (spectra as documented), metrics (closed forms) and the paper's matrices (eq. 1, 6-8)."""

import numpy as np
import pytest
from scipy.signal import welch

from qcsim.rig.equations import (CostWeights, linearisation_error, nonlinear_drift, performance_index,
                             state_matrices, suspension_force)
from qcsim.sim.metrics import acceleration_psd, compute_metrics, rms
from qcsim.rig.params import RigParameters
from qcsim.rig.roads import BumpRoad, CsvRoad, Iso8608Road, RandomRoad, SineRoad
from qcsim.sim.simulation import Trajectory


def test_random_road_rms_and_flat_band_limited_spectrum():
    road = RandomRoad(rms_m=2e-3, bandwidth_hz=5.0, seed=1, fade_in_s=0.0)
    fs = 100.0
    t = np.arange(0, road.period_s, 1 / fs)
    w = road(t)
    assert rms(w) == pytest.approx(2e-3, rel=1e-12)  # exact over one period
    f, p = welch(w, fs=fs, nperseg=2048)
    in_band = p[(f > 0.5) & (f < 4.5)]
    expected = 2e-3 ** 2 / 5.0
    assert np.mean(in_band) == pytest.approx(expected, rel=0.05)   # flat level rms²/B
    assert np.max(p[f > 6.0]) < 1e-3 * expected                     # nothing above B


def test_iso8608_class_slope_and_level():
    # 1000 components over 200 s: slope within 0.003 of -2 and level within 0.3 % (seeds 2-4), far
    # inside the tolerances below, at a tenth of the cost of 4000 over 400 s (a direct sum each)
    road = Iso8608Road(road_class="C", speed_m_per_s=10.0, seed=2, fade_in_s=0.0, n_components=1000)
    fs = 64.0  # above twice the road's highest frequency, v·n_max = 28.3 Hz: nothing aliases into the band
    t = np.arange(0, 200, 1 / fs)
    f, p = welch(road(t), fs=fs, nperseg=2048)
    band = (f > 1.0) & (f < 20.0)
    slope = np.polyfit(np.log(f[band]), np.log(p[band]), 1)[0]
    assert slope == pytest.approx(-2.0, abs=0.1)  # G_d ∝ n^-2
    # Temporal PSD G(f) = G_d(n)/v with n = f/v; class C: G_d(n0) = 256e-6 m³.
    expected = 256e-6 * ((f[band] / 10.0) / 0.1) ** -2 / 10.0
    assert np.median(p[band] / expected) == pytest.approx(1.0, rel=0.1)


def test_sine_bump_and_csv_roads():
    t = np.array([0.0, 0.25, 1.0, 1.0625])
    np.testing.assert_allclose(SineRoad(amplitude_m=1e-3, frequency_hz=1.0, fade_in_s=0)(t),
                               [0, 1e-3, 0, 1e-3 * np.sin(2 * np.pi * 1.0625)], atol=1e-18)
    bump = BumpRoad(height_m=4e-3, duration_s=0.2, start_s=1.0)
    np.testing.assert_allclose(bump(np.array([0.5, 1.1, 1.2, 2.0])), [0, 4e-3, 0, 0], atol=1e-18)


def test_csv_road_interpolates(tmp_path):
    path = tmp_path / "r.csv"
    path.write_text("t_s,w_m\n0,0\n1,0.002\n2,0\n")
    road = CsvRoad(str(path))
    np.testing.assert_allclose(road(np.array([0.5, 1.0, 1.5])), [1e-3, 2e-3, 1e-3])
    assert road.end_s == 2.0


def _trajectory(t, **signals):
    columns = {"time_s": t}
    for name in ("acc_z1_m_per_s2", "vel_z1_m_per_s", "z1_m", "susp_m", "tire_m", "u_applied_N", "vel_z2_m_per_s"):
        columns[name] = signals.get(name, np.zeros_like(t))
    return Trajectory(columns, False, None, "test")


def test_rms_j_and_psd_closed_forms():
    t = np.arange(0, 10.0 + 1e-9, 0.01)
    acc = 3.0 * np.sin(2 * np.pi * 4.0 * t)
    vel = 0.1 * np.cos(2 * np.pi * 2.0 * t)
    u = np.full_like(t, 50.0)
    tr = _trajectory(t, acc_z1_m_per_s2=acc, vel_z1_m_per_s=vel, u_applied_N=u)
    m = compute_metrics(tr, (0.0, 9.99))
    assert m["rms"]["acc_z1"] == pytest.approx(3.0 / np.sqrt(2), rel=1e-9)
    assert m["rms"]["u"] == 50.0
    w = CostWeights()
    assert m["J"] == pytest.approx(w.q1 * 0.1 ** 2 / 2 + w.r * 50.0 ** 2, rel=1e-9)
    f, p = acceleration_psd(tr, (0.0, 10.0))
    assert f[np.argmax(p)] == pytest.approx(4.0, abs=0.2)
    # Parseval: the PSD integrates to the mean square.
    assert np.trapezoid(p, f) == pytest.approx(4.5, rel=0.02)


def test_Q_of_eq8_reproduces_the_weighted_sum():
    w = CostWeights(q1=1.3, q2=0.2, q3=0.05, q4=0.7, r=1e-6)
    x = np.random.default_rng(0).normal(size=(50, 5))
    dz1, z1, dz2, z2, road = x.T
    direct = w.q1 * dz1 ** 2 + w.q2 * (z1 - z2) ** 2 + w.q3 * dz2 ** 2 + w.q4 * (z2 - road) ** 2
    np.testing.assert_allclose(np.einsum("ni,ij,nj->n", x, w.Q(), x), direct, rtol=1e-12)
    assert performance_index(dz1, z1 - z2, dz2, z2 - road, np.zeros(50), w) == pytest.approx(direct.mean())


def test_A_is_the_jacobian_of_F_inside_the_gap_and_dF_is_the_bump_force():
    p = RigParameters.default()
    A, b, d = state_matrices(p)
    x0 = np.array([0.01, 2e-4, -0.02, 1e-4, 5e-5])  # |z1 − z2| < a
    eps = 1e-9
    jac = np.column_stack([(nonlinear_drift(x0 + eps * e, p) - nonlinear_drift(x0 - eps * e, p)) / (2 * eps)
                           for e in np.eye(5)])
    np.testing.assert_allclose(jac, A, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(linearisation_error(x0, p), 0.0, atol=1e-12)
    x = np.array([0.0, 3e-3, 0.0, 0.0, 0.0])  # beyond the gap: ΔF = k1'(δ − a)·[−1/m1, 0, 1/m2, 0, 0]
    bump = p.k1_bump_N_per_m * (3e-3 - p.a_m)
    np.testing.assert_allclose(linearisation_error(x, p), [-bump / p.m1_kg, 0, bump / p.m2_kg, 0, 0], rtol=1e-12)
    assert float(suspension_force(3e-3, p)) == pytest.approx(p.k1_N_per_m * 3e-3 + bump)
    np.testing.assert_array_equal(b, [1 / p.m1_kg, 0, -1 / p.m2_kg, 0, 0])
    np.testing.assert_array_equal(d, [0, 0, 0, 0, 1])
    assert p.k2_N_per_m == pytest.approx(120e3 * 100e3 / 220e3)


@pytest.mark.parametrize("chunk", [20_000, 1000])
def test_harmonic_sum_equals_the_direct_sum(monkeypatch, chunk):
    """Both of harmonic_sum's paths (one inverse FFT of a short period, tiled; Bluestein's chirp
    z-transform chunk by chunk) against Σ c_k e^{2πi kj/m} summed directly (complex128, phases
    reduced in integers): to 1e-13 of Σ|c_k|, for fewer points than components, more, several
    periods, several chunks and components past the grid's Nyquist (aliasing included)."""
    from qcsim.rig import roads

    monkeypatch.setattr(roads, "CHUNK_POINTS", chunk)
    rng = np.random.default_rng(1)
    for m, n_coeffs, count in ((4000, 1001, 300), (4000, 11, 9000), (500, 900, 200), (999, 700, 2500),
                               (10 ** 6, 1001, 2300), (10 ** 6, 11, 25)):
        c = rng.normal(size=n_coeffs) + 1j * rng.normal(size=n_coeffs)
        j, k = np.arange(count)[:, None], np.arange(n_coeffs)[None, :]
        direct = (np.exp(2j * np.pi * ((j * k) % m) / m) @ c).real
        np.testing.assert_allclose(roads.harmonic_sum(c, m, count), direct, rtol=0, atol=1e-13 * np.abs(c).sum())


def test_a_random_roads_values_do_not_depend_on_the_grids_length():
    """A shorter run's road is a longer one's first points, bit for bit: on the control ticks (one
    inverse FFT of the period) and at the physics step (chunks of the chirp z-transform, the last
    padded)."""
    road = RandomRoad(rms_m=1e-3, seed=5)
    for t in (np.arange(4501) * 0.01, (np.arange(45_000) + 0.5) * 5e-4):
        for short in (1501, 20_000, 25_000):
            if short < len(t):
                np.testing.assert_array_equal(road(t[:short]), road(t)[:short])


def test_harmonic_sum_keeps_small_plans_only(monkeypatch):
    """A chunk plan is kept for the next rig of a batch, one beyond PLAN_CACHE_POINTS is not (a road
    of 10⁷ components would hold half a gigabyte a plan); both give the same bits."""
    from qcsim.rig import roads

    c = np.random.default_rng(2).normal(size=301) + 0j
    roads._chirp_plan.cache_clear()
    kept = roads.harmonic_sum(c, 10 ** 6, 700)
    assert roads._chirp_plan.cache_info().currsize == 1
    monkeypatch.setattr(roads, "PLAN_CACHE_POINTS", 1000)
    np.testing.assert_array_equal(roads.harmonic_sum(c, 10 ** 6, 700), kept)
    np.testing.assert_array_equal(roads.harmonic_sum(c, 10 ** 6 + 1, 700), roads.harmonic_sum(c, 10 ** 6 + 1, 700))
    assert roads._chirp_plan.cache_info().currsize == 1


def test_random_road_fft_path_equals_the_direct_sum():
    """On a uniform grid the random road is harmonic_sum's; it must equal Σ a_k cos(...) to rounding."""
    from qcsim.rig.roads import _fade

    road = RandomRoad(rms_m=1e-3, seed=5)
    for t in ((np.arange(40000) + 0.5) * 5e-4, np.arange(0.0, 450.0, 0.01)):  # midpoints; past two periods
        assert road._on_fft_grid(t) is not None
        some = np.r_[0:500, 500:len(t):7]  # the fade, then every 7th point: the direct sum is O(points × components)
        direct = road._multisine(t[some]) * _fade(t[some], road.fade_in_s)
        np.testing.assert_allclose(road(t)[some], direct, rtol=0, atol=1e-12 * np.max(np.abs(direct)))
    irregular = np.sort(np.random.default_rng(0).uniform(0, 10, 500))
    assert road._on_fft_grid(irregular) is None


def test_random_road_fft_path_only_on_or_near_the_grid_it_sums():
    """harmonic_sum gives the road at g_j = t0 + jP/m. A grid that is that one to a few ulps takes it
    as it is, however late and fine (a 1e-5 s step 3000 s in: the whole-number test on P/step was
    once absolute and sent it to the direct sum, ~100× slower). A grid near it (wobbling by 5e-10 of
    its step, a step 2e-12 off, a step written as a rounded decimal) takes it with the first-order
    correction w'(g)(t − g): the FFT path once gave such grids values ~1e-9 of the RMS off, silently.
    Farther grids, and a step of 2P (m would be 0), get the direct sum, bit for bit. Tolerances: the
    direct sum's own rounding of 2πft, ~1e-13 of the RMS at t of tens of seconds and ~1e-11 at 3000 s."""
    from qcsim.rig.roads import _fade

    road = RandomRoad(rms_m=1e-3, seed=5)

    def direct(t):
        return road._multisine(t) * _fade(t, road.fade_in_s)

    late = (np.arange(3000 * 10 ** 5, 3000 * 10 ** 5 + 200_000) + 0.5) * 1e-5
    assert road._on_fft_grid(late) is not None
    some = np.arange(0, len(late), 997)
    np.testing.assert_allclose(road(late)[some], direct(late[some]), rtol=0, atol=1e-10 * road.rms_m)
    t = (np.arange(4000) + 0.5) * 5e-4
    wobbling = t + np.random.default_rng(1).uniform(-1, 1, len(t)) * 5e-4 * 5e-10
    rounded = (np.arange(60_000) + 0.5) * 0.000333333333333  # P/h = 600000.0000006
    for near in (wobbling, t * (1 + 2e-12), rounded):
        assert road._on_fft_grid(near) is not None
        some = np.arange(0, len(near), max(1, len(near) // 500))
        np.testing.assert_allclose(road(near)[some], direct(near[some]), rtol=0, atol=1e-12 * road.rms_m)
    shaky = t + np.random.default_rng(2).uniform(-1, 1, len(t)) * 1e-7
    for far in (t * (1 + 1e-6), shaky, np.arange(64) * 2 * road.period_s):
        assert road._on_fft_grid(far) is None
        np.testing.assert_array_equal(road(far), direct(far))
    for bad in (np.where(np.arange(len(t)) == 99, np.nan, t), np.full(len(t), 1.0), t[::-1], t * 1e-320):
        assert road._on_fft_grid(bad) is None
