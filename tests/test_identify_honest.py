"""`qcsim identify` never misleads (issue 22): the delay searched over whole control periods with
the other parameters fitted at each, several starts where friction makes the cost non-smooth, and
a verdict (`fit_quality`) from the residuals; a fit that does not explain the data warns, exits 1
and gives no intervals.

The issue's case: data of a closed-loop Method B run with c = 150 N s/m, d = 30 ms and 8 N of pole
friction, fitted for all three from the MJCF's 100 N s/m, 40 ms and no friction. Before: c = 539,
d = 0, residuals 6-26 % of the signals' RMS, no warning."""

import csv
import json

import numpy as np
import pytest

import qcsim
from conftest import run_cli
from qcsim.rig.params import RigParameters
from qcsim.studies import identify as ident

TRUE = {"c_Ns_per_m": 150.0, "delay_s": 0.03, "pole_friction_z1_N": 8.0}


def _closed_loop_b(path, rig, duration_s):
    """A Method B run on the default (sine) road written as identify's data (trajectory.csv's columns)."""
    result = qcsim.run({"run": {"method": "B", "duration_s": duration_s}, "rig": rig})
    columns = dict(result.trajectory)
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(columns)
        writer.writerows(zip(*columns.values(), strict=True))
    return path


@pytest.mark.slow
def test_the_issues_case_recovers_damping_delay_and_friction(tmp_path):
    """0.5 s of the issue's data, delays 0-4 periods searched. Noise-free, so what is left is the
    road spline's error (relative residuals ~1e-5): c and the friction within 0.1 %, d exactly
    3 periods, fit good. (0.5 s, not 1.5: the same verdict and the estimates as close, c within
    2e-5, in 6 s of CPU instead of 15.)"""
    data = ident.read_data(_closed_loop_b(tmp_path / "b.csv", TRUE, 0.5))
    result = ident.identify(data, ["c_Ns_per_m", "delay_s", "pole_friction_z1_N"], max_delay_periods=4)
    assert result.fit_quality == "good" and result.intervals_meaningful and result.verdict is None
    assert result.estimates["c_Ns_per_m"] == pytest.approx(150.0, rel=1e-3)
    assert result.estimates["pole_friction_z1_N"] == pytest.approx(8.0, rel=1e-3)
    assert result.estimates["delay_s"] == pytest.approx(0.03, abs=1e-12)
    assert all(result.intervals[n] is not None for n in result.names)
    assert max(result.relative_residual.values()) < ident.GOOD_FIT_RESIDUAL
    # the profile: every delay searched, its minimum at 3
    assert list(result.delay_profile) == list(range(5)) and min(result.delay_profile, key=result.delay_profile.get) == 3
    assert len(result.search["starts"]) == 1 + len(ident.FRICTION_STARTS)


@pytest.mark.slow
def test_a_fit_the_model_cannot_explain_is_poor_exits_1_and_has_no_intervals(tmp_path):
    """The issue's rig (friction, 30 ms) fitted for c alone, the delay held at the MJCF's wrong 40 ms
    and no friction: no c explains these data."""
    _closed_loop_b(tmp_path / "b.csv", TRUE, 1.5)
    proc = run_cli("identify", "--data", "b.csv", "--fit", "c_Ns_per_m", "--max-iter", "3", "--out", "fit",
                   cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr
    assert "qcsim: warning: the fit does not explain the data" in proc.stderr
    assert "no interval: the fit does not explain the data" in proc.stdout and "fit quality: poor" in proc.stdout
    doc = json.loads((tmp_path / "fit" / "identify.json").read_text())
    assert doc["fit_quality"] == "poor" and doc["intervals_meaningful"] is False
    assert doc["intervals"] == {"c_Ns_per_m": None} and doc["estimates"]["c_Ns_per_m"] is not None
    assert "no intervals" in doc["verdict"]
    assert max(doc["relative_residual"].values()) > ident.GOOD_FIT_RESIDUAL


def _result(ratio, *, top=False):
    return ident.Identification(("c_Ns_per_m",), {"c_Ns_per_m": 1.0}, {"c_Ns_per_m": (0.9, 1.1)},
                                {"c_Ns_per_m": True}, {"z1_m": ratio}, {"z1_m": ratio}, 0.0, 1, np.zeros((1, 2)),
                                search={"delay_at_top_of_range": top, "delays_periods": [0, 8]})


@pytest.mark.parametrize("ratio, top, quality", [(0.049, False, "good"), (0.051, False, "poor"),
                                                 (0.01, True, "poor")])
def test_the_verdict_follows_its_stated_thresholds(ratio, top, quality):
    result = _result(ratio, top=top)
    ident.judge(result)
    assert result.fit_quality == quality
    assert (result.intervals["c_Ns_per_m"] is None) == (quality == "poor") and result.intervals_meaningful == (
        quality == "good")


def test_the_delay_is_searched_in_whole_periods():
    base = RigParameters.default()
    assert list(ident.delay_range(base)) == list(range(2 * base.delay_periods + 1))
    assert list(ident.delay_range(base, 3)) == [0, 1, 2, 3]
    assert ident.shifted_commands([1.0, 2.0, 3.0], 2).tolist() == [0.0, 0.0, 1.0]


def test_shifted_commands_on_a_rig_without_delay_are_the_delayed_replay_bit_for_bit():
    """What lets every delay run as rigs of one batch: for l >= 1 the same bits as the rig's own
    delay line, every signal, every sample."""
    n = 60
    t = np.arange(n) * 0.01
    data = ident.Measured(t, 1e-3 * np.sin(2 * np.pi * 3 * t), 20 * np.sin(2 * np.pi * 2 * t),
                          {"z1_m": np.zeros(n), "z2_m": np.zeros(n), "acc_z1_m_per_s2": np.zeros(n)})
    base = RigParameters.default()
    candidates = [{"delay_s": lag * 0.01, "pole_friction_z1_N": 3.0} for lag in (1, 2, 5)]
    shifted = ident.simulate_candidates(base, data, candidates, nthread=0)
    for k, c in enumerate(candidates):
        assert np.array_equal(shifted[k], ident.simulate_candidates(base, data, [c], nthread=0, shift=False)[0])


def test_the_starts_are_deterministic_and_only_where_friction_is_fitted(tmp_path):
    n = 30
    data = ident.Measured(np.arange(n) * 0.01, np.zeros(n), np.full(n, 4.0), {"z1_m": np.zeros(n)})
    base = RigParameters.default()
    assert ident.starts(base, data, ["c_Ns_per_m"]).shape == (1, 1)
    a = ident.starts(base, data, ["c_Ns_per_m", "pole_friction_z1_N"])
    assert np.array_equal(a, ident.starts(base, data, ["c_Ns_per_m", "pole_friction_z1_N"])) and a.shape == (3, 2)
    assert a[1:, 1].tolist() == pytest.approx([0.25 * 4.0, 1.0 * 4.0])  # × the RMS commanded force
