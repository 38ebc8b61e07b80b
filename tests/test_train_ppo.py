"""scripts/train_ppo.py: its evaluation is qcsim's (a zero policy is Method C's run, bit for bit;
A and B are the reproduction's runs), and its --quick mode trains and compares (needs the rl extra)."""

import json
import pathlib
import runpy

import pytest

pytest.importorskip("gymnasium")

import qcsim  # noqa: E402

SCRIPT = pathlib.Path(__file__).resolve().parents[1] / "scripts" / "train_ppo.py"
ROAD = {"kind": "random", "bandwidth_hz": 5.0, "rms_m": 1e-3, "seed": 0}


def _script():
    return runpy.run_path(str(SCRIPT), run_name="qcsim_script")


def test_a_zero_policy_evaluates_as_method_c_and_a_b_as_qcsim_run():
    window = (0.5, 2.0)
    table = _script()["evaluate"](lambda obs: [0.0], {"random": ROAD}, window)["random"]
    run = {"transient_s": window[0], "duration_s": window[1]}
    for method, key in (("C", "PPO"), ("A", "A"), ("B", "B")):
        assert table[key] == qcsim.run({"run": {**run, "method": method}, "road": ROAD}).metrics["rms"]["acc_z1"]


@pytest.mark.slow
def test_quick_trains_and_compares_on_both_roads(capsys):
    pytest.importorskip("stable_baselines3", reason="stable-baselines3 is not installed (the rl extra: "
                                                    "pip install -e '.[rl]')")
    summary = _script()["main"](["--quick", "--nthread", "0"])
    assert summary["steps"] >= 2048 and set(summary["acc_z1_rms_m_per_s2"]) == {"sine", "random"}
    for row in summary["acc_z1_rms_m_per_s2"].values():
        assert row["PPO"] is not None and row["PPO"] > 0 and row["B"] < row["A"]  # B beats A, as in Tables 1-2
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1]) == summary
