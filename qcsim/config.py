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
    [controller]               # design, q1-q4, r (CostWeights) and ControlSettings fields
    design = "discrete"        # sampled-data at Δt (default), or "continuous" (eq. 10 as printed)
    us_star = 1.01
    T = [0.0, 0.0, 0.007, 0.012]
"""

from __future__ import annotations

import dataclasses
import pathlib
import tomllib

from controllers.laws import ControlSettings
from controllers.lq import DESIGNS
from controllers.predictor import PREDICTORS
from qcsim.equations import CostWeights
from qcsim.errors import QcsimInputError, require_finite
from qcsim.params import RigParameters
from qcsim.roads import ROADS, make_road
from qcsim.simulation import SensorNoise

METHODS = ("A", "B", "C", "D")
PLANTS = ("3dof", "2dof")


@dataclasses.dataclass(frozen=True)
class ControlConfig:
    """The controller table: LQ design variant, the weights of eq. 8, and the law's settings.

    `weights` define J (eq. 8) for the metrics, as printed. The LQ gain is designed with the same
    q1-q4 and `design_r` for r (default the printed 1e-8; separate so that a design can be varied
    without changing J). Assumed `design = "discrete"`, the sampled-data design at Δt: eq. 10 as
    printed (`design = "continuous"`) puts a pole near -233 rad/s, and sampled at Δt = 0.01 s with
    the delay that loop is unstable (spectral radius 1.53 on the 3-DOF rig, 1.54 on the reduced
    model; design.md fact 2). The sampled-data design at r = 1e-8 gives 0.985 on the 3-DOF rig
    with its Assumed table damping (0.985 reduced); on the undamped rig of eq. 4 it gives 1.030.
    """

    design: str = "discrete"
    weights: CostWeights = CostWeights()
    settings: ControlSettings = ControlSettings()
    design_r: float = 1e-8

    @property
    def design_weights(self) -> CostWeights:
        return dataclasses.replace(self.weights, r=self.design_r)

    def __post_init__(self):
        if self.design not in DESIGNS:
            raise QcsimInputError("controller.design", self.design, "one of " + ", ".join(DESIGNS))
        w = self.weights
        for name in ("q1", "q2", "q3", "q4", "r"):
            require_finite(f"controller.{name}", getattr(w, name), "a finite number > 0", lambda v: v > 0)
        require_finite("controller.design_r", self.design_r, "a finite number > 0", lambda v: v > 0)
        st = self.settings
        require_finite("controller.us_star", st.us_star, "a finite number > 0 (paper: 1.01)", lambda v: v > 0)
        for name in ("epsilon_N", "switch_gain_N", "boundary_layer"):
            require_finite(f"controller.{name}", getattr(st, name), "a finite number >= 0", lambda v: v >= 0)
        if len(st.T) != 4:
            raise QcsimInputError("controller.T", list(st.T), "four numbers T1, T2, T3, T4")
        for i, v in enumerate(st.T):
            require_finite(f"controller.T{i + 1}", v, "a finite number")
        require_finite("controller.T3", st.T[2], "a finite number > 0 (observer stability, section 4)", lambda v: v > 0)
        if st.observer not in ("on", "true"):
            raise QcsimInputError("controller.observer", st.observer, "on (eq. 21-22) or true (the true road)")
        if st.predictor not in PREDICTORS:
            raise QcsimInputError("controller.predictor", st.predictor, "one of " + ", ".join(PREDICTORS))

    @classmethod
    def from_table(cls, values: dict) -> "ControlConfig":
        values = dict(values)
        weight_names = {f.name for f in dataclasses.fields(CostWeights)}
        setting_names = {f.name for f in dataclasses.fields(ControlSettings)}
        known = weight_names | setting_names | {"design", "design_r"}
        for key in values:
            if key not in known:
                raise QcsimInputError(f"controller.{key}", values[key], "controller settings are " + ", ".join(sorted(known)))
        weights = CostWeights(**{k: values[k] for k in weight_names if k in values})
        settings = {k: values[k] for k in setting_names if k in values}
        if "T" in settings:
            settings["T"] = tuple(settings["T"])
        top = {k: values[k] for k in ("design", "design_r") if k in values}
        return cls(weights=weights, settings=ControlSettings(**settings), **top)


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
    control: ControlConfig = ControlConfig()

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
    allowed = {"run", "road", "rig", "noise", "controller"}
    for key in data:
        if key not in allowed or not isinstance(data[key], dict):
            raise QcsimInputError(f"config.{key}", data[key], "tables [run], [road], [rig], [noise], [controller]")
    return data


def build_config(file_data: dict | None = None, overrides: dict | None = None) -> RunConfig:
    """Merge TOML data and flag overrides (same nested layout) into a validated RunConfig."""
    merged: dict = {"run": {}, "road": {}, "rig": {}, "noise": {}, "controller": {}}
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
    control = ControlConfig.from_table(merged["controller"])
    config = RunConfig(road=road, rig=rig, noise=noise, control=control, **run)
    config.make_road()  # validate the road settings now, before any run starts
    return config


def _dataclass_from(table, cls, values):
    known = {f.name for f in dataclasses.fields(cls)}
    for key in values:
        if key not in known:
            raise QcsimInputError(f"{table}.{key}", values[key], f"{table} settings are " + ", ".join(sorted(known)))
    return cls(**values)
