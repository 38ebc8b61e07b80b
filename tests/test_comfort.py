"""ISO 2631-1 ride comfort: Wk against the standard's tabulated values, a_w of a steady sine,
VDV of a stationary signal against its closed form, MTVV and the comfort bands, in metrics.json,
sweeps and metrics-only batches."""

import numpy as np
import pytest

import qcsim
from qcsim.sim import comfort

# ISO 2631-1:1997 Table 3, Wk (band-limited), at the one-third-octave centres asked for.
TABULATED_WK = {1.0: 0.482, 2.0: 0.531, 4.0: 0.967, 8.0: 1.036, 16.0: 0.768}
DT = 0.01  # the rig's sampling period


@pytest.mark.parametrize("f", list(TABULATED_WK))
def test_wk_magnitude_against_the_standards_table(f):
    assert abs(comfort.wk(f)) == pytest.approx(TABULATED_WK[f], rel=0.01)  # measured within 0.2 %


@pytest.mark.parametrize("f", [1.0, 2.5, 4.0, 6.3, 12.5])
def test_a_w_of_a_steady_sine_is_its_rms_times_wk(f):
    t = np.arange(0, 40.0, DT)
    x = 1.3 * np.sin(2 * np.pi * f * t)
    mask = t >= 10.0  # after the weighting's start transient (its slowest pole is 0.4 Hz)
    result = comfort.iso2631(x, DT, mask)
    assert result["a_w_m_per_s2"] == pytest.approx(1.3 / np.sqrt(2) * abs(comfort.wk(f)), rel=0.005)
    assert result["crest_factor"] == pytest.approx(np.sqrt(2), rel=0.01)
    # MTVV, the largest 1 s running RMS: for a sine, mean sin² over T peaks at 1/2 + |sin ωT|/(2ωT)
    omega_T = 2 * np.pi * f * comfort.MTVV_WINDOW_S
    expected = result["a_w_m_per_s2"] * np.sqrt(1 + abs(np.sin(omega_T)) / omega_T)
    assert result["mtvv_m_per_s2"] == pytest.approx(expected, rel=0.002)


def test_vdv_of_a_stationary_sine_against_its_closed_form():
    """VDV = (∫ a_w⁴ dt)^¼ = (3/8 · A⁴ · T)^¼ for a weighted sine of amplitude A over T seconds."""
    f, amplitude, t = 4.0, 2.0, np.arange(0, 60.0, DT)
    mask = t >= 10.0
    result = comfort.iso2631(amplitude * np.sin(2 * np.pi * f * t), DT, mask)
    weighted_amplitude = amplitude * abs(comfort.wk(f))
    duration = mask.sum() * DT
    assert result["vdv_m_per_s1_75"] == pytest.approx((3 / 8 * weighted_amplitude ** 4 * duration) ** 0.25, rel=0.005)


def test_mtvv_sees_a_burst_that_a_w_averages_away():
    t = np.arange(0, 30.0, DT)
    x = 0.1 * np.sin(2 * np.pi * 5 * t) + np.where((t > 20) & (t < 21), 2.0 * np.sin(2 * np.pi * 5 * t), 0.0)
    result = comfort.iso2631(x, DT, t >= 10.0)
    assert result["mtvv_m_per_s2"] > 3 * result["a_w_m_per_s2"] and result["crest_factor"] > 5


def test_comfort_bands_overlap_as_the_standard_does():
    assert comfort.comfort_reactions(0.2) == ["not uncomfortable"]
    assert comfort.comfort_reactions(0.55) == ["a little uncomfortable", "fairly uncomfortable"]
    assert comfort.comfort_reactions(3.0) == ["extremely uncomfortable"]


def test_iso2631_in_metrics_json_sweeps_and_metrics_only_batches(tmp_path):
    settings = {"run": {"method": "B", "duration_s": 4.0, "transient_s": 1.0},
                "road": {"kind": "random", "rms_m": 1e-3, "seed": 2}}
    recorded = qcsim.run(settings).metrics["iso2631"]
    assert recorded["a_w_m_per_s2"] > 0 and recorded["comfort"] and recorded["vdv_m_per_s1_75"] > 0
    only = qcsim.run_batch([settings], record=False)[0].metrics["iso2631"]
    assert only == recorded  # the same acceleration samples, the same numbers
    summary = qcsim.sweep({"base": settings, "grid": {"road.seed": [0, 1]}}, tmp_path / "s", workers=1)
    assert summary["by_method"]["all"]["iso2631_a_w_m_per_s2"]["mean"] > 0
    assert "iso2631_vdv_m_per_s1_75" in (tmp_path / "s" / "results.csv").read_text().splitlines()[0]
