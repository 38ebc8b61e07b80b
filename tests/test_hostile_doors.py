"""One way in for every door: the same hostile settings through every door qcsim has (a `qcsim run
--config` file, the Python API's dicts, `run_batch`, a sweep's base, the Gymnasium environments),
then each door's own arguments (RunConfig built directly, the API's counts and lists, actions,
seeds and episodes of the environments). Every case is refused before anything runs, in one line
naming the setting (a QcsimInputError, or exit 2 with "qcsim: error: ..."), and changes nothing on
disk. Nothing here simulates, so the table is fast."""

import math

import gymnasium
import numpy as np
import pytest

import qcsim
import qcsim.gym
from conftest import tree_snapshot
from qcsim.cli import main
from qcsim.errors import QcsimInputError
from qcsim.rig.params import RigParameters
from qcsim.outputs.toml_writer import to_toml
from qcsim.sim.config import RunConfig

RUN = {"duration_s": 1.0}


def _setup(tmp):
    """The user's files, present before every case."""
    (tmp / "mine.txt").write_text("the user's notes\n")
    (tmp / "short.csv").write_text("0,0\n0.5,0.001\n")
    (tmp / "out").mkdir()
    (tmp / "out" / "user.txt").write_text("placed in the target folder beforehand\n")


def _in(tmp, value):
    """`value` with "{tmp}" in its text replaced by the case's folder, all the way down."""
    if isinstance(value, str):
        return value.replace("{tmp}", str(tmp))
    if isinstance(value, dict):
        return {k: _in(tmp, v) for k, v in value.items()}
    return value


# (id, settings tables, words the one line holds, the TOML file's text for the command line:
# None to write the tables with to_toml, "" where a TOML file cannot say it (numpy, keys that are
# not text, None)).
SETTINGS_CASES = [
    ("misspelt-table-road", {"raod": {"kind": "random"}, "run": RUN}, ["raod", "tables [run], [road]"], None),
    ("misspelt-table-run", {"runn": {"duration_s": 1.0}}, ["runn", "tables [run], [road]"], None),
    ("table-not-a-table", {"run": 3}, [".run=3", "tables [run]"], "run = 3\n"),
    ("road-not-a-table", {"road": "sine", "run": RUN}, [".road='sine'", "tables [run]"], 'road = "sine"\n'),
    ("table-key-not-text", {1: {}, "run": RUN}, [".1=", "tables [run]"], ""),
    ("setting-key-not-text", {"run": {1: 2.0}}, ["run.1=", "named by text"], ""),
    ("unknown-setting", {"run": RUN, "rig": {"wheels": 4}}, ["rig.wheels", "rig settings are"], None),
    ("unknown-run-setting", {"run": {**RUN, "duration": 2.0}}, ["run.duration=", "run settings are"], None),
    ("duration-between-periods", {"run": {"duration_s": 1.237}},
     ["run.duration_s=1.237", "a whole number of control periods of 0.01 s", "1.23 s or 1.24 s"], None),
    ("duration-just-off", {"run": {"duration_s": 1.004}}, ["run.duration_s", "1 s or 1.01 s"], None),
    ("duration-below-one-period", {"run": {"duration_s": 0.004}}, ["run.duration_s", "nearest: 0.01 s)"], None),
    ("duration-list", {"run": {"duration_s": [1.0]}}, ["run.duration_s", "a list"], None),
    ("duration-boolean", {"run": {"duration_s": True}}, ["run.duration_s", "a boolean"], None),
    ("duration-numpy-boolean", {"run": {"duration_s": np.bool_(True)}}, ["run.duration_s", "a boolean"], ""),
    ("duration-text", {"run": {"duration_s": "1"}}, ["run.duration_s", "without quotes"], None),
    ("duration-none", {"run": {"duration_s": None}}, ["run.duration_s", "NoneType"], ""),
    ("transient-list", {"run": {**RUN, "transient_s": [0.5]}}, ["run.transient_s", "a list"], None),
    ("mass-list", {"run": RUN, "rig": {"m1_kg": [40.0]}}, ["rig.m1_kg", "a list"], None),
    ("mass-boolean", {"run": RUN, "rig": {"m1_kg": False}}, ["rig.m1_kg", "a boolean"], None),
    ("noise-seed-negative", {"run": RUN, "noise": {"seed": -1}}, ["noise.seed", "whole number"], None),
    ("noise-seed-numpy-float", {"run": RUN, "noise": {"seed": np.float64(1.5)}}, ["noise.seed"], ""),
    ("controller-T-three", {"run": RUN, "controller": {"T": [0.0, 0.0, 0.007]}}, ["controller.T", "four"], None),
    ("options-none", {"run": RUN, "controller": {"options": {"gain": None}}},
     ["controller.options.gain", "no None"], ""),
    ("road-kind-unknown", {"run": RUN, "road": {"kind": "gravel"}}, ["road.kind", '"sine"'], None),
    ("road-above-physics-nyquist", {"run": RUN, "road": {"frequency_hz": 5000.0}},
     ["road.frequency_hz", "Nyquist"], None),
    ("csv-road-shorter-than-run", {"run": {"duration_s": 2.0}, "road": {"kind": "csv", "path": "{tmp}/short.csv"}},
     ["run.duration_s", "road file's length, 0.5 s"], None),
    ("bump-after-the-run", {"run": RUN, "road": {"kind": "bump", "start_s": 2.0}},
     ["road.start_s=2.0", "starts before the run ends (1 s)"], None),
    ("bump-at-the-end", {"run": RUN, "road": {"kind": "bump", "start_s": 1.0}}, ["road.start_s=1.0"], None),
    ("bump-before-the-window", {"run": {**RUN, "transient_s": 0.5}, "road": {"kind": "bump", "start_s": 0.1}},
     ["run.transient_s=0.5", "before the bump ends (0.2 s)"], None),
]


def _cli_file(tables, tmp, toml):
    path = tmp / "case.toml"
    path.write_text(to_toml(tables) if toml is None else toml)
    return path


def _door_cli(tables, tmp, capsys):
    code = main(["run", "--config", str(tmp / "case.toml"), "--out", "new"])
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("qcsim: error: "), (code, err)
    return lines[0]


def _refused(call) -> str:
    with pytest.raises(QcsimInputError) as info:
        call()
    return str(info.value)


DOORS = {
    "cli-config-file": _door_cli,
    "api-run-dict": lambda tables, tmp, capsys: _refused(lambda: qcsim.run(tables)),
    "api-config-dict": lambda tables, tmp, capsys: _refused(lambda: qcsim.config(tables)),
    "api-run-batch": lambda tables, tmp, capsys: _refused(lambda: qcsim.run_batch([{"run": RUN}, tables])),
    "api-sweep-base": lambda tables, tmp, capsys: _refused(lambda: qcsim.sweep({"base": tables}, tmp / "new")),
    "gym-env": lambda tables, tmp, capsys: _refused(lambda: qcsim.gym.QuarterCarEnv(tables)),
    "gym-vector-env": lambda tables, tmp, capsys: _refused(lambda: qcsim.gym.QuarterCarVectorEnv(2, tables)),
}

PARAMS = [pytest.param(door, tables, words, toml, id=f"{door}:{name}")
          for name, tables, words, toml in SETTINGS_CASES for door in DOORS
          if not (door == "cli-config-file" and toml == "")]


@pytest.mark.parametrize("door, tables, words, toml", PARAMS)
def test_every_door_refuses_the_same_settings_in_one_line(tmp_path, monkeypatch, capsys, door, tables, words, toml):
    monkeypatch.chdir(tmp_path)
    _setup(tmp_path)
    tables = _in(tmp_path, tables)
    if door == "cli-config-file":
        _cli_file(tables, tmp_path, toml)
    before = tree_snapshot(tmp_path)
    line = DOORS[door](tables, tmp_path, capsys)
    assert "\n" not in line and "Traceback" not in line
    for word in words:
        assert word in line, (word, line)
    assert tree_snapshot(tmp_path) == before  # nothing created, changed or removed


def test_every_door_gives_the_same_message():
    """The command line's words, from each door: one check, not several that agree."""
    tables = {"run": {"duration_s": 1.237}}
    messages = {_refused(lambda: qcsim.config(tables)), _refused(lambda: qcsim.gym.QuarterCarEnv(tables)),
                _refused(lambda: qcsim.run_batch([tables])), _refused(lambda: RunConfig(duration_s=1.237))}
    assert len(messages) == 1, messages


# RunConfig built directly refuses what the tables refuse: (id, keyword arguments, words).
RUNCONFIG_CASES = [
    ("duration-between-periods", {"duration_s": 1.237}, ["run.duration_s", "1.23 s or 1.24 s"]),
    ("duration-numpy-between-periods", {"duration_s": np.float64(0.505)}, ["run.duration_s", "0.5 s or 0.51 s"]),
    ("csv-road-shorter-than-run", {"duration_s": 2.0, "road": {"kind": "csv", "path": "{tmp}/short.csv"}},
     ["run.duration_s", "road file's length"]),
    ("bump-after-the-run", {"duration_s": 1.0, "road": {"kind": "bump", "start_s": 3.0}}, ["road.start_s"]),
    ("road-not-a-table", {"road": "sine"}, ["road='sine'", "a table of road settings"]),
    ("road-key-not-text", {"road": {"kind": "sine", 1: 2}}, ["road.1=2", "named by text"]),
    ("road-kind-unknown", {"road": {"kind": "gravel"}}, ["road.kind"]),
    ("road-setting-unknown", {"road": {"kind": "sine", "height_m": 1.0}}, ["road.height_m"]),
    ("road-above-physics-nyquist", {"road": {"kind": "random", "bandwidth_hz": 2000.0}}, ["road.bandwidth_hz"]),
    ("rig-not-parameters", {"rig": {"m1_kg": 40.0}}, ["rig=", "RigParameters"]),
    ("noise-not-noise", {"noise": {"pos_m": 1e-3}}, ["noise=", "SensorNoise"]),
    ("control-not-control", {"control": "A"}, ["control='A'", "ControlConfig"]),
    ("method-number", {"method": 3}, ["run.method"]),
]


@pytest.mark.parametrize("kwargs, words", [c[1:] for c in RUNCONFIG_CASES], ids=[c[0] for c in RUNCONFIG_CASES])
def test_runconfig_built_directly_refuses_what_the_tables_refuse(tmp_path, kwargs, words):
    _setup(tmp_path)
    kwargs = _in(tmp_path, kwargs)
    before = tree_snapshot(tmp_path)
    line = _refused(lambda: RunConfig(**kwargs))
    assert "\n" not in line and all(word in line for word in words), line
    assert tree_snapshot(tmp_path) == before


PLAN = {"base": {"run": RUN}, "grid": {"run.method": ["C"]}}

# The API's own arguments: (id, call(tmp), words).
API_CASES = [
    ("config-of-a-number", lambda tmp: qcsim.config(3), ["settings=3"]),
    ("config-of-a-list", lambda tmp: qcsim.config([{"run": RUN}]), ["settings=", "a dict of settings tables"]),
    ("controller-not-callable", lambda tmp: qcsim.config({"run": RUN}, controller=3), ["controller=3"]),
    ("run-batch-of-text", lambda tmp: qcsim.run_batch("abc"), ["settings_list='abc'", "a list of settings"]),
    ("run-batch-of-one-dict", lambda tmp: qcsim.run_batch({"run": RUN}), ["settings_list=", "a list"]),
    ("run-batch-empty", lambda tmp: qcsim.run_batch([]), ["settings_list", "at least one run"]),
    ("run-batch-nthread", lambda tmp: qcsim.run_batch([{"run": RUN}], nthread=-1), ["nthread=-1"]),
    ("run-batch-record", lambda tmp: qcsim.run_batch([{"run": RUN}], record="yes"), ["record='yes'"]),
    ("run-batch-mixed-timing", lambda tmp: qcsim.run_batch([{"run": RUN}, {"run": {"duration_s": 2.0}}]),
     ["settings_list", "one duration"]),
    ("sweep-workers-negative", lambda tmp: qcsim.sweep(PLAN, tmp / "new", workers=-1), ["workers=-1", ">= 1"]),
    ("sweep-workers-zero", lambda tmp: qcsim.sweep(PLAN, tmp / "new", workers=0), ["workers=0"]),
    ("sweep-workers-fraction", lambda tmp: qcsim.sweep(PLAN, tmp / "new", workers=1.5), ["workers=1.5"]),
    ("sweep-resume-text", lambda tmp: qcsim.sweep(PLAN, tmp / "new", resume="no"), ["resume='no'"]),
    ("sweep-plan-number", lambda tmp: qcsim.sweep(3, tmp / "new"), ["plan=3"]),
    ("sweep-plan-list", lambda tmp: qcsim.sweep([PLAN], tmp / "new"), ["plan="]),
    ("sweep-grid-none", lambda tmp: qcsim.sweep({**PLAN, "grid": {"road.seed": [None]}}, tmp / "new"),
     ["grid.road.seed=None", "no None"]),
    ("sweep-grid-misspelt-table", lambda tmp: qcsim.sweep({**PLAN, "grid": {"raod.seed": [1]}}, tmp / "new"),
     ["raod.seed", "TABLE.FIELD"]),
    ("sweep-grid-key-not-text", lambda tmp: qcsim.sweep({**PLAN, "grid": {1: [1]}}, tmp / "new"), ["setting=1"]),
    ("sweep-grid-between-periods", lambda tmp: qcsim.sweep({**PLAN, "grid": {"run.duration_s": [1.0, 1.237]}},
                                                          tmp / "new"), ["run.duration_s=1.237", "1.23 s or 1.24 s"]),
    ("sweep-grid-and-random", lambda tmp: qcsim.sweep({**PLAN, "grid": {"road.seed": [1]}, "random": {
        "samples": 2, "road.seed": {"integers": [0, 9]}}}, tmp / "new"), ["random.road.seed", "not both"]),
    ("sweep-random-seed-text", lambda tmp: qcsim.sweep({**PLAN, "random": {"seed": "x", "samples": 2}},
                                                      tmp / "new"), ["random.seed='x'"]),
    ("sweep-random-bounds-boolean", lambda tmp: qcsim.sweep({**PLAN, "random": {
        "samples": 2, "rig.m1_kg": {"uniform": [True, 50.0]}}}, tmp / "new"), ["random.rig.m1_kg"]),
    ("sweep-setting-misspelt", lambda tmp: qcsim.sweep({**PLAN, "sweep": {"batch_sise": 3}}, tmp / "new"),
     ["sweep.batch_sise", "sweep settings are"]),
    ("sweep-section-misspelt", lambda tmp: qcsim.sweep({**PLAN, "gird": {}}, tmp / "new"), ["sweep.gird"]),
    ("sweep-base-misspelt", lambda tmp: qcsim.sweep({"base": {"raod": {}}}, tmp / "new"), ["base.raod"]),
    ("sweep-bump-after-the-run",
     lambda tmp: qcsim.sweep({"base": {"run": RUN, "road": {"kind": "bump", "start_s": 0.5}},
                              "grid": {"road.start_s": [0.5, 1.5]}}, tmp / "new"),
     ["road.start_s=1.5"]),
    ("reproduce-between-periods", lambda tmp: qcsim.reproduce(tmp / "new", duration_s=1.237),
     ["run.duration_s", "1.23 s or 1.24 s"]),
    ("reproduce-tune-evals", lambda tmp: qcsim.reproduce(tmp / "new", tune_evals=0), ["tune_evals=0"]),
    ("reproduce-controllers-text", lambda tmp: qcsim.reproduce(tmp / "new", controllers="abc"),
     ["controllers='abc'"]),
    ("record-not-results", lambda tmp: qcsim.record("abc", tmp / "x.rrd"), ["results='abc'"]),
    ("record-empty", lambda tmp: qcsim.record([], tmp / "x.rrd"), ["results=[]"]),
]


@pytest.mark.parametrize("call, words", [c[1:] for c in API_CASES], ids=[c[0] for c in API_CASES])
def test_api_arguments_are_checked_before_anything_is_created(tmp_path, call, words):
    _setup(tmp_path)
    before = tree_snapshot(tmp_path)
    line = _refused(lambda: call(tmp_path))
    assert "\n" not in line and all(word in line for word in words), line
    assert tree_snapshot(tmp_path) == before  # the sweep's folder, too, is not created


SHORT = {"run": {"duration_s": 0.05}}


def _env(**kwargs):
    env = qcsim.gym.QuarterCarEnv(SHORT, **kwargs)
    env.reset(seed=0)
    return env


def _vector(n=2):
    env = qcsim.gym.QuarterCarVectorEnv(n, SHORT, nthread=0)
    env.reset(seed=0)
    return env


def _ended():
    env = _env()
    while not env.step(np.zeros(1))[3]:
        pass
    return env


# The environments' own arguments: (id, call, exception, words).
GYM_CASES = [
    ("max-force-negative", lambda: qcsim.gym.QuarterCarEnv(SHORT, max_force_N=-1), QcsimInputError, ["max_force_N=-1"]),
    ("max-force-nan", lambda: qcsim.gym.QuarterCarEnv(SHORT, max_force_N=math.nan), QcsimInputError,
     ["max_force_N=nan"]),
    ("max-force-inf", lambda: qcsim.gym.QuarterCarEnv(SHORT, max_force_N=math.inf), QcsimInputError, ["max_force_N"]),
    ("max-force-beyond-mujoco", lambda: qcsim.gym.QuarterCarEnv(SHORT, max_force_N=1e11), QcsimInputError,
     ["max_force_N", "1e+10"]),
    ("max-force-text", lambda: qcsim.gym.QuarterCarVectorEnv(2, SHORT, max_force_N="5"), QcsimInputError,
     ["max_force_N='5'"]),
    ("reward-not-callable", lambda: qcsim.gym.QuarterCarEnv(SHORT, reward=3), QcsimInputError, ["reward=3"]),
    ("plant-2dof", lambda: qcsim.gym.QuarterCarEnv({"run": {**SHORT["run"], "plant": "2dof"}}), QcsimInputError,
     ["run.plant='2dof'", "MuJoCo"]),
    ("num-envs-zero", lambda: qcsim.gym.QuarterCarVectorEnv(0, SHORT), QcsimInputError, ["num_envs=0"]),
    ("num-envs-not-the-list", lambda: qcsim.gym.QuarterCarVectorEnv(3, [SHORT, SHORT]), QcsimInputError,
     ["num_envs=3", "(2)"]),
    ("nthread-negative", lambda: qcsim.gym.QuarterCarVectorEnv(2, SHORT, nthread=-1), QcsimInputError,
     ["nthread=-1"]),
    ("step-before-reset", lambda: qcsim.gym.QuarterCarEnv(SHORT).step(np.zeros(1)), gymnasium.error.ResetNeeded,
     ["call reset() first"]),
    ("vector-step-before-reset", lambda: qcsim.gym.QuarterCarVectorEnv(2, SHORT).step(np.zeros((2, 1))),
     gymnasium.error.ResetNeeded, ["call reset() first"]),
    ("step-after-the-episode", lambda: _ended().step(np.zeros(1)), gymnasium.error.ResetNeeded,
     ["call reset() first"]),
    ("action-two-numbers", lambda: _env().step([1.0, 2.0]), QcsimInputError, ["action=[1.0, 2.0]", "shape (2,)"]),
    ("action-empty", lambda: _env().step([]), QcsimInputError, ["action=[]", "shape (0,)"]),
    ("action-text", lambda: _env().step("5"), QcsimInputError, ["action='5'", "text"]),
    ("action-text-in-a-list", lambda: _env().step(["5"]), QcsimInputError, ["action=['5']", "text"]),
    ("action-none", lambda: _env().step(None), QcsimInputError, ["action=None", "NoneType"]),
    ("action-nan", lambda: _env().step(np.array([np.nan])), QcsimInputError, ["action=", "NaN or infinity"]),
    ("action-inf", lambda: _env().step([math.inf]), QcsimInputError, ["action=[inf]", "NaN or infinity"]),
    ("action-boolean", lambda: _env().step(np.array([True])), QcsimInputError, ["action=", "booleans"]),
    ("action-object", lambda: _env().step(np.array([object()])), QcsimInputError, ["action="]),
    ("action-ragged", lambda: _env().step([[1.0], 2.0]), QcsimInputError, ["action="]),
    ("action-column", lambda: _env().step(np.zeros((1, 1))), QcsimInputError, ["shape (1, 1)"]),
    ("vector-action-too-many", lambda: _vector().step(np.zeros((3, 1))), QcsimInputError,
     ["action=", "shape (2, 1)", "got shape (3, 1)"]),
    ("vector-action-two-columns", lambda: _vector().step(np.zeros((2, 2))), QcsimInputError, ["got shape (2, 2)"]),
    ("vector-action-one-nan", lambda: _vector().step(np.array([[0.0], [np.nan]])), QcsimInputError,
     ["NaN or infinity"]),
    ("vector-action-none", lambda: _vector().step(None), QcsimInputError, ["action=None"]),
    ("reset-seed-negative", lambda: qcsim.gym.QuarterCarEnv(SHORT).reset(seed=-1), QcsimInputError, ["seed=-1"]),
    ("reset-seed-fraction", lambda: qcsim.gym.QuarterCarEnv(SHORT).reset(seed=1.5), QcsimInputError, ["seed=1.5"]),
    ("reset-seed-list-single", lambda: qcsim.gym.QuarterCarEnv(SHORT).reset(seed=[1]), QcsimInputError, ["seed=[1]"]),
    ("vector-reset-seeds-too-few", lambda: qcsim.gym.QuarterCarVectorEnv(3, SHORT).reset(seed=[1, 2]),
     QcsimInputError, ["seed=[1, 2]", "a list of 3 (num_envs)"]),
    ("vector-reset-seed-negative", lambda: qcsim.gym.QuarterCarVectorEnv(2, SHORT).reset(seed=[1, -2]),
     QcsimInputError, ["seed=[1, -2]"]),
    ("vector-reset-seed-text", lambda: qcsim.gym.QuarterCarVectorEnv(2, SHORT).reset(seed="1"), QcsimInputError,
     ["seed='1'"]),
]


@pytest.mark.parametrize("call, error, words", [c[1:] for c in GYM_CASES], ids=[c[0] for c in GYM_CASES])
def test_gym_arguments_actions_and_episodes_are_checked(tmp_path, monkeypatch, call, error, words):
    monkeypatch.chdir(tmp_path)
    _setup(tmp_path)
    before = tree_snapshot(tmp_path)
    with pytest.raises(error) as info:
        call()
    line = str(info.value)
    assert "\n" not in line and all(word in line for word in words), line
    assert tree_snapshot(tmp_path) == before


def test_a_refused_action_leaves_the_episode_as_it_was():
    """The check comes before the step: the episode goes on from where it was."""
    env, twin = _env(), _env()
    with pytest.raises(QcsimInputError):
        env.step([math.nan])
    for _ in range(3):
        assert np.array_equal(env.step(np.array([50.0]))[0], twin.step(np.array([50.0]))[0])


@pytest.mark.parametrize("argv, words", [
    (["--duration", "1.237"], ["run.duration_s=1.237", "1.23 s or 1.24 s"]),
    (["--duration", "1.004"], ["run.duration_s", "1 s or 1.01 s"]),
    (["--duration", "0.5", "--road", "bump"], ["road.start_s=1.0", "before the run ends"]),
], ids=["duration-between-periods", "duration-just-off", "bump-after-the-run"])
def test_the_command_line_flags_go_through_the_same_check(tmp_path, monkeypatch, capsys, argv, words):
    monkeypatch.chdir(tmp_path)
    _setup(tmp_path)
    before = tree_snapshot(tmp_path)
    assert main(["run", *argv, "--out", "new"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and all(word in lines[0] for word in words), lines
    assert tree_snapshot(tmp_path) == before


def test_whole_durations_within_rounding_are_taken():
    """1e-9 relative is floating point's slack: 0.1 + 0.2 s is 30 periods; the reproduction's and
    the tuner's durations are whole."""
    assert RunConfig(duration_s=0.1 + 0.2).duration_s == 0.1 + 0.2
    for duration in (25.0, 12.0, 5.0, 0.05, 1e4):
        RunConfig(duration_s=duration)
    with pytest.raises(QcsimInputError, match="whole number of control periods"):
        RunConfig(duration_s=1.0 + 1e-6)


def test_numpy_values_are_taken_as_plain_numbers_everywhere(tmp_path):
    """np.float64 and np.int64 settings run, bit for bit as the plain numbers, and settings.toml
    and metrics.json hold plain numbers (they did not save before)."""
    import json
    import tomllib

    plain = {"run": {"duration_s": 0.5, "transient_s": 0.1}, "road": {"kind": "random", "rms_m": 1e-3, "seed": 3},
             "rig": {"m1_kg": 40.0}, "noise": {"pos_m": 1e-5, "seed": 2}, "controller": {"T": [0.0, 0.0, 0.007, 0.012]}}
    numpy = {"run": {"duration_s": np.float64(0.5), "transient_s": np.float32(0.1).item()},
             "road": {"kind": np.str_("random"), "rms_m": np.float64(1e-3), "seed": np.int64(3)},
             "rig": {"m1_kg": np.int64(40)}, "noise": {"pos_m": np.float64(1e-5), "seed": np.uint8(2)},
             "controller": {"T": np.array([0.0, 0.0, 0.007, 0.012])}}
    numpy["run"]["transient_s"] = np.float64(0.1)
    a, b = qcsim.run(plain), qcsim.run(numpy)
    assert a.metrics == b.metrics and np.array_equal(a.trajectory["acc_z1_m_per_s2"], b.trajectory["acc_z1_m_per_s2"])
    folder = b.save(tmp_path / "numpy")
    settings = tomllib.loads((folder / "settings.toml").read_text())
    assert settings["road"]["seed"] == 3 and type(settings["noise"]["seed"]) is int
    json.loads((folder / "metrics.json").read_text())
    direct = RunConfig(duration_s=np.int64(1), transient_s=np.float64(0.5),
                       road={"kind": "sine", "amplitude_m": np.float64(1e-3)},
                       rig=RigParameters.default().replace(m1_kg=np.float64(40.0)))
    assert type(direct.duration_s) is int and type(direct.transient_s) is float
    assert type(direct.road["amplitude_m"]) is float and type(direct.rig.m1_kg) is float
    batch = qcsim.run_batch([numpy, plain])
    assert batch[0].metrics == batch[1].metrics == a.metrics


def test_a_passive_batch_shorter_than_an_open_loop_chunk_is_its_single_runs():
    """Open-loop rigs step 100 periods a rollout call; a run that ends inside a chunk (0.5 s, 1.5 s)
    once came back from a batch of two as diverged at its chunk's start ("MuJoCo reset the state")."""
    for duration in (0.5, 1.5):
        settings = {"run": {"duration_s": duration}, "road": {"kind": "random", "rms_m": 1e-3, "seed": 3}}
        single = qcsim.run(settings)
        for result in qcsim.run_batch([settings, settings], nthread=0):
            assert not result.diverged and result.metrics == single.metrics
            assert np.array_equal(result.trajectory["acc_z1_m_per_s2"], single.trajectory["acc_z1_m_per_s2"])
