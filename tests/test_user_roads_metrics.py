"""Users' roads and metrics named by a SPEC (qcsim.sim.user_code), against independent answers: a
user's road equal to the built-in sine gives its metrics bit for bit, a user's RMS metric equals the
built-in RMS; through settings, the command line, the API, sweeps, settings.toml and the Gym
environment; every failure of the user's code one line naming the SPEC."""

import csv
import json

import numpy as np
import pytest

import qcsim
from conftest import run_cli
from qcsim.errors import QcsimInputError
from qcsim.outputs.toml_writer import to_toml
from qcsim.sim.config import build_config, load_toml, settings_tables
from qcsim.sim.batch import run

RUN = {"duration_s": 1.0, "transient_s": 0.3}
USER_CODE = '''
import numpy as np

class Sine:
    """The built-in sine road written again (qcsim.rig.roads.SineRoad's formula)."""

    def __init__(self, amplitude_m=1e-3, frequency_hz=4.0, fade_in_s=0.5):
        self.a, self.f, self.fade = amplitude_m, frequency_hz, fade_in_s
        self.bandwidth_hz = frequency_hz

    def w_m(self, t_s):
        x = np.clip(t_s / self.fade, 0.0, 1.0)
        return self.a * np.sin(2 * np.pi * self.f * t_s) * (0.5 - 0.5 * np.cos(np.pi * x))

def rms_acc(trajectory):
    return {"my_rms_acc": float(np.sqrt(np.mean(np.square(trajectory["acc_z1_m_per_s2"]))))}

def span(trajectory):
    t = trajectory["time_s"]
    return {"first_s": t[0], "last_s": t[-1]}

def raises(**options):
    raise RuntimeError("no road today")

def no_w(**options):
    return object()

def nan_road(**options):
    class R:
        bandwidth_hz = 4.0
        def w_m(self, t):
            return np.where(t > 0.5, np.nan, 0.0)
    return R()

def words(trajectory):
    return {"verdict": "good"}

def clash(trajectory):
    return {"rms_acc_z1": 1.0}

def not_a_dict(trajectory):
    return [1.0]
'''


@pytest.fixture
def mine(tmp_path):
    path = tmp_path / "mine.py"
    path.write_text(USER_CODE)
    return str(path)


def test_a_user_sine_road_gives_the_builtin_metrics_bit_for_bit(mine):
    builtin = run(build_config({"run": RUN, "road": {"kind": "sine", "amplitude_m": 2e-3}})).metrics
    user = run(build_config({"run": RUN, "road": {"kind": f"{mine}:Sine", "options": {"amplitude_m": 2e-3}}})).metrics
    assert json.dumps(user) == json.dumps(builtin)


def test_a_user_rms_metric_equals_the_builtin_rms(mine):
    m = run(build_config({"run": {**RUN, "method": "A"},
                          "metrics": {"extra": [f"{mine}:rms_acc", f"{mine}:span"]}})).metrics
    assert m["extra"]["my_rms_acc"] == m["rms"]["acc_z1"]
    assert m["extra"]["first_s"] == pytest.approx(0.3) and m["extra"]["last_s"] == pytest.approx(1.0)  # the window


def test_the_api_takes_python_objects_and_settings_toml_reruns_bit_for_bit(tmp_path, mine):
    import importlib.util

    spec = importlib.util.spec_from_file_location("mine_module", mine)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    direct = qcsim.run({"run": RUN, "road": {"kind": module.Sine}, "metrics": {"extra": [module.rms_acc]}})
    assert direct.metrics["extra"]["my_rms_acc"] == direct.metrics["rms"]["acc_z1"]
    config = build_config({"run": RUN, "road": {"kind": f"{mine}:Sine", "options": {"frequency_hz": 3.0}},
                           "metrics": {"extra": [f"{mine}:rms_acc"]}})
    path = tmp_path / "settings.toml"
    path.write_text(to_toml(settings_tables(config)))
    again = build_config(load_toml(path))
    assert again.road == config.road and again.metrics == config.metrics
    assert json.dumps(run(again).metrics) == json.dumps(run(config).metrics)


def test_the_command_line_takes_road_and_metric(tmp_path, mine):
    proc = run_cli("run", "--road", f"{mine}:Sine", "--metric", f"{mine}:rms_acc", "--duration", "1",
                   "--out", "out", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert doc["road"]["kind"] == f"{mine}:Sine" and doc["extra"]["my_rms_acc"] == doc["rms"]["acc_z1"]
    assert "my_rms_acc" in proc.stdout
    rerun = run_cli("run", "--config", "out/settings.toml", "--out", "again", cwd=tmp_path)
    assert rerun.returncode == 0, rerun.stderr
    assert (tmp_path / "again" / "metrics.json").read_bytes() == (tmp_path / "out" / "metrics.json").read_bytes()
    refused = run_cli("run", "--road", f"{mine}:Sine", "--frequency", "3", "--out", "x", cwd=tmp_path)
    assert refused.returncode == 2 and "--frequency" in refused.stderr and len(refused.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("settings, words", [
    ({"road": {"kind": "{mine}:raises"}}, ["road.kind", "RuntimeError: no road today"]),
    ({"road": {"kind": "{mine}:no_w"}}, ["road.kind", "w_m(t_s)"]),
    ({"road": {"kind": "{mine}:nan_road"}}, ["road.kind", "finite", "t = 0.51"]),
    ({"road": {"kind": "{mine}:Sine", "options": {"frequency_hz": 5000.0}}}, ["road.bandwidth_hz", "Nyquist"]),
    ({"road": {"kind": "{mine}:Sine", "speed": 3}}, ["road.speed", "options"]),
    ({"road": {"kind": "{mine}:Missing"}}, ["road.kind", "Missing is missing"]),
    ({"metrics": {"extra": ["{mine}:words"]}}, ["metrics.extra", "finite numbers", "verdict"]),
    ({"metrics": {"extra": ["{mine}:clash"]}}, ["metrics.extra", "rms_acc_z1 is a built-in"]),
    ({"metrics": {"extra": ["{mine}:rms_acc", "{mine}:rms_acc"]}}, ["metrics.extra", "each metric SPEC once"]),
    ({"metrics": {"extra": ["{mine}:not_a_dict"]}}, ["metrics.extra", "dict of name: number"]),
    ({"metrics": {"color": 1}}, ["metrics.color", "extra"]),
])
def test_failures_are_one_line_naming_the_spec(mine, settings, words):
    text = json.loads(json.dumps(settings).replace("{mine}", mine))
    with pytest.raises(QcsimInputError) as caught:
        run(build_config({"run": RUN, **text}))
    message = str(caught.value)
    assert "\n" not in message and all(w in message for w in words), message


def test_two_metrics_with_one_name_clash(tmp_path, mine):
    other = tmp_path / "other.py"
    other.write_text("def rms_acc(trajectory):\n    return {'my_rms_acc': 0.0}\n")
    with pytest.raises(QcsimInputError, match="another user metric"):
        run(build_config({"run": RUN, "metrics": {"extra": [f"{mine}:rms_acc", f"{other}:rms_acc"]}}))


def test_a_sweep_writes_user_metrics_as_columns_and_summarises_them(tmp_path, mine):
    plan = {"base": {"run": RUN, "road": {"kind": f"{mine}:Sine"}, "metrics": {"extra": [f"{mine}:rms_acc"]}},
            "grid": {"run.method": ["A", "C"]}}
    summary = qcsim.sweep(plan, tmp_path / "sw", workers=1)
    with open(tmp_path / "sw" / "results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["my_rms_acc"] for r in rows] == [r["rms_acc_z1"] for r in rows] and len(rows) == 2
    assert summary["by_method"]["A"]["my_rms_acc"] == summary["by_method"]["A"]["rms_acc_z1"]


def test_the_recording_table_shows_user_metrics():
    from qcsim.sim.results import metric_rows as _metric_rows

    m = run(build_config({"run": RUN})).metrics
    rows = _metric_rows({**m, "extra": {"mine": 1.5}})
    assert rows[-1] == ("mine", "", "1.5")


def test_the_gym_environment_drives_a_user_road(mine):
    gymnasium = pytest.importorskip("gymnasium")  # noqa: F841
    import qcsim.gym

    settings = {"run": RUN, "road": {"kind": f"{mine}:Sine"}}
    env = qcsim.gym.QuarterCarEnv(settings)
    env.reset(seed=3)
    w = []
    for _ in range(5):
        obs, reward, terminated, truncated, info = env.step(np.array([0.0]))
        w.append(float(obs[-1]))
    assert np.isfinite(w).all()


def _p95_acc(trajectory):
    return {"acc_z1_p95_m_per_s2": float(np.percentile(np.abs(trajectory["acc_z1_m_per_s2"]), 95))}


@pytest.mark.slow
def test_the_reproduction_takes_users_metrics_and_each_reruns_alone(tmp_path):
    summary = qcsim.reproduce(tmp_path / "rep", metrics=[_p95_acc], duration_s=2.0, transient_s=0.5, tune_evals=1)
    mine = summary["user_metrics"]
    assert set(mine) == {"sine", "random"} and set(mine["sine"]) == set("ABCD")
    # The settings file of a run gives the same number alone (the metric by its SPEC), bit for bit.
    alone = qcsim.run(tmp_path / "rep" / "settings" / "random_B.toml")
    assert alone.metrics["extra"] == mine["random"]["B"]
    window = alone.trajectory["time_s"] >= 0.5
    expected = np.percentile(np.abs(alone.trajectory["acc_z1_m_per_s2"][window]), 95)
    assert mine["random"]["B"]["acc_z1_p95_m_per_s2"] == float(expected)


def test_a_reproduction_with_a_metric_that_does_not_load_runs_nothing(tmp_path):
    proc = run_cli("reproduce", "--metric", "nowhere.py:m", "--out", "rep", cwd=tmp_path)
    assert proc.returncode == 2 and "nowhere.py" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []
