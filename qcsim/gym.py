"""Gymnasium environments of the rig: `import qcsim.gym` registers "qcsim/QuarterCar-v0".

The agent is the controller: every control period Δt it sees what the rig's sensors report and
commands the pneumatic force, which the rig applies after the delay d, exactly as in `qcsim run`:
the same pieces of its loop (qcsim.sim.simulation.run_loop): the MuJoCo engine
(`qcsim.rig.simulators.MujocoRigs`, with its valve lag and pole friction), the sensor noise of the
settings' [noise] table (`Noise`, seeded by its seed, the same stream every episode), the
divergence checks, and the settings' one check (`qcsim.config`). An episode with a given sequence
of actions observes, bit for bit, what a controller commanding them would measure in `qcsim.run`.

Observation: what the `Measurement` of a controller holds (with the sensor noise; the reward is
of the true signals). By default (observation="scaled") float32, each signal divided by its scale
below and clipped to ±SCALED_OBSERVATION_BOUND (10: ten scales, far beyond the paper's runs);
observation="si": the raw float64 signals in SI units, unbounded.

| index | name               | sensor                                      | unit   | scale (OBSERVATION_SCALE) |
|-------|--------------------|---------------------------------------------|--------|---------------------------|
| 0     | acc_z1_m_per_s2    | S1 body acceleration (gravity removed)      | m/s²   | 1 m/s²                    |
| 1     | vel_z1_m_per_s     | S2 body velocity                            | m/s    | 0.05 m/s                  |
| 2     | z1_m               | S4 body displacement from equilibrium       | m      | 0.005 m                   |
| 3     | vel_z2_m_per_s     | S3 wheel velocity                           | m/s    | 0.05 m/s                  |
| 4     | z2_m               | S5 wheel displacement from equilibrium      | m      | 0.005 m                   |
| 5     | u_applied_N        | force the actuator applies now (delayed u)  | N      | the force bound B         |

(The scales are the passive rig's peaks on the paper's random road, rounded: the signals are of
order one.) Action: by default (action="unit") float32 a in [−1, 1], shape (1,), the commanded
force u = a·B newtons; action="newton": u itself in newtons (float64) within ±B. B is the rig's
force limit, or `max_force_N` if it has none. Actions outside are clipped. An action that is not
finite numbers of that shape (text, None, NaN, a list of two) is refused with a one-line
QcsimInputError (a ValueError) naming it; so is stepping before reset() or after the episode
ended (gymnasium.error.ResetNeeded: call reset() first).
Reward: by default −(q1ż1² + q2(z1 − z2)² + q3ż2² + q4(z2 − w)² + r u²), the negative integrand of
J (eq. 8) at the new true sample with the weights of the settings' [controller] table, so that the
mean reward over the window is −J; or `reward(true_row: dict, u_N) -> float` of your own.
terminated: the run diverged (info["diverged_reason"] says why); truncated: the run's duration.

Episodes: every reset() draws the episode's road seed (and, with mass_variation v > 0, the body
and wheel masses, each × U(1 − v, 1 + v)) from the environment's own generator `np_random`, which
`reset(seed=...)` seeds (Gymnasium's convention: seed once, and every later episode follows from
it; never seeded, it starts from fresh entropy). info of reset() records the episode's
"road_seed", "m1_kg" and "m2_kg", so `qcsim.run` with that road seed (and masses) reruns it.
`reset(options={"road_seed": N})` pins this episode's road seed to N (the draw still happens, so
the later episodes do not move). A sine road has nothing to seed: the same every episode. The
sensor noise is the settings' [noise] seed, the same every episode.
The default settings (settings=None) are qcsim's defaults on the paper's random road (the 5 Hz
band-limited road of Table 2) rather than its sine, so that episodes differ; MAX_EPISODE_STEPS
(2000: the default 20 s run at Δt = 10 ms) is the registration's `max_episode_steps`.

Render: render_mode="rgb_array" draws the rig with MuJoCo's offscreen renderer (`mujoco.Renderer`;
displacements magnified RENDER_MAGNIFICATION times, the rig's millimetres being invisible at its
scale); on Linux without a display and without MUJOCO_GL it uses EGL, else OSMesa; with neither a
one-line QcsimInputError naming render_mode. render_mode="human" opens MuJoCo's own viewer window
(`mujoco.viewer.launch_passive`), updated at every step; it needs a display, so it is offered
(metadata["render_modes"]) only where there is one.

Environments pickle: the unpickled one has the same settings, options and generator state (its
next reset() gives the episode the original's would); an episode under way is not carried (the
copy needs reset()). `sb3_vec_env` wraps the vector environment as a stable-baselines3 VecEnv.
"""

from __future__ import annotations

import dataclasses
import numbers
import os
import sys
from collections.abc import Callable, Sequence
from typing import Any, Literal

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv

from qcsim.errors import QcsimInputError, one_line, require_finite, require_seed
from qcsim.rig.equations import cost_integrand
from qcsim.rig.model import build_models
from qcsim.rig.simulators import COL, ROAD_BLOCK_PERIODS, MujocoRigs
from qcsim.sim.batch import check_batchable
from qcsim.sim.config import RunConfig, config_from
from qcsim.sim.metrics import J_COLUMNS
from qcsim.sim.simulation import MAX_FORCE_N, Noise, divergence

OBSERVATION = ("acc_z1_m_per_s2", "vel_z1_m_per_s", "z1_m", "vel_z2_m_per_s", "z2_m", "u_applied_N")
# Each observed signal's scale in its SI unit (observation="scaled" divides by it); None: the force bound B.
OBSERVATION_SCALE: dict[str, float | None] = {"acc_z1_m_per_s2": 1.0, "vel_z1_m_per_s": 0.05, "z1_m": 0.005,
                                              "vel_z2_m_per_s": 0.05, "z2_m": 0.005, "u_applied_N": None}
SCALED_OBSERVATION_BOUND = 10.0  # the scaled observation is clipped to ± this (its Box's bounds)
DEFAULT_MAX_FORCE_N = 500.0  # the action bound for a rig without a force limit
# settings=None: qcsim's defaults on the paper's random road (Table 2's), so that episodes differ.
DEFAULT_SETTINGS = {"road": {"kind": "random", "bandwidth_hz": 5.0}}
MAX_EPISODE_STEPS = 2000  # the default settings' 20 s at Δt = 10 ms: the registration's max_episode_steps
RENDER_MAGNIFICATION = 20.0  # rgb_array/human draw displacements this many times their size
ENV_ID = "qcsim/QuarterCar-v0"
ObservationForm = Literal["scaled", "si"]
ActionForm = Literal["unit", "newton"]
RenderMode = Literal["rgb_array", "human"]
RewardFunction = Callable[[dict, float], float]
Settings = dict | str | os.PathLike | RunConfig | None
_OBS = [COL[c] for c in OBSERVATION]
_J = [COL[c] for c in J_COLUMNS]
_SEED_RANGE = 2**31  # episodes' road seeds are drawn in [0, 2**31)


def _has_display() -> bool:
    """A window can open here: macOS and Windows, or an X11/Wayland display on other systems."""
    return sys.platform in ("darwin", "win32") or bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


RENDER_MODES = ["rgb_array", "human"] if _has_display() else ["rgb_array"]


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
        self.settings_models = self.models = build_models([c.rig for c in configs])
        self.plant = None
        self.running = False  # an episode is under way: step() may be called

    def reset(self, roads, rigs=None):
        """A new episode on `roads`; rigs: each rig's RigParameters this episode (None: the settings')."""
        if self.plant is not None:
            self.plant.close()
        self.models = self.settings_models if rigs is None else build_models(rigs)
        self.plant = MujocoRigs(None, roads, nthread=self.nthread, models=self.models)
        self.plant.reset(self.ticks)
        self.noise = Noise([c.noise for c in self.configs], min(ROAD_BLOCK_PERIODS, self.ticks + 1))  # as run_configs
        self.tick = 0
        self.alive = np.ones(len(self.configs), dtype=bool)
        self.blocks = self.plant.block > 0
        if self.blocks:
            self.plant.start_blocks()
            self._stepped = 0  # the periods before this one are stepped (MujocoRigs.step_block)
            self.sample, _ = self._sampled(0)
        else:
            self.sample, self.state = self.plant.sample(True), self.plant.state
        self.running = True
        return self.sample

    def _sampled(self, tick: int):
        """Block path: the row (N, PLANT_COLUMNS) and the failures of `tick`, the periods up to it
        stepped m at a time where the commands are in (MujocoRigs.block: with the delay l, the
        forces of the next l periods are known): one rollout call every m steps, the same bits."""
        plant = self.plant
        if tick >= self._stepped:
            self._start = plant.state  # the state at `tick`, where the next call starts
            count = min(plant.block, self.ticks - tick)
            self._first, self._stepped = tick, tick + count
            self._states, self._accs = plant.step_block(tick, count) if count else (None, None)
        j = tick - self._first
        state = self._start[:, None] if j == 0 else self._states[:, j - 1:j]
        row = plant.block_rows(state, tick)[:, 0]
        # the acceleration: the rollout's sensors at the period's first step; at the last tick (no period
        # after it) a forward pass, as sample(True) does
        row[:, COL["acc_z1_m_per_s2"]] = self._accs[:, j] if tick < self.ticks else plant.finish()
        self.state = state[:, 0]
        return row, plant.block_failures(state, tick)[0]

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
        u = np.where(self.alive, u, 0.0)
        if self.blocks:
            self.plant.enter(self.tick, u)
            self.tick += 1
            self.sample, failures = self._sampled(self.tick)
        else:
            self.plant.advance(u)
            self.tick += 1
            self.sample, failures = self.plant.sample(True), self.plant.failures()
            self.state = self.plant.state
        sick = {k: r for k, r in divergence(self.sample, failures).items() if self.alive[k]}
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
    """The action as float64 numbers (flat), clipped to [low, high]; an action of another shape, of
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


def _check_options(max_force_N, reward, nthread, observation="si", action="newton", mass_variation=0.0,
                   render_mode=None, render_modes=()) -> None:
    require_finite("max_force_N", max_force_N, f"a finite force > 0 and <= {MAX_FORCE_N:g} N (beyond it MuJoCo "
                                               "discards the command)", lambda v: 0 < v <= MAX_FORCE_N)
    if reward is not None and not callable(reward):
        raise QcsimInputError("reward", reward, "None (the integrand of J) or a function reward(row, u_N) -> float")
    if isinstance(nthread, bool) or not isinstance(nthread, int) or nthread < 0:
        raise QcsimInputError("nthread", nthread, "a whole number >= 0")
    if not isinstance(observation, str) or observation not in ("scaled", "si"):
        raise QcsimInputError("observation", observation, "'scaled' (float32, each signal over its scale) or 'si' "
                                                          "(float64 SI units)")
    if not isinstance(action, str) or action not in ("unit", "newton"):
        raise QcsimInputError("action", action, "'unit' (float32 in [-1, 1] times the force bound) or 'newton'")
    require_finite("mass_variation", mass_variation, "a fraction >= 0 and < 1 (0.2: each mass x U(0.8, 1.2))",
                   lambda v: 0 <= v < 1)
    if render_mode is not None and (not isinstance(render_mode, str) or render_mode not in render_modes):
        why = "" if render_mode != "human" else " ('human' opens a window: there is no display here)"
        raise QcsimInputError("render_mode", render_mode,
                              "None or one of " + ", ".join(repr(m) for m in render_modes) + why)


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


def _settings(settings: Settings) -> RunConfig:
    return config_from(DEFAULT_SETTINGS if settings is None else settings)


def _pinned_seed(options) -> int | None:
    """reset's options: None, or {"road_seed": a whole number >= 0} (this episode's road seed)."""
    if options is None:
        return None
    if not isinstance(options, dict) or set(options) - {"road_seed"}:
        raise QcsimInputError("options", options, "None or {'road_seed': a whole number >= 0}")
    seed = options.get("road_seed")
    if seed is not None:
        require_seed("options.road_seed", seed)
        seed = int(seed)
    return seed


def _draw(rng: np.random.Generator, config: RunConfig, mass_variation: float, pinned: int | None):
    """One episode's road seed and rig from the generator: the seed first, then (with a variation)
    the two masses' factors, so the stream advances alike whatever is pinned."""
    seed = int(rng.integers(_SEED_RANGE))
    rig = config.rig
    if mass_variation > 0:
        f1, f2 = rng.uniform(1.0 - mass_variation, 1.0 + mass_variation, size=2)
        rig = dataclasses.replace(rig, m1_kg=rig.m1_kg * float(f1), m2_kg=rig.m2_kg * float(f2))
    return (seed if pinned is None else pinned), rig


class _Scaling:
    """The observation and action forms of the options: raw SI newtons, or scaled float32."""

    def __init__(self, bounds: np.ndarray, observation: ObservationForm, action: ActionForm):
        self.observation, self.action, self.bounds = observation, action, bounds
        self.scale = np.array([[b if OBSERVATION_SCALE[n] is None else OBSERVATION_SCALE[n] for n in OBSERVATION]
                               for b in bounds])  # (N, 6)

    def observation_box(self) -> spaces.Box:
        if self.observation == "si":
            return spaces.Box(-np.inf, np.inf, shape=(len(OBSERVATION),), dtype=np.float64)
        b = SCALED_OBSERVATION_BOUND
        return spaces.Box(-b, b, shape=(len(OBSERVATION),), dtype=np.float32)

    def action_box(self, bound: float) -> spaces.Box:
        if self.action == "newton":
            return spaces.Box(-bound, bound, shape=(1,), dtype=np.float64)
        return spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)

    def observe(self, si: np.ndarray) -> np.ndarray:
        """(N, 6) SI signals in the observation's form."""
        if self.observation == "si":
            return si
        b = SCALED_OBSERVATION_BOUND
        return np.clip(si / self.scale, -b, b).astype(np.float32)

    def forces(self, action, shapes, what: str) -> np.ndarray:
        """The action (checked, clipped) as forces in N, one a rig."""
        if self.action == "newton":
            return _forces(action, shapes, -self.bounds, self.bounds, f"finite forces in N: {what}")
        unit = _forces(action, shapes, -1.0, 1.0, f"finite numbers in [-1, 1] (x the force bound): {what}")
        return unit * self.bounds


class _Picture:
    """The rig drawn from a MuJoCo state: an offscreen `mujoco.Renderer` (rgb_array) or MuJoCo's
    viewer window (human), displacements magnified RENDER_MAGNIFICATION times."""

    WIDTH, HEIGHT = 480, 480

    def __init__(self, model, mode: RenderMode):
        import mujoco

        self.mode, self.model = mode, model
        self.data = mujoco.MjData(model)
        self.renderer = self.viewer = None
        try:
            if mode == "rgb_array":
                _headless_gl()
                self.renderer = mujoco.Renderer(model, self.HEIGHT, self.WIDTH)
            else:
                import mujoco.viewer

                self.viewer = mujoco.viewer.launch_passive(model, self.data, show_left_ui=False, show_right_ui=False)
        except QcsimInputError:
            raise
        except Exception as error:  # no OpenGL, no window: the one line says which, not a traceback
            raise QcsimInputError("render_mode", mode, "a mode this machine can draw: MuJoCo could not "
                                  f"({type(error).__name__}: {one_line(error, 160)}); set MUJOCO_GL=egl or "
                                  "osmesa, or render_mode=None") from None
        self.camera = mujoco.MjvCamera()
        self.camera.lookat[:] = (0.0, 0.0, 0.45)
        self.camera.distance, self.camera.azimuth, self.camera.elevation = 1.9, 90.0, -8.0
        if self.viewer is not None:
            with self.viewer.lock():
                self.viewer.cam.lookat[:] = self.camera.lookat
                self.viewer.cam.distance = self.camera.distance
                self.viewer.cam.azimuth, self.viewer.cam.elevation = self.camera.azimuth, self.camera.elevation

    def draw(self, model, state) -> np.ndarray | None:
        """The frame (H, W, 3) uint8 of the rig at `state` (a full-physics state; None: at rest)."""
        import mujoco

        mujoco.mj_resetData(model, self.data)
        if state is not None:
            mujoco.mj_setState(model, self.data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
            self.data.qpos[:] *= RENDER_MAGNIFICATION  # qpos: displacements from equilibrium (models/quarter_car.xml)
        mujoco.mj_kinematics(model, self.data)
        if self.viewer is not None:
            self.viewer.sync()
            return None
        self.renderer.update_scene(self.data, camera=self.camera)
        return self.renderer.render()

    def close(self) -> None:
        if self.renderer is not None:
            self.renderer.close()
        if self.viewer is not None:
            self.viewer.close()
        self.renderer = self.viewer = None


def _gl_library(name: str) -> str | None:
    """The system's OpenGL library `name` (EGL, OSMesa), or None where it is not installed."""
    import ctypes.util

    return ctypes.util.find_library(name)


def _headless_gl() -> None:
    """On Linux with no display and no MUJOCO_GL, make MuJoCo's offscreen renderer use EGL where
    its library is installed, else OSMesa (MuJoCo's default, GLFW, needs a display); MUJOCO_GL set:
    MuJoCo's own choice stands. MuJoCo reads MUJOCO_GL when it is imported, and PyOpenGL fixes its
    platform when first loaded, so the choice is made once, by the libraries present, before either
    is loaded."""
    if not sys.platform.startswith("linux") or os.environ.get("MUJOCO_GL") or _has_display():
        return
    from mujoco.rendering.classic import gl_context

    if getattr(gl_context, "_qcsim_headless", False):
        return
    backend = next((b for b, lib in (("egl", "EGL"), ("osmesa", "OSMesa")) if _gl_library(lib)), None)
    if backend is None:
        raise QcsimInputError("render_mode", "rgb_array", "a mode this machine can draw: there is no display, and "
                              "neither EGL nor OSMesa is installed (libEGL, libOSMesa); install one, or "
                              "render_mode=None")
    module = __import__(f"mujoco.{backend}", fromlist=["GLContext"])
    gl_context.GLContext, gl_context._qcsim_headless = module.GLContext, True


class QuarterCarEnv(gymnasium.Env):
    """One rig (module docstring: observation and action forms, reward, episodes, render).

    settings: as for `qcsim.run` (dict, TOML path or RunConfig; its run.method is ignored: the
    agent controls); None: DEFAULT_SETTINGS (the paper's random road). reward: None (−integrand of
    J) or a callable. observation: "scaled" (float32) or "si" (float64, SI units). action: "unit"
    (float32 in [−1, 1] × the force bound) or "newton". mass_variation: v in [0, 1), each episode's
    body and wheel masses × U(1 − v, 1 + v) (0: the settings' masses). render_mode: None,
    "rgb_array" or "human" (metadata["render_modes"])."""

    metadata = {"render_modes": RENDER_MODES, "render_fps": 100}

    def __init__(self, settings: Settings = None, *, reward: RewardFunction | None = None,
                 max_force_N: float = DEFAULT_MAX_FORCE_N, observation: ObservationForm = "scaled",
                 action: ActionForm = "unit", mass_variation: float = 0.0, render_mode: RenderMode | None = None):
        _check_options(max_force_N, reward, 0, observation, action, mass_variation, render_mode, RENDER_MODES)
        self.config = _settings(settings)
        self._rigs = _Rigs([self.config], nthread=0)
        self._options = {"reward": reward, "max_force_N": max_force_N, "observation": observation, "action": action,
                         "mass_variation": mass_variation, "render_mode": render_mode}
        bound = _bound(self.config, max_force_N)
        self._scaling = _Scaling(np.array([bound]), observation, action)
        self.action_space = self._scaling.action_box(bound)
        self.observation_space = self._scaling.observation_box()
        self.reward_fn, self.mass_variation, self.render_mode = reward, float(mass_variation), render_mode
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.config.rig.control_period_s)}
        self._picture = None if render_mode is None else _Picture(self._rigs.models[0], render_mode)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        if seed is not None:
            require_seed("seed", seed)
            seed = int(seed)  # numpy's integers too
        pinned = _pinned_seed(options)
        super().reset(seed=seed)
        road_seed, rig = _draw(self.np_random, self.config, self.mass_variation, pinned)
        self._rigs.reset(_roads([self.config], [road_seed]), None if rig is self.config.rig else [rig])
        if self.render_mode == "human":
            self.render()
        observation = self._scaling.observe(self._rigs.measured())[0]
        return observation, {"t_s": 0.0, "road_seed": road_seed, "m1_kg": rig.m1_kg, "m2_kg": rig.m2_kg}

    def step(self, action) -> tuple[np.ndarray, float, bool, bool, dict]:
        rigs = self._rigs
        rigs.require_running()
        u = self._scaling.forces(action, ((1,), ()), "an array of shape (1,), or one number")
        sample, sick = rigs.step(u)
        row = sample[0]
        info = {"t_s": rigs.tick * self.config.rig.control_period_s, "u_command_N": float(u[0])}
        measured = rigs.measured()
        if self.render_mode == "human":
            self.render()
        if sick:
            info["diverged_reason"] = sick[0]
            return self._scaling.observe(np.nan_to_num(measured, posinf=0.0, neginf=0.0))[0], 0.0, True, False, info
        if self.reward_fn is None:
            reward = float(rigs.rewards(sample)[0])
        else:
            reward = _user_reward(self.reward_fn, row, float(u[0]))
        return self._scaling.observe(measured)[0], reward, False, rigs.tick >= rigs.ticks, info

    def render(self) -> np.ndarray | None:
        """rgb_array: the rig now, (480, 480, 3) uint8; human: the viewer window updated (None)."""
        if self._picture is None:
            return None
        rigs = self._rigs
        return self._picture.draw(rigs.models[0], None if rigs.plant is None else rigs.state[0])

    def close(self) -> None:
        self._rigs.close()
        if self._picture is not None:
            self._picture.close()
            self._picture = None

    def __getstate__(self) -> dict:
        generator = None if self._np_random is None else self._np_random.bit_generator.state
        return {"config": self.config, "options": self._options, "generator": generator,
                "np_random_seed": self._np_random_seed}

    def __setstate__(self, state: dict) -> None:
        self.__init__(state["config"], **state["options"])
        if state["generator"] is not None:
            self._np_random, _ = seeding.np_random(0)
            self._np_random.bit_generator.state = state["generator"]
            self._np_random_seed = state["np_random_seed"]


class QuarterCarVectorEnv(VectorEnv):
    """N rigs stepped together by the batch engine (`nthread` threads; one `mujoco.rollout` call
    every m steps, four for the default rig: MujocoRigs.block). All N episodes run in lockstep:
    every rig is truncated at the run's duration and the next step resets them all (autoreset
    "next step"); a rig that diverges is terminated there, and until that reset its observation
    stays frozen and its reward is 0. settings: one for all rigs
    (rig k's sensor noise then from [noise] seed + k; None: DEFAULT_SETTINGS), or a list of
    num_envs (one duration, Δt and delay). Rig k has its own generator: reset(seed=...) seeds rig k's
    with seed + k (a whole number) or with the list's k-th entry (num_envs of them; None leaves that
    rig's generator as it is), and each reset draws each rig's road seed (and masses) from its own,
    as QuarterCarEnv does: rig k with seed s + k is the single environment with seed s + k, bit for
    bit. reset's info: "road_seed", "m1_kg", "m2_kg" per rig. Actions: shape (num_envs, 1) or
    (num_envs,), finite numbers; observation, action, mass_variation and reward as QuarterCarEnv's."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int | None = None, settings: Settings | Sequence[Settings] = None, *,
                 nthread: int = 2, reward: RewardFunction | None = None, max_force_N: float = DEFAULT_MAX_FORCE_N,
                 observation: ObservationForm = "scaled", action: ActionForm = "unit", mass_variation: float = 0.0):
        _check_options(max_force_N, reward, nthread, observation, action, mass_variation)
        many = isinstance(settings, (list, tuple))
        if num_envs is not None and (isinstance(num_envs, bool) or not isinstance(num_envs, numbers.Integral)
                                     or num_envs < 1 or (many and num_envs != len(settings))):
            raise QcsimInputError("num_envs", num_envs, "a whole number >= 1"
                                  + (f", the length of the settings list ({len(settings)})" if many else ""))
        if many:
            self.configs = [_settings(s) for s in settings]
        else:
            self.configs = _noise_seeds([_settings(settings)] * int(num_envs or 1))
        self._options = {"nthread": nthread, "reward": reward, "max_force_N": max_force_N, "observation": observation,
                         "action": action, "mass_variation": mass_variation}
        self.num_envs = len(self.configs)
        self._rigs = _Rigs(self.configs, nthread=nthread)
        bounds = np.array([_bound(c, max_force_N) for c in self.configs])
        self._scaling = _Scaling(bounds, observation, action)
        self.single_action_space = self._scaling.action_box(float(bounds.min()))
        self.single_observation_space = self._scaling.observation_box()
        if action == "newton":
            self.action_space = spaces.Box(-bounds[:, None], bounds[:, None], dtype=np.float64)
        else:
            self.action_space = spaces.Box(-1.0, 1.0, shape=(self.num_envs, 1), dtype=np.float32)
        self.observation_space = gymnasium.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        self.reward_fn, self.mass_variation = reward, float(mass_variation)
        self.render_mode = None
        self._generators: list[np.random.Generator | None] = [None] * self.num_envs
        self._needs_reset = False

    def reset(self, *, seed: int | Sequence[int | None] | None = None,
              options: dict | None = None) -> tuple[np.ndarray, dict]:
        if seed is not None:
            for k, s in enumerate(self._seed_list(seed)):
                if s is not None:
                    self._generators[k] = seeding.np_random(s)[0]
        pinned = _pinned_seed(options)
        for k, g in enumerate(self._generators):
            if g is None:
                self._generators[k] = seeding.np_random()[0]
        drawn = [_draw(g, c, self.mass_variation, pinned) for g, c in zip(self._generators, self.configs, strict=True)]
        rigs = [rig for _, rig in drawn]
        varied = any(rig is not c.rig for rig, c in zip(rigs, self.configs, strict=True))
        self._rigs.reset(_roads(self.configs, [s for s, _ in drawn]), rigs if varied else None)
        self._needs_reset = False
        self._obs = self._scaling.observe(self._rigs.measured()).copy()
        every = np.ones(self.num_envs, bool)
        info = {"road_seed": np.array([s for s, _ in drawn], dtype=np.int64), "_road_seed": every,
                "m1_kg": np.array([r.m1_kg for r in rigs]), "_m1_kg": every,
                "m2_kg": np.array([r.m2_kg for r in rigs]), "_m2_kg": every}
        return self._obs.copy(), info

    def _seed_list(self, seed) -> list:
        """Each rig's generator seed: `seed` + k, or the list's k-th entry (exactly num_envs of them)."""
        allowed = f"a whole number >= 0, or a list of {self.num_envs} (num_envs) whole numbers >= 0 (or None)"
        if isinstance(seed, np.ndarray):
            seed = seed.tolist()
        if not isinstance(seed, (list, tuple)):
            require_seed("seed", seed)
            return [int(seed) + k for k in range(self.num_envs)]
        if len(seed) != self.num_envs or not all(s is None or (isinstance(s, numbers.Integral)
                                                              and not isinstance(s, bool) and s >= 0) for s in seed):
            raise QcsimInputError("seed", seed, allowed)
        return [None if s is None else int(s) for s in seed]

    def step(self, actions) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        if self._needs_reset:
            obs, info = self.reset()
            zeros = np.zeros(self.num_envs)
            return obs, zeros, np.zeros(self.num_envs, bool), np.zeros(self.num_envs, bool), info
        rigs = self._rigs
        rigs.require_running()
        n = self.num_envs
        u = self._scaling.forces(actions, ((n, 1), (n,)), f"an array of shape ({n}, 1), or ({n},)")
        was_alive = rigs.alive.copy()
        sample, sick = rigs.step(u)
        terminated = np.zeros(self.num_envs, bool)
        terminated[list(sick)] = True
        if self.reward_fn is None:
            rewards = np.where(rigs.alive, rigs.rewards(sample), 0.0)
        else:
            rewards = np.array([_user_reward(self.reward_fn, sample[k], u[k]) if rigs.alive[k] else 0.0
                                for k in range(self.num_envs)])
        self._obs[rigs.alive] = self._scaling.observe(rigs.measured())[rigs.alive]
        truncated = np.full(self.num_envs, rigs.tick >= rigs.ticks) & was_alive & ~terminated
        self._needs_reset = rigs.tick >= rigs.ticks or not rigs.alive.any()
        info = {"t_s": rigs.tick * self.configs[0].rig.control_period_s}
        if sick:
            info["diverged_reason"] = np.array([sick.get(k, "") for k in range(self.num_envs)], dtype=object)
        return self._obs.copy(), rewards, terminated, truncated, info

    def close(self, **kwargs) -> None:
        self._rigs.close()

    def __getstate__(self) -> dict:
        return {"configs": self.configs, "options": self._options,
                "generators": [None if g is None else g.bit_generator.state for g in self._generators]}

    def __setstate__(self, state: dict) -> None:
        self.__init__(len(state["configs"]), state["configs"], **state["options"])
        for k, g in enumerate(state["generators"]):
            if g is not None:
                self._generators[k] = seeding.np_random(0)[0]
                self._generators[k].bit_generator.state = g


def scaled_observation(signals_si: Sequence[float] | np.ndarray, force_bound_N: float) -> np.ndarray:
    """The observation="scaled" form (float32, shape (6,)) of the six signals in SI units, in
    OBSERVATION's order, for a rig whose force bound is B = force_bound_N (module docstring)."""
    si = np.asarray(signals_si, dtype=float).reshape(1, len(OBSERVATION))
    return _Scaling(np.array([float(force_bound_N)]), "scaled", "unit").observe(si)[0]


class PolicyController:
    """A policy trained on the environment's default forms, as a qcsim controller (the factory
    interface of qcsim.sim.plugins: `qcsim.run(settings, controller=functools.partial(
    PolicyController, policy=f))`): each control period its Measurement as the scaled
    observation, a = policy(observation) clipped to [−1, 1], u = a·B newtons (B: the rig's force
    limit, or max_force_N). It commands, tick by tick, what the policy would in the environment, so
    its runs are evaluated by qcsim's own metrics, comparable with Tables 1-2."""

    signal_names = ()
    uses_acceleration = True

    def __init__(self, plant, policy: Callable[[np.ndarray], Any], max_force_N: float = DEFAULT_MAX_FORCE_N):
        self.bound = float(plant.force_limit_N if plant.force_limit_N is not None else max_force_N)
        self.policy = policy

    def reset(self) -> None:
        pass

    def __call__(self, m) -> float:
        obs = scaled_observation([m.acc_z1_m_per_s2, m.vel_z1_m_per_s, m.z1_m, m.vel_z2_m_per_s, m.z2_m,
                                  m.u_applied_N], self.bound)
        a = float(np.clip(np.asarray(self.policy(obs), dtype=float).reshape(-1)[0], -1.0, 1.0))
        return a * self.bound

    def signals(self) -> tuple:
        return ()


def sb3_vec_env(n_envs: int, settings: Settings | Sequence[Settings] = None, **options: Any):
    """A stable-baselines3 VecEnv (`QuarterCarSB3VecEnv`) over QuarterCarVectorEnv(n_envs, settings,
    **options): the batch engine, one rollout call a step. Needs stable-baselines3 (the rl extra)."""
    return _sb3_class()(QuarterCarVectorEnv(n_envs, settings, **options))


_SB3_CLASS: list = []


def _sb3_class():
    """QuarterCarSB3VecEnv, defined the first time it is asked for (stable-baselines3 is imported then)."""
    if _SB3_CLASS:
        return _SB3_CLASS[0]
    try:
        from stable_baselines3.common.vec_env import VecEnv
    except ImportError:
        raise QcsimInputError("sb3_vec_env", "stable-baselines3", "installed: pip install 'qcsim-rig[rl]'") from None

    class QuarterCarSB3VecEnv(VecEnv):
        """stable-baselines3's VecEnv over a QuarterCarVectorEnv `venv`, with SB3's semantics: reset()
        returns the observations only (reset_infos the infos: road seeds, masses); step returns
        (obs, rewards, dones, infos) with dones = terminated | truncated, and where an episode ended
        infos[k]["terminal_observation"] is its last observation and infos[k]["TimeLimit.truncated"]
        whether the time limit ended it; the episodes run in lockstep and end together at the run's
        duration, when every rig is reset at once (new roads, from each rig's generator) and obs is
        the new episode's. A rig that diverges is done there; until the others end it idles (frozen
        observation, reward 0) and is done again (truncated) with them. seed(s): rig k's generator
        from s + k at the next reset (SB3's convention)."""

        def __init__(self, venv: QuarterCarVectorEnv):
            self.venv = venv
            super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
            self._actions = None

        def reset(self) -> np.ndarray:
            seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
            obs, info = self.venv.reset(seed=seeds)
            self.reset_infos = [{key: info[key][k].item() for key in ("road_seed", "m1_kg", "m2_kg")}
                                for k in range(self.num_envs)]
            self._reset_seeds()
            self._reset_options()
            return obs

        def step_async(self, actions: np.ndarray) -> None:
            self._actions = actions

        def step_wait(self):
            actions = np.asarray(self._actions).reshape(self.num_envs, -1)
            obs, rewards, terminated, truncated, info = self.venv.step(actions)
            infos: list[dict] = [{} for _ in range(self.num_envs)]
            reasons = info.get("diverged_reason")
            dones = terminated | truncated
            ending = self.venv._needs_reset  # every episode ends now: the next step would reset them all
            if ending:
                dones = np.ones(self.num_envs, bool)
            for k in np.flatnonzero(dones):
                infos[k]["terminal_observation"] = obs[k].copy()
                infos[k]["TimeLimit.truncated"] = bool(not terminated[k])
                if reasons is not None and reasons[k]:
                    infos[k]["diverged_reason"] = reasons[k]
            if ending:
                obs = self.reset()
            return obs, rewards.astype(np.float32), dones, infos

        def close(self) -> None:
            self.venv.close()

        def get_attr(self, attr_name: str, indices=None) -> list:
            return [getattr(self.venv, attr_name)] * len(self._get_indices(indices))

        def set_attr(self, attr_name: str, value, indices=None) -> None:
            setattr(self.venv, attr_name, value)

        def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list:
            result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
            return [result] * len(self._get_indices(indices))

        def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
            return [False] * len(self._get_indices(indices))

        def _get_indices(self, indices) -> list[int]:
            if indices is None:
                return list(range(self.num_envs))
            return [indices] if isinstance(indices, int) else list(indices)

    QuarterCarSB3VecEnv.__module__ = __name__
    globals()["QuarterCarSB3VecEnv"] = QuarterCarSB3VecEnv
    _SB3_CLASS.append(QuarterCarSB3VecEnv)
    return QuarterCarSB3VecEnv


def __getattr__(name: str):
    if name == "QuarterCarSB3VecEnv":  # pickle finds the lazily defined class by its name
        return _sb3_class()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="qcsim.gym:QuarterCarEnv",
                       vector_entry_point="qcsim.gym:QuarterCarVectorEnv", max_episode_steps=MAX_EPISODE_STEPS)
