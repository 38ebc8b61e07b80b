"""qcsim's Python API: runs, batches and sweeps from a script or a notebook (re-exported by `qcsim`).

Settings are given as the tables of a `qcsim run --config` file (a dict such as
{"run": {"method": "B"}, "road": {"kind": "sine"}}), a path to such a TOML file, or a
`RunConfig`. A run through the API and `qcsim run` with the same settings give the same numbers,
bit for bit: both go through `qcsim.sim.batch.run`.

Every function checks all its arguments before it runs or writes anything, the settings through
the one check of the command line (`qcsim.sim.config.build_config` and `RunConfig`): a bad one is
a `qcsim.errors.QcsimInputError` naming it, with the command line's message.
"""

from __future__ import annotations

import dataclasses
import numbers
import os
import pathlib
from collections.abc import Callable, Sequence

import numpy as np

from qcsim.errors import QcsimInputError, QcsimWarning
from qcsim.sim.config import RunConfig, config_from
from qcsim.sim.plugins import normalise, spec_of

# What the API takes: settings tables in the TOML layout (or None: the defaults), a TOML file's path
# or a RunConfig; a controller as a factory (class or function) or its SPEC; a folder or file path.
SettingsLike = dict | str | os.PathLike | RunConfig | None
ControllerLike = Callable | str | None
PathLike = str | os.PathLike


@dataclasses.dataclass
class Result:
    """One finished run.

    Attributes:
      config: the RunConfig it ran (every effective setting).
      metrics: the `metrics.json` document as a dict (docs/formats.md): rms, J, peak, diverged, ...
      trajectory: {column: (n,) numpy array}, keyed by the trajectory.csv columns (SI units in the
        names: time_s, acc_z1_m_per_s2, z1_m, u_applied_N, ... and the controller's signals).
      psd: (frequency_Hz, psd_acc_z1_m2_per_s4_per_Hz) of the body acceleration over the metrics
        window (Welch), or () if the run diverged.
      run: the underlying `qcsim.sim.results.RunResult`.
    """

    run: object

    @property
    def config(self) -> RunConfig:
        return self.run.config

    @property
    def metrics(self) -> dict:
        return self.run.metrics_document()

    @property
    def trajectory(self) -> dict[str, np.ndarray]:
        return self.run.trajectory.columns

    @property
    def psd(self) -> tuple:
        return self.run.psd

    @property
    def diverged(self) -> bool:
        return self.run.trajectory.diverged

    def __repr__(self) -> str:  # one line: a notebook cell ending in qcsim.run(...) shows this, not the arrays
        from qcsim.sim.results import summary_rows, summary_text

        return f"<qcsim Result: {summary_text(summary_rows(self.config, self.run.metrics, self.run.warnings()))}>"

    def _repr_html_(self) -> str:
        """The run in brief as a small HTML table (Jupyter's display of a Result)."""
        from qcsim.sim.results import summary_html, summary_rows

        return summary_html(summary_rows(self.config, self.run.metrics, self.run.warnings()),
                            f"qcsim run: method {self.config.label}")

    def to_pandas(self):
        """The trajectory as a pandas DataFrame: a row per control tick, the trajectory.csv columns
        (SI units in the names: time_s, acc_z1_m_per_s2, z1_m, u_applied_N, ... and the controller's
        signals). Needs pandas (`pip install 'qcsim-rig[pandas]'`); a run of `run_batch(...,
        record=False)` kept no trajectory and has none to give."""
        try:
            import pandas
        except ImportError:
            raise ImportError("Result.to_pandas() needs pandas: pip install 'qcsim-rig[pandas]'") from None
        if not self.trajectory:
            raise QcsimInputError("record", False, "a run that kept its trajectory (run_batch(..., record=False) "
                                                   "keeps only the metrics)")
        return pandas.DataFrame({name: np.asarray(values) for name, values in self.trajectory.items()})

    def save(self, out_dir: PathLike) -> pathlib.Path:
        """Write the files of `qcsim run --out DIR` (metrics.json, trajectory.csv, psd.csv, settings.toml)
        into a new, empty or qcsim-written folder, atomically; returns the folder."""
        from qcsim.outputs.run_files import write_run

        write_run(self.run, out_dir)
        return pathlib.Path(out_dir).resolve()

    def record(self, path: PathLike) -> pathlib.Path:
        """Save the run as a Rerun recording (.rrd; `qcsim view FILE` opens it); returns the path."""
        return record([self], path)


def config(settings: SettingsLike = None, *, controller: ControllerLike = None) -> RunConfig:
    """A validated RunConfig from settings tables (dict), a TOML file path, or a RunConfig: a dict
    and a file are checked by the same code (`build_config`), a RunConfig by its own construction.

    controller: a user's factory (class or function, called as factory(plant, **options) with the
    `qcsim.controllers.design_model.PlantDescription`) or a SPEC string (qcsim.sim.plugins); it
    replaces the method.
    """
    method = None if controller is None else {"run": {"method": spec_of(controller)}}
    return config_from(settings, method)


def linear_model(settings: SettingsLike = None, dof: int = 3):
    """The rig about its static equilibrium, bump springs inactive, as a continuous
    `control.StateSpace` (python-control): dof=3 the linearisation of eq. 2-4 (the MuJoCo rig:
    body, wheel and vibrator table), dof=2 eq. 5's model (the one the paper designs on).

    Inputs w_m (the road, m) and u_N (the actuator force, N: +u on the body, −u on the wheel);
    outputs acc_z1_m_per_s2, vel_z1_m_per_s, z1_m, vel_z2_m_per_s, z2_m, u_applied_N (the measured
    signals, in the order of a plug-in's linear_form), susp_m (z1 − z2) and tire_m (the tyre
    deflection of the trajectory), then the states not among them (dof=3: vel_w_prime_m_per_s,
    w_prime_m); states named likewise. settings: as for `config` (the rig's parameters are used).

    Examples:
        >>> sys = qcsim.linear_model()
        >>> control.dcgain(sys[["z1_m"], ["w_m"]])   # 1.0: the body follows a slow road
    """
    from qcsim.sim.linear import rig_state_space

    rig = config(settings).rig
    model = rig_state_space(rig, _dof(dof))
    _warn_not_modelled(rig)
    return model


def closed_loop_model(settings: SettingsLike = None, *, controller: ControllerLike = None, dof: int = 3,
                      cut: bool = False):
    """The sampled, delayed closed loop of the settings' method as a discrete `control.StateSpace`
    at dt = Δt (the control period), the model `qcsim frequency-response` and the stability report use.

    The loop over one period: the rig (linear_model, dof) held over Δt (zero-order hold), the
    pneumatic delay of l = d/Δt periods (eq. 23), and the controller: B, the LQ law (eq. 9) on the
    predicted state (eq. 26/27) with the road observer (eq. 21-22; or the true road, observer =
    "true"); D, its linear part: D's loop without its switching term (switch_gain_N = 0), i.e.
    u = −(gᵀb)⁻¹ gᵀA x̂, the equivalent control of eq. 12 on the linear design model; C, the plant
    alone held over Δt; a plug-in controller (`controller`, or a SPEC as the method) that declares
    `linear_form()` (qcsim.controllers.base), its discrete controller. A (sliding mode) and a
    plug-in without linear_form are not linear: QcsimInputError naming the method.

    Input w_m, the road held over each period at its value at the sampling instant (the engine's
    road moves within the period: `qcsim frequency-response` puts the sine's exact effect over
    the period in place of this input column, the same M and C otherwise). Outputs as
    linear_model's, sampled at the instants (z̈1 with the force applied from then on). Not
    modelled: the force limit (never clipped), the bump springs, pole friction, the valve lag.
    States: the plant's, then the controller's (B, D: w_star_m, the observer's ŵ*), then the l
    forces in the delay line (u_pending_1_N oldest).

    cut=True: instead, the loop cut at the actuator's input, road at zero: L from the force v_N
    entering the delay line to minus_u_N, minus the controller's command (so that the loop is L's
    negative feedback, python-control's convention for margins); the margins `qcsim
    frequency-response` reports are L's. C has no loop to cut (QcsimInputError).
    """
    from qcsim.sim.linear import closed_loop_state_space, loop_transfer, sampled_loop

    _require_flag("cut", cut)
    run_config = config(settings, controller=controller)
    if not cut:
        model = closed_loop_state_space(run_config, _dof(dof))
    else:
        model = loop_transfer(sampled_loop(run_config, _dof(dof)))
        if model is None:
            raise QcsimInputError("run.method", run_config.method, "a method with a controller to cut the loop of "
                                                                   "(B, D or a linear plug-in; C has none)")
    _warn_not_modelled(run_config.rig)
    return model


def _warn_not_modelled(rig) -> None:
    """A QcsimWarning when the rig has what a linear model leaves out (as the stability report's
    `not_in_the_linear_loop` says it): the model is then of the rig without it."""
    import warnings

    from qcsim.sim.linear import not_modelled

    left_out = not_modelled(rig)
    if left_out:
        warnings.warn("the linear model leaves out " + " and ".join(left_out) + ": it is the rig's without them",
                      QcsimWarning, stacklevel=3)


def _dof(dof) -> int:
    from qcsim.sim.linear import check_dof

    return check_dof(dof)


def _settings_list(settings_list, name: str) -> list:
    """A list (or tuple) of settings, each as `config` takes it: not one dict, path or text."""
    if not isinstance(settings_list, (list, tuple)):
        raise QcsimInputError(name, settings_list, "a list of settings: dicts of tables, TOML file paths or RunConfigs")
    return list(settings_list)


def _require_count(name: str, value, low: int) -> None:
    """A whole number >= low (not a bool): thread, worker and evaluation counts."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < low:
        raise QcsimInputError(name, value, f"a whole number >= {low}")


def _require_flag(name: str, value) -> None:
    if not isinstance(value, bool):
        raise QcsimInputError(name, value, "True or False")


def run(settings: SettingsLike = None, *, controller: ControllerLike = None) -> Result:
    """Simulate one run (nothing written). settings, controller: as for `config`.

    Examples:
        >>> result = qcsim.run({"run": {"method": "B", "duration_s": 10}})
        >>> result.metrics["rms"]["acc_z1"], result.trajectory["acc_z1_m_per_s2"]
    """
    from qcsim.sim.batch import run as run_one

    result = Result(run_one(config(settings, controller=controller)))
    _warn(result)
    return result


def _warn(result: Result) -> None:
    """The run's warnings (metrics.json's "warnings") through `warnings.warn`, as QcsimWarning,
    pointing at the caller's line."""
    import warnings

    for text in result.run.warnings():
        warnings.warn(f"method {result.config.label}: {text}", QcsimWarning, stacklevel=3)


def run_batch(settings_list: Sequence[SettingsLike], *, controller: ControllerLike = None, nthread: int = 2,
              record: bool = True) -> list[Result]:
    """Several runs stepped together on the MuJoCo rig (one duration, timestep, control period and
    delay for all; rigs, roads, methods and controllers may differ), bit for bit the single runs.
    record=False keeps only the metrics (no trajectories, much less memory)."""
    from qcsim.sim.batch import check_batchable, run_batch as run_many

    configs = [config(s, controller=controller) for s in _settings_list(settings_list, "settings_list")]
    check_batchable(configs, name="settings_list")
    _require_count("nthread", nthread, 0)
    _require_flag("record", record)
    results = [Result(r) for r in run_many(configs, nthread=nthread, record=record)]
    for result in results:
        _warn(result)
    return results


def sweep(plan: dict | PathLike, out_dir: PathLike, *, workers: int = 2, resume: bool = False) -> dict:
    """Run a sweep (the `qcsim sweep` file format: qcsim.studies.sweep.plan) into `out_dir`; returns
    its summary (summary.json). plan: a path to a sweep TOML file, or its tables as a dict."""
    from qcsim.studies.sweep import load_plan, plan_from_tables, run_sweep

    _require_count("workers", workers, 1)
    _require_flag("resume", resume)
    if isinstance(plan, dict):
        sweep_plan = plan_from_tables(plan)  # every row checked (the same code as a sweep file's)
    elif isinstance(plan, (str, os.PathLike)):
        sweep_plan = load_plan(plan)
    else:
        raise QcsimInputError("plan", plan, "a sweep TOML file's path, or its tables as a dict")
    return run_sweep(sweep_plan, out_dir, workers=workers, resume=resume, progress=False)


def reproduce(out_dir: PathLike, *, controllers: Sequence[Callable | str] = (), duration_s: float = 25.0,
              transient_s: float = 5.0, tune_evals: int = 16, metrics: Sequence[Callable | str] = ()) -> dict:
    """`qcsim reproduce` from Python: the paper's Tables 1-2 and Figures 2-7 into `out_dir`, with
    each of `controllers` (factories or SPECs) as one more column and line, and verdicts against A,
    B and C; `metrics` (callables or SPECs) computed for every method's run (`user_metrics`).
    Returns the summary (summary.json): calibrated amplitudes, verdicts, tuned values."""
    from qcsim.studies.reproduce import reproduce as run_reproduction

    RunConfig(duration_s=duration_s, transient_s=transient_s)  # both checked before anything runs
    _require_count("tune_evals", tune_evals, 1)
    if not isinstance(controllers, (list, tuple)):
        raise QcsimInputError("controllers", controllers, "a list of factories or SPECs")
    specs = [normalise(spec_of(c)) for c in controllers]  # each loads, before anything runs
    if not isinstance(metrics, (list, tuple)):
        raise QcsimInputError("metrics", metrics, "a list of metric functions or SPECs")
    return run_reproduction(out_dir, duration_s=duration_s, transient_s=transient_s, tune_evals=tune_evals,
                            controllers=specs, metrics=list(metrics))


def benchmark(out_dir: PathLike, *, methods: Sequence[str] | str = ("A", "B", "C", "D"),
              controllers: Sequence[Callable | str] = (), quick: bool = False, scenarios: PathLike | None = None,
              only: Sequence[str] = (), shipped: bool = True, workers: int | None = None) -> dict:
    """`qcsim benchmark` from Python: the built-in `methods`, the controllers that ship with qcsim
    (`shipped`) and `controllers` (factories or SPECs) on the standard scenarios (`quick`: the
    reduced set; `scenarios`: a file of your own beside them; `only`: scenario or group names),
    into `out_dir`. Returns the leaderboard document (leaderboard.json). workers: local processes
    (default every core; 1 runs in this process, where a factory defined here is found)."""
    from qcsim.studies.benchmark import benchmark as run_benchmark

    _require_flag("quick", quick)
    _require_flag("shipped", shipped)
    if workers is not None:
        _require_count("workers", workers, 1)
    if not isinstance(controllers, (list, tuple)):
        raise QcsimInputError("controllers", controllers, "a list of factories or SPECs")
    return run_benchmark(out_dir, methods=methods, controllers=list(controllers), quick=quick, scenarios_file=scenarios,
                         only=only, shipped=shipped, workers=workers, progress=False)


def record(results: Sequence[Result], path: PathLike) -> pathlib.Path:
    """Save runs (a Result or a list of them) side by side as one Rerun recording (.rrd), as `qcsim
    run --rrd` does."""
    from qcsim.outputs.folders import check_output_file, output_file
    from qcsim.outputs.recording import Recording, record as record_runs

    results = [results] if isinstance(results, Result) else results
    if not isinstance(results, (list, tuple)) or not results or not all(isinstance(r, Result) for r in results):
        raise QcsimInputError("results", results, "a Result or a non-empty list of Results (of qcsim.run, run_batch)")
    target = check_output_file(path, flag="path")
    with output_file(target) as (tmp, commit):
        recording = Recording(rrd_path=tmp)
        try:
            record_runs({"": [r.run for r in results]}, recording)
        finally:
            recording.close()
        commit()
    return target.path
