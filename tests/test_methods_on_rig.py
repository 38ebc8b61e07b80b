"""Methods A, B, C, D on the 3-DOF MuJoCo rig with the default settings, and on the 2-DOF model.

Roads: the 4 Hz sine at 2 mm and the 5 Hz random road at 1 mm RMS (amplitudes Assumed: the
paper does not print them; `qcsim reproduce` calibrates them). Measured at the defaults (sampled-data LQ
at the printed r = 1e-8, table damping 47.8 N s/m), body acceleration RMS in m/s²:
sine A 1.41, B 0.726, C 1.53, D 1.13; random A 0.622, B 0.216, C 1.50, D 0.558.
"""

import numpy as np
import pytest

from qcsim.sim.config import build_config
from qcsim.sim.batch import run_batch
from qcsim.sim.batch import run

ROADS = {"sine": {"kind": "sine", "amplitude_m": 2e-3}, "random": {"kind": "random", "rms_m": 1e-3}}


@pytest.fixture(scope="module")
def rig_runs():
    # One batch: the same engine as eight single runs, bit for bit (test_batch), on both cores.
    keys = [(road_name, method) for road_name in ROADS for method in "ABCD"]
    configs = [build_config({"run": {"method": m, "duration_s": 20.0}, "road": ROADS[r]}) for r, m in keys]
    return dict(zip(keys, run_batch(configs, nthread=2), strict=True))


@pytest.mark.slow
@pytest.mark.parametrize("road", list(ROADS))
def test_all_methods_run_20_s_without_diverging(rig_runs, road):
    for method in "ABCD":
        result = rig_runs[road, method]
        rms = result.metrics["rms"]
        print(f"{road} {method}: " + ", ".join(f"{k} {v:.4g}" for k, v in rms.items())
              + f", J {result.metrics['J']:.4g}")
        assert not result.metrics["diverged"], (road, method, result.metrics["diverged_at_s"])
        assert len(result.trajectory.time_s) == 2001


@pytest.mark.slow
@pytest.mark.parametrize("road", list(ROADS))
def test_sliding_mode_A_beats_passive_on_body_acceleration(rig_runs, road):
    assert rig_runs[road, "A"].metrics["rms"]["acc_z1"] < rig_runs[road, "C"].metrics["rms"]["acc_z1"]


@pytest.mark.slow
@pytest.mark.parametrize("road", list(ROADS))
def test_lq_B_beats_passive_on_body_acceleration(rig_runs, road):
    assert rig_runs[road, "B"].metrics["rms"]["acc_z1"] < 0.6 * rig_runs[road, "C"].metrics["rms"]["acc_z1"]


@pytest.mark.slow
def test_controller_signals_are_recorded(rig_runs):
    columns = rig_runs["sine", "A"].trajectory.columns
    for name in ("s", "u_E_N", "w_hat_m", "xhat_vel_z1_m_per_s", "xhat_z1_m", "xhat_vel_z2_m_per_s", "xhat_z2_m",
                 "xhat_w_m", "u_command_N", "u_applied_N"):
        assert name in columns and np.all(np.isfinite(columns[name]))
    assert np.std(columns["w_hat_m"]) > 0.5 * np.std(columns["road_w_m"])  # the observer tracks the road


@pytest.mark.parametrize("method", "ABD")
def test_methods_run_on_the_reduced_2dof_plant(method):
    config = build_config({"run": {"method": method, "plant": "2dof", "duration_s": 4.0, "transient_s": 2.0},
                           "road": ROADS["random"]})
    result = run(config)
    assert not result.metrics["diverged"] and result.trajectory.plant == "2dof"
    assert result.metrics["rms"]["u"] > 0
