"""Plants the control loop can drive: N ≥ 1 rigs of the 3-DOF MJCF in MuJoCo (`MujocoRigs`; one
rig: `MujocoPlant`), and the analytic models in scipy (`ScipyPlant`).

A plant advances one control period Δt at a time with commanded forces u (one per rig), applies them after the
pneumatic delay d = l·Δt through a `DelayLine` (zero-order hold), and reports its signals at the
sampling instants. Signals (`PLANT_COLUMNS`, SI units in the names):
  acc_z1 (S1, gravity removed), vel_z1, z1, vel_z2, z2, road w, suspension displacement z1 − z2,
  tire deflection z2 − w of eq. 5 (on the 3-DOF rig (k2'/k2)(z2 − w'), section 2),
  u applied (after the delay, from t_i on), and w' (the vibrator table; on 2-DOF it equals w).
"""

from __future__ import annotations

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from qcsim.controllers.delay import DelayLine
from qcsim.rig import analytic
from qcsim.errors import QcsimInputError
from qcsim.rig.model import RIG_XML, build_model, build_models, read_parameters
from qcsim.rig.params import RigParameters
from qcsim.rig.roads import shareable

# MuJoCo's default warning handler prints and appends to MUJOCO_LOG.TXT in the working folder: a
# file qcsim did not ask for, in the user's folder. qcsim keeps the text instead; every warning
# still fails its run (MujocoRigs.failures reads the data's warning counters, or their effects).
ENGINE_MESSAGES: list[str] = []
_WARNINGS = [0]  # warnings MuJoCo has raised in this process (it calls the handler on a type's first)


def _keep_warning(text: str) -> None:
    ENGINE_MESSAGES[:] = [*ENGINE_MESSAGES[-9:], text]
    _WARNINGS[0] += 1


def keep_engine_warnings() -> None:
    """Make `_keep_warning` MuJoCo's warning handler (idempotent, a pointer set): done by the engine
    when it builds rigs, not when qcsim is imported, so that importing leaves a process's handler alone."""
    if mujoco.get_mju_user_warning() is not _keep_warning:
        mujoco.set_mju_user_warning(_keep_warning)

# How long a reset waits for the control thread of an interrupted run that is still busy (s).
OUTLIVED_WAIT_S = 5.0

# The vibrator force is generated this many control periods at a time (10 s at Δt = 0.01 s), by
# single runs and batches alike (so both compute the same bits), which bounds its memory.
ROAD_BLOCK_PERIODS = 1000


def vibrator_forces(road, params: RigParameters, first_period: int, n_periods: int) -> np.ndarray:
    """f_e = K·w at the midpoints of the physics steps of control periods [first, first + n), N."""
    steps = params.steps_per_control
    start = first_period * steps
    index = np.arange(start, start + n_periods * steps)
    return params.K_support_N_per_m * road((index + 0.5) * params.timestep_s)


RESET = "MuJoCo reset the state after a warning (bad acceleration, position or velocity)"
PLANT_COLUMNS = ("acc_z1_m_per_s2", "vel_z1_m_per_s", "z1_m", "vel_z2_m_per_s", "z2_m", "road_w_m",
                 "susp_m", "tire_m", "u_applied_N", "w_prime_m")
COL = {name: i for i, name in enumerate(PLANT_COLUMNS)}
# MuJoCo's full-physics state is [time, z1, z2, w', ż1, ż2, w'̇, ...] (the joints' qpos then qvel).
# (an index array: numpy converts a list on every use)
_FROM_STATE = np.array([COL[c] for c in ("z1_m", "z2_m", "w_prime_m", "vel_z1_m_per_s", "vel_z2_m_per_s")])
_STATE_OF = slice(1, 6)  # a view: a fancy index would copy the states first
_Z1, _Z2, _WP = COL["z1_m"], COL["z2_m"], COL["w_prime_m"]
_FLOAT_MAX = np.finfo(float).max


class MujocoRigs:
    """N ≥ 1 rigs of `models/quarter_car.xml`, stepped together by `mujoco.rollout` in C (threads
    `nthread`): the one MuJoCo engine, for one run (N = 1) and for batches alike.

    The vibrator force f_e = K·w is set for every physics step from the road at the step's midpoint
    (second-order accurate for a force held over the step); the pneumatic force is held over each
    control period through one DelayLine (eq. 23). With no controller in the loop (`open_loop`:
    every command is 0) MuJoCo steps `chunk` control periods per call.

    The loop's interface (qcsim.sim.simulation.run_loop), shared with ScipyPlant:
      reset(n_periods); sample(acceleration) -> (N, len(PLANT_COLUMNS)) rows at this tick, the
      body acceleration computed only if asked (else 0, and `advance` returns it); failures() ->
      None when every rig is well, else a reason or None per rig; step_ahead() steps this
      period before its commands are known (if can_step_ahead); advance(u (N,)) -> the acceleration
      of the tick just sampled (the rollout's sensors at its first step); finish() -> the
      acceleration at the last tick.
    """

    name = "3dof"

    def __init__(self, params, roads, *, nthread: int = 0, open_loop: bool = False, models=None,
                 step_ahead: bool = True):
        keep_engine_warnings()
        # step_ahead: step each period while the tick's work is done (`step_ahead()`, where
        # can_step_ahead); False does each tick in turn, the same bits (the tests compare them).
        self._may_step_ahead = bool(step_ahead)
        self.models = list(models) if models is not None else build_models(params)
        self.params_list = [read_parameters(m) for m in self.models]
        self.roads = list(roads)
        self.n = len(self.models)
        self._same_road = _same_road(self.roads, self.params_list)
        p0 = self.params_list[0]
        self.steps, self.dt, self.h = p0.steps_per_control, p0.control_period_s, p0.timestep_s
        self.nthread = nthread
        m0 = self.models[0]
        obj = mujoco.mjtObj
        self._vib = mujoco.mj_name2id(m0, obj.mjOBJ_ACTUATOR, "vibrator")
        self._pneu = mujoco.mj_name2id(m0, obj.mjOBJ_ACTUATOR, "pneumatic")
        self._acc = int(m0.sensor_adr[mujoco.mj_name2id(m0, obj.mjOBJ_SENSOR, "S1_body_accelerometer")]) + 2
        self._spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self._nstate = mujoco.mj_stateSize(m0, self._spec)
        self.datas = [mujoco.MjData(m0) for _ in range(max(nthread, 1))]
        self.data = self.datas[0]  # for N = 1 with nthread 0: the rig's own data (its warning counters)
        self.delay = DelayLine(self.n, p0.delay_periods, [np.inf if p.force_limit_N is None else p.force_limit_N
                                                          for p in self.params_list])
        self._gravity = np.array([p.gravity_m_per_s2 for p in self.params_list])
        # The valve's first-order lag (τ > 0): its force f(t) = u + (f_i − u)·e^{−(t − t_i)/τ} over a
        # period with the delayed command u held, set at each physics step's midpoint (as the road).
        tau = self._tau = np.array([p.valve_time_constant_s for p in self.params_list])
        self.lagged = bool(np.any(tau > 0))
        with np.errstate(divide="ignore"):
            rate = np.where(tau > 0, 1.0 / np.where(tau > 0, tau, 1.0), np.inf)
        self._lag_mid = np.exp(-np.outer(rate, (np.arange(self.steps) + 0.5) * self.h))  # 0 where τ = 0
        self._lag_end = np.exp(-rate * self.dt)
        self.valve = np.zeros(self.n)  # the valve's force at this tick, N (with a lag)
        self._ratio = np.array([p.tire_deflection_ratio for p in self.params_list])
        self.chunk = _open_loop_chunk(self.n) if open_loop and not self.lagged else 1
        self._control = np.zeros((self.n, self.chunk * self.steps, m0.nu))
        self._out_state = np.empty((self.n, self.chunk * self.steps, self._nstate))
        self._out_sensor = np.empty((self.n, self.chunk * self.steps, m0.nsensordata))
        self._roller = None
        self._stepped = False  # step_ahead has stepped this tick's period
        self._trace_ticks = None  # trace_physics: the ticks whose physics steps' S1 is kept
        self._applied = None
        self._outlived_by = None  # outlived_by: an interrupted run's control thread, still busy
        self._block = self._block_size()

    def trace_physics(self, span_s: tuple[float, float]) -> None:
        """Keep the body acceleration S1 of every physics step (timestep h, not Δt) in `span_s`, for
        plots that resolve what the rig did between samples (`physics_trace`). Changes no bit of the run."""
        self._trace_ticks = (int(np.floor(span_s[0] / self.dt + 1e-9)), int(np.ceil(span_s[1] / self.dt - 1e-9)))
        self._trace = []

    def _keep_traced(self, sensor, first: int, count: int) -> None:
        """Keep S1 of the physics steps of periods [first, first + count) that trace_physics asked for;
        sensor (N, steps…, nsensordata): a rollout's sensors from period `first`'s first step."""
        if self._trace_ticks is None:
            return
        lo, hi = max(first, self._trace_ticks[0]), min(first + count, self._trace_ticks[1])
        if lo < hi:
            steps = self.steps
            self._trace.append(sensor[:, (lo - first) * steps:(hi - first) * steps, self._acc] - self._gravity[:, None])

    def physics_trace(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(time_s (m,), acc_z1_m_per_s2 (N, m)) of the physics steps kept by trace_physics, else None.
        At the sampling instants it equals the sampled acceleration, bit for bit."""
        if self._trace_ticks is None or not self._trace:
            return None
        acc = np.concatenate(self._trace, axis=1)
        first = self._trace_ticks[0] * self.steps
        return (first + np.arange(acc.shape[1])) * self.h, acc

    @property
    def model(self):
        return self.models[0]

    @property
    def params(self):
        return self.params_list[0]

    def outlived_by(self, worker) -> None:
        """A run on these rigs was interrupted while its control thread `worker` was still busy (a
        user's controller in C code, or ignoring the interruption): it may still write into these
        rigs' arrays, so the next reset waits for it (OUTLIVED_WAIT_S), and refuses to go on if it
        has not ended."""
        self._outlived_by = worker

    def reset(self, n_periods: int) -> None:
        """Back to rest at t = 0, for a run of `n_periods` control periods (road forces come per block)."""
        worker, self._outlived_by = self._outlived_by, None
        if worker is not None:
            worker.join(OUTLIVED_WAIT_S)
            if worker.is_alive():
                self._outlived_by = worker
                raise RuntimeError("the rigs' last run was interrupted while its controller was still running, and "
                                   f"it still is after {OUTLIVED_WAIT_S:g} s: a new run needs new rigs (MujocoRigs)")
        self.ticks, self.tick = n_periods, 0
        self.state = np.empty((self.n, self._nstate))
        for k, m in enumerate(self.models):
            mujoco.mj_resetData(m, self.data)
            mujoco.mj_getState(m, self.data, self.state[k], self._spec)
        self._warnings_at_reset = _WARNINGS[0]
        self.w_ticks = np.empty((self.n, n_periods + 1))

        def fill(k):
            self.w_ticks[k] = self.roads[k](np.arange(n_periods + 1) * self.dt)

        _each_road(fill, self._same_road, self.w_ticks)
        self._forces = np.empty((self.n, min(ROAD_BLOCK_PERIODS, max(n_periods, 1)) * self.steps))
        self.delay.reset()
        self.valve = np.zeros(self.n)
        if self._trace_ticks is not None:
            self._trace = []
        self.close()
        self._roller = mj_rollout.Rollout(nthread=self.nthread)
        self._stepped = False
        self._applied = None  # start_blocks: the forces the commands entered so far apply, by period

    def _fill_road_block(self, first: int) -> None:
        """The vibrator forces of the road block starting at period `first` into _forces: one buffer,
        the same bits for one rig or many (the per-period, chunk and block paths alike)."""
        block, steps = min(ROAD_BLOCK_PERIODS, self.ticks - first), self.steps

        def fill(k):
            self._forces[k, :block * steps] = vibrator_forces(self.roads[k], self.params_list[k], first, block)

        _each_road(fill, self._same_road, self._forces)

    @property
    def block(self) -> int:
        """Control periods per rollout call in closed loop (`_block_size`, fixed at construction)."""
        return self._block

    def _block_size(self) -> int:
        """Control periods per rollout call in closed loop (run_loop's block path), 0 where it does
        not apply. The force of period p is the command of tick p − l, so once the ticks up to b are
        worked (their commands entered), one call may step m ≤ l periods from tick b: the ticks it
        gives, b + 1 … b + m, then have every applied force they read already in (m = l + 1 would
        make the last of them read the first one's command). A divisor of ROAD_BLOCK_PERIODS (a call
        never straddles a road block); 0 with a valve lag, step_ahead=False or an open-loop chunk
        (which take the per-period paths), and with pole friction: that constraint's solver starts
        each call from its warm start anew, so steps within one call and across calls differ in the
        last bits. Used by run_loop and by the Gymnasium environments (one call every m steps)."""
        if not (self._may_step_ahead and self.chunk == 1 and not self.lagged
                and not any(p.has_pole_friction for p in self.params_list)):
            return 0
        for m in range(self.delay.periods, 1, -1):
            if ROAD_BLOCK_PERIODS % m == 0:
                return m
        return 0

    def overlap_block(self, needs_acceleration: bool) -> int:
        """Control periods per rollout call when the ticks' work runs in a second thread while the
        physics steps (run_loop's overlapped block path), 0 where it does not apply: where `block`
        is 0, and where MuJoCo's own rollout threads use the cores (nthread > 0).

        A call stepping periods b … b + m − 1 needs the commands of ticks up to b + m − 1 − l. While
        it runs, the other thread works the m ticks the call before gave: b − m + 1 … b, or, for a
        controller that reads the acceleration (each tick's is its period's first step's sensor),
        b − m … b − 1. Neither may be a tick the call needs: 2m ≤ l + 1, or 2m ≤ l. A divisor of
        ROAD_BLOCK_PERIODS, as `block`; 2 for the default rig (l = 4)."""
        if not self._block or self.nthread != 0:
            return 0
        lag = self.delay.periods
        for m in range(lag // 2 if needs_acceleration else (lag + 1) // 2, 0, -1):
            if ROAD_BLOCK_PERIODS % m == 0:
                return m
        return 0

    def start_blocks(self, divergence_limit_m: float = np.inf, overlap: int = 0) -> None:
        """Run the periods in blocks (`step_block`); after reset, before the first block.
        divergence_limit_m: the loop's displacement limit (`quiet_block`). overlap: 0 for `block`
        periods a call, else `overlap_block`'s: then two sets of a call's arrays take turns, so that
        the other thread reads the states a call gave and prepares the next call while one runs."""
        m, n = overlap or self.block, self.n
        # quiet_block: the states' z1, z2, w' within the limit and ż1, ż2 finite; the rows' z1 − z2
        # and (k2'/k2)(z2 − w') then finite too where 2·limit·max(1, |k2'/k2|) is; the road finite
        limit = float(divergence_limit_m)
        self._state_bounds = np.array([limit, limit, limit, _FLOAT_MAX, _FLOAT_MAX])
        self._derived_safe = 2.0 * limit * max(1.0, float(np.max(np.abs(self._ratio)))) <= _FLOAT_MAX
        finite = (np.abs(self.w_ticks) <= _FLOAT_MAX).all(axis=0)
        self._road_finite_until = self.ticks + 1 if finite.all() else int(np.argmin(finite))
        # period p's pneumatic force: tick p − l's command, clipped as it is entered (0 before l)
        self._applied = np.zeros((n, self.ticks + 1 + self.delay.periods))
        self._call_arrays(m, 2 if overlap else 1)
        self._warned_from = None  # one rig on its own data: the first tick its warning shows at, and the text

    def end_overlap(self) -> None:
        """From here on `block` periods a call, in turn (the loop leaves the overlapped path)."""
        self._call_arrays(self.block, 1)

    def _call_arrays(self, m: int, sets: int) -> None:
        """`sets` sets of a call's arrays for m periods (`_new_call`), taking turns."""
        self._call_periods, self._calls, self._turn = m, [self._new_call(m) for _ in range(sets)], 0

    def _new_call(self, m: int) -> tuple:
        """A call's arrays for m periods, C-contiguous (rollout without checks needs them): its
        controls, its outputs, and step_block's views of them."""
        n, steps = self.n, self.steps
        control = np.zeros((n, m * steps, self._control.shape[2]))
        out_state = np.empty((n, m * steps, self._nstate))
        out_sensor = np.empty((n, m * steps, self._out_sensor.shape[2]))
        return control, out_state, out_sensor, self._views(control, out_state, out_sensor, m)

    def enter(self, tick: int, u_command_N) -> None:
        """The commands (N,) of `tick` (block path): the delay line's push, applied l periods on."""
        self.enter_block(tick, np.asarray(u_command_N)[:, None])

    def enter_block(self, first: int, u_command_N) -> None:
        """The commands (N, m) of ticks first … first + m − 1 (block path): `enter` for each, each
        clipped to the rig's force limit as DelayLine clips it (np.clip's values, in two ufunc calls)."""
        lag, delay = self.delay.periods, self.delay
        out = self._applied[:, first + lag:first + lag + u_command_N.shape[1]]
        if delay.unbounded:
            out[...] = u_command_N
        else:
            np.minimum(np.maximum(u_command_N, delay.lower, out=out), delay.upper, out=out)

    def forces(self, first: int, count: int) -> np.ndarray:
        """(N, count) pneumatic forces over periods [first, first + count) (block path): DelayLine's
        clipped command of tick p − l, 0 before the first command (the same values as push/upcoming).
        A view of the applied forces: read it, do not write it."""
        return self._applied[:, first:first + count]

    def step_block(self, first: int, count: int):
        """Step periods [first, first + count) from this tick's state in one rollout call (block
        path; the forces of `forces`). Returns the states (N, count, state) at ticks first + 1 …
        first + count and the body acceleration (N, count) at ticks first … first + count − 1 (the
        rollout's sensors at each period's first step): advance()'s values, bit for bit.
        `prepare_block`, `run_block` and `accelerations` in turn."""
        states, sensor = self.run_block(self.prepare_block(first, count))
        return states, self.accelerations(sensor)

    def prepare_block(self, first: int, count: int) -> tuple:
        """The call that steps periods [first, first + count), for `run_block`: its controls set
        (the road's vibrator force at every step, each period's pneumatic force held over its
        steps). It reads the forces of those periods only: with the overlapped block path, the other
        thread prepares a call while this one runs the call before."""
        steps = self.steps
        offset = first % ROAD_BLOCK_PERIODS
        if offset == 0:  # the next road block, as _step
            self._fill_road_block(first)
        if count == self._call_periods:
            call = self._calls[self._turn]
            self._turn = (self._turn + 1) % len(self._calls)
        else:  # a shorter call (the last, or the serial path's first after the overlapped one's)
            call = self._new_call(count)
        vibrator, pneumatic = call[3][:2]
        vibrator[...] = self._forces[:, offset * steps:(offset + count) * steps]
        pneumatic[...] = self.forces(first, count)[:, :, None]  # each period's force held over its steps
        return first, count, call

    def run_block(self, call: tuple):
        """Step a call `prepare_block` gave, from this tick's state. Returns the states (N, count,
        state) at ticks first + 1 … first + count and the raw sensors (N, count) of S1 at ticks first
        … first + count − 1 (`accelerations` makes them the body's): views of the call's arrays,
        which stay as they are until a call after the next (overlapped) or the next call."""
        first, count, (control, out_state, out_sensor, (_, _, states, sensor)) = call
        start = self.state
        self._roller.rollout(self.models, self.datas, start, control, nstep=count * self.steps,
                             state=out_state, sensordata=out_sensor, skip_checks=True)
        if self.n == 1 and self.nthread == 0 and self._warned_from is None and self._warning() is not None:
            self._warned_from = (self._first_warned(first, count, start, control), self._warning())
        if self._trace_ticks is not None:
            self._keep_traced(out_sensor, first, count)
        self.state = out_state[:, -1].copy()
        self.tick = first + count
        return states, sensor

    def accelerations(self, sensor) -> np.ndarray:
        """The body acceleration z̈1 (N, m) from the accelerometer S1's readings (gravity removed)."""
        return sensor - self._gravity[:, None]

    def _views(self, control, out_state, out_sensor, count: int):
        """step_block's views of a call's arrays for `count` periods: the vibrator's control column,
        the pneumatic one as (N, count, steps), the states at the periods' ends, S1 at their starts."""
        n, steps = self.n, self.steps
        return (control[:, :, self._vib], control.reshape(n, count, steps, -1)[:, :, :, self._pneu],
                out_state[:, steps - 1::steps], out_sensor[:, ::steps, self._acc])

    def _first_warned(self, first: int, count: int, start, control) -> int:
        """The tick a warning of this block shows at, as one call per period would have it (the
        tick after the period that raised it): the block stepped again period by period (the same
        bits), the rig's warning counters cleared first. Only after a warning: runs end there."""
        w, steps, kinds = self.data.warning, self.steps, range(int(mujoco.mjtWarning.mjNWARNING))
        for k in kinds:
            w[k].number = 0
        state = start
        for j in range(count):
            out_state = np.empty((1, steps, self._nstate))
            out_sensor = np.empty((1, steps, self._out_sensor.shape[2]))
            self._roller.rollout(self.models, self.datas, state,
                                 np.ascontiguousarray(control[:, j * steps:(j + 1) * steps]), nstep=steps,
                                 state=out_state, sensordata=out_sensor, skip_checks=True)
            if any(w[k].number > 0 for k in kinds):
                return first + j + 1
            state = out_state[:, -1].copy()
        return first + 1

    def block_rows(self, states, first: int) -> np.ndarray:
        """sample()'s rows (N, m, PLANT_COLUMNS) at ticks first … first + m − 1 from their states (block
        path), the acceleration column 0."""
        m = states.shape[1]
        rows = self._rows(states, self.w_ticks[:, first:first + m], self.forces(first, m))
        rows[:, :, COL["acc_z1_m_per_s2"]] = 0.0
        return rows

    def block_failures(self, states, first: int) -> list:
        """failures() at ticks first … first + m − 1 from their states (block path): one entry a tick."""
        m = states.shape[1]
        if self.n == 1 and self.nthread == 0:
            warned = self._warned_from
            return [None if warned is None or first + j < warned[0] else [warned[1]] for j in range(m)]
        late = self._reset(states[:, :, 0], np.arange(first, first + m))
        if not late.any():
            return [None] * m
        return [[RESET if bad else None for bad in late[:, j]] if late[:, j].any() else None for j in range(m)]

    def close(self) -> None:
        if self._roller is not None:
            self._roller.close()
            self._roller = None

    def sample(self, acceleration: bool = False) -> np.ndarray:
        upcoming = self.delay.upcoming()  # the force from now on: with a lag, the valve's force at this instant
        applied = np.where(self._tau > 0, self.valve, upcoming) if self.lagged else upcoming
        rows = self._rows(self.state[:, None], self.w_ticks[:, self.tick, None], applied[:, None])[:, 0]
        rows[:, COL["acc_z1_m_per_s2"]] = self._forward_acceleration() if acceleration else 0.0
        return rows

    def _rows(self, states, w, applied) -> np.ndarray:
        """Sampled rows (N, m, PLANT_COLUMNS) from the states (N, m, state) at m ticks, the road w and the
        applied force (N, m); the acceleration column is left for the caller. Eq. 5's tyre deflection
        on the 3-DOF rig is (k2'/k2)(z2 − w') (section 2)."""
        rows = np.empty((self.n, states.shape[1], len(PLANT_COLUMNS)))
        self.block_state_rows(rows, states)
        self._derive(rows, w, applied)
        return rows

    def _derive(self, rows, w, applied) -> None:
        """The rows' columns that are not the state's, from the state's columns already in `rows`
        (N, m, PLANT_COLUMNS): the road w, z1 − z2, the tyre deflection (k2'/k2)(z2 − w') and the
        applied force (N, m)."""
        rows[:, :, COL["road_w_m"]] = w
        rows[:, :, COL["susp_m"]] = rows[:, :, _Z1] - rows[:, :, _Z2]
        rows[:, :, COL["tire_m"]] = self._ratio[:, None] * (rows[:, :, _Z2] - rows[:, :, _WP])
        rows[:, :, COL["u_applied_N"]] = applied

    def derive_block_rows(self, rows, first: int) -> None:
        """Complete rows (N, m, PLANT_COLUMNS) of ticks first … first + m − 1 whose state columns
        `quiet_block`'s caller copied from their states (`block_state_rows`): block_rows's values."""
        m = rows.shape[1]
        self._derive(rows, self.w_ticks[:, first:first + m], self.forces(first, m))

    @staticmethod
    def block_state_rows(rows, states) -> None:
        """The state's columns of rows (N, m, PLANT_COLUMNS) from the states (N, m, state) at their ticks."""
        rows[:, :, _FROM_STATE] = states[:, :, _STATE_OF]

    def quiet_block(self, states, first: int, sampled_accs=None) -> bool:
        """Whether ticks first … first + m − 1 (block path), from their states (N, m, state) alone,
        have no MuJoCo failure (block_failures all None) and rows (with sampled_accs (N, m), if
        given, as their accelerations) within `divergence`'s bounds for start_blocks's limit: so
        that the loop need not build the rows to check them. A False only sends the loop to its
        tick-by-tick checks (the same bits): where a row's derived columns could overflow (a huge
        limit or tyre ratio), it is always False."""
        m = states.shape[1]
        if not self._derived_safe or first + m > self._road_finite_until:
            return False
        if self.n == 1 and self.nthread == 0:
            if self._warned_from is not None and first + m > self._warned_from[0]:
                return False
        elif self._reset(states[:, :, 0], np.arange(first, first + m)).any():
            return False
        if sampled_accs is not None and not (np.abs(sampled_accs) <= _FLOAT_MAX).all():
            return False
        return bool((np.abs(states[:, :, _STATE_OF]) <= self._state_bounds).all())

    def failures(self) -> list | None:
        """None if every rig is well at this tick, else per rig why its state ends its run (a reset
        by MuJoCo, a MuJoCo warning) or None. (Values that are not finite, or too large, the loop
        itself checks.)"""
        if self.n == 1 and self.nthread == 0:  # the rig's own data: its counters see every warning
            warning = self._warning()
            return None if warning is None else [warning]
        late = self._reset(self.state[:, 0], self.tick)
        return [RESET if bad else None for bad in late] if late.any() else None

    def _reset(self, time_s, tick):
        """Whether MuJoCo reset each state after a warning: its time is not that of its tick (arrays alike)."""
        t = np.asarray(tick) * self.steps * self.h
        return np.abs(time_s - t) >= 1e-9 * np.maximum(1.0, t) + 1e-12

    def _warning(self) -> str | None:
        if _WARNINGS[0] == self._warnings_at_reset:
            return None  # the common case, checked every tick: no warning anywhere since the reset
        w = self.data.warning
        for k in range(int(mujoco.mjtWarning.mjNWARNING)):
            if w[k].number > 0:
                text = f": {ENGINE_MESSAGES[-1]}" if ENGINE_MESSAGES else ""
                return f"MuJoCo warning {mujoco.mjtWarning(k).name} (info {w[k].lastinfo}){text}"
        return None

    @property
    def can_step_ahead(self) -> bool:
        """Whether step_ahead may run: a delay to hide behind (l ≥ 1) and one period per rollout call."""
        return self._may_step_ahead and self.delay.periods >= 1 and self.chunk == 1

    def step_ahead(self) -> None:
        """Step this period's physics before this tick's commands are known (`can_step_ahead`).

        With the pneumatic delay the force applied over this period was commanded l ticks ago, so
        the physics need not wait for this tick's commands: the loop computes them in another
        thread meanwhile (MuJoCo's C code releases Python's lock), and `advance` then only enters
        them. The same numbers in the same order: not a bit changes.
        """
        self._step(self.delay.upcoming())
        self._stepped = True

    def advance(self, u_command_N) -> np.ndarray:
        i, steps = self.tick, self.steps
        applied = self.delay.push(np.asarray(u_command_N, dtype=float))
        j = i % self.chunk  # this tick's place in the chunk of periods stepped by one rollout call
        if self._stepped:
            self._stepped = False
        elif j == 0:
            self._step(applied)
        acc = self._out_sensor[:, j * steps, self._acc] - self._gravity
        if self.lagged:
            self.valve = self._valve_next
        self._keep_traced(self._out_sensor[:, j * steps:], i, 1)
        self.state = self._out_state[:, (j + 1) * steps - 1].copy()
        self.tick += 1
        return acc

    def _step(self, applied) -> None:
        """One rollout call over the chunk of periods from this tick, with the pneumatic force `applied`."""
        i, steps = self.tick, self.steps
        offset = i % ROAD_BLOCK_PERIODS
        if offset == 0:  # the next road block
            self._fill_road_block(i)
        span = min(self.chunk, self.ticks - i)
        self._control[:, :span * steps, self._vib] = self._forces[:, offset * steps:(offset + span) * steps]
        if self.lagged:  # chunk 1 (open loop chunks only rigs whose commands are all 0)
            self._control[:, :self.steps, self._pneu] = (applied[:, None]
                                                         + (self.valve - applied)[:, None] * self._lag_mid)
            # the valve's force at the next tick, taken on by advance (sample() may read this tick's meanwhile)
            self._valve_next = applied + (self.valve - applied) * self._lag_end
        else:
            self._control[:, :, self._pneu] = applied[:, None]  # a chunk > 1 only in open loop, u = 0 throughout
        if span == self.chunk:
            control, out_state, out_sensor = self._control, self._out_state, self._out_sensor
        else:  # a shorter last chunk: rollout without checks reads and writes C-contiguous arrays, which
            # a slice of the rigs' buffers is not for N > 1 (their states came back wrong: a false reset)
            n = span * steps
            control = np.ascontiguousarray(self._control[:, :n])
            out_state = np.empty((self.n, n, self._nstate))
            out_sensor = np.empty((self.n, n, self._out_sensor.shape[2]))
        self._roller.rollout(self.models, self.datas, self.state, control, nstep=span * steps,
                             state=out_state, sensordata=out_sensor, skip_checks=True)
        if span != self.chunk:
            self._out_state[:, :n], self._out_sensor[:, :n] = out_state, out_sensor

    def sample_chunk(self) -> tuple[np.ndarray, list]:
        """Open loop (chunk > 1: every command 0, no valve lag): step the next chunk of periods in one
        rollout call and return what sample(), failures() and advance() give tick by tick, without
        Python per tick: rows (N, m, PLANT_COLUMNS) of the m ticks the chunk starts from, each with
        its body acceleration, and failures per tick (None where every rig is well). Bit for bit
        the tick-by-tick rows (the same copies and the same arithmetic, as arrays)."""
        i, steps = self.tick, self.steps
        m = min(self.chunk, self.ticks - i)
        warned_before = self.failures() if self.n == 1 and self.nthread == 0 else None
        states = np.empty((self.n, m, self._nstate))
        states[:, 0] = self.state
        self._step(self.delay.upcoming())  # the whole chunk's physics in one rollout call (u = 0)
        self._keep_traced(self._out_sensor, i, m)
        states[:, 1:] = self._out_state[:, steps - 1:(m - 1) * steps:steps]
        self.state = self._out_state[:, m * steps - 1].copy()
        self.tick = i + m
        rows = self._rows(states, self.w_ticks[:, i:i + m], self.delay.upcoming()[:, None])  # u 0: open loop
        rows[:, :, COL["acc_z1_m_per_s2"]] = self._out_sensor[:, 0:m * steps:steps, self._acc] - self._gravity[:, None]
        if self.n == 1 and self.nthread == 0:  # the rig's own counters: a warning shows from the next tick on
            warned_after = self._warning()
            return rows, [warned_before] + [None if warned_after is None else [warned_after]] * (m - 1)
        late = self._reset(states[:, :, 0], np.arange(i, i + m))
        return rows, [[RESET if bad else None for bad in late[:, j]] if late[:, j].any() else None for j in range(m)]

    def finish(self) -> np.ndarray:
        """The acceleration at the last tick (no step follows it); releases the rollout threads."""
        self.close()
        return self._forward_acceleration()

    def _forward_acceleration(self) -> np.ndarray:
        """S1 at this tick's state, one forward pass per rig (the same bits as the rollout's first step)."""
        d, out = self.data, np.empty(self.n)
        upcoming = self.delay.upcoming() if self._applied is None else self.forces(self.tick, 1)[:, 0]
        if self.lagged:  # the force of the first physics step, as the rollout's own S1 at this tick
            upcoming = upcoming + (self.valve - upcoming) * self._lag_mid[:, 0]
        for k, m in enumerate(self.models):
            mujoco.mj_setState(m, d, self.state[k], self._spec)
            d.ctrl[self._pneu] = upcoming[k]
            mujoco.mj_forward(m, d)
            out[k] = d.sensordata[self._acc] - self._gravity[k]
        return out


def _same_road(roads, params_list) -> list[list[int]]:
    """The rigs grouped by the vibrator force they get: an equal road (a road is its settings and
    seed: the same numbers) and an equal K. A road whose class is not `shareable` (one read from a
    file), or an object that is no qcsim road class (a user's), is only itself."""
    groups: dict = {}
    for k, (road, params) in enumerate(zip(roads, params_list, strict=True)):
        known = shareable(road)
        groups.setdefault((road if known else id(road), params.K_support_N_per_m), []).append(k)
    return list(groups.values())


def _each_road(fill, groups, out) -> None:
    """fill(k) for the first rig k of each group of `_same_road`, its row of `out` copied to the
    group's other rigs: a sweep of controllers on one road builds that road once (a random road's
    block is a chirp z-transform of its components; an ISO 8608 road's a sum of them)."""

    def fill_group(g):
        first, *others = groups[g]
        fill(first)
        if others:
            out[others] = out[first]

    _each_rig(fill_group, len(groups))


def _each_rig(fill, n: int) -> None:
    """fill(k) for k = 0 … n − 1, on two threads for many rigs: a random road's values come from FFTs
    (scipy's release Python's lock), the same bits on any thread."""
    if n < 8:
        for k in range(n):
            fill(k)
        return
    import concurrent.futures

    with concurrent.futures.ThreadPoolExecutor(max_workers=2, thread_name_prefix="qcsim-road") as pool:
        for _ in pool.map(fill, range(n)):
            pass


class MujocoPlant(MujocoRigs):
    """One rig (N = 1) of MujocoRigs, in this process's thread."""

    def __init__(self, params: RigParameters, road, *, xml_path=RIG_XML):
        super().__init__([params], [road], models=[build_model(params, xml_path=xml_path)])


def _open_loop_chunk(n: int) -> int:
    """Control periods per rollout call for open-loop rigs: a divisor of ROAD_BLOCK_PERIODS (so a
    chunk never straddles a road block), at most 100, with its outputs (about 2.5 kB a period and
    rig) held to about 16 MB."""
    for chunk in (100, 50, 25, 20, 10, 5, 4, 2, 1):
        if ROAD_BLOCK_PERIODS % chunk == 0 and n * chunk <= 6400:
            return chunk
    return 1


class ScipyPlant:
    """The analytic rig (scipy, `qcsim.rig.analytic`), one rig: 2-DOF reduced (eq. 2, 5) or 3-DOF
    (eq. 2-4), with MujocoRigs's interface for the loop."""

    n = 1

    def __init__(self, params: RigParameters, road, *, dof: int = 2):
        if dof not in (2, 3):
            raise QcsimInputError("dof", dof, "2 or 3")
        self.params, self.road, self.dof = params, road, dof
        self.params_list, self.roads = [params], [road]
        self.dt = params.control_period_s
        self.name = f"{dof}dof" if dof == 2 else "3dof-scipy"
        self.delay = DelayLine(1, params.delay_periods, params.force_limit_N)
        self._y = np.zeros(2 * dof)
        self.tick = 0
        self._acc = np.zeros(1)

    def reset(self, n_periods: int) -> None:
        self._y = np.zeros(2 * self.dof)
        self.tick = 0
        self.delay.reset()

    def failures(self) -> None:
        return None  # scipy raises instead (qcsim.rig.analytic.integrate_interval)

    can_step_ahead = False  # scipy's integration holds Python's lock: nothing to overlap

    def advance(self, u_command_N) -> np.ndarray:
        applied = float(self.delay.push(np.asarray(u_command_N, dtype=float))[0])
        t0 = self.tick * self.dt
        self._y = analytic.integrate_interval(self.dof, self._y, t0, t0 + self.dt, self.params, self.road, applied)
        self.tick += 1
        return self._acc

    def finish(self) -> np.ndarray:
        return self._acc

    def close(self) -> None:
        pass

    def sample(self, acceleration: bool = True) -> np.ndarray:
        p, y = self.params, self._y
        t = self.tick * self.dt
        u = float(self.delay.upcoming()[0])
        w = float(self.road(t))
        acc = analytic.RHS[self.dof](t, y, p, lambda _t: w, u)[1]
        self._acc = np.array([acc])
        z1, v1, z2, v2 = y[:4]
        if self.dof == 3:
            wp = y[4]
            tire = p.tire_deflection_ratio * (z2 - wp)
        else:
            wp, tire = w, z2 - w
        return np.array([[acc, v1, z1, v2, z2, w, z1 - z2, tire, u, wp]])
