"""One run wired together: road, plant, controller, the loop, metrics, and the files it writes.

This is the composition layer: the only place that knows all of plant, controller and outputs.
"""

from __future__ import annotations

import dataclasses

from qcsim.controllers.methods import METHODS
from qcsim.controllers.lq import DESIGNS, design_lq
from qcsim.controllers.stability import loop_stability, reduced_plant
from qcsim.controllers.design_model import PlantDescription
from qcsim.rig.equations import CostWeights, linear_3dof_matrices, nonlinear_drift, state_matrices
from qcsim.sim.config import ControlConfig, RunConfig, result_warnings, settings_tables, to_toml, warnings_for
from qcsim.errors import QcsimInputError
from qcsim.outputs.folders import check_output_dir, output_dir, write_columns_csv, write_json
from qcsim.rig.model import rig_geometry


# The files of one run's folder (`qcsim run --out`); settings.toml reruns it with --config.
RUN_FILES = ("metrics.json", "trajectory.csv", "psd.csv", "settings.toml")


def plant_description(params, weights: CostWeights) -> PlantDescription:
    """What the controllers are designed on: eq. 6-8 from the rig's parameters."""
    A, b, d = state_matrices(params)
    return PlantDescription(A=A, b=b, d=d, F=lambda x: nonlinear_drift(x, params), Q=weights.Q(), r=weights.r,
                            dt_s=params.control_period_s, delay_periods=params.delay_periods,
                            force_limit_N=params.force_limit_N, m1_kg=params.m1_kg, m2_kg=params.m2_kg,
                            k_bump_N_per_m=params.k1_bump_N_per_m, gap_m=params.a_m)


def make_controller(method: str, params, control: ControlConfig, design=None):
    """The controller of a paper method (A, B, C, D) with its LQ design (solved here unless given),
    or of a user's factory SPEC (qcsim.sim.plugins, called with the plant description)."""
    builtin = METHODS.get(method)
    if builtin is not None and builtin.passive:
        return builtin.controller()
    description = plant_description(params, control.design_weights)
    if builtin is None:
        from qcsim.sim import plugins

        return plugins.make_controller(method, description, control.options)
    design = design or solve_design(description, control.design)
    return builtin.controller(description, design, control.settings)


def solve_design(description: PlantDescription, variant: str):
    """The LQ design (eq. 10, or its sampled-data form); a rig or weights without one is bad input."""
    import numpy as np

    try:
        design = design_lq(description, variant)
    except (np.linalg.LinAlgError, ValueError) as e:
        raise QcsimInputError("rig", "these parameters and weights", f"a rig with an LQ design (eq. 10): {e}") from None
    if not np.all(np.isfinite(design.g)):
        raise QcsimInputError("rig", "these parameters and weights", "a rig with a finite LQ gain (eq. 10)")
    return design


def stability_report(params, control: ControlConfig, *, variants=DESIGNS, loops=("reduced", "3dof"),
                     designs=None) -> dict:
    """Closed-loop spectral radius of the sampled, delayed LQ loop (with the configured observer
    and predictor) on the reduced model and on the 3-DOF linearisation (`loops`), for both designs
    (`variants`; a study that needs one asks for that one only). `designs`: {variant: LQDesign}
    already solved for these parameters (each is solved once)."""
    description = plant_description(params, control.design_weights)
    st = control.settings
    report = {"design_r": control.design_r, "observer": st.observer, "predictor": st.predictor}
    omitted = []
    if params.has_pole_friction:
        omitted.append("pole friction: Coulomb friction has no linearisation at zero velocity (it is a dead zone "
                       "of the force, not a stiffness or a damping); the radii are those of the frictionless loop")
    if params.valve_time_constant_s > 0:
        omitted.append(f"valve lag τ = {params.valve_time_constant_s:g} s: the design model and this loop apply "
                       "the delayed command at once; the radii are those without the lag")
    if omitted:
        report["not_in_the_linear_loop"] = omitted
    for variant in variants:
        design = (designs or {}).get(variant) or solve_design(description, variant)
        entry = {"g": design.g.tolist(), "gTb": float(design.g @ description.b),
                 "riccati_residual": design.residual}
        plants = {"reduced": lambda: reduced_plant(description), "3dof": lambda: linear_3dof_matrices(params)}
        for name in loops:
            A_p, b_p, C = plants[name]()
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
    geometry: object = None  # qcsim.rig.model.RigGeometry of the compiled rig, for drawing it

    def metrics_document(self) -> dict:
        """The `metrics.json` document (its fields: README, "Outputs"), SI units."""
        road = self.config.make_road().describe()
        doc = {"method": self.config.method, "plant": self.trajectory.plant, "road": road}
        doc.update(self.metrics)
        doc["duration_s"] = self.config.duration_s
        doc["rig"] = dataclasses.asdict(self.params)
        doc["controller"] = settings_tables(self.config)["controller"]
        doc["noise"] = dataclasses.asdict(self.config.noise)
        doc["warnings"] = warnings_for(self.config) + result_warnings(self.config, self.metrics)
        if self.stability is not None:
            doc["stability"] = self.stability
        return doc


def run(config: RunConfig) -> RunResult:
    """Simulate one configured run and compute its metrics (nothing written): the one engine and
    loop of batches, with one rig (qcsim.sim.batch)."""
    from qcsim.rig.simulators import ScipyPlant
    from qcsim.sim.batch import run_batch, run_configs

    if config.plant == "3dof":
        return run_batch([config], stability=True)[0]
    return run_configs([config], ScipyPlant(config.rig, config.make_road(), dof=2), stability=True)[0]


def write_run_files(result: RunResult, folder) -> None:
    """RUN_FILES of one run into `folder` (made if missing); callers write into a temporary folder."""
    folder.mkdir(exist_ok=True)
    write_json(folder / "metrics.json", result.metrics_document())
    header = ("The effective settings of this run, in full: `qcsim run --config settings.toml` reruns it\n"
              "exactly (SI units; the tables and names of a qcsim settings file).")
    (folder / "settings.toml").write_text(to_toml(settings_tables(result.config), header))
    write_columns_csv(folder / "trajectory.csv", result.trajectory.columns)
    if len(result.psd):
        freq, psd = result.psd
        write_columns_csv(folder / "psd.csv", {"frequency_Hz": freq, "psd_acc_z1_m2_per_s4_per_Hz": psd})


def write_run(result: RunResult, out_dir) -> None:
    """Write RUN_FILES into `out_dir` (new, empty, or qcsim's own: qcsim.outputs.folders), atomically."""
    with output_dir(check_output_dir(out_dir, names=RUN_FILES)) as tmp:
        write_run_files(result, tmp)


def record(groups: dict[str, list[RunResult]], recording) -> None:
    """Log runs side by side into an open `qcsim.outputs.recording.Recording`: {prefix: [results]}, one
    blueprint tab per prefix ("" for a single group)."""
    from qcsim.outputs import recording as rec_mod
    from qcsim.rig.model import build_model

    first = next(iter(groups.values()))[0]
    geometry = first.geometry or rig_geometry(build_model(first.params))
    for prefix, results in groups.items():
        runs = [(r.config.label, r.trajectory, r.metrics, r.psd) for r in results]
        rec_mod.record_runs(recording.stream, runs, geometry, prefix=prefix, send_blueprint=False)
    recording.stream.send_blueprint(rec_mod.blueprint([(p, [r.config.label for r in rs]) for p, rs in groups.items()]))
