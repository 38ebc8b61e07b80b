"""Configured runs through the one engine: N runs on the 3-DOF rig stepped together (`run_batch`);
a single run is N = 1 (`run`), and the 2-DOF model runs through the same loop.

Each control tick: the N controllers are one array computation (`qcsim.controllers.pipeline`), then the
physics of all N rigs advances one control period in MuJoCo's C code (`mujoco.rollout`, threads
`nthread`; qcsim.rig.simulators.MujocoRigs), with no Python per physics step. Each rig's arithmetic
is the same whatever N is, so a batch equals its runs done one by one, bit for bit (tested).
MuJoCo's warnings: a rollout thread's data serves several rigs, so in a batch a warning is caught
by its effect (a state MuJoCo reset is caught by its time, a control it would discard by its size
before it is applied); a run of one rig also reads its own data's warning counters.

Users' controllers (qcsim.sim.plugins) run in the same loop, one object per rig; the runs of each
SPEC form a batch of their own beside the paper methods' one.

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

import numpy as np

from qcsim.controllers.laws import PASSIVE, ControlSettings
from qcsim.controllers.methods import METHODS
from qcsim.controllers.pipeline import SIGNALS, Pipeline, PipelineArrays
from qcsim.sim import metrics as metrics_mod
from qcsim.sim import plugins
from qcsim.sim.config import RunConfig
from qcsim.errors import QcsimInputError
from qcsim.sim.design import cached_pipeline_arrays, plant_description, stability_report
from qcsim.sim.results import RunResult
from qcsim.rig.model import build_model, build_models, rig_geometry
from qcsim.rig.simulators import PLANT_COLUMNS, ROAD_BLOCK_PERIODS, MujocoRigs
from qcsim.sim.threads import single_blas_thread
from qcsim.sim.simulation import DIVERGENCE_LIMIT_M, Noise, PerRigControllers, Trajectory, run_loop, trajectory_of


def check_batchable(configs, *, name: str = "configs") -> None:
    """What can run as one batch (the one check, for run_batch, sweep plans and the vector
    environment): a list of RunConfigs, at least one, all on the 3-DOF rig, with one duration,
    timestep, control period and delay."""
    if not isinstance(configs, (list, tuple)) or not all(isinstance(c, RunConfig) for c in configs):
        raise QcsimInputError(name, configs, "a list of RunConfigs (qcsim.config makes them from settings)")
    if not configs:
        raise QcsimInputError(name, [], "at least one run")
    def timing(c):
        return (c.duration_s, c.rig.timestep_s, c.rig.control_period_s, c.rig.delay_periods)
    for c in configs:
        if c.plant != "3dof":
            raise QcsimInputError("run.plant", c.plant, "3dof for batches and sweeps (they run in batches)")
        if timing(c) != timing(configs[0]):
            raise QcsimInputError(name, "mixed timing",
                                  "one duration, timestep, control period and delay for the whole batch")


def _arrays(config, params):
    """Pipeline constants and LQ design of one run, computed once per distinct rig and control
    settings (qcsim.sim.design.cached_pipeline_arrays); a passive rig gets the default settings
    (its law is u = 0)."""
    method = METHODS[config.method]
    settings = config.control.settings if not method.passive else ControlSettings()
    return cached_pipeline_arrays(params, config.control.design_weights, config.control.design, settings, method.law)


class PipelineControllers:
    """The built-in control pipeline of N rigs (qcsim.controllers.pipeline) behind the loop's
    interface (qcsim.sim.simulation.run_loop); passive rigs get u = 0 (laws.command)."""

    needs_acceleration = False  # the pipeline measures x1 = [ż1, z1, ż2, z2] and the applied force
    signal_names = SIGNALS

    def __init__(self, arrays: PipelineArrays, periods: int):
        self.pipeline = Pipeline(arrays, periods)
        self.open_loop = bool(np.all(arrays.method == PASSIVE))
        self._zeros = np.zeros(len(arrays.gb))

    def reset(self) -> None:
        self.pipeline.reset()

    @property
    def signals(self):
        return self.pipeline.signals

    def command(self, t_s, measured, w_true, alive):
        if self.open_loop:
            return self._zeros
        return self.pipeline.step(measured[:, 1:5], w_true, measured[:, 5])

    def command_block(self, times_s, x1, w_true, u_applied, acc=None):
        """`command` for m ticks in turn (run_loop's quiet blocks): times_s (m,) and acc (unused),
        x1 (N, m, 4) = [ż1, z1, ż2, z2], w_true and u_applied (N, m).
        Returns the commands (N, m) and the signals (N, m, 8). The pipeline of a rig never reads
        another's, so ticks after a rig's run has ended in the block change nothing the others see."""
        if self.open_loop:
            n, m = w_true.shape
            return np.zeros((n, m)), np.zeros((n, m, len(SIGNALS)))
        return self.pipeline.step_block(x1, w_true, u_applied)


def _loop_controller(configs, params):
    """The loop's controller for runs of one kind: the built-in pipeline for paper methods, or the
    users' controllers of one SPEC (one object per rig, built by its factory; a factory that fails
    or a controller whose interface is wrong is a QcsimInputError naming the SPEC, before the run).
    Also each run's LQ design (None for a user's controller)."""
    if configs[0].builtin:
        arrays, designs = zip(*[_arrays(c, p) for c, p in zip(configs, params, strict=True)], strict=True)
        return PipelineControllers(PipelineArrays.stack(list(arrays)), params[0].delay_periods), designs
    objects = [plugins.make_controller(c.method, plant_description(p, c.control.design_weights), c.control.options)
               for c, p in zip(configs, params, strict=True)]
    # PerRigControllers checks their interfaces (one set of signal_names for all) before the run.
    return PerRigControllers(objects, names=[c.method for c in configs]), [None] * len(configs)


def _passive(config) -> bool:
    """A run of a passive built-in method (u = 0: no controller signals, no stability report)."""
    method = METHODS.get(config.method)
    return method is not None and method.passive


def _kind(config) -> str:
    return "" if config.builtin else config.method


def run_configs(configs, plant, *, stability: bool = False, record: bool = True,
                divergence_limit_m: float = DIVERGENCE_LIMIT_M) -> list[RunResult]:
    """Run `configs` (of one kind: paper methods, or one user SPEC) on `plant` (MujocoRigs of
    their rigs, or a one-rig ScipyPlant) through the one loop; what `run` returns for each (with
    Trajectory.physics if the plant traced its physics steps). divergence_limit_m: run_loop's."""
    params = plant.params_list
    dt = params[0].control_period_s
    ticks = round(configs[0].duration_s / dt)
    controller, designs = _loop_controller(configs, params)
    # users' metrics (qcsim.sim.user_code) are given the samples: their runs keep them
    record = record or any(c.metrics for c in configs)
    sums = metrics_mod.RunningSums(configs, dt, PLANT_COLUMNS, params) if not record else None
    noise = Noise([c.noise for c in configs], min(ROAD_BLOCK_PERIODS, ticks + 1))
    out = run_loop(plant, controller, ticks=ticks, noise=noise, sums=sums, divergence_limit_m=divergence_limit_m)
    models = getattr(plant, "models", None)
    trace = plant.physics_trace() if hasattr(plant, "physics_trace") else None

    def report(k):
        if not stability or _passive(configs[k]) or designs[k] is None:
            return None
        return stability_report(params[k], configs[k].control)  # on the run's design, cached_design's

    results = []
    for k, config in enumerate(configs):
        # The drawing's geometry: the compiled rig's, or the MJCF's for the analytic 2-DOF model.
        geometry = rig_geometry(models[k] if models else build_model(params[k]))
        if not record:
            trajectory = Trajectory({}, out["diverged_at"][k] is not None, out["diverged_at"][k], plant.name,
                                    out["reasons"][k])
            results.append(RunResult(config, params[k], trajectory, sums.metrics(k, trajectory), (), report(k),
                                     geometry))
            continue
        names = controller.signal_names if not _passive(config) else ()
        trajectory = trajectory_of(out, k, dt, names, plant.name)
        keep = None if trace is None else trace[0] <= trajectory.time_s[-1] + 1e-12
        if keep is not None and keep.any():  # the trace up to the run's last sample (a diverged run's, too)
            trajectory.physics = {"time_s": trace[0][keep], "acc_z1_m_per_s2": trace[1][k, keep]}
        event = config.make_road().event
        metrics = metrics_mod.compute_metrics(trajectory, config.window_s, config.control.weights,
                                              gap_m=params[k].a_m if event else None, rig=params[k])
        if config.metrics:
            metrics["extra"] = metrics_mod.user_metrics(trajectory, config.window_s, config.metrics)
        psd = () if trajectory.diverged else metrics_mod.acceleration_psd(trajectory, config.window_s)
        results.append(RunResult(config, params[k], trajectory, metrics, psd, report(k), geometry))
    return results


def run_batch(configs, *, nthread: int = 0, stability: bool = False, record: bool = True,
              physics_span_s: tuple[float, float] | None = None) -> list[RunResult]:
    """Run every config together on the MuJoCo rig (one MujocoRigs of N rigs); returns what
    `run` returns for each.

    stability: also compute each rig's LQ stability report (a few ms per rig; `run` always does).
    record: keep every sampled signal (trajectories, PSD); False keeps only the metrics' sums.
    physics_span_s: also keep the body acceleration of every physics step in this span (Trajectory.physics).
    """
    check_batchable(configs)
    with single_blas_thread():  # BLAS beside the rollout and control threads (qcsim.sim.threads)
        return _run_groups(configs, nthread, stability, record, physics_span_s)


def _run_groups(configs, nthread, stability, record, physics_span_s) -> list[RunResult]:
    groups: dict[str, list[int]] = {}
    for k, c in enumerate(configs):  # paper methods in one batch, each user SPEC in one of its own
        groups.setdefault(_kind(c), []).append(k)
    results = [None] * len(configs)
    for members in groups.values():
        group = [configs[k] for k in members]
        plant = MujocoRigs(None, [c.make_road() for c in group], nthread=nthread,
                           models=build_models([c.rig for c in group]), open_loop=all(_passive(c) for c in group))
        if physics_span_s is not None:
            plant.trace_physics(physics_span_s)
        for k, result in zip(members, run_configs(group, plant, stability=stability, record=record), strict=True):
            results[k] = result
    return results


def run(config: RunConfig) -> RunResult:
    """Simulate one configured run and compute its metrics (nothing written): the one engine and
    loop of batches, with one rig (the 2-DOF model on scipy's integrator, ScipyPlant)."""
    from qcsim.rig.simulators import ScipyPlant

    if config.plant == "3dof":
        return run_batch([config], stability=True)[0]
    return run_configs([config], ScipyPlant(config.rig, config.make_road(), dof=2), stability=True)[0]
