"""Batch runs: N configured runs on the 3-DOF rig stepped together.

Each control tick: the N controllers are one array computation (`qcsim.controllers.pipeline`), then the
physics of all N rigs advances one control period in MuJoCo's C code (`mujoco.rollout`, threads
`nthread`), with no Python per physics step. A batch equals N single runs (`qcsim.sim.experiments.run`)
bit for bit: the same models, road forces, delay line, sensor noise streams and controller
arithmetic (tested).

Constraints: every run on the 3-DOF plant with the same duration, timestep, control period and
delay periods l (rigs may differ in any other parameter, road, method or controller setting).
Memory per rig, whatever the duration: its vibrator force for one road block (ROAD_BLOCK_PERIODS
control periods, 10 s: 20 000 floats, 160 kB), its state, and with sensor noise one block of
draws (6 000 floats, 48 kB). With `record=True` (the default) it also keeps its sampled signals,
about 20 floats per control period (96 kB per minute at 100 Hz); with `record=False` (sweeps)
only running sums for the metrics. Measured: a 1000-rig, 60 s
Method A batch with record=False peaks at 0.60 GB resident (of which ~0.24 GB are the 1000
compiled models and ~0.12 GB the imports), where all its road forces alone would be 0.96 GB.
record=False gives the same metrics as single runs to rounding (~1e-15 relative: the sums are
accumulated tick by tick instead of by numpy's pairwise mean), and no trajectory or PSD.
"""

from __future__ import annotations

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from qcsim.controllers.delay import DelayLine
from qcsim.controllers.laws import METHOD_CODES, ControlSettings
from qcsim.controllers.pipeline import SIGNALS, Pipeline, PipelineArrays, pipeline_arrays
from qcsim.sim import metrics as metrics_mod
from qcsim.errors import QcsimInputError
from qcsim.sim.experiments import RunResult, plant_description, solve_design, stability_report
from qcsim.rig.model import build_model, read_parameters, rig_geometry
from qcsim.rig.simulators import PLANT_COLUMNS, ROAD_BLOCK_PERIODS, vibrator_forces
from qcsim.sim.simulation import DIVERGENCE_LIMIT_M, MAX_FORCE_N, Trajectory

PASSIVE = METHOD_CODES["C"]  # u = 0


def check_batchable(configs, *, name: str = "configs") -> None:
    """What can run as one batch (the one check, for run_batch and for sweep plans): at least one
    run, all on the 3-DOF rig, with one duration, timestep, control period and delay."""
    if not configs:
        raise QcsimInputError(name, [], "at least one run")
    timing = lambda c: (c.duration_s, c.rig.timestep_s, c.rig.control_period_s, c.rig.delay_periods)
    for c in configs:
        if c.plant != "3dof":
            raise QcsimInputError("run.plant", c.plant, "3dof for batches and sweeps (they run in batches)")
        if timing(c) != timing(configs[0]):
            raise QcsimInputError(name, "mixed timing",
                                  "one duration, timestep, control period and delay for the whole batch")


def _open_loop_chunk(n: int) -> int:
    """Control periods per rollout call for open-loop batches: a divisor of ROAD_BLOCK_PERIODS (so
    a chunk never straddles a road block), at most 100, with its outputs (about 2.5 kB a period and
    rig) held to about 16 MB."""
    for chunk in (100, 50, 25, 20, 10, 5, 4, 2, 1):
        if ROAD_BLOCK_PERIODS % chunk == 0 and n * chunk <= 6400:
            return chunk
    return 1


def _arrays(config, params):
    """Pipeline constants and LQ design of one run; a passive rig gets the default settings (its law
    is u = 0)."""
    description = plant_description(params, config.control.design_weights)
    settings = config.control.settings if config.method != "C" else ControlSettings()
    design = solve_design(description, config.control.design)
    return pipeline_arrays(description, design, settings, config.method), design


def run_batch(configs, *, nthread: int = 0, stability: bool = False, record: bool = True) -> list[RunResult]:
    """Run every config together; returns what `qcsim.sim.experiments.run` returns for each.

    stability: also compute each rig's LQ stability report (a few ms per rig; `run` always does).
    record: keep every sampled signal (trajectories, PSD); False keeps only the metrics' sums.
    """
    check_batchable(configs)
    n = len(configs)
    models = [build_model(c.rig) for c in configs]
    params = [read_parameters(m) for m in models]
    p0 = params[0]
    steps, dt, h = p0.steps_per_control, p0.control_period_s, p0.timestep_s
    ticks = round(configs[0].duration_s / dt)
    roads = [c.make_road() for c in configs]
    w_ticks = np.stack([r(np.arange(ticks + 1) * dt) for r in roads])

    arrays, designs = zip(*[_arrays(c, p) for c, p in zip(configs, params)])
    stacked = PipelineArrays.stack(list(arrays))
    pipeline = Pipeline(stacked, p0.delay_periods)
    plant_delay = DelayLine(n, p0.delay_periods, stacked.limit)

    obj = mujoco.mjtObj
    m0 = models[0]
    vib = mujoco.mj_name2id(m0, obj.mjOBJ_ACTUATOR, "vibrator")
    pneu = mujoco.mj_name2id(m0, obj.mjOBJ_ACTUATOR, "pneumatic")
    acc_adr = int(m0.sensor_adr[mujoco.mj_name2id(m0, obj.mjOBJ_SENSOR, "S1_body_accelerometer")]) + 2
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    nstate = mujoco.mj_stateSize(m0, spec)
    threads = max(nthread, 1)
    datas = [mujoco.MjData(m0) for _ in range(threads)]
    state = np.empty((n, nstate))
    for i, (m, d) in enumerate(zip(models, [mujoco.MjData(models[0])] * n)):
        mujoco.mj_resetData(m, d)
        mujoco.mj_getState(m, d, state[i], spec)
    gravity = np.array([p.gravity_m_per_s2 for p in params])
    ratio = np.array([p.tire_deflection_ratio for p in params])

    kept = ticks + 1 if record else 1
    rows = np.zeros((n, kept, len(PLANT_COLUMNS)))
    u_cmd = np.zeros((n, kept))
    extra = np.zeros((n, kept, len(SIGNALS)))
    sums = metrics_mod.RunningSums(configs, dt, PLANT_COLUMNS) if not record else None
    alive = np.ones(n, dtype=bool)
    last = np.full(n, ticks)
    diverged_at = [None] * n
    reasons = [None] * n
    # With no controller in the loop (every rig passive) the forces are known ahead, so MuJoCo steps
    # `chunk` control periods per call: the same steps, fewer calls (and no pipeline to evaluate).
    open_loop = bool(np.all(stacked.method == PASSIVE))
    chunk = _open_loop_chunk(n) if open_loop else 1
    control = np.zeros((n, chunk * steps, m0.nu))
    forces = np.empty((n, min(ROAD_BLOCK_PERIODS, ticks) * steps))
    noise = _Noise(configs, min(ROAD_BLOCK_PERIODS, ticks + 1))
    out_state = np.empty((n, chunk * steps, nstate))
    out_sensor = np.empty((n, chunk * steps, m0.nsensordata))
    zeros = np.zeros(n)
    pipeline.reset()
    plant_delay.reset()
    with mj_rollout.Rollout(nthread=nthread) as roller:
        for i in range(ticks + 1):
            r = i if record else 0  # the row this tick is written to
            if not record and i > 0:  # the previous tick, complete with its acceleration, still valid if alive
                sums.add(i - 1, rows[:, 0], alive)
            qpos, qvel = state[:, 1:4], state[:, 4:7]
            upcoming = plant_delay.upcoming()
            finite = np.all(np.isfinite(state[:, 1:7]), axis=1)
            bounded = np.max(np.abs(qpos), axis=1) <= DIVERGENCE_LIMIT_M
            in_time = np.abs(state[:, 0] - i * steps * h) < 1e-9 * max(1.0, i * steps * h) + 1e-12  # no silent reset
            for k in np.flatnonzero(alive & ~(finite & bounded & in_time)):
                alive[k], last[k], diverged_at[k] = False, i - 1, i * dt
                reasons[k] = ("MuJoCo reset the state after a warning (bad acceleration, position or velocity)"
                              if not in_time[k] else "a signal became NaN or infinite" if not finite[k]
                              else f"a displacement beyond {DIVERGENCE_LIMIT_M} m")
            z1, z2, wp = qpos[:, 0], qpos[:, 1], qpos[:, 2]
            v1, v2 = qvel[:, 0], qvel[:, 1]
            rows[:, r] = np.column_stack([np.zeros(n), v1, z1, v2, z2, w_ticks[:, i], z1 - z2, ratio * (z2 - wp),
                                          upcoming, wp])
            if open_loop:
                u = zeros
            else:
                x1, measured_u = noise.measure(i, np.column_stack([v1, z1, v2, z2]), upcoming, alive)
                u = pipeline.step(x1, w_ticks[:, i], measured_u)  # 0 for passive rigs (laws.command)
            for k in np.flatnonzero(alive & ~(np.abs(u) <= MAX_FORCE_N)):  # MuJoCo would discard it
                alive[k], last[k], diverged_at[k] = False, i - 1, i * dt
                reasons[k] = f"the controller commanded u = {float(u[k]):g} N (not finite, or beyond 1e10 N)"
            u_cmd[:, r] = u
            extra[:, r] = pipeline.signals
            if i == ticks:
                break
            applied = plant_delay.push(np.where(alive, u, 0.0))
            offset = i % ROAD_BLOCK_PERIODS
            if offset == 0:  # the next road block, exactly as a single run generates it, into one buffer
                block = min(ROAD_BLOCK_PERIODS, ticks - i)
                for k, (road, p) in enumerate(zip(roads, params)):
                    forces[k, :block * steps] = vibrator_forces(road, p, i, block)
            j = i % chunk  # this tick's place in the chunk of periods stepped by one rollout call
            if j == 0:
                span = min(chunk, ticks - i)
                control[:, :span * steps, vib] = forces[:, offset * steps:(offset + span) * steps]
                control[:, :, pneu] = applied[:, None]  # constant over a chunk: open loop has chunk > 1 only with u = 0
                roller.rollout(models, datas, state, control[:, :span * steps], nstep=span * steps,
                               state=out_state[:, :span * steps], sensordata=out_sensor[:, :span * steps],
                               skip_checks=True)
            rows[:, r, 0] = out_sensor[:, j * steps, acc_adr] - gravity  # the sensors of t_i, as a single run samples them
            state = out_state[:, (j + 1) * steps - 1].copy()
    # The acceleration at the last instant: one forward pass per rig, as a single run's last sample.
    d = mujoco.MjData(m0)
    for k, m in enumerate(models):
        mujoco.mj_setState(m, d, state[k], spec)
        d.ctrl[pneu] = plant_delay.upcoming()[k]
        mujoco.mj_forward(m, d)
        rows[k, kept - 1, 0] = d.sensordata[acc_adr] - gravity[k]
    if not record:
        sums.add(ticks, rows[:, 0], alive)

    def report(k):
        if not stability or configs[k].method == "C":
            return None
        return stability_report(params[k], configs[k].control, designs={configs[k].control.design: designs[k]})

    results = []
    for k, config in enumerate(configs):
        if not record:
            trajectory = Trajectory({}, diverged_at[k] is not None, diverged_at[k], "3dof", reasons[k])
            results.append(RunResult(config, params[k], trajectory, sums.metrics(k, trajectory), (), report(k),
                                     rig_geometry(models[k])))
            continue
        keep = slice(0, last[k] + 1)
        columns = {"time_s": np.arange(last[k] + 1) * dt}
        columns.update({name: rows[k, keep, j].copy() for j, name in enumerate(PLANT_COLUMNS)})
        columns["u_command_N"] = u_cmd[k, keep].copy()
        if config.method != "C":
            columns.update({name: extra[k, keep, j].copy() for j, name in enumerate(SIGNALS)})
        trajectory = Trajectory(columns, diverged_at[k] is not None, diverged_at[k], "3dof", reasons[k])
        metrics = metrics_mod.compute_metrics(trajectory, config.window_s, config.control.weights)
        psd = () if trajectory.diverged else metrics_mod.acceleration_psd(trajectory, config.window_s)
        results.append(RunResult(config, params[k], trajectory, metrics, psd, report(k), rig_geometry(models[k])))
    return results



class _Noise:
    """Each noisy rig's sensor noise, drawn from its own generator as a single run draws it: six
    standard normals per tick (acc, vel_z1, z1, vel_z2, z2, u_applied; `SensorNoise.sigma`), in
    blocks of `block` ticks (the same stream as one draw per tick)."""

    def __init__(self, configs, block):
        self.rigs = np.array([k for k, c in enumerate(configs) if c.noise.active], dtype=int)
        self.rngs = [np.random.default_rng(configs[k].noise.seed) for k in self.rigs]
        self.sigma = np.array([configs[k].noise.sigma() for k in self.rigs]).reshape(-1, 6)
        self.block = block
        self.draws = np.empty((len(self.rigs), block, 6))

    def measure(self, tick, x1, u_applied, alive):
        """What the controllers see at `tick`: x1 (N, 4) and u_applied (N,) with noise added."""
        if not len(self.rigs):
            return x1, u_applied
        offset = tick % self.block
        if offset == 0:
            for j, rng in enumerate(self.rngs):
                self.draws[j] = rng.standard_normal((self.block, 6))
        # A single run stops drawing when it diverges; a dead rig's measurement is never used.
        live = alive[self.rigs]
        rigs = self.rigs[live]
        noisy = np.column_stack([np.zeros(len(x1)), x1, u_applied])
        noisy[rigs] = noisy[rigs] + self.sigma[live] * self.draws[live, offset]
        return noisy[:, 1:5], noisy[:, 5]
