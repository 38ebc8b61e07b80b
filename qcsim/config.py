"""Run settings: defaults, then a TOML file, then command-line flags (each overriding the last).

TOML layout (every key optional; units in the key names, as in the dataclasses):

    [run]                      # method, plant, duration_s, transient_s
    method = "C"
    plant = "3dof"
    duration_s = 20.0
    transient_s = 5.0          # the metrics window is [transient_s, duration_s]
    [road]                     # kind and that road's fields (qcsim.roads)
    kind = "sine"
    amplitude_m = 0.001
    frequency_hz = 4.0
    [rig]                      # RigParameters fields (qcsim.params)
    m1_kg = 44.3
    [noise]                    # SensorNoise fields (qcsim.simulation)
    pos_m = 1e-5
"""

from __future__ import annotations

import dataclasses
import pathlib
import tomllib

from qcsim.errors import QcsimInputError, require_finite
from qcsim.params import RigParameters
from qcsim.roads import ROADS, make_road
from qcsim.simulation import SensorNoise

METHODS = ("A", "B", "C", "D")
PLANTS = ("3dof", "2dof")


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """Everything one run needs. `road` is the road's kind plus its settings."""

    method: str = "C"
    plant: str = "3dof"
    duration_s: float = 20.0
    transient_s: float = 5.0
    road: dict = dataclasses.field(default_factory=lambda: {"kind": "sine"})
    rig: RigParameters = RigParameters()
    noise: SensorNoise = SensorNoise()

    def __post_init__(self):
        if self.method not in METHODS:
            raise QcsimInputError("method", self.method, "one of " + ", ".join(METHODS))
        if self.plant not in PLANTS:
            raise QcsimInputError("plant", self.plant, "one of " + ", ".join(PLANTS))
        require_finite("duration", self.duration_s, "a finite number of seconds > 0", lambda v: v > 0)
        require_finite("transient", self.transient_s, "a finite number of seconds")
        if not 0 <= self.transient_s < self.duration_s:
            raise QcsimInputError("transient", self.transient_s, f"0 <= transient < duration ({self.duration_s} s)")

    def make_road(self):
        settings = dict(self.road)
        kind = settings.pop("kind", "sine")
        return make_road(kind, **settings)

    @property
    def window_s(self) -> tuple[float, float]:
        return (float(self.transient_s), float(self.duration_s))


def load_toml(path: str | pathlib.Path) -> dict:
    path = pathlib.Path(path)
    if not path.is_file():
        raise QcsimInputError("config", str(path), "an existing TOML file")
    try:
        with path.open("rb") as f:
            data = tomllib.load(f)
    except tomllib.TOMLDecodeError as e:
        raise QcsimInputError("config", str(path), f"valid TOML ({e})") from None
    allowed = {"run", "road", "rig", "noise"}
    for key in data:
        if key not in allowed or not isinstance(data[key], dict):
            raise QcsimInputError(f"config.{key}", data[key], "tables [run], [road], [rig], [noise]")
    return data


def build_config(file_data: dict | None = None, overrides: dict | None = None) -> RunConfig:
    """Merge TOML data and flag overrides (same nested layout) into a validated RunConfig."""
    merged: dict = {"run": {}, "road": {}, "rig": {}, "noise": {}}
    for source in (file_data or {}, overrides or {}):
        for table, values in source.items():
            merged.setdefault(table, {}).update(values)
    run = merged["run"]
    run_fields = {"method", "plant", "duration_s", "transient_s"}
    for key in run:
        if key not in run_fields:
            raise QcsimInputError(f"run.{key}", run[key], "run settings are " + ", ".join(sorted(run_fields)))
    road = dict(merged["road"])
    road.setdefault("kind", "sine")
    if road["kind"] not in ROADS:
        raise QcsimInputError("road", road["kind"], "one of " + ", ".join(ROADS))
    rig = _dataclass_from("rig", RigParameters, merged["rig"])
    noise = _dataclass_from("noise", SensorNoise, merged["noise"])
    config = RunConfig(road=road, rig=rig, noise=noise, **run)
    config.make_road()  # validate the road settings now, before any run starts
    return config


def _dataclass_from(table, cls, values):
    known = {f.name for f in dataclasses.fields(cls)}
    for key in values:
        if key not in known:
            raise QcsimInputError(f"{table}.{key}", values[key], f"{table} settings are " + ", ".join(sorted(known)))
    return cls(**values)
