"""The Gymnasium environments are `qcsim run`'s loop, not a second one: with sensor noise, valve lag
and pole friction, an episode of given actions observes bit for bit what a controller commanding
the same forces measures in `qcsim.run`, and its rewards are of the true signals."""

import numpy as np
import pytest

pytest.importorskip("gymnasium")

import qcsim  # noqa: E402
import qcsim.gym  # noqa: E402
from qcsim.rig.equations import cost_integrand  # noqa: E402

NOISY = {"run": {"duration_s": 1.0, "transient_s": 0.0}, "road": {"kind": "random", "rms_m": 1e-3, "seed": 7},
         "rig": {"valve_time_constant_s": 0.005, "pole_friction_z1_N": 2.0},
         "noise": {"acc_m_per_s2": 0.05, "vel_m_per_s": 1e-3, "pos_m": 1e-3, "force_N": 1.0, "seed": 11,
                   "acc_bias_m_per_s2": 0.01, "encoder_resolution_m": 1e-5}}
RAW = {"observation": "si", "action": "newton"}  # the raw forms: float64 SI signals, forces in N
ACTIONS = np.random.default_rng(0).uniform(-200.0, 200.0, 100)


class Replay:
    """A controller that commands the forces u_N in turn and records each Measurement it is given
    as its signals (so the run's trajectory holds what it measured, tick by tick)."""

    signal_names = tuple(f"seen_{name}" for name in qcsim.gym.OBSERVATION)
    uses_acceleration = True

    def __init__(self, plant, u_N=()):
        self.u, self.tick, self.seen = list(u_N), 0, (0.0,) * 6

    def reset(self):
        self.tick = 0

    def __call__(self, m):
        self.seen = (m.acc_z1_m_per_s2, m.vel_z1_m_per_s, m.z1_m, m.vel_z2_m_per_s, m.z2_m, m.u_applied_N)
        u = self.u[min(self.tick, len(self.u) - 1)]
        self.tick += 1
        return u

    def signals(self):
        return self.seen


def _episode(env, seed=7):
    obs, _ = env.reset(options={"road_seed": seed})  # the settings' road (seed 7) this episode
    rows, rewards = [obs], []
    for u in ACTIONS:
        obs, reward, terminated, truncated, _ = env.step(np.array([u]))
        rows.append(obs)
        rewards.append(reward)
        assert not terminated
    assert truncated
    return np.array(rows), np.array(rewards)


def test_an_episode_observes_what_a_controller_measures_in_qcsim_run_bit_for_bit():
    rows, rewards = _episode(qcsim.gym.QuarterCarEnv(NOISY, **RAW))
    replay = qcsim.run({**NOISY, "controller": {"options": {"u_N": ACTIONS.tolist()}}}, controller=Replay)
    t = replay.trajectory
    assert not replay.diverged and len(rows) == len(t["time_s"]) == 101
    for j, name in enumerate(qcsim.gym.OBSERVATION):
        assert np.array_equal(rows[:, j], t[f"seen_{name}"]), name
        assert not np.array_equal(rows[1:, j], t[name][1:]), name  # the noise is there: not the truth
    truth = -cost_integrand(t["vel_z1_m_per_s"], t["susp_m"], t["vel_z2_m_per_s"], t["tire_m"], t["u_applied_N"],
                            replay.config.control.weights)[1:]
    assert np.array_equal(rewards, truth)  # the reward is of the true signals


def test_the_noise_is_the_settings_and_the_same_every_episode():
    env = qcsim.gym.QuarterCarEnv(NOISY, **RAW)
    first, _ = _episode(env)
    again, _ = _episode(env)
    quiet, _ = _episode(qcsim.gym.QuarterCarEnv({k: v for k, v in NOISY.items() if k != "noise"}, **RAW))
    other, _ = _episode(qcsim.gym.QuarterCarEnv({**NOISY, "noise": {**NOISY["noise"], "seed": 12}}, **RAW))
    assert np.array_equal(first, again)
    assert not np.array_equal(first, quiet) and not np.array_equal(first, other)


def test_vector_env_rig_k_has_noise_seed_plus_k_and_equals_the_single_env():
    n = 2
    vector = qcsim.gym.QuarterCarVectorEnv(n, NOISY, nthread=0, **RAW)
    obs, _ = vector.reset(options={"road_seed": 7})
    rows = [obs]
    for u in ACTIONS:
        obs, *_ = vector.step(np.full((n, 1), u))
        rows.append(obs)
    rows = np.array(rows)
    for k in range(n):
        single = {**NOISY, "noise": {**NOISY["noise"], "seed": NOISY["noise"]["seed"] + k}}
        assert np.array_equal(rows[:, k], _episode(qcsim.gym.QuarterCarEnv(single, **RAW))[0]), k
    assert not np.array_equal(rows[:, 0], rows[:, 1])  # one road, but each rig's own noise


PLAIN = {"run": {"duration_s": 1.0, "transient_s": 0.0}, "road": {"kind": "random", "rms_m": 1e-3, "seed": 7},
         "noise": {"acc_m_per_s2": 0.05, "vel_m_per_s": 1e-3, "seed": 11}}


def test_the_block_path_steps_four_periods_a_call_and_observes_what_qcsim_run_measures():
    """On a rig with no valve lag or pole friction the environment steps m = l periods per rollout
    call (MujocoRigs.block): the forces of the next l periods are known, so one call serves four
    steps. Its episode is still the one `qcsim.run` measures, bit for bit, the last tick included."""
    env = qcsim.gym.QuarterCarEnv(PLAIN, **RAW)
    rows, rewards = _episode(env)
    assert env._rigs.blocks and env._rigs.plant.block == 4
    replay = qcsim.run({**PLAIN, "controller": {"options": {"u_N": ACTIONS.tolist()}}}, controller=Replay)
    t = replay.trajectory
    for j, name in enumerate(qcsim.gym.OBSERVATION):
        assert np.array_equal(rows[:, j], t[f"seen_{name}"]), name
    truth = -cost_integrand(t["vel_z1_m_per_s"], t["susp_m"], t["vel_z2_m_per_s"], t["tire_m"], t["u_applied_N"],
                            replay.config.control.weights)[1:]
    assert np.array_equal(rewards, truth)


def test_vector_env_blocks_equal_one_period_a_call_when_a_rig_diverges_mid_block(monkeypatch):
    """Three rigs, one pushed out of bounds by huge forces: the terminations, the frozen observation
    and the rewards on the block path equal one period per call (MujocoRigs.block forced to 0)."""
    from qcsim.rig.simulators import MujocoRigs

    def episode():
        env = qcsim.gym.QuarterCarVectorEnv(3, PLAIN, nthread=2, max_force_N=1e7, **RAW)
        obs, _ = env.reset(options={"road_seed": 7})
        seen, rewards, ended = [obs], [], []
        for i, u in enumerate(ACTIONS):
            obs, reward, terminated, _, _ = env.step(np.array([[u], [u if i < 20 else 5e6], [-u]]))
            seen.append(obs)
            rewards.append(reward)
            ended.append(terminated)
        return np.array(seen), np.array(rewards), np.array(ended), env._rigs.blocks

    blocked = episode()
    monkeypatch.setattr(MujocoRigs, "block", property(lambda self: 0))
    per_period = episode()
    assert blocked[3] and not per_period[3]
    for a, b in zip(blocked[:3], per_period[:3], strict=True):
        assert np.array_equal(a, b)
    ended = blocked[2]
    assert ended[:, 1].sum() == 1 and not ended[:, [0, 2]].any()  # rig 1 terminated once, mid-episode
    step = int(np.flatnonzero(ended[:, 1])[0])
    assert 20 < step < 99 and step % 4 != 3  # not at a call's boundary
