"""Metrics that fit the road: a single event (bump, CSV road) gets peaks, travel, time on the bump
springs and settling time, its window includes the event; a rough ISO 8608 road warns when the
suspension lives far beyond the bump-spring gap."""

import numpy as np
import pytest

import qcsim
from qcsim.sim.metrics import event_metrics


def test_event_metrics_against_a_known_decay():
    """|z̈1| = e^(−t/τ)|sin(ωt)| peaks near the start and last exceeds 5 % of its peak at about
    τ·ln(20) (to within a half period, where |sin| is largest)."""
    dt, tau, omega = 0.001, 0.3, 2 * np.pi * 5
    t = np.arange(0, 5, dt)
    acc = np.exp(-t / tau) * np.sin(omega * t)
    susp = 2e-3 * np.exp(-t / tau) * np.cos(omega * t)
    result = event_metrics(t, acc, susp, 0.5 * susp, np.ones_like(t, bool), gap_m=1e-3)
    peak = np.max(np.abs(acc))
    assert result["peak_acc_z1_m_per_s2"] == pytest.approx(peak)
    first = t[np.argmax(np.abs(acc) > 0.05 * peak)]
    assert result["settling_time_s"] + first == pytest.approx(tau * np.log(20 * peak), abs=0.5 * np.pi / omega)
    assert result["max_susp_travel_m"] == pytest.approx(2e-3) and result["peak_tire_m"] == pytest.approx(1e-3)
    assert result["bump_springs_engaged"] and 0 < result["time_beyond_gap_s"] < tau * np.log(2) + 0.1


def test_a_bump_run_reports_its_event_in_every_path(tmp_path):
    settings = {"run": {"method": "A", "duration_s": 4.0}, "road": {"kind": "bump", "height_m": 5e-3}}
    result = qcsim.run(settings)
    m = result.metrics
    assert m["window_s"][0] == 0.0  # the default window holds the bump at 1 s
    event = m["event"]
    acc = np.abs(result.trajectory["acc_z1_m_per_s2"])
    assert event["peak_acc_z1_m_per_s2"] == pytest.approx(acc.max())
    assert event["bump_springs_engaged"] and event["time_beyond_gap_s"] > 0
    assert 0 < event["settling_time_s"] < 3.0
    assert qcsim.run_batch([settings], record=False)[0].metrics["event"] == event  # metrics-only batches too
    assert "event" not in qcsim.run({"run": {"duration_s": 2.0}}).metrics  # a stationary road has none


def test_a_rough_iso8608_road_warns_about_the_gap():
    # 500 components (of the default 2000): the same spectrum level, a quarter of the direct sum's cost
    with pytest.warns(qcsim.QcsimWarning, match="times the bump-spring gap"):  # the API says it as it runs
        rough = qcsim.run({"run": {"duration_s": 4.0}, "road": {"kind": "iso8608", "road_class": "B",
                                                                 "speed_m_per_s": 15.0, "n_components": 500}})
    warnings = rough.metrics["warnings"]
    assert any("times the bump-spring gap" in w for w in warnings)
    smooth = qcsim.run({"run": {"duration_s": 4.0}, "road": {"kind": "iso8608", "road_class": "A", "speed_m_per_s": 2.0,
                                                              "n_components": 500}})
    assert not any("bump-spring gap" in w for w in smooth.metrics["warnings"])
