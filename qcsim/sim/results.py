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


# The metrics a run's short summary shows (repr, notebook table): (label, path in the metrics, unit).
SUMMARY_METRICS = (("RMS acc_z1", ("rms", "acc_z1"), "m/s²"), ("RMS susp", ("rms", "susp"), "m"),
                   ("RMS tire", ("rms", "tire"), "m"), ("RMS u", ("rms", "u"), "N"), ("J (eq. 8)", ("J",), ""))


def summary_rows(config: RunConfig, metrics: dict, warnings: list[str]) -> list[tuple[str, str]]:
    """(what, value text) of a run in brief: method, plant, road, duration and window, the key
    metrics (SUMMARY_METRICS), whether it diverged (when and why), its warnings' count."""
    road = config.make_road().describe()
    start, end = metrics.get("window_s") or config.window_s
    rows = [("method", config.label), ("plant", config.plant), ("road", str(road.get("kind", "?"))),
            ("duration", f"{config.duration_s:g} s (metrics window {start:g}–{end:g} s)")]
    for label, path, unit in SUMMARY_METRICS:
        value = metrics
        for key in path:
            value = value.get(key) if isinstance(value, dict) else None
        rows.append((label, value_text(value) + (f" {unit}" if unit and value is not None else "")))
    if metrics.get("diverged"):
        rows.append(("diverged", f"yes, at t = {metrics['diverged_at_s']:.3f} s: {metrics['diverged_reason']}"))
    else:
        rows.append(("diverged", "no"))
    if warnings:
        rows.append(("warnings", str(len(warnings))))
    return rows


def summary_text(rows: list[tuple[str, str]], limit: int = 300) -> str:
    """`summary_rows` on one line (at most `limit` characters)."""
    from qcsim.errors import one_line

    return one_line("; ".join(f"{what} {value}" for what, value in rows), limit)


def summary_html(rows: list[tuple[str, str]], title: str) -> str:
    """`summary_rows` as a small HTML table (a notebook's display), every text escaped."""
    import html

    body = "".join(f"<tr><th style='text-align:left'>{html.escape(what)}</th><td style='text-align:left'>"
                   f"{html.escape(value)}</td></tr>" for what, value in rows)
    return f"<table><caption>{html.escape(title)}</caption>{body}</table>"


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
        doc["warnings"] = self.warnings()
        if self.stability is not None:
            doc["stability"] = self.stability
        return doc

    def settings_tables(self) -> dict:
        """The run's effective settings as the tables of a settings file (`settings.toml`)."""
        return settings_tables(self.config)

    def metric_rows(self) -> list[tuple[str, str, str]]:
        """The rows of the run's metrics table (`metric_rows`), as the recording shows them."""
        return metric_rows(self.metrics)

    def warnings(self) -> list[str]:
        """What the run tells its user: the settings' warnings, then the results' (metrics.json's)."""
        return warnings_for(self.config) + result_warnings(self.config, self.metrics)

    def __repr__(self) -> str:  # short: the whole trajectory is no repr (a notebook prints it)
        return f"<RunResult {summary_text(summary_rows(self.config, self.metrics, self.warnings()))}>"

    def _repr_html_(self) -> str:
        return summary_html(summary_rows(self.config, self.metrics, self.warnings()), "qcsim run")
