"""The closed loop, one for a single run and for a batch: every Δt sample the N rigs, call the
controller, advance the plant (`run_loop`), as in dm_control's `rl/control.py`.

The plant is `MujocoRigs` (N ≥ 1 rigs, `mujoco.rollout`) or `ScipyPlant` (one analytic rig); the
controller is the built-in pipeline (qcsim.sim.batch.PipelineControllers) or controller objects of
the `controllers.base` interface (`PerRigControllers`, each seeing its rig's `Measurement`). Sensor
noise is seeded per rig. The recorder keeps the true plant signals, the commanded force and the
controller's own signals. A run that blows up stops at once and is reported as diverged with the
time it happened and why; the others go on.
"""

from __future__ import annotations

import dataclasses
import math
import numbers

import numpy as np

from qcsim.controllers.base import measurement_of
from qcsim.errors import QcsimInputError, require_finite, require_seed
from qcsim.sim.plugins import check_interface, describe_exception, one_line
from qcsim.sim import overlap as overlap_mod
from qcsim.sim.control_thread import ControlThread
from qcsim.rig.simulators import COL, PLANT_COLUMNS, ROAD_BLOCK_PERIODS

# A displacement beyond this (m) or a non-finite signal means the run has diverged: the rig's
# travel is a few centimetres, so a metre is far outside anything physical.
DIVERGENCE_LIMIT_M = 1.0
# MuJoCo discards (with a warning) a control beyond mjMAXVAL = 1e10; a command that large has diverged.
MAX_FORCE_N = 1e10


@dataclasses.dataclass(frozen=True)
class SensorNoise:
    """What the sensors add to what the controller measures (not to the recorded truth).

    Gaussian standard deviations: acceleration m/s², velocities m/s, displacements m, force N;
    acc_bias_m_per_s2: a constant offset of the accelerometer S1; encoder_resolution_m: the
    encoders' step (S4, S5 report round(z / step)·step; 0: continuous). Noise first, then the
    bias and the quantisation.
    """

    acc_m_per_s2: float = 0.0
    vel_m_per_s: float = 0.0
    pos_m: float = 0.0
    force_N: float = 0.0
    seed: int = 0
    acc_bias_m_per_s2: float = 0.0
    encoder_resolution_m: float = 0.0

    def __post_init__(self):
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name == "seed":
                require_seed("noise.seed", v)
            elif f.name == "acc_bias_m_per_s2":
                require_finite("noise.acc_bias_m_per_s2", v, "a finite number (m/s²)")
            elif f.name == "encoder_resolution_m":
                require_finite("noise.encoder_resolution_m", v, "a finite encoder step >= 0 (m; 0: continuous)",
                               lambda x: x >= 0)
            else:
                require_finite(f"noise.{f.name}", v, "a finite standard deviation >= 0", lambda x: x >= 0)

    @property
    def active(self) -> bool:
        return any((self.acc_m_per_s2, self.vel_m_per_s, self.pos_m, self.force_N, self.acc_bias_m_per_s2,
                    self.encoder_resolution_m))

    def sigma(self) -> np.ndarray:
        """Per measured channel: acc, vel_z1, z1, vel_z2, z2, u_applied."""
        v, p = self.vel_m_per_s, self.pos_m
        return np.array([self.acc_m_per_s2, v, p, v, p, self.force_N])


@dataclasses.dataclass
class Trajectory:
    """Signals sampled every Δt: `columns[name]` is an (n,) array; names carry their SI unit."""

    columns: dict[str, np.ndarray]
    diverged: bool
    diverged_at_s: float | None
    plant: str
    diverged_reason: str | None = None
    # Body acceleration at every physics step of a span, when asked for (MujocoRigs.trace_physics):
    # {"time_s": (m,), "acc_z1_m_per_s2": (m,)}, up to the last sample.
    physics: dict | None = None

    @property
    def time_s(self) -> np.ndarray:
        return self.columns["time_s"]


_DISPLACEMENTS = [COL["z1_m"], COL["z2_m"], COL["w_prime_m"]]
_ROAD = COL["road_w_m"]


def divergence_bounds(limit_m: float = DIVERGENCE_LIMIT_M) -> np.ndarray:
    """|signal| <= these bounds in one comparison: displacements within `limit_m`, everything finite."""
    bounds = np.full(len(PLANT_COLUMNS), np.finfo(float).max)
    bounds[_DISPLACEMENTS] = limit_m
    return bounds


_BOUNDS = divergence_bounds()  # the default's, built once
_MEASURED = [COL[c] for c in ("acc_z1_m_per_s2", "vel_z1_m_per_s", "z1_m", "vel_z2_m_per_s", "z2_m",
                              "u_applied_N")]


class Noise:
    """Each noisy rig's sensor noise, from its own generator (`SensorNoise.seed`): six standard normals
    a tick (acc, vel_z1, z1, vel_z2, z2, u_applied; `SensorNoise.sigma`), drawn in blocks of `block`
    ticks, which is the same stream as one draw a tick. A rig stops drawing when its run ends."""

    def __init__(self, noises, block: int):
        self.rigs = np.array([k for k, s in enumerate(noises) if s.active], dtype=int)
        self.rngs = [np.random.default_rng(noises[k].seed) for k in self.rigs]
        self.sigma = np.array([noises[k].sigma() for k in self.rigs]).reshape(-1, 6)
        self.bias = np.array([noises[k].acc_bias_m_per_s2 for k in self.rigs])
        self.step = np.array([noises[k].encoder_resolution_m for k in self.rigs])
        self.sensors = bool(np.any(self.bias) or np.any(self.step))  # beyond Gaussian noise
        self.block = block
        self.draws = np.empty((len(self.rigs), block, 6))

    def measure(self, tick: int, measured, alive):
        """measured (N, 6) true values -> what the controllers see."""
        if not len(self.rigs):
            return measured
        offset = tick % self.block
        if offset == 0:
            for j, rng in enumerate(self.rngs):
                self.draws[j] = rng.standard_normal((self.block, 6))
        live = alive[self.rigs]
        rigs = self.rigs[live]
        noisy = measured.copy()
        noisy[rigs] = noisy[rigs] + self.sigma[live] * self.draws[live, offset]
        if self.sensors:
            noisy[rigs, 0] += self.bias[live]
            step = self.step[live]
            for col in (2, 4):  # the encoders S4 (z1) and S5 (z2)
                noisy[rigs, col] = np.where(step > 0, np.round(noisy[rigs, col] / np.where(step > 0, step, 1.0)) * step,
                                            noisy[rigs, col])
        return noisy


class PerRigControllers:
    """Controller objects of the `controllers.base` interface, one per rig, behind the loop's
    interface: each sees a Measurement of its own rig (S1-S5 and the applied force).

    names: what messages call each rig's controller (a user factory's SPEC; else its class name).
    Checked here, before any run (qcsim.sim.plugins.check_interface, QcsimInputError naming it): the
    interface, signal_names (distinct text, none of the rig's columns; the same for every rig),
    uses_acceleration. During the run, a controller whose reset() or __call__ raises (any exception,
    sys.exit() too; KeyboardInterrupt stays Ctrl-C), whose __call__ returns something other than a
    real number (int, float, a numpy real scalar or 0-d array; never bool, text, complex or None),
    or whose signals() are not len(signal_names) real numbers (a tuple, list or 1-d array) ends its
    rig's run (`errors`, naming it), never the others'."""

    def __init__(self, controllers, names=None):
        self.controllers = list(controllers)
        self.names = list(names) if names is not None else ["" for _ in self.controllers]
        self._who = [n or type(c).__name__ for c, n in zip(self.controllers, self.names, strict=True)]
        interfaces = [check_interface(c, who) for c, who in zip(self.controllers, self._who, strict=True)]
        signal_names = {i.signal_names for i in interfaces}
        if len(signal_names) > 1:
            raise QcsimInputError("controller", self._who[0], "a factory whose controllers all have the same "
                                  f"signal_names (got {sorted(signal_names)})")
        self.needs_acceleration = any(i.uses_acceleration for i in interfaces)
        self.signal_names = interfaces[0].signal_names
        self.signals = np.zeros((len(self.controllers), len(self.signal_names)))
        self.errors: dict[int, str] = {}

    def reset(self) -> None:
        """Reset every controller; one that fails has its run end at its first tick (`errors`)."""
        self.errors.clear()
        for k, c in enumerate(self.controllers):
            try:
                c.reset()
            except KeyboardInterrupt:
                raise
            except BaseException as e:  # noqa: BLE001 - a user's controller: its run fails, reported
                self.errors[k] = self._said(k, f"reset() raised {describe_exception(e)}")

    def command(self, t_s: float, measured, w_true, alive):
        u = np.zeros(len(self.controllers))
        for k in np.flatnonzero(alive):
            u[k] = self._command_of(k, (t_s, *measured[k].tolist(), float(w_true[k])))
        return u

    def command_block(self, times_s, x1, w_true, u_applied, acc=None):
        """`command` for m ticks in turn (run_loop's quiet blocks, every rig running at the first):
        times_s (m,), x1 (N, m, 4) = [ż1, z1, ż2, z2], w_true and u_applied (N, m), acc (N, m) the
        sampled body acceleration (None: 0, for controllers that do not read it). Returns the
        commands (N, m) and the signals (N, m, k). A rig's controller is not called after a command
        that ends its run (one not finite or beyond MAX_FORCE_N, as run_loop checks), as `command`
        is not once its run has ended."""
        n, m = w_true.shape
        u = [[0.0] * m for _ in range(n)]
        width = len(self.signal_names)
        signals = np.empty((n, m, width))
        states, roads, forces = x1.tolist(), w_true.tolist(), u_applied.tolist()
        accs = acc.tolist() if acc is not None else [[0.0] * m] * n
        running = list(range(n))
        for j, t_s in enumerate(times_s):
            for k in running:
                v1, z1, v2, z2 = states[k][j]
                u[k][j] = value = self._command_of(k, (t_s, accs[k][j], v1, z1, v2, z2, forces[k][j], roads[k][j]))
                if not abs(value) <= MAX_FORCE_N:
                    running = [r for r in running if r != k]
            if width:
                signals[:, j] = self.signals
        return np.array(u), signals

    def _command_of(self, k: int, values: tuple) -> float:
        """Rig k's command from its Measurement's values (in the fields' order), its signals
        into signals[k]; NaN where its controller failed (`errors` says how)."""
        if self.errors and k in self.errors:  # its reset() failed: its run ends now
            return math.nan
        controller = self.controllers[k]
        width = len(self.signal_names)
        try:
            value = controller(measurement_of(*values))
            value = value if type(value) is float else _real_command(value)  # float(value), checked
            row = controller.signals()
            if type(row) is not tuple or len(row) != width or (width and not all(type(v) is float for v in row)):
                row = _signal_row(row, width)  # the common case, a tuple of floats, costs no call
            if width:
                self.signals[k] = row
            return value
        except KeyboardInterrupt:
            raise
        except _Refused as e:
            self.errors[k] = self._said(k, str(e))
        except BaseException as e:  # noqa: BLE001 - a user's controller, sys.exit() too: its run fails, reported
            self.errors[k] = self._said(k, f"raised {describe_exception(e)}")
        return math.nan

    def _said(self, k: int, what: str) -> str:
        return f"the controller {self.names[k]} {what}".replace("  ", " ")

    def failure(self, k: int, u: float) -> str:
        """Why rig k's command ends its run."""
        return self.errors.get(k) or command_failure(u, self.names[k])


class _Refused(Exception):
    """A controller's value qcsim will not take (its message says what and why)."""


def _is_real(value) -> bool:
    """An int, a float or a numpy real scalar (or 0-d array), not a bool: what float() may read as a
    number of the controller's. Text, complex, None and bools are not (float("250") would be 250)."""
    if isinstance(value, (bool, np.bool_)):
        return False
    if isinstance(value, (numbers.Real, np.integer, np.floating)):
        return True
    return isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iuf"


def _real_command(value) -> float:
    """float(value) of a controller's command that `_is_real`; else _Refused naming its type."""
    if not _is_real(value):
        raise _Refused(f"returned {_value_text(value)}, not a real number of newtons (int or float)")
    return float(value)


def _signal_row(values, width: int):
    """A controller's signals(), checked: `width` real numbers, as a tuple, list or 1-d array (never
    stretched to fit, nor read from text); else _Refused saying what it returned."""
    if type(values) in (tuple, list):
        if len(values) == width and all(type(v) is float or _is_real(v) for v in values):
            return values
        problem = (f"{len(values)} values" if len(values) != width
                   else "a value " + next(_value_text(v) for v in values if not (type(v) is float or _is_real(v))))
    elif isinstance(values, np.ndarray) and values.ndim == 1 and values.dtype.kind in "iuf":
        if len(values) == width:
            return values
        problem = f"{len(values)} values"
    else:
        problem = _value_text(values)
    raise _Refused(f"signals() returned {problem}: a tuple, list or 1-d array of real numbers is needed, one for "
                   f"each of its {width} signal_names")


def _value_text(value) -> str:
    """A user's value in a message: its type, and its repr cut short on one line."""
    return f"{type(value).__name__} {one_line(value, 40, repr)}"


def command_failure(u_N: float, name: str = "") -> str:
    """Why a command ends its run: not a finite number, or beyond MAX_FORCE_N."""
    who = f" {name}" if name else ""
    return f"the controller{who} commanded u = {u_N:g} N (not finite, or beyond 1e10 N)"


def divergence(sample, engine, bounds: np.ndarray = _BOUNDS) -> dict[int, str]:
    """The rigs whose sampled row (N, PLANT_COLUMNS) ends their run, with why: a MuJoCo failure
    (`engine`: the plant's failures(), None if every rig is well), a signal that is not finite, a
    displacement beyond the limit of `bounds` (divergence_bounds; default DIVERGENCE_LIMIT_M).
    Empty, at the cost of one comparison, when all is well."""
    healthy = (np.abs(sample) <= bounds).all(axis=1)  # finite, and displacements within the limit
    if engine is None and healthy.all():
        return {}
    engine = engine or [None] * len(sample)
    finite = np.isfinite(sample).all(axis=1)
    return {int(k): engine[k] or ("a signal became NaN or infinite" if not finite[k]
                                  else f"a displacement beyond {float(bounds[_DISPLACEMENTS[0]])} m")
            for k in np.flatnonzero(~(healthy & np.array([e is None for e in engine])))}


def run_loop(plant, controller, *, ticks: int, noise: Noise, sums=None,
             divergence_limit_m: float = DIVERGENCE_LIMIT_M) -> dict:
    """The closed loop, for one rig or N: sample → controller → plant.advance(Δt), every Δt.
    Where the delay allows (MujocoRigs.block) the plant steps m periods per call and the ticks they
    give are worked together: their rows and checks as arrays, and where all is well ("quiet": no
    rig failing or out of bounds, no sensor noise, no running sums) the controller's commands for
    all m in one call (controller.command_block, ticks in turn); for a controller that reads the
    acceleration the m periods are stepped first, then the m ticks they start from, each with its
    period's first-step sensor. Else (valve lag, pole friction), where the plant can step ahead
    (MujocoRigs.can_step_ahead), the tick's work runs in a second thread while the plant steps the
    period (qcsim.sim.control_thread.ControlThread); on the block path, with a core to spare, each
    call's ticks are worked there while the next call steps (qcsim.sim.overlap). Every path gives
    the same bits (tests/test_per_tick.py).

    plant: MujocoRigs or ScipyPlant; controller: an object with reset(), command(t, measured (N, 6),
    w_true (N,), alive (N,)) -> u (N,), signals (N, k), signal_names, needs_acceleration (the
    built-in pipeline, or PerRigControllers). A rig whose run diverges stops there (its time and
    reason kept) and gets u = 0 from then on; the loop ends when every rig has. sums: a
    metrics.RunningSums to feed instead of keeping the samples. divergence_limit_m: a displacement
    beyond it ends a rig's run (divergence).
    Returns rows (N, kept, PLANT_COLUMNS), u_cmd (N, kept), extra (N, kept, k), last (N,) index of
    each rig's last sample, diverged_at and reasons (lists of N).
    """
    n, dt = plant.n, plant.dt
    kept = ticks + 1 if sums is None else 1
    rows = np.zeros((n, kept, len(PLANT_COLUMNS)))
    u_cmd = np.zeros((n, kept))
    extra = np.zeros((n, kept, len(controller.signal_names)))
    alive = np.ones(n, dtype=bool)
    last = np.full(n, ticks)
    diverged_at, reasons = [None] * n, [None] * n
    bounds = _BOUNDS if divergence_limit_m == DIVERGENCE_LIMIT_M else divergence_bounds(divergence_limit_m)

    def end(k, i, reason):
        alive[k], last[k], diverged_at[k], reasons[k] = False, i - 1, i * dt, reason

    failure = getattr(controller, "failure", None) or (lambda k, u: command_failure(u))
    everyone = True  # every rig still running: the common case takes no per-rig step
    thread = None
    try:
        plant.reset(ticks)
        controller.reset()
        first = 0
        if getattr(plant, "chunk", 1) > 1:  # open loop: every tick but the last, a chunk at a time
            first = _open_loop(plant, ticks, rows, sums, alive, end, bounds)
            everyone = bool(alive.all())
        def tick(i, engine, sample=None):
            """Tick i up to its commands: the sums of the tick before, this tick's row and checks, the
            commands u (None once every rig's run has ended)."""
            nonlocal everyone
            r = i if sums is None else 0  # the row this tick is written to
            if sums is not None and i > 0:  # the previous tick, complete with its acceleration
                sums.add(i - 1, rows[:, 0], alive)
            if sample is None:
                sample = plant.sample(False)
            sick = divergence(sample, engine, bounds)
            if sick:
                for k, reason in sick.items():
                    if alive[k]:
                        end(k, i, reason)
                everyone = bool(alive.all())
                if not alive.any():
                    return None
            rows[:, r] = sample
            u = controller.command(i * dt, noise.measure(i, sample[:, _MEASURED], alive), sample[:, _ROAD], alive)
            if not (np.abs(u) <= MAX_FORCE_N).all():  # MuJoCo would discard it
                for k in np.flatnonzero(alive & ~(np.abs(u) <= MAX_FORCE_N)):
                    end(k, i, failure(k, float(u[k])))
                everyone = bool(alive.all())
            u_cmd[:, r] = u
            extra[:, r] = controller.signals
            return u if everyone or alive.any() else None

        def job(t0, states, accs, sampled_accs=None):
            """The block path's work: ticks t0 … t0 + m − 1 from their states (N, m, state), each tick's
            commands entered; accs (N, m − 1): the accelerations of all but the last tick (whose period
            the next call steps), for the rows. sampled_accs (N, m): every tick's acceleration, in
            its sample before the controller sees it (a controller that reads it: the periods are
            stepped before their ticks are worked). False once every rig's run has ended."""
            if quiet_possible and everyone and plant.quiet_block(states, t0, sampled_accs):
                return quiet_job(t0, states, sampled_accs)
            complete_rows()
            engines = plant.block_failures(states, t0)
            samples = plant.block_rows(states, t0)
            if sampled_accs is not None:
                samples[:, :, 0] = sampled_accs
            for j in range(states.shape[1]):
                t = t0 + j
                u = tick(t, engines[j], samples[:, j])
                if u is None:
                    return False
                if t == ticks:
                    return True
                plant.enter(t, u if everyone else np.where(alive, u, 0.0))
                if j < accs.shape[1]:
                    rows[:, t if sums is None else 0, 0] = accs[:, j]
            return True

        def quiet_job(t0, states, sampled_accs):
            """job() for a block of ticks where every rig is well and stays in bounds (plant.quiet_block),
            with no sensor noise and no running sums: the rows' state columns copied (the others are
            derived later, for many blocks at once: complete_rows), the commands in one call
            (controller.command_block, ticks in turn), the same values as job()."""
            nonlocal everyone
            m = states.shape[1]
            ticks_of = slice(t0, t0 + m)
            block = rows[:, ticks_of]
            plant.block_state_rows(block, states)
            if sampled_accs is not None:  # else the loop wrote the accelerations of all but the last tick
                block[:, :, 0] = sampled_accs
            u, signals = controller.command_block(times_s[ticks_of], block[:, :, 1:5], plant.w_ticks[:, ticks_of],
                                                  plant.forces(t0, m), sampled_accs)
            u_cmd[:, ticks_of], extra[:, ticks_of] = u, signals
            deferred[:] = [deferred[0] if deferred else t0, t0 + m]  # consecutive: the ticks complete_rows completes
            entered = m - (t0 + m > ticks)  # every tick's command but the run's last tick's
            if not np.maximum.reduce(np.abs(u), axis=None) <= MAX_FORCE_N:  # MuJoCo would discard one (NaN too):
                bad = ~(np.abs(u) <= MAX_FORCE_N)  # the rigs' runs end at their first, as job() ends them
                for j in range(m):
                    for k in np.flatnonzero(alive & bad[:, j]):
                        end(k, t0 + j, failure(k, float(u[k, j])))
                    if not alive.any():
                        return False
                    u[:, j] = np.where(alive, u[:, j], 0.0)
                everyone = False
            plant.enter_block(t0, u[:, :entered])
            return True

        def complete_rows():
            """The derived columns of the rows quiet_job left (MujocoRigs.derive_block_rows), at once."""
            if deferred:
                first, stop = deferred
                plant.derive_block_rows(rows[:, first:stop], first)
                deferred.clear()

        block = getattr(plant, "block", 0) if ticks > 0 else 0
        # quiet blocks: no running sums, the controller's commands of a block in one call, no sensor noise
        quiet_possible = sums is None and hasattr(controller, "command_block") and not noise.rigs.size
        deferred: list[int] = []  # [first, end) of the ticks whose rows quiet_job left to complete_rows
        times_s = [i * dt for i in range(ticks + 1)] if block and quiet_possible else None
        # With a core to spare, each call's ticks are worked in a second thread while the next call
        # steps (qcsim.sim.overlap; shorter calls, so that a call need not wait for their commands).
        could = plant.overlap_block(controller.needs_acceleration) if block else 0
        overlap = could if could and overlap_mod.second_thread_wanted() else 0
        if block:
            plant.start_blocks(divergence_limit_m, overlap)
        serial, resume = bool(block), None  # the serial block path runs, from `resume` (None: the start)
        if overlap:
            thread = ControlThread()
            if controller.needs_acceleration:
                switched, resume = overlap_mod.blocks_after(plant, thread, job, ticks, overlap)
            else:
                switched, resume = overlap_mod.blocks_before(plant, thread, job, ticks, overlap, rows, sums is None)
            serial = resume is not None
            if serial:
                plant.end_overlap()
        if could:
            overlap_mod.PATHS_TAKEN["serial" if not overlap else "overlapped, then serial" if switched
                                    else "overlapped"] += 1
        if serial and controller.needs_acceleration:
            # m periods per call, then the m ticks they start from: each tick's acceleration is its
            # period's first step's sensor
            b, none = resume or 0, np.empty((n, 0))
            while True:
                start, count = plant.state, min(block - b % block, ticks - b)
                if count:
                    stepped, accs = plant.step_block(b, count)
                    states = np.concatenate([start[:, None], stepped[:, :-1]], axis=1)
                else:  # the last tick: no period after it, its acceleration by a forward pass
                    states, accs = start[:, None], plant.finish()[:, None]
                if not job(b, states, none, accs) or not count:
                    break
                b += count
        elif serial:
            # m periods per rollout call, after the ticks whose states the call before gave
            t0, states, accs = resume or (0, plant.state[:, None], np.empty((n, 0)))
            b = t0 + accs.shape[1]  # the last of those ticks
            while True:
                count = min(block - b % block, ticks - b)  # a call never straddles a road block
                if not job(t0, states, accs) or not count:
                    break
                next_states, next_accs = plant.step_block(b, count)
                # the job's last tick is b; a job that works ticks b + 1 … itself writes their rows
                # whole, then these accelerations again (job), or leaves them there (quiet_job)
                if sums is None:
                    rows[:, b:b + count, 0] = next_accs
                else:
                    rows[:, 0, 0] = next_accs[:, 0]
                t0, states, accs = b + 1, next_states, next_accs[:, 1:]
                b += count
        complete_rows()
        if not block:
            thread = ControlThread() if plant.can_step_ahead and ticks > 0 else None
        for i in range(first, ticks + 1 if alive.any() and not block else 0):
            beside = thread is not None and i < ticks
            # An acceleration comes from a forward pass on the rollout's MjData: sampled here, first;
            # a sample without one the other thread takes itself.
            sample = (None if beside and not controller.needs_acceleration
                      else plant.sample(controller.needs_acceleration))
            engine = plant.failures()  # after the sample's forward pass, before this period's rollout
            if beside:  # this period's physics here, the tick's work there
                # Run within this period (result() below waits for it): this period's values, bound.
                thread.start(lambda i=i, engine=engine, sample=sample: tick(i, engine, sample))
                plant.step_ahead()
                u = thread.result()
            else:
                u = tick(i, engine, sample)
            if u is None or i == ticks:
                break
            rows[:, i if sums is None else 0, 0] = plant.advance(u if everyone else np.where(alive, u, 0.0))
        if alive.any():
            rows[:, kept - 1, 0] = plant.finish()
            if sums is not None:
                sums.add(ticks, rows[:, 0], alive)
    finally:
        if thread is not None and (worker := thread.close()) is not None and hasattr(plant, "outlived_by"):
            plant.outlived_by(worker)
        plant.close()
    return {"rows": rows, "u_cmd": u_cmd, "extra": extra, "last": last, "diverged_at": diverged_at,
            "reasons": reasons}


def _open_loop(plant, ticks: int, rows, sums, alive, end, bounds) -> int:
    """Ticks 0 … ticks − 1 of an open-loop run (MujocoRigs with chunk > 1: every command 0), a chunk
    of ticks per rollout call with no Python per tick (MujocoRigs.sample_chunk): the rows, the
    divergence checks and the running sums of run_loop's tick-by-tick path, in its order and bit for
    bit. Returns the tick run_loop carries on from (the last, which has no period after it)."""
    i = 0
    while i < ticks and alive.any():
        block, failures = plant.sample_chunk()
        m = block.shape[1]
        if sums is None:
            rows[:, i:i + m] = block
        quiet = bool((np.abs(block) <= bounds).all()) and all(f is None for f in failures)
        if sums is not None or not quiet:  # tick by tick: the sums, or a rig's run ends in this chunk
            for j in range(m):
                t = i + j
                if sums is not None and t > 0:  # the previous tick, complete with its acceleration
                    sums.add(t - 1, rows[:, 0], alive)
                for k, reason in divergence(block[:, j], failures[j], bounds).items():
                    if alive[k]:
                        end(k, t, reason)
                if not alive.any():
                    return ticks
                if sums is not None:
                    rows[:, 0] = block[:, j]
        i += m
    return ticks


def trajectory_of(out: dict, k: int, dt: float, signal_names, plant_name: str) -> Trajectory:
    """Rig k's Trajectory from run_loop's output (its samples up to its last)."""
    keep = slice(0, out["last"][k] + 1)
    columns = {"time_s": np.arange(out["last"][k] + 1) * dt}
    columns.update({name: out["rows"][k, keep, j].copy() for j, name in enumerate(PLANT_COLUMNS)})
    columns["u_command_N"] = out["u_cmd"][k, keep].copy()
    columns.update({name: out["extra"][k, keep, j].copy() for j, name in enumerate(signal_names)})
    return Trajectory(columns, out["diverged_at"][k] is not None, out["diverged_at"][k], plant_name,
                      out["reasons"][k])


def simulate(plant, controller, *, duration_s: float, noise: SensorNoise | None = None) -> Trajectory:
    """Run one `controllers.base` controller on a one-rig plant for `duration_s`, from rest.

    Returns the trajectory at t = iΔt, i = 0..n (n = duration/Δt): plant signals, `u_command_N`
    (computed at t_i, applied from t_i + d), and the controller's signals.
    """
    p = plant.params
    dt = p.control_period_s
    require_finite("duration", duration_s, "a finite number of seconds > 0", lambda v: v > 0)
    n = round(duration_s / dt)
    if n < 1 or abs(n * dt - duration_s) > 1e-9 * duration_s:
        raise QcsimInputError("duration", duration_s, f"a whole multiple > 0 of the control period {dt} s")
    end = getattr(plant.roads[0], "end_s", math.inf)
    if duration_s > end + 1e-12:
        raise QcsimInputError("duration", duration_s, f"at most the road file's length, {end} s")
    adapter = PerRigControllers([controller])
    out = run_loop(plant, adapter, ticks=n, noise=Noise([noise or SensorNoise()], min(ROAD_BLOCK_PERIODS, n + 1)))
    return trajectory_of(out, 0, dt, adapter.signal_names, plant.name)
