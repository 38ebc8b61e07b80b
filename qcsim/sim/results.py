"""A finished run as documents: `RunResult`, its `metrics.json` document, its settings tables and the
rows of its metrics table (what the files of qcsim.outputs.run_files and the recording of
qcsim.outputs.recording are written from; they import nothing of qcsim.sim)."""

from __future__ import annotations

import dataclasses

from qcsim.sim.config import RunConfig, result_warnings, settings_tables, warnings_for
from qcsim.sim.metrics import METRICS, value_text


def metric_rows(metrics: dict) -> list[tuple[str, str, str]]:
    """(name, unit, value text) of one run's metrics: every metric of qcsim.sim.metrics.METRICS the
    run has (a mean or peak metric always, "diverged" if it diverged; ISO 2631-1 and an event's where
    computed), then a user's metrics (`extra`)."""
    rows = [(m.label, m.unit, value_text(m.value(metrics))) for m in METRICS
            if m.windowed or m.value(metrics) is not None]
    rows += [(name, "", value_text(value)) for name, value in (metrics.get("extra") or {}).items()]
    return rows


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
        """The `metrics.json` document (its fields: docs/formats.md), SI units."""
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

    def settings_tables(self) -> dict:
        """The run's effective settings as the tables of a settings file (`settings.toml`)."""
        return settings_tables(self.config)

    def metric_rows(self) -> list[tuple[str, str, str]]:
        """The rows of the run's metrics table (`metric_rows`), as the recording shows them."""
        return metric_rows(self.metrics)
