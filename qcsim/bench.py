"""`qcsim bench`: the closed loop's cost measured side by side with its floor and with scipy.

Contenders, timed in one process, interleaved, best of `repeats` each (machines are shared and
noisy; the minimum is the least disturbed measurement):
  * closed_loop: a passive (Method C) run through `qcsim.simulation.simulate` on the MuJoCo rig;
  * rollout: raw `mujoco.rollout` of the same model, same steps, same vibrator forces, one thread
    (the engine's floor: no Python in the loop);
  * scipy_3dof: the same run on the analytic 3-DOF model (`qcsim.analytic`, DOP853);
  * closed_loop_recorded: the closed loop plus its Rerun recording saved to a temporary .rrd
    (`qcsim.recording`: the rig, every series, PSD, metrics, blueprint).
Ratios are throughputs relative to the closed loop (> 1: faster than the closed loop).
"""

from __future__ import annotations

import os
import platform
import shutil
import tempfile
import time

import mujoco
import numpy as np
from mujoco import rollout

from controllers import PassiveController
from qcsim.metrics import acceleration_psd, compute_metrics
from qcsim.model import rig_geometry
from qcsim.recording import Recording, record_runs
from qcsim.params import RigParameters
from qcsim.plants import MujocoPlant, ScipyPlant
from qcsim.roads import SineRoad
from qcsim.simulation import simulate


def _best(fn, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def run_benchmark(*, duration_s: float = 20.0, repeats: int = 3) -> dict:
    params = RigParameters()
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
        record_runs(rec.stream, [("C", trajectory, compute_metrics(trajectory, window),
                                  acceleration_psd(trajectory, window))], geometry)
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
    scipy_s = _best(lambda: simulate(ScipyPlant(params, road, dof=3), PassiveController(),
                                     duration_s=duration_s), 1)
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
        f"  closed loop (qcsim.simulate)   {s['closed_loop']*1e3:8.1f} ms  {r['us_per_step']['closed_loop']:6.2f} us/step",
        f"  raw mujoco.rollout (floor)     {s['rollout']*1e3:8.1f} ms  {r['us_per_step']['rollout']:6.2f} us/step",
        f"  scipy 3-DOF (DOP853)           {s['scipy_3dof']*1e3:8.1f} ms",
        f"  closed loop + Rerun recording  {s['closed_loop_recorded']*1e3:8.1f} ms  "
        f"(recording adds {100 * r['recording_overhead']:.1f} %)",
        f"  throughput closed loop / rollout = {r['closed_loop_vs_rollout']:.2f}",
        f"  throughput closed loop / scipy   = {r['closed_loop_vs_scipy']:.1f}",
        f"  real-time factor of the closed loop = {r['realtime_factor']:.0f}x",
    ])
