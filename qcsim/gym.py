"""Gymnasium environments of the rig: `import qcsim.gym` registers "qcsim/QuarterCar-v0".

The agent is the controller: every control period Δt it sees what the rig's sensors report and
commands the pneumatic force, which the rig applies after the delay d, exactly as in `qcsim run`
(the same MuJoCo engine, `qcsim.rig.simulators.MujocoRigs`, and the same divergence rules).

Observation (float64, SI units), what the `Measurement` of a controller holds:

| index | name               | sensor                                      | unit   |
|-------|--------------------|---------------------------------------------|--------|
| 0     | acc_z1_m_per_s2    | S1 body acceleration (gravity removed)      | m/s²   |
| 1     | vel_z1_m_per_s     | S2 body velocity                            | m/s    |
| 2     | z1_m               | S4 body displacement from equilibrium       | m      |
| 3     | vel_z2_m_per_s     | S3 wheel velocity                           | m/s    |
| 4     | z2_m               | S5 wheel displacement from equilibrium      | m      |
| 5     | u_applied_N        | force the actuator applies now (delayed u)  | N      |

Action: the commanded force u in newtons, shape (1,), within ±(the rig's force limit, or
`max_force_N` if it has none); actions outside are clipped.
Reward: by default −(q1ż1² + q2(z1 − z2)² + q3ż2² + q4(z2 − w)² + r u²), the negative integrand of
J (eq. 8) at the new sample with the weights of the settings' [controller] table, so that the
mean reward over the window is −J; or `reward(observation_row: dict, u_N) -> float` of your own.
terminated: the run diverged (info["diverged_reason"] says why); truncated: the run's duration.
`reset(seed=...)` seeds the road (random and ISO 8608 roads; a sine has nothing to seed).
"""

from __future__ import annotations

import dataclasses

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv

from qcsim.api import config as make_config
from qcsim.rig.equations import cost_integrand
from qcsim.rig.model import build_model
from qcsim.rig.simulators import COL, MujocoRigs
from qcsim.sim.metrics import J_COLUMNS
from qcsim.sim.simulation import divergence

OBSERVATION = ("acc_z1_m_per_s2", "vel_z1_m_per_s", "z1_m", "vel_z2_m_per_s", "z2_m", "u_applied_N")
DEFAULT_MAX_FORCE_N = 500.0  # the action bound for a rig without a force limit
ENV_ID = "qcsim/QuarterCar-v0"
_OBS = [COL[c] for c in OBSERVATION]
_J = [COL[c] for c in J_COLUMNS]


class _Rigs:
    """N rigs in lockstep for the environments: reset, then one control period per step."""

    def __init__(self, configs, nthread: int):
        self.configs, self.nthread = configs, nthread
        self.ticks = round(configs[0].duration_s / configs[0].rig.control_period_s)
        weights = [c.control.weights for c in configs]
        self.weights = dataclasses.replace(weights[0], **{f.name: np.array([getattr(w, f.name) for w in weights])
                                                          for f in dataclasses.fields(weights[0])})
        self.models = [build_model(c.rig) for c in configs]

    def reset(self, roads):
        self.plant = MujocoRigs(None, roads, nthread=self.nthread, models=self.models)
        self.plant.reset(self.ticks)
        self.tick = 0
        self.alive = np.ones(len(self.configs), dtype=bool)
        self.sample = self.plant.sample(True)
        return self.sample

    def step(self, u):
        """Advance one Δt with commands u (N,); returns the new sample and who diverged, with why."""
        self.plant.advance(np.where(self.alive, u, 0.0))
        self.tick += 1
        self.sample = self.plant.sample(True)
        sick = {k: r for k, r in divergence(self.sample, self.plant.failures()).items() if self.alive[k]}
        for k in sick:
            self.alive[k] = False
        if self.tick >= self.ticks or not self.alive.any():
            self.plant.close()
        return self.sample, sick

    def rewards(self, sample):
        return -cost_integrand(*sample[:, _J].T, self.weights)


def _roads(configs, seeds):
    """Each config's road, with its seed replaced where one is given and the road has one."""
    out = []
    for c, seed in zip(configs, seeds):
        road = dict(c.road)
        if seed is not None and road.get("kind") in ("random", "iso8608"):
            road["seed"] = int(seed)
        out.append(dataclasses.replace(c, road=road).make_road())
    return out


def _user_reward(reward_fn, row, u_N) -> float:
    """A reward function of your own on one sampled row: the observation by name, and the road."""
    return float(reward_fn(dict(zip(OBSERVATION, row[_OBS].tolist())) | {"road_w_m": float(row[COL["road_w_m"]])}, u_N))


def _bound(config, max_force_N):
    limit = config.rig.force_limit_N
    return float(limit if limit is not None else max_force_N)


class QuarterCarEnv(gymnasium.Env):
    """One rig (module docstring). settings: as for `qcsim.run` (dict, TOML path or RunConfig;
    its run.method is ignored: the agent controls). reward: None (−integrand of J) or a callable."""

    metadata = {"render_modes": []}

    def __init__(self, settings=None, *, reward=None, max_force_N: float = DEFAULT_MAX_FORCE_N):
        self.config = make_config(settings)
        self._rigs = _Rigs([self.config], nthread=0)
        bound = _bound(self.config, max_force_N)
        self.action_space = spaces.Box(-bound, bound, shape=(1,), dtype=np.float64)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(len(OBSERVATION),), dtype=np.float64)
        self.reward_fn = reward
        self._seed = None

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if seed is not None:
            self._seed = seed
        sample = self._rigs.reset(_roads([self.config], [self._seed]))
        return sample[0, _OBS].copy(), {"t_s": 0.0}

    def step(self, action):
        u = float(np.clip(np.asarray(action, dtype=float).reshape(-1)[0], self.action_space.low[0],
                          self.action_space.high[0]))
        rigs = self._rigs
        sample, sick = rigs.step(np.array([u]))
        row = sample[0]
        info = {"t_s": rigs.tick * self.config.rig.control_period_s, "u_command_N": u}
        if sick:
            info["diverged_reason"] = sick[0]
            return np.nan_to_num(row[_OBS], posinf=0.0, neginf=0.0), 0.0, True, False, info
        if self.reward_fn is None:
            reward = float(rigs.rewards(sample)[0])
        else:
            reward = _user_reward(self.reward_fn, row, u)
        return row[_OBS].copy(), reward, False, rigs.tick >= rigs.ticks, info


class QuarterCarVectorEnv(VectorEnv):
    """N rigs stepped together by the batch engine (one `mujoco.rollout` call per step, `nthread`
    threads), each with its own road seed (seed + k). All N episodes run in lockstep: every rig is
    truncated at the run's duration and the next step resets them all (autoreset "next step"); a
    rig that diverges is terminated there, and until that reset its observation stays frozen and
    its reward is 0. settings: one for all rigs, or a list of N (one duration, Δt and delay)."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, settings=None, *, nthread: int = 2, reward=None,
                 max_force_N: float = DEFAULT_MAX_FORCE_N):
        if isinstance(settings, list):
            self.configs = [make_config(s) for s in settings]
        else:
            self.configs = [make_config(settings)] * num_envs
        from qcsim.sim.batch import check_batchable

        check_batchable(self.configs, name="settings")
        self.num_envs = len(self.configs)
        self._rigs = _Rigs(self.configs, nthread=nthread)
        bounds = np.array([_bound(c, max_force_N) for c in self.configs])
        self.single_action_space = spaces.Box(-bounds.min(), bounds.min(), shape=(1,), dtype=np.float64)
        self.single_observation_space = spaces.Box(-np.inf, np.inf, shape=(len(OBSERVATION),), dtype=np.float64)
        self.action_space = spaces.Box(-bounds[:, None], bounds[:, None], dtype=np.float64)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(self.num_envs, len(OBSERVATION)), dtype=np.float64)
        self.reward_fn = reward
        self._seeds = [None] * self.num_envs
        self._needs_reset = False

    def reset(self, *, seed=None, options=None):
        if seed is not None:
            self._seeds = list(seed) if isinstance(seed, (list, tuple)) else [seed + k for k in range(self.num_envs)]
        sample = self._rigs.reset(_roads(self.configs, self._seeds))
        self._needs_reset = False
        self._obs = sample[:, _OBS].copy()
        return self._obs.copy(), {}

    def step(self, actions):
        if self._needs_reset:
            obs, info = self.reset()
            zeros = np.zeros(self.num_envs)
            return obs, zeros, np.zeros(self.num_envs, bool), np.zeros(self.num_envs, bool), info
        rigs = self._rigs
        u = np.clip(np.asarray(actions, dtype=float).reshape(self.num_envs), self.action_space.low[:, 0],
                    self.action_space.high[:, 0])
        was_alive = rigs.alive.copy()
        sample, sick = rigs.step(u)
        terminated = np.zeros(self.num_envs, bool)
        terminated[list(sick)] = True
        if self.reward_fn is None:
            rewards = np.where(rigs.alive, rigs.rewards(sample), 0.0)
        else:
            rewards = np.array([_user_reward(self.reward_fn, sample[k], u[k]) if rigs.alive[k] else 0.0
                                for k in range(self.num_envs)])
        self._obs[rigs.alive] = sample[rigs.alive][:, _OBS]
        truncated = np.full(self.num_envs, rigs.tick >= rigs.ticks) & was_alive & ~terminated
        self._needs_reset = rigs.tick >= rigs.ticks or not rigs.alive.any()
        info = {"t_s": rigs.tick * self.configs[0].rig.control_period_s}
        if sick:
            info["diverged_reason"] = np.array([sick.get(k, "") for k in range(self.num_envs)], dtype=object)
        return self._obs.copy(), rewards, terminated, truncated, info


if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="qcsim.gym:QuarterCarEnv", vector_entry_point="qcsim.gym:QuarterCarVectorEnv")
