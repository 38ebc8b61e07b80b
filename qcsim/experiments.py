"""One run wired together: road, plant, controller, the loop, metrics, and the files it writes.

This is the composition layer: the only place that knows all of plant, controller and outputs.
"""

from __future__ import annotations

import dataclasses

from controllers import PassiveController
from controllers.laws import ConventionalSlidingModeController, LQController, SlidingModeController
from controllers.lq import DESIGNS, design_lq
from controllers.stability import loop_stability, reduced_plant
from controllers.plant import PlantDescription
from qcsim.equations import CostWeights, linear_3dof_matrices, nonlinear_drift, state_matrices
from qcsim import metrics as metrics_mod
from qcsim.config import ControlConfig, RunConfig
from qcsim.output import atomic_directory, write_columns_csv, write_json
from qcsim.plants import make_plant
from qcsim.simulation import simulate


LAWS = {"A": SlidingModeController, "B": LQController, "D": ConventionalSlidingModeController}


def plant_description(params, weights: CostWeights) -> PlantDescription:
    """What the controllers are designed on: eq. 6-8 from the rig's parameters."""
    A, b, d = state_matrices(params)
    return PlantDescription(A=A, b=b, d=d, F=lambda x: nonlinear_drift(x, params), Q=weights.Q(), r=weights.r,
                            dt_s=params.control_period_s, delay_periods=params.delay_periods,
                            force_limit_N=params.force_limit_N, m1_kg=params.m1_kg, m2_kg=params.m2_kg,
                            k_bump_N_per_m=params.k1_bump_N_per_m, gap_m=params.a_m)


def make_controller(method: str, params, control: ControlConfig):
    """The controller of a paper method (A, B, C, D) with its LQ design."""
    if method == "C":
        return PassiveController()
    description = plant_description(params, control.design_weights)
    design = design_lq(description, control.design)
    return LAWS[method](description, design, control.settings)


def stability_report(params, control: ControlConfig) -> dict:
    """Closed-loop spectral radius of the sampled, delayed LQ loop (with the configured observer
    and predictor) on the reduced model and on the 3-DOF linearisation, for both designs."""
    description = plant_description(params, control.design_weights)
    st = control.settings
    report = {"design_r": control.design_r, "observer": st.observer, "predictor": st.predictor}
    for variant in DESIGNS:
        design = design_lq(description, variant)
        entry = {"g": design.g.tolist(), "gTb": float(design.g @ description.b),
                 "riccati_residual": design.residual}
        for name, (A_p, b_p, C) in (("reduced", reduced_plant(description)), ("3dof", linear_3dof_matrices(params))):
            loop = loop_stability(name, A_p, b_p, C, description, design.g, T=st.T, predictor=st.predictor,
                                  observer=st.observer)
            entry[name] = {"spectral_radius": loop.spectral_radius, "stable": loop.stable}
        report[variant] = entry
    return report


@dataclasses.dataclass
class RunResult:
    """A finished run: its settings, the rig parameters the plant actually used, the results."""

    config: RunConfig
    params: object
    trajectory: object
    metrics: dict
    psd: tuple
    stability: dict | None = None

    def metrics_document(self) -> dict:
        """The `metrics.json` document (schema in design.md), SI units."""
        road = self.config.make_road().describe()
        doc = {"method": self.config.method, "plant": self.trajectory.plant, "road": road}
        doc.update(self.metrics)
        doc["duration_s"] = self.config.duration_s
        doc["rig"] = dataclasses.asdict(self.params)
        if self.stability is not None:
            doc["stability"] = self.stability
        return doc


def run(config: RunConfig) -> RunResult:
    """Simulate one configured run and compute its metrics (nothing written)."""
    road = config.make_road()
    plant = make_plant(config.plant, config.rig, road)
    controller = make_controller(config.method, plant.params, config.control)
    trajectory = simulate(plant, controller, duration_s=config.duration_s, noise=config.noise)
    result_metrics = metrics_mod.compute_metrics(trajectory, config.window_s, config.control.weights)
    psd = () if trajectory.diverged else metrics_mod.acceleration_psd(trajectory, config.window_s)
    stability = None if config.method == "C" else stability_report(plant.params, config.control)
    return RunResult(config, plant.params, trajectory, result_metrics, psd, stability)


def _write_files(result: RunResult, folder) -> None:
    folder.mkdir(exist_ok=True)
    write_json(folder / "metrics.json", result.metrics_document())
    write_columns_csv(folder / "trajectory.csv", result.trajectory.columns)
    if len(result.psd):
        freq, psd = result.psd
        write_columns_csv(folder / "psd.csv", {"frequency_Hz": freq, "psd_acc_z1_m2_per_s4_per_Hz": psd})


def write_run(result: RunResult, out_dir) -> None:
    """Write metrics.json, trajectory.csv and psd.csv into `out_dir`, atomically."""
    with atomic_directory(out_dir) as tmp:
        _write_files(result, tmp)


def write_runs(results: list[RunResult], out_dir) -> None:
    """Several methods: out_dir/<method>/ for each, written atomically as one directory."""
    with atomic_directory(out_dir) as tmp:
        for result in results:
            _write_files(result, tmp / result.config.method)


def record(groups: dict[str, list[RunResult]], recording) -> None:
    """Log runs side by side into an open `qcsim.recording.Recording`: {prefix: [results]}, one
    blueprint tab per prefix ("" for a single group)."""
    from qcsim import recording as rec_mod
    from qcsim.model import build_model, rig_geometry

    first = next(iter(groups.values()))[0]
    geometry = rig_geometry(build_model(first.params))
    for prefix, results in groups.items():
        runs = [(r.config.method, r.trajectory, r.metrics, r.psd) for r in results]
        rec_mod.record_runs(recording.stream, runs, geometry, prefix=prefix, send_blueprint=False)
    recording.stream.send_blueprint(rec_mod.blueprint([(p, [r.config.method for r in rs]) for p, rs in groups.items()]))
