"""The environments ready for RL (issue 22): episodes drawn from the environment's own generator
(a seed reproduces them all, the recorded road seed and masses rerun an episode in `qcsim.run`),
the scaled float32 forms against the raw SI ones, both checkers without warnings, rendering,
pickling, the stable-baselines3 VecEnv's semantics, and the policy as a `qcsim.run` controller."""

import functools
import math
import pickle
import warnings

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

import qcsim  # noqa: E402
import qcsim.gym  # noqa: E402
from qcsim.errors import QcsimInputError  # noqa: E402

SETTINGS = {"run": {"duration_s": 0.3, "transient_s": 0.0}, "road": {"kind": "random", "rms_m": 2e-3}}
RAW = {"observation": "si", "action": "newton"}
SCALE = np.array([1.0, 0.05, 0.005, 0.05, 0.005, 500.0])  # the documented scales, B = 500 N (no force limit)


def _episode(env, actions=None, **reset):
    """Observations, rewards and the reset info of one whole episode (actions: a = actions[i], else 0)."""
    obs, info = env.reset(**reset)
    rows, rewards, i = [obs], [], 0
    while True:
        a = np.zeros(env.action_space.shape, env.action_space.dtype) if actions is None else actions[i]
        obs, reward, terminated, truncated, _ = env.step(a)
        rows.append(obs)
        rewards.append(reward)
        i += 1
        if terminated or truncated:
            return np.array(rows), np.array(rewards), info


def _passive(settings, road_seed, rig=None):
    """Method C's trajectory (zero force) on the settings' road with this seed: the observations
    (no noise) of an episode of zero actions, in SI units."""
    tables = {**settings, "run": {**settings["run"], "method": "C"}, "road": {**settings["road"], "seed": road_seed}}
    if rig:
        tables["rig"] = rig
    t = qcsim.run(tables).trajectory
    return np.column_stack([t[name] for name in qcsim.gym.OBSERVATION])


def test_resets_draw_new_roads_and_the_recorded_seed_reruns_the_episode_in_qcsim_run():
    env = qcsim.gym.QuarterCarEnv(SETTINGS, **RAW)
    first, _, info1 = _episode(env)
    second, _, info2 = _episode(env)  # no seed: the generator goes on
    assert info1["road_seed"] != info2["road_seed"] and not np.array_equal(first, second)
    for rows, info in ((first, info1), (second, info2)):
        assert np.array_equal(rows, _passive(SETTINGS, info["road_seed"]))


def test_a_seed_reproduces_every_episode_bit_for_bit():
    actions = np.random.default_rng(1).uniform(-1, 1, (30, 1)).astype(np.float32)

    def episodes(seed):
        env = qcsim.gym.QuarterCarEnv(SETTINGS, mass_variation=0.2)
        return [_episode(env, actions, seed=seed)] + [_episode(env, actions) for _ in range(2)]

    a, b, c = episodes(3), episodes(3), episodes(4)
    for (rows_a, rew_a, info_a), (rows_b, rew_b, info_b) in zip(a, b, strict=True):
        assert np.array_equal(rows_a, rows_b) and np.array_equal(rew_a, rew_b) and info_a == info_b
    assert len({info["road_seed"] for _, _, info in a}) == 3
    assert [info["road_seed"] for _, _, info in a] != [info["road_seed"] for _, _, info in c]


def test_mass_variation_is_within_its_bounds_and_the_recorded_masses_rerun_the_episode():
    env = qcsim.gym.QuarterCarEnv(SETTINGS, mass_variation=0.2, **RAW)
    rig = qcsim.config(SETTINGS).rig
    env.reset(seed=0)
    masses = []
    for _ in range(20):
        _, info = env.reset()
        masses.append((info["m1_kg"] / rig.m1_kg, info["m2_kg"] / rig.m2_kg))
    masses = np.array(masses)
    assert np.all(masses >= 0.8) and np.all(masses <= 1.2) and masses.std(axis=0).min() > 0.05
    rows, _, info = _episode(env)
    assert info["m1_kg"] != rig.m1_kg
    assert np.array_equal(rows, _passive(SETTINGS, info["road_seed"], {"m1_kg": info["m1_kg"],
                                                                       "m2_kg": info["m2_kg"]}))
    plain = qcsim.gym.QuarterCarEnv(SETTINGS)  # off by default
    assert all(plain.reset()[1]["m1_kg"] == rig.m1_kg for _ in range(3))


def test_pinned_road_seed_leaves_the_later_episodes_where_they_were():
    env, twin = qcsim.gym.QuarterCarEnv(SETTINGS), qcsim.gym.QuarterCarEnv(SETTINGS)
    assert env.reset(seed=5, options={"road_seed": 11})[1]["road_seed"] == 11
    twin.reset(seed=5)
    assert env.reset()[1] == twin.reset()[1]


def test_the_scaled_forms_are_the_si_forms_over_the_stated_scales():
    actions = np.random.default_rng(2).uniform(-1.2, 1.2, (30, 1)).astype(np.float32)  # some beyond ±1: clipped
    scaled = qcsim.gym.QuarterCarEnv(SETTINGS)
    raw = qcsim.gym.QuarterCarEnv(SETTINGS, **RAW)
    rows, rewards, _ = _episode(scaled, actions, seed=9)
    si, si_rewards, _ = _episode(raw, np.clip(actions.astype(float), -1, 1) * 500.0, seed=9)
    assert rows.dtype == np.float32 and si.dtype == np.float64
    assert scaled.action_space == gymnasium.spaces.Box(-1.0, 1.0, (1,), np.float32)
    assert np.array_equal(rows, np.clip(si / SCALE, -10, 10).astype(np.float32))
    assert np.array_equal(rewards, si_rewards)
    assert np.abs(si[:, 5]).max() == 500.0 and np.abs(rows[:, 5]).max() == 1.0  # the clipped actions: ±B
    assert all(scaled.observation_space.contains(r) for r in rows)
    assert np.array_equal(qcsim.gym.scaled_observation(si[7], 500.0), rows[7])


def test_gymnasium_check_env_passes_with_no_warning_and_the_registration_states_the_episode_length():
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gymnasium.make("qcsim/QuarterCar-v0", settings=SETTINGS)
        check_env(env.unwrapped)  # the render modes too, through the spec
    default = qcsim.config(qcsim.gym.DEFAULT_SETTINGS)
    assert env.spec.max_episode_steps == round(default.duration_s / default.rig.control_period_s) == 2000
    assert default.road["kind"] == "random"


def test_rgb_array_draws_the_rig_where_it_is():
    env = qcsim.gym.QuarterCarEnv(SETTINGS, render_mode="rgb_array", max_force_N=2000.0)
    assert env.metadata["render_fps"] == 100 and "rgb_array" in env.metadata["render_modes"]
    rest = env.render()  # before reset: at rest
    env.reset(seed=0)
    assert np.array_equal(env.render(), rest)
    for _ in range(15):
        env.step(np.ones(1, np.float32))  # 2000 N up: the body rises by centimetres
    moved = env.render()
    assert rest.shape == (480, 480, 3) and rest.dtype == np.uint8 and rest.std() > 5
    assert np.mean(np.any(moved != rest, axis=2)) > 0.005
    env.close()


def test_no_opengl_is_one_line_naming_render_mode(monkeypatch):
    from mujoco.rendering.classic import gl_context

    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(gl_context, "_qcsim_headless", False, raising=False)
    monkeypatch.setattr(gl_context, "GLContext", gl_context.GLContext)  # restored afterwards
    monkeypatch.setattr(qcsim.gym, "_gl_library", lambda name: None)  # neither library installed
    monkeypatch.setattr(qcsim.gym.sys, "platform", "linux")
    with pytest.raises(QcsimInputError) as error:
        qcsim.gym.QuarterCarEnv(SETTINGS, render_mode="rgb_array")
    line = str(error.value)
    assert "\n" not in line and "render_mode='rgb_array'" in line and "EGL" in line and "OSMesa" in line


@pytest.mark.skipif(qcsim.gym._has_display(), reason="a display is here: 'human' is offered")
def test_human_without_a_display_is_one_line_naming_render_mode():
    assert "human" not in qcsim.gym.QuarterCarEnv.metadata["render_modes"]
    with pytest.raises(QcsimInputError) as error:
        qcsim.gym.QuarterCarEnv(SETTINGS, render_mode="human")
    assert "render_mode='human'" in str(error.value) and "display" in str(error.value)


@pytest.mark.parametrize("kwargs, words", [
    ({"observation": "raw"}, ["observation='raw'", "'scaled'", "'si'"]),
    ({"action": "N"}, ["action='N'", "'unit'", "'newton'"]),
    ({"mass_variation": 1.5}, ["mass_variation=1.5"]),
    ({"mass_variation": -0.1}, ["mass_variation=-0.1"]),
    ({"mass_variation": math.nan}, ["mass_variation=nan"]),
    ({"render_mode": "rgb"}, ["render_mode='rgb'", "'rgb_array'"]),
])
def test_bad_options_are_one_line_at_every_door(kwargs, words):
    def made():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # gymnasium's own warning of an unknown render mode, before ours
            return gymnasium.make("qcsim/QuarterCar-v0", settings=SETTINGS, **kwargs)

    doors = [lambda: qcsim.gym.QuarterCarEnv(SETTINGS, **kwargs), made]
    if "render_mode" not in kwargs:
        doors.append(lambda: qcsim.gym.QuarterCarVectorEnv(2, SETTINGS, **kwargs))
    for door in doors:
        with pytest.raises(QcsimInputError) as error:
            door()
        line = str(error.value)
        assert "\n" not in line and all(w in line for w in words), line


@pytest.mark.parametrize("options, words", [({"road_sed": 1}, ["options=", "road_seed"]),
                                            ({"road_seed": -1}, ["options.road_seed=-1"]),
                                            ("seed", ["options='seed'"])])
def test_bad_reset_options_are_one_line(options, words):
    for env in (qcsim.gym.QuarterCarEnv(SETTINGS), qcsim.gym.QuarterCarVectorEnv(2, SETTINGS, nthread=0)):
        with pytest.raises(QcsimInputError) as error:
            env.reset(options=options)
        assert all(w in str(error.value) for w in words), str(error.value)


def test_unit_actions_are_refused_alike():
    env = qcsim.gym.QuarterCarEnv(SETTINGS)
    env.reset(seed=0)
    for bad, words in (([math.nan], "NaN or infinity"), ([0.1, 0.2], "shape (2,)"), ("x", "text")):
        with pytest.raises(QcsimInputError, match=None) as error:
            env.step(bad)
        assert words in str(error.value) and "[-1, 1]" in str(error.value)


def test_environments_pickle_into_equivalent_ones():
    env = qcsim.gym.QuarterCarEnv(SETTINGS, mass_variation=0.1)
    _episode(env, seed=4)
    copy = pickle.loads(pickle.dumps(env))
    assert copy.observation_space == env.observation_space and copy.action_space == env.action_space
    assert copy.config == env.config and copy.mass_variation == 0.1
    a, b = _episode(env), _episode(copy)  # the next episode of each: the same draw
    assert all(np.array_equal(x, y) for x, y in zip(a[:2], b[:2], strict=True)) and a[2] == b[2]
    vector = qcsim.gym.QuarterCarVectorEnv(2, SETTINGS, nthread=0)
    vector.reset(seed=8)
    twin = pickle.loads(pickle.dumps(vector))
    (o1, i1), (o2, i2) = vector.reset(), twin.reset()
    assert np.array_equal(o1, o2) and np.array_equal(i1["road_seed"], i2["road_seed"])
    for _ in range(5):
        assert np.array_equal(vector.step(np.full((2, 1), 0.5, np.float32))[0],
                              twin.step(np.full((2, 1), 0.5, np.float32))[0])


def test_vector_rig_k_is_the_single_env_seeded_seed_plus_k_every_episode():
    vector = qcsim.gym.QuarterCarVectorEnv(2, SETTINGS, nthread=0, mass_variation=0.2)
    singles = [qcsim.gym.QuarterCarEnv(SETTINGS, mass_variation=0.2) for _ in range(2)]
    for episode in range(2):
        obs, info = vector.reset(seed=20) if episode == 0 else vector.reset()
        rows = [obs]
        for _ in range(30):
            obs, *_ = vector.step(np.zeros((2, 1), np.float32))
            rows.append(obs)
        for k, single in enumerate(singles):
            mine, _, single_info = _episode(single, seed=20 + k) if episode == 0 else _episode(single)
            assert np.array_equal(np.array(rows)[:, k], mine) and info["road_seed"][k] == single_info["road_seed"]
            assert info["m1_kg"][k] == single_info["m1_kg"]


def test_the_policy_as_a_controller_commands_in_qcsim_run_what_it_commands_in_the_environment():
    def policy(obs):
        return np.array([-3.0 * obs[1] + 0.5 * obs[0]], np.float32)

    settings = {**SETTINGS, "road": {**SETTINGS["road"], "seed": 5}}
    env = qcsim.gym.QuarterCarEnv(settings)
    obs, _ = env.reset(options={"road_seed": 5})
    commands = []
    while True:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        commands.append(info["u_command_N"])
        if terminated or truncated:
            break
    run = qcsim.run(settings, controller=functools.partial(qcsim.gym.PolicyController, policy=policy))
    assert np.array_equal(run.trajectory["u_command_N"][:-1], commands) and np.abs(commands).max() > 1.0
