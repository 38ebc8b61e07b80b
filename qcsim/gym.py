"""Gymnasium environments of the rig: `import qcsim.gym` registers "qcsim/QuarterCar-v0".

The agent is the controller: every control period Δt it sees what the rig's sensors report and
commands the pneumatic force, which the rig applies after the delay d, exactly as in `qcsim run`:
the same pieces of its loop (qcsim.sim.simulation.run_loop): the MuJoCo engine
(`qcsim.rig.simulators.MujocoRigs`, with its valve lag and pole friction), the sensor noise of the
settings' [noise] table (`Noise`, seeded by its seed, the same stream every episode), the
divergence checks, and the settings' one check (`qcsim.config`). An episode with a given sequence
of actions observes, bit for bit, what a controller commanding them would measure in `qcsim.run`.

Observation (float64, SI units), what the `Measurement` of a controller holds (with the sensor
noise; the reward is of the true signals):

| index | name               | sensor                                      | unit   |
|-------|--------------------|---------------------------------------------|--------|
| 0     | acc_z1_m_per_s2    | S1 body acceleration (gravity removed)      | m/s²   |
| 1     | vel_z1_m_per_s     | S2 body velocity                            | m/s    |
| 2     | z1_m               | S4 body displacement from equilibrium       | m      |
| 3     | vel_z2_m_per_s     | S3 wheel velocity                           | m/s    |
| 4     | z2_m               | S5 wheel displacement from equilibrium      | m      |
| 5     | u_applied_N        | force the actuator applies now (delayed u)  | N      |

Action: the commanded force u in newtons, shape (1,) (or one number), within ±(the rig's force
limit, or `max_force_N` if it has none); actions outside are clipped. An action that is not
finite numbers of that shape (text, None, NaN, a list of two) is refused with a one-line
QcsimInputError (a ValueError) naming it; so is stepping before reset() or after the episode
ended (gymnasium.error.ResetNeeded: call reset() first).
Reward: by default −(q1ż1² + q2(z1 − z2)² + q3ż2² + q4(z2 − w)² + r u²), the negative integrand of
J (eq. 8) at the new true sample with the weights of the settings' [controller] table, so that the
mean reward over the window is −J; or `reward(true_row: dict, u_N) -> float` of your own.
terminated: the run diverged (info["diverged_reason"] says why); truncated: the run's duration.
`reset(seed=...)` seeds the road (random and ISO 8608 roads; a sine has nothing to seed), not the
sensor noise (its seed is the settings' [noise] seed).
"""

from __future__ import annotations

import dataclasses
import numbers

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded
from gymnasium.vector import AutoresetMode, VectorEnv

from qcsim.errors import QcsimInputError, require_finite, require_seed
from qcsim.rig.equations import cost_integrand
from qcsim.rig.model import build_model
from qcsim.rig.simulators import COL, ROAD_BLOCK_PERIODS, MujocoRigs
from qcsim.sim.batch import check_batchable
from qcsim.sim.config import config_from
from qcsim.sim.metrics import J_COLUMNS
from qcsim.sim.simulation import MAX_FORCE_N, Noise, divergence

OBSERVATION = ("acc_z1_m_per_s2", "vel_z1_m_per_s", "z1_m", "vel_z2_m_per_s", "z2_m", "u_applied_N")
DEFAULT_MAX_FORCE_N = 500.0  # the action bound for a rig without a force limit
ENV_ID = "qcsim/QuarterCar-v0"
_OBS = [COL[c] for c in OBSERVATION]
_J = [COL[c] for c in J_COLUMNS]


class _Rigs:
    """N rigs in lockstep for the environments: reset, then one control period per step, through
    the pieces of `qcsim run`'s loop (the plant, its divergence checks, the sensor noise)."""

    def __init__(self, configs, nthread: int):
        for c in configs:
            if c.plant != "3dof":
                raise QcsimInputError("run.plant", c.plant, "3dof: the environments step the MuJoCo rig")
        check_batchable(configs, name="settings")  # one duration, timestep, Δt and delay
        self.configs, self.nthread = configs, nthread
        self.ticks = round(configs[0].duration_s / configs[0].rig.control_period_s)
        weights = [c.control.weights for c in configs]
        self.weights = dataclasses.replace(weights[0], **{f.name: np.array([getattr(w, f.name) for w in weights])
                                                          for f in dataclasses.fields(weights[0])})
        self.models = [build_model(c.rig) for c in configs]
        self.plant = None
        self.running = False  # an episode is under way: step() may be called

    def reset(self, roads):
        if self.plant is not None:
            self.plant.close()
        self.plant = MujocoRigs(None, roads, nthread=self.nthread, models=self.models)
        self.plant.reset(self.ticks)
        self.noise = Noise([c.noise for c in self.configs], min(ROAD_BLOCK_PERIODS, self.ticks + 1))  # as run_configs
        self.tick = 0
        self.alive = np.ones(len(self.configs), dtype=bool)
        self.sample = self.plant.sample(True)
        self.running = True
        return self.sample

    def measured(self):
        """(N, 6) what the rigs' controllers would measure now: the true signals with the sensor noise."""
        return self.noise.measure(self.tick, self.sample[:, _OBS], self.alive)

    def require_running(self) -> None:
        if not self.running:
            raise ResetNeeded("no episode is running (before the first reset, or after the episode ended): "
                              "call reset() first")

    def step(self, u):
        """Advance one Δt with commands u (N,); returns the new sample and who diverged, with why."""
        self.require_running()
        self.plant.advance(np.where(self.alive, u, 0.0))
        self.tick += 1
        self.sample = self.plant.sample(True)
        sick = {k: r for k, r in divergence(self.sample, self.plant.failures()).items() if self.alive[k]}
        for k in sick:
            self.alive[k] = False
        if self.tick >= self.ticks or not self.alive.any():
            self.plant.close()
            self.running = False
        return self.sample, sick

    def rewards(self, sample):
        return -cost_integrand(*sample[:, _J].T, self.weights)

    def close(self):
        if self.plant is not None:
            self.plant.close()
        self.running = False


def _forces(action, shapes, low, high, allowed: str) -> np.ndarray:
    """The action as commanded forces (flat), clipped to [low, high]; an action of another shape, of
    values that are not numbers (text, None, booleans) or not finite: a one-line QcsimInputError."""
    try:
        a = np.asarray(action)
    except (TypeError, ValueError):  # a ragged list
        a = np.asarray(None)
    if a.dtype.kind not in "iuf":
        got = "text" if a.dtype.kind in "US" else "booleans" if a.dtype.kind == "b" else f"a {type(action).__name__}"
        raise QcsimInputError("action", _shown(action), f"{allowed} (got {got})")
    if a.shape not in shapes:
        raise QcsimInputError("action", _shown(action), f"{allowed} (got shape {a.shape})")
    u = a.astype(float).reshape(-1)
    if not np.isfinite(u).all():
        raise QcsimInputError("action", _shown(action), f"{allowed} (got NaN or infinity)")
    return np.clip(u, low, high)


def _shown(action):
    """The action as an error message shows it: itself if short, else its type and shape (one line)."""
    text = repr(action)
    if "\n" not in text and len(text) <= 60:
        return action
    return f"<{type(action).__name__} of shape {getattr(action, 'shape', '?')}>"


def _check_options(max_force_N, reward, nthread) -> None:
    require_finite("max_force_N", max_force_N, f"a finite force > 0 and <= {MAX_FORCE_N:g} N (beyond it MuJoCo "
                                               "discards the command)", lambda v: 0 < v <= MAX_FORCE_N)
    if reward is not None and not callable(reward):
        raise QcsimInputError("reward", reward, "None (the integrand of J) or a function reward(row, u_N) -> float")
    if isinstance(nthread, bool) or not isinstance(nthread, int) or nthread < 0:
        raise QcsimInputError("nthread", nthread, "a whole number >= 0")


def _roads(configs, seeds):
    """Each config's road, with its seed replaced where one is given and the road has one."""
    out = []
    for c, seed in zip(configs, seeds, strict=True):
        road = dict(c.road)
        if seed is not None and c.make_road().takes_seed():
            road["seed"] = int(seed)
        out.append(dataclasses.replace(c, road=road).make_road())
    return out


def _user_reward(reward_fn, row, u_N) -> float:
    """A reward function of your own on one sampled row: the observation by name, and the road."""
    observation = dict(zip(OBSERVATION, row[_OBS].tolist(), strict=True))
    return float(reward_fn(observation | {"road_w_m": float(row[COL["road_w_m"]])}, u_N))


def _bound(config, max_force_N):
    limit = config.rig.force_limit_N
    return float(limit if limit is not None else max_force_N)


def _noise_seeds(configs):
    """One settings for N rigs: rig k's sensor noise from [noise] seed + k (as its road from seed + k)."""
    return [c if not c.noise.active else
            dataclasses.replace(c, noise=dataclasses.replace(c.noise, seed=c.noise.seed + k))
            for k, c in enumerate(configs)]


class QuarterCarEnv(gymnasium.Env):
    """One rig (module docstring). settings: as for `qcsim.run` (dict, TOML path or RunConfig;
    its run.method is ignored: the agent controls). reward: None (−integrand of J) or a callable."""

    metadata = {"render_modes": []}

    def __init__(self, settings=None, *, reward=None, max_force_N: float = DEFAULT_MAX_FORCE_N):
        _check_options(max_force_N, reward, 0)
        self.config = config_from(settings)
        self._rigs = _Rigs([self.config], nthread=0)
        bound = _bound(self.config, max_force_N)
        self.action_space = spaces.Box(-bound, bound, shape=(1,), dtype=np.float64)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(len(OBSERVATION),), dtype=np.float64)
        self.reward_fn = reward
        self._seed = None

    def reset(self, *, seed=None, options=None):
        if seed is not None:
            require_seed("seed", seed)
            seed = self._seed = int(seed)  # numpy's integers too
        super().reset(seed=seed)
        self._rigs.reset(_roads([self.config], [self._seed]))
        return self._rigs.measured()[0], {"t_s": 0.0}

    def step(self, action):
        rigs = self._rigs
        rigs.require_running()
        u = _forces(action, ((1,), ()), self.action_space.low, self.action_space.high,
                    "a finite force in N: an array of shape (1,), or one number")
        sample, sick = rigs.step(u)
        row = sample[0]
        info = {"t_s": rigs.tick * self.config.rig.control_period_s, "u_command_N": float(u[0])}
        observation = rigs.measured()[0]
        if sick:
            info["diverged_reason"] = sick[0]
            return np.nan_to_num(observation, posinf=0.0, neginf=0.0), 0.0, True, False, info
        if self.reward_fn is None:
            reward = float(rigs.rewards(sample)[0])
        else:
            reward = _user_reward(self.reward_fn, row, float(u[0]))
        return observation, reward, False, rigs.tick >= rigs.ticks, info

    def close(self):
        self._rigs.close()


class QuarterCarVectorEnv(VectorEnv):
    """N rigs stepped together by the batch engine (one `mujoco.rollout` call per step, `nthread`
    threads), each with its own road seed (seed + k). All N episodes run in lockstep: every rig is
    truncated at the run's duration and the next step resets them all (autoreset "next step"); a
    rig that diverges is terminated there, and until that reset its observation stays frozen and
    its reward is 0. settings: one for all rigs (rig k's sensor noise then from [noise] seed + k),
    or a list of num_envs (one duration, Δt and delay). Actions: shape (num_envs, 1) or (num_envs,),
    finite numbers; reset(seed=...): a whole number (rig k's road from seed + k) or a list of
    num_envs of them (None: the settings' road seed)."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int | None = None, settings=None, *, nthread: int = 2, reward=None,
                 max_force_N: float = DEFAULT_MAX_FORCE_N):
        _check_options(max_force_N, reward, nthread)
        many = isinstance(settings, (list, tuple))
        if num_envs is not None and (isinstance(num_envs, bool) or not isinstance(num_envs, numbers.Integral)
                                     or num_envs < 1 or (many and num_envs != len(settings))):
            raise QcsimInputError("num_envs", num_envs, "a whole number >= 1"
                                  + (f", the length of the settings list ({len(settings)})" if many else ""))
        if many:
            self.configs = [config_from(s) for s in settings]
        else:
            self.configs = _noise_seeds([config_from(settings)] * int(num_envs or 1))
        self.num_envs = len(self.configs)
        self._rigs = _Rigs(self.configs, nthread=nthread)
        bounds = np.array([_bound(c, max_force_N) for c in self.configs])
        self.single_action_space = spaces.Box(-bounds.min(), bounds.min(), shape=(1,), dtype=np.float64)
        self.single_observation_space = spaces.Box(-np.inf, np.inf, shape=(len(OBSERVATION),), dtype=np.float64)
        self.action_space = spaces.Box(-bounds[:, None], bounds[:, None], dtype=np.float64)
        self._low, self._high = -bounds, bounds
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(self.num_envs, len(OBSERVATION)), dtype=np.float64)
        self.reward_fn = reward
        self._seeds = [None] * self.num_envs
        self._needs_reset = False

    def reset(self, *, seed=None, options=None):
        if seed is not None:
            self._seeds = self._seed_list(seed)
        self._rigs.reset(_roads(self.configs, self._seeds))
        self._needs_reset = False
        self._obs = self._rigs.measured().copy()
        return self._obs.copy(), {}

    def _seed_list(self, seed) -> list:
        """Each rig's road seed: `seed` + k, or the list's k-th entry (exactly num_envs of them)."""
        allowed = f"a whole number >= 0, or a list of {self.num_envs} (num_envs) whole numbers >= 0 (or None)"
        if isinstance(seed, np.ndarray):
            seed = seed.tolist()
        if not isinstance(seed, (list, tuple)):
            require_seed("seed", seed)
            return [int(seed) + k for k in range(self.num_envs)]
        if len(seed) != self.num_envs or not all(s is None or (isinstance(s, numbers.Integral)
                                                              and not isinstance(s, bool) and s >= 0) for s in seed):
            raise QcsimInputError("seed", seed, allowed)
        return list(seed)

    def step(self, actions):
        if self._needs_reset:
            obs, info = self.reset()
            zeros = np.zeros(self.num_envs)
            return obs, zeros, np.zeros(self.num_envs, bool), np.zeros(self.num_envs, bool), info
        rigs = self._rigs
        rigs.require_running()
        n = self.num_envs
        u = _forces(actions, ((n, 1), (n,)), self._low, self._high,
                    f"finite forces in N: an array of shape ({n}, 1), or ({n},)")
        was_alive = rigs.alive.copy()
        sample, sick = rigs.step(u)
        terminated = np.zeros(self.num_envs, bool)
        terminated[list(sick)] = True
        if self.reward_fn is None:
            rewards = np.where(rigs.alive, rigs.rewards(sample), 0.0)
        else:
            rewards = np.array([_user_reward(self.reward_fn, sample[k], u[k]) if rigs.alive[k] else 0.0
                                for k in range(self.num_envs)])
        self._obs[rigs.alive] = rigs.measured()[rigs.alive]
        truncated = np.full(self.num_envs, rigs.tick >= rigs.ticks) & was_alive & ~terminated
        self._needs_reset = rigs.tick >= rigs.ticks or not rigs.alive.any()
        info = {"t_s": rigs.tick * self.configs[0].rig.control_period_s}
        if sick:
            info["diverged_reason"] = np.array([sick.get(k, "") for k in range(self.num_envs)], dtype=object)
        return self._obs.copy(), rewards, terminated, truncated, info

    def close(self, **kwargs):
        self._rigs.close()


if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="qcsim.gym:QuarterCarEnv",
                       vector_entry_point="qcsim.gym:QuarterCarVectorEnv")
