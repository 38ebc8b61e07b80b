"""The Gymnasium environments: check_env, a zero action is the passive run bit for bit, the reward
is eq. 8's integrand, divergence terminates, and the vector environment equals N single ones."""

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

import qcsim  # noqa: E402
import qcsim.gym  # noqa: E402
from qcsim.rig.equations import cost_integrand  # noqa: E402

SETTINGS = {"run": {"duration_s": 1.0, "transient_s": 0.0}, "road": {"kind": "random", "rms_m": 1e-3, "seed": 7}}
RAW = {"observation": "si", "action": "newton"}  # the raw forms: float64 SI signals, forces in N


def _episode(env, actions):
    obs, _ = env.reset(options={"road_seed": 7})  # the settings' road (seed 7) this episode
    rows, rewards = [obs], []
    for u in actions:
        obs, reward, terminated, truncated, info = env.step(np.array([u]))
        rows.append(obs)
        rewards.append(reward)
        if terminated or truncated:
            return np.array(rows), np.array(rewards), terminated, truncated, info
    raise AssertionError("the episode did not end at the run's duration")


def test_registered_and_passes_check_env():
    from gymnasium.utils.env_checker import check_env

    env = gymnasium.make("qcsim/QuarterCar-v0", settings=SETTINGS)
    check_env(env.unwrapped, skip_render_check=True)
    assert env.action_space.shape == (1,) and env.observation_space.shape == (6,)


def test_zero_action_is_the_passive_run_bit_for_bit_and_the_reward_is_eq8():
    env = qcsim.gym.QuarterCarEnv(SETTINGS, **RAW)
    rows, rewards, terminated, truncated, _ = _episode(env, np.zeros(1000))
    assert truncated and not terminated and len(rows) == 101
    passive = qcsim.run({**SETTINGS, "run": {**SETTINGS["run"], "method": "C"}}).trajectory
    for j, name in enumerate(qcsim.gym.OBSERVATION):
        assert np.array_equal(rows[:, j], passive[name]), name
    c = passive
    expected = -cost_integrand(c["vel_z1_m_per_s"], c["susp_m"], c["vel_z2_m_per_s"], c["tire_m"], c["u_applied_N"],
                               qcsim.run(SETTINGS).config.control.weights)[1:]
    assert np.array_equal(rewards, expected)


def test_the_action_reaches_the_rig_after_the_delay_and_is_clipped():
    env = qcsim.gym.QuarterCarEnv(SETTINGS, max_force_N=100.0, **RAW)
    rows, *_ = _episode(env, np.full(1000, 250.0))
    n_delay = qcsim.run(SETTINGS).config.rig.delay_periods
    # Tick i applies the command of i − l (l = n_delay).
    assert np.all(rows[:n_delay, 5] == 0.0) and np.all(rows[n_delay:, 5] == 100.0)


def test_divergence_terminates_with_its_reason():
    env = qcsim.gym.QuarterCarEnv(SETTINGS, max_force_N=1e7, **RAW)
    rows, rewards, terminated, truncated, info = _episode(env, np.full(1000, 1e7))
    assert terminated and not truncated and "displacement beyond" in info["diverged_reason"]


def test_reset_seeds_the_road():
    env = qcsim.gym.QuarterCarEnv(SETTINGS)
    a, _ = env.reset(seed=1)
    road_a = [env.step(np.zeros(1))[0] for _ in range(30)]
    env.reset(seed=2)
    road_b = [env.step(np.zeros(1))[0] for _ in range(30)]
    env.reset(seed=1)
    road_c = [env.step(np.zeros(1))[0] for _ in range(30)]
    assert np.array_equal(road_a, road_c) and not np.array_equal(road_a, road_b)


def test_vector_env_equals_single_envs_and_resets_in_lockstep():
    n = 3
    vector = qcsim.gym.QuarterCarVectorEnv(n, SETTINGS, nthread=2, **RAW)
    obs, _ = vector.reset(seed=[5, 6, 7])
    gains = np.array([0.0, 200.0, 500.0])
    rows = [obs]
    for _ in range(100):
        obs, reward, terminated, truncated, _ = vector.step((-gains * obs[:, 1])[:, None])
        rows.append(obs)
    assert truncated.all() and not terminated.any()
    for k in range(n):
        single = qcsim.gym.QuarterCarEnv(SETTINGS, **RAW)
        o, _ = single.reset(seed=5 + k)
        mine = [o]
        for _ in range(100):
            o, *_ = single.step(np.array([-gains[k] * o[1]]))
            mine.append(o)
        assert np.array_equal(np.array(rows)[:, k], np.array(mine)), k
    obs, reward, terminated, truncated, _ = vector.step(np.zeros((n, 1)))  # next step: the reset
    assert np.array_equal(obs, np.array(rows)[0]) and not reward.any()
