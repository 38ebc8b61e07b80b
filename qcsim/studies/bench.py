"""`qcsim bench`: the closed loop's cost measured side by side with its floor and with scipy,
and (run_closed_loop_benchmark) Method A single and batch runs against raw rollout.

Contenders, timed in one process, interleaved, best of `repeats` each (machines are shared and
noisy; the minimum is the least disturbed measurement):
  * closed_loop: a passive (Method C) run through `qcsim.sim.simulation.simulate` on the MuJoCo rig;
  * rollout: raw `mujoco.rollout` of the same model, same steps, same vibrator forces, one thread
    (the engine's floor: no Python in the loop);
  * scipy_3dof: the same run on the analytic 3-DOF model (`qcsim.rig.analytic`, DOP853);
  * closed_loop_recorded: the closed loop plus its Rerun recording saved to a temporary .rrd
    (`qcsim.outputs.recording`: the rig, every series, PSD, metrics, blueprint).
Ratios are throughputs relative to the closed loop (> 1: faster than the closed loop).
"""

from __future__ import annotations

import math
import os
import platform
import shutil
import tempfile
import time

import mujoco
import numpy as np
from mujoco import rollout

from qcsim.controllers import PassiveController
from qcsim.sim.metrics import acceleration_psd, compute_metrics
from qcsim.rig.model import rig_geometry
from qcsim.outputs.recording import Recording, record_runs
from qcsim.rig.params import RigParameters
from qcsim.rig.simulators import MujocoPlant, ScipyPlant
from qcsim.rig.roads import SineRoad
from qcsim.sim.results import metric_rows
from qcsim.sim.simulation import simulate


def _best(fn, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


class _NoProgress:
    def update(self, n=1):
        pass


def run_benchmark(*, duration_s: float = 20.0, repeats: int = 3, progress=None) -> dict:
    """The passive contenders (module docstring); `progress` (a tqdm bar) advances per timing."""
    progress = progress or _NoProgress()
    params = RigParameters.default()
    road = SineRoad(amplitude_m=2e-3, frequency_hz=4.0)
    plant = MujocoPlant(params, road)
    n_periods = round(duration_s / params.control_period_s)
    nstep = n_periods * params.steps_per_control

    model = plant.model
    data = mujoco.MjData(model)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, state0, spec)
    control = np.zeros((1, nstep, model.nu))
    control[0, :, 0] = params.K_support_N_per_m * road((np.arange(nstep) + 0.5) * params.timestep_s)
    roller = rollout.Rollout(nthread=0)

    geometry = rig_geometry(model)
    tmpdir = tempfile.mkdtemp(prefix="qcsim-bench-")

    def recorded():
        trajectory = simulate(plant, PassiveController(), duration_s=duration_s)
        window = (min(5.0, duration_s / 2), duration_s)
        rec = Recording(rrd_path=os.path.join(tmpdir, "bench.rrd"))
        metrics = compute_metrics(trajectory, window)
        record_runs(rec.stream,
                    [("C", trajectory, metrics, acceleration_psd(trajectory, window), metric_rows(metrics))],
                    geometry)
        rec.close()

    contenders = {
        "closed_loop": lambda: simulate(plant, PassiveController(), duration_s=duration_s),
        "rollout": lambda: roller.rollout(model, data, state0[None], control),
        "closed_loop_recorded": recorded,
    }
    best = {name: np.inf for name in contenders}
    for _ in range(repeats):  # interleaved, so drifts in machine load hit every contender alike
        for name, fn in contenders.items():
            best[name] = min(best[name], _best(fn, 1))
            progress.update(1)
    scipy_s = _best(lambda: simulate(ScipyPlant(params, road, dof=3), PassiveController(),
                                     duration_s=duration_s), 1)
    progress.update(1)
    roller.close()
    shutil.rmtree(tmpdir, ignore_errors=True)
    return {
        "duration_s": duration_s,
        "physics_steps": nstep,
        "timestep_s": params.timestep_s,
        "integrator": mujoco.mjtIntegrator(model.opt.integrator).name,
        "seconds": {"closed_loop": best["closed_loop"], "rollout": best["rollout"], "scipy_3dof": scipy_s,
                    "closed_loop_recorded": best["closed_loop_recorded"]},
        "us_per_step": {k: v / nstep * 1e6 for k, v in
                        (("closed_loop", best["closed_loop"]), ("rollout", best["rollout"]))},
        "closed_loop_vs_rollout": best["rollout"] / best["closed_loop"],
        "closed_loop_vs_scipy": scipy_s / best["closed_loop"],
        "realtime_factor": duration_s / best["closed_loop"],
        "recording_overhead": best["closed_loop_recorded"] / best["closed_loop"] - 1.0,
        "machine": {"python": platform.python_version(), "mujoco": mujoco.__version__,
                    "processor": platform.machine()},
    }


def format_benchmark(r: dict) -> str:
    s = r["seconds"]
    return "\n".join([
        f"{r['duration_s']:g} s passive run, {r['physics_steps']} steps of {r['timestep_s']*1e3:g} ms "
        f"({r['integrator']}), best of interleaved repeats:",
        f"  closed loop (qcsim.simulate)   {s['closed_loop']*1e3:8.1f} ms  "
        f"{r['us_per_step']['closed_loop']:6.2f} us/step",
        f"  raw mujoco.rollout (floor)     {s['rollout']*1e3:8.1f} ms  {r['us_per_step']['rollout']:6.2f} us/step",
        f"  scipy 3-DOF (DOP853)           {s['scipy_3dof']*1e3:8.1f} ms",
        f"  closed loop + Rerun recording  {s['closed_loop_recorded']*1e3:8.1f} ms  "
        f"(recording adds {100 * r['recording_overhead']:.1f} %)",
        f"  throughput closed loop / rollout = {r['closed_loop_vs_rollout']:.2f}",
        f"  throughput closed loop / scipy   = {r['closed_loop_vs_scipy']:.1f}",
        f"  real-time factor of the closed loop = {r['realtime_factor']:.0f}x",
    ] + ([] if "batch_vs_rollout" not in r else [
        "Method A, raw rollout of the same steps and threads as the floor:",
        f"  single {r['single_seconds']['duration_s']:g} s run: {r['single_seconds']['closed_loop_method_A']:.2f} s "
        f"against {r['single_seconds']['rollout']:.2f} s, single_vs_rollout = {r['single_vs_rollout']:.2f}",
        f"  batch of {r['batch_seconds']['rigs']} x {r['batch_seconds']['duration_s']:g} s on "
        f"{r['batch_seconds']['threads']} threads: {r['batch_seconds']['closed_loop_method_A']:.1f} s against "
        f"{r['batch_seconds']['rollout']:.1f} s, batch_vs_rollout = {r['batch_vs_rollout']:.2f}",
        f"  batch scaling from 1 thread: {r['batch_scaling_1_to_n_threads']:.2f}x",
        f"  setup of one run {r['setup_seconds_per_run'] * 1e3:.1f} ms; Python per control tick "
        f"(closed loop - rollout - setup) {r['python_us_per_tick']:.1f} us",
    ]) + ([] if "vector_env_vs_separate_envs" not in r else [
        f"Gymnasium: {r['env_rigs']} rigs x {r['env_duration_s']:g} s, vector env "
        f"{r['env_rig_steps_per_s']['vector_env']:.0f} rig-steps/s against "
        f"{r['env_rig_steps_per_s']['separate_envs']:.0f} "
        f"for separate envs: vector_env_vs_separate_envs = {r['vector_env_vs_separate_envs']:.2f}"
        + (f", vector_env_vs_rollout = {r['vector_env_vs_rollout']:.2f}" if "vector_env_vs_rollout" in r else ""),
    ]) + ([] if "small_batch_vs_rollout" not in r else [
        f"  batch of {r['small_batch_seconds']['rigs']} x {r['small_batch_seconds']['duration_s']:g} s: "
        f"{r['small_batch_seconds']['closed_loop_method_A']:.1f} s against "
        f"{r['small_batch_seconds']['rollout']:.1f} s, "
        f"small_batch_vs_rollout = {r['small_batch_vs_rollout']:.2f}",
    ]) + ([] if "threads" not in r else [
        f"threads: {r['threads']['cores']} cores; BLAS "
        + ", ".join(f"{b['prefix']} {b['threads']}" for b in r["threads"]["blas"])
        + (f" (set by the user: {r['threads']['user_set']})" if r["threads"]["user_set"] else "")
        + f"; MuJoCo rollout threads {r['threads']['rollout']}"
        + ("" if "overlap_paths" not in r["threads"] else "; one-thread runs by path: "
           + (", ".join(f"{k} {v}" for k, v in sorted(r["threads"]["overlap_paths"].items())) or "none")),
    ]))


def _raw_rollout_seconds(models, forces, steps, nthread) -> float:
    """One rollout call over the whole batch and every step: the engine's floor for that batch."""
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    data = mujoco.MjData(models[0])
    state0 = np.empty((len(models), mujoco.mj_stateSize(models[0], spec)))
    for k, m in enumerate(models):
        mujoco.mj_resetData(m, data)
        mujoco.mj_getState(m, data, state0[k], spec)
    control = np.zeros((len(models), forces.shape[1], models[0].nu))
    control[:, :, 0] = forces
    datas = [mujoco.MjData(models[0]) for _ in range(max(nthread, 1))]
    with rollout.Rollout(nthread=nthread) as roller:
        t0 = time.perf_counter()
        roller.rollout(models, datas, state0, control)
        return time.perf_counter() - t0


def run_closed_loop_benchmark(*, single_duration_s: float = 20.0, batch_rigs: int = 1000,
                              batch_duration_s: float = 10.0, nthread: int = 2, progress=None,
                              small_batch_rigs: int = 200, repeats: int = 3, batch_repeats: int = 2) -> dict:
    """single_vs_rollout and batch_vs_rollout for Method A, and the batch's scaling 1 → nthread threads.

    Ratios are throughputs (raw rollout time / closed-loop time, same steps, same threads): 1 means
    the controllers, observer, predictor and bookkeeping cost nothing beside the engine. The single
    run, the small batch and their floors are each the best of `repeats`, interleaved; the large batch
    and its floor the best of `batch_repeats`, interleaved (at 1000 × 10 s, about 85 s a timing on 2
    cores; timed once, the floor alone swung 78–89 s on a quiet machine, more than the Python the
    ratio measures), its one-thread run (for the scaling) once.
    """
    from qcsim.sim.batch import run_batch
    from qcsim.sim.config import build_config
    from qcsim.sim.batch import run
    from qcsim.rig.model import build_model

    progress = progress or _NoProgress()
    single = build_config({"run": {"method": "A", "duration_s": single_duration_s,
                                   "transient_s": min(1.0, single_duration_s / 2)},
                           "road": {"kind": "sine", "amplitude_m": 2e-3}})
    model = build_model(single.rig)
    p = single.rig
    steps = round(single_duration_s / p.timestep_s)
    road = single.make_road()
    forces = p.K_support_N_per_m * road((np.arange(steps) + 0.5) * p.timestep_s)
    single_s = single_floor = math.inf
    for _ in range(repeats):  # interleaved, best of each (the batches below are too long to repeat)
        single_s = min(single_s, _best(lambda: run(single), 1))
        single_floor = min(single_floor, _raw_rollout_seconds([model], forces[None], steps, 0))
    progress.update(1)
    setup_s = _best(lambda: _setup_of_one_run(single), repeats)
    python_us = (single_s - single_floor - setup_s) / round(single_duration_s / p.control_period_s) * 1e6

    configs = _method_a_rigs(batch_rigs, batch_duration_s)
    timings = {threads: math.inf for threads in {1, nthread}}
    batch_floor = math.inf
    for repeat in range(batch_repeats):  # interleaved; the one-thread run, for the scaling, once
        for threads in sorted(timings) if repeat == 0 else [nthread]:
            t0 = time.perf_counter()
            run_batch(configs, nthread=threads)
            timings[threads] = min(timings[threads], time.perf_counter() - t0)
            progress.update(1)
        batch_floor = min(batch_floor, _batch_floor(configs, batch_duration_s, nthread))
        progress.update(1)
    small = _method_a_rigs(small_batch_rigs, SMALL_BATCH_DURATION_S) if small_batch_rigs > 0 else []
    small_s = small_floor = math.inf
    for _ in range(repeats if small else 0):  # interleaved, best of each: short enough to repeat
        t0 = time.perf_counter()
        run_batch(small, nthread=nthread)
        small_s = min(small_s, time.perf_counter() - t0)
        small_floor = min(small_floor, _batch_floor(small, SMALL_BATCH_DURATION_S, nthread))
    progress.update(1)
    return {
        "setup_seconds_per_run": setup_s,
        "python_us_per_tick": python_us,
        "single_vs_rollout": single_floor / single_s,
        "single_seconds": {"closed_loop_method_A": single_s, "rollout": single_floor, "duration_s": single_duration_s},
        "batch_vs_rollout": batch_floor / timings[nthread],
        "batch_seconds": {"closed_loop_method_A": timings[nthread], "rollout": batch_floor, "rigs": batch_rigs,
                          "duration_s": batch_duration_s, "threads": nthread},
        "batch_scaling_1_to_n_threads": timings[1] / timings[nthread],
        "batch_seconds_by_threads": {str(k): v for k, v in timings.items()},
        **({"small_batch_vs_rollout": small_floor / small_s,
            "small_batch_seconds": {"closed_loop_method_A": small_s, "rollout": small_floor, "rigs": small_batch_rigs,
                                    "duration_s": SMALL_BATCH_DURATION_S, "threads": nthread}} if small else {}),
    }


def run_env_benchmark(*, rigs: int = 32, duration_s: float = 5.0, nthread: int = 2, repeats: int = 3) -> dict:
    """Steps per second of the Gymnasium vector environment (N rigs through the batch engine, `nthread`
    threads) against N separate QuarterCarEnv in a gymnasium SyncVectorEnv, zero actions, same roads,
    and against raw rollout of the same rigs (its floor): each the best of `repeats`, interleaved."""
    import gymnasium

    from qcsim.gym import QuarterCarEnv, QuarterCarVectorEnv

    settings = {"run": {"duration_s": duration_s}, "road": {"kind": "random", "rms_m": 1e-3}}
    steps = round(duration_s / RigParameters.default().control_period_s)
    actions = np.zeros((rigs, 1))
    makers = {"vector_env": lambda: QuarterCarVectorEnv(rigs, settings, nthread=nthread),
              "separate_envs": lambda: gymnasium.vector.SyncVectorEnv(
                  [lambda: QuarterCarEnv(settings) for _ in range(rigs)])}
    timings, configs, floor = dict.fromkeys(makers, math.inf), None, math.inf
    for _ in range(repeats):
        for name, make in makers.items():
            env = make()
            env.reset(seed=0)
            t0 = time.perf_counter()
            for _ in range(steps):
                env.step(actions)
            timings[name] = min(timings[name], time.perf_counter() - t0)
            if name == "vector_env":
                configs = list(env.configs)
            env.close()
        if configs:
            floor = min(floor, _env_floor(configs, steps, nthread))
    rig_steps = rigs * steps
    return {"env_rigs": rigs, "env_duration_s": duration_s, "env_threads": nthread,
            "env_rig_steps_per_s": {k: rig_steps / v for k, v in timings.items()},
            "vector_env_vs_separate_envs": timings["separate_envs"] / timings["vector_env"],
            **({"vector_env_vs_rollout": floor / timings["vector_env"], "env_rollout_seconds": floor}
               if configs else {})}


def _env_floor(configs, steps: int, nthread: int) -> float:
    """Raw rollout of the vector environment's rigs, its steps, its threads, the road forces."""
    from qcsim.rig.model import build_models

    models = build_models([c.rig for c in configs])
    p = configs[0].rig
    nstep = steps * p.steps_per_control
    forces = np.stack([c.rig.K_support_N_per_m * c.make_road()((np.arange(nstep) + 0.5) * p.timestep_s)
                       for c in configs])
    return _raw_rollout_seconds(models, forces, nstep, nthread)


def _setup_of_one_run(config) -> None:
    """What one Method A run does before its first tick, as `qcsim.run` does it (its settings
    cache included: a second run of the same settings pays what this measures): the LQ design,
    the predictor and observer constants (pipeline_arrays), the stability report, the compiled
    rig and its road (MujocoRigs), with BLAS as the run has it."""
    from qcsim.rig.model import build_model
    from qcsim.rig.simulators import MujocoRigs
    from qcsim.sim.batch import _loop_controller
    from qcsim.sim.design import stability_report
    from qcsim.sim.threads import single_blas_thread

    with single_blas_thread():
        plant = MujocoRigs(None, [config.make_road()], nthread=0, models=[build_model(config.rig)])
        _loop_controller([config], plant.params_list)
        stability_report(plant.params_list[0], config.control)
        plant.close()


SMALL_BATCH_DURATION_S = 5.0  # with 200 rigs (the default), the size of a sweep's batch


def _method_a_rigs(rigs: int, duration_s: float) -> list:
    """Method A rigs on seeded random roads, each with its own m1 within ±20 %."""
    from qcsim.sim.config import build_config

    rng = np.random.default_rng(0)
    m1 = RigParameters.default().m1_kg
    return [build_config({"run": {"method": "A", "duration_s": duration_s, "transient_s": min(1.0, duration_s / 2)},
                          "road": {"kind": "random", "rms_m": 1e-3, "seed": int(seed)},
                          "rig": {"m1_kg": float(m1 * rng.uniform(0.8, 1.2))}})
            for seed in range(rigs)]


def _batch_floor(configs, duration_s: float, nthread: int) -> float:
    """Raw rollout of the same rigs, steps, road forces and threads."""
    from qcsim.rig.model import build_models

    models = build_models([c.rig for c in configs])
    p = configs[0].rig
    steps = round(duration_s / p.timestep_s)
    forces = np.stack([c.rig.K_support_N_per_m * c.make_road()((np.arange(steps) + 0.5) * p.timestep_s)
                       for c in configs])
    return _raw_rollout_seconds(models, forces, steps, nthread)
