"""The stable-baselines3 side of the environments (issue 22; skipped without the rl extra): its
checker passes with no warning, its VecEnv over the batch vector environment keeps SB3's
semantics (auto-reset, terminal_observation, TimeLimit.truncated, seeds), PPO learns on it."""

import warnings

import numpy as np
import pytest

pytest.importorskip("gymnasium")
sb3 = pytest.importorskip("stable_baselines3", reason="stable-baselines3 is not installed (the rl extra)")

import qcsim.gym  # noqa: E402

SETTINGS = {"run": {"duration_s": 0.3, "transient_s": 0.0}, "road": {"kind": "random", "rms_m": 2e-3}}


def test_stable_baselines3_check_env_passes_with_no_warning():
    from stable_baselines3.common.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(qcsim.gym.QuarterCarEnv(SETTINGS))


def test_sb3_vec_env_auto_resets_with_terminal_observations_and_time_limits():
    n, ticks = 3, 30
    venv = qcsim.gym.sb3_vec_env(n, SETTINGS, nthread=0)
    plain = qcsim.gym.QuarterCarVectorEnv(n, SETTINGS, nthread=0)
    venv.seed(6)
    obs = venv.reset()
    expected, info = plain.reset(seed=6)
    assert np.array_equal(obs, expected) and [i["road_seed"] for i in venv.reset_infos] == list(info["road_seed"])
    actions = np.random.default_rng(3).uniform(-1, 1, (ticks, n, 1)).astype(np.float32)
    for i in range(ticks):
        obs, rewards, dones, infos = venv.step(actions[i])
        expected, expected_rewards, _, truncated, _ = plain.step(actions[i])
        assert np.allclose(rewards, expected_rewards, rtol=1e-6, atol=0) and rewards.dtype == np.float32
        if i < ticks - 1:
            assert not dones.any() and np.array_equal(obs, expected) and infos == [{}] * n
    assert dones.all() and truncated.all()
    for k in range(n):
        assert np.array_equal(infos[k]["terminal_observation"], expected[k]) and infos[k]["TimeLimit.truncated"]
    new, _, _, _, new_info = plain.step(np.zeros((n, 1), np.float32))  # its next-step reset: the new episode
    assert np.array_equal(obs, new)
    assert [i["road_seed"] for i in venv.reset_infos] == list(new_info["road_seed"])


def test_sb3_vec_env_a_diverged_rig_is_done_and_not_truncated():
    venv = qcsim.gym.sb3_vec_env(2, SETTINGS, nthread=0, max_force_N=1e7, action="newton", observation="si")
    venv.reset()
    for _ in range(30):
        _, _, dones, infos = venv.step(np.array([[1e7], [0.0]]))
        if dones[0]:
            break
    assert dones[0] and not dones[1] and not infos[0]["TimeLimit.truncated"]
    assert "displacement beyond" in infos[0]["diverged_reason"] and "terminal_observation" in infos[0]


@pytest.mark.slow
def test_ppo_learns_on_the_sb3_vec_env():
    venv = qcsim.gym.sb3_vec_env(4, SETTINGS, nthread=0)
    model = sb3.PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=256)
    assert model.num_timesteps == 256
    action, _ = model.predict(venv.reset(), deterministic=True)
    assert action.shape == (4, 1) and np.all(np.abs(action) <= 1)
