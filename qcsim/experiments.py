"""One run wired together: road, plant, controller, the loop, metrics, and the files it writes.

This is the composition layer: the only place that knows all of plant, controller and outputs.
"""

from __future__ import annotations

import dataclasses

from controllers import PassiveController
from qcsim import metrics as metrics_mod
from qcsim.config import RunConfig
from qcsim.errors import QcsimInputError
from qcsim.output import atomic_directory, write_columns_csv, write_json
from qcsim.plants import make_plant
from qcsim.simulation import simulate


def make_controller(method: str, plant):
    """The controller of a paper method: C passive (A, B, D: see the controllers issue)."""
    if method == "C":
        return PassiveController()
    raise QcsimInputError("method", method, "C (methods A, B and D are not implemented yet)")


@dataclasses.dataclass
class RunResult:
    """A finished run: its settings, the rig parameters the plant actually used, the results."""

    config: RunConfig
    params: object
    trajectory: object
    metrics: dict
    psd: tuple

    def metrics_document(self) -> dict:
        """The `metrics.json` document (schema in design.md), SI units."""
        road = self.config.make_road().describe()
        doc = {"method": self.config.method, "plant": self.trajectory.plant, "road": road}
        doc.update(self.metrics)
        doc["duration_s"] = self.config.duration_s
        doc["rig"] = dataclasses.asdict(self.params)
        return doc


def run(config: RunConfig) -> RunResult:
    """Simulate one configured run and compute its metrics (nothing written)."""
    road = config.make_road()
    plant = make_plant(config.plant, config.rig, road)
    controller = make_controller(config.method, plant)
    trajectory = simulate(plant, controller, duration_s=config.duration_s, noise=config.noise)
    result_metrics = metrics_mod.compute_metrics(trajectory, config.window_s)
    psd = () if trajectory.diverged else metrics_mod.acceleration_psd(trajectory, config.window_s)
    return RunResult(config, plant.params, trajectory, result_metrics, psd)


def write_run(result: RunResult, out_dir) -> None:
    """Write metrics.json, trajectory.csv and psd.csv into `out_dir`, atomically."""
    with atomic_directory(out_dir) as tmp:
        write_json(tmp / "metrics.json", result.metrics_document())
        write_columns_csv(tmp / "trajectory.csv", result.trajectory.columns)
        if len(result.psd):
            freq, psd = result.psd
            write_columns_csv(tmp / "psd.csv", {"frequency_Hz": freq, "psd_acc_z1_m2_per_s4_per_Hz": psd})
