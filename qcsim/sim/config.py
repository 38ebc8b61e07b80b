"""Run settings: defaults, then a TOML file, then command-line flags (each overriding the last).

TOML layout (every key optional; units in the key names, as in the dataclasses):

    [run]                      # method, plant, duration_s, transient_s
    method = "C"
    plant = "3dof"
    duration_s = 20.0
    transient_s = 5.0          # the metrics window is [transient_s, duration_s]
    [road]                     # kind and that road's fields (qcsim.rig.roads)
    kind = "sine"
    amplitude_m = 0.001
    frequency_hz = 4.0
    [rig]                      # RigParameters fields (qcsim.rig.params)
    m1_kg = 44.3
    [noise]                    # SensorNoise fields (qcsim.sim.simulation)
    pos_m = 1e-5
    [controller]               # design, q1-q4, r (CostWeights) and ControlSettings fields
    design = "discrete"        # sampled-data at Δt (default), or "continuous" (eq. 10 as printed)
    us_star = 1.01
    T = [0.0, 0.0, 0.007, 0.012]
    factory = "my_pkg.ctrl:Skyhook"   # a user's controller (qcsim.sim.plugins) instead of a method;
    options = { c_sky_Ns_per_m = 1500.0 }   # keyword arguments of that factory
    [metrics]                  # users' metrics (qcsim.sim.user_code), beside the built-in ones
    extra = ["my_pkg.metrics:peak_to_peak", "path/to/mine.py:crest"]

A user's road is `[road] kind = "SPEC"` with `[road] options = { ... }` (qcsim.sim.user_code).
"""

from __future__ import annotations

import dataclasses
import math
import os
import pathlib
import tomllib

import numpy as np

from qcsim.controllers.laws import ControlSettings
from qcsim.controllers.lq import DESIGNS
from qcsim.controllers.methods import LETTERS
from qcsim.controllers.predictor import PREDICTORS
from qcsim.rig.equations import CostWeights
from qcsim.errors import QcsimInputError, require_finite, require_text
from qcsim.outputs.toml_writer import toml_writable
from qcsim.rig.params import RigParameters
from qcsim.rig.roads import ROADS, make_road
from qcsim.sim import plugins, user_code
from qcsim.sim.simulation import SensorNoise

METHODS = LETTERS  # the paper's methods' letters (qcsim.controllers.methods), in table order
# The suspension "lives beyond the gap" when its RMS exceeds this many gaps a (a warning, ISO 8608).
GAP_WARNING_FACTOR = 2.0
PLANTS = ("3dof", "2dof")
# The tables of a settings file (and of a settings dict), in the order settings.toml writes them.
TABLES = ("run", "road", "rig", "noise", "controller", "metrics")
TABLE_WORDS = "[run], [road], [rig], [noise], [controller], [metrics]"


def plain_value(value):
    """numpy scalars and arrays as the Python numbers and lists they hold, tuples as lists, tables
    likewise all the way down: what TOML and JSON write."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return [plain_value(v) for v in value]
    if isinstance(value, dict):
        return {k: plain_value(v) for k, v in value.items()}
    return value


def _holds_numpy(value) -> bool:
    if isinstance(value, (np.generic, np.ndarray)):
        return True
    if isinstance(value, (list, tuple)):
        return any(_holds_numpy(v) for v in value)
    if isinstance(value, dict):
        return any(_holds_numpy(v) for v in value.values())
    return False


def _plain_dataclass(obj):
    """A settings dataclass with the numpy values of its fields made plain (a tuple stays a tuple;
    checked again by its own __post_init__); `obj` itself when it holds none."""
    changes = {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj) if _holds_numpy(getattr(obj, f.name))}
    changes = {k: tuple(plain_value(v)) if isinstance(v, tuple) else plain_value(v) for k, v in changes.items()}
    return dataclasses.replace(obj, **changes) if changes else obj


def checked_options(name: str, options) -> dict:
    """A user factory's keyword arguments (`[controller] options`, `[road] options`), made plain:
    identifiers as keys, TOML's values only (settings.toml keeps them)."""
    if not isinstance(options, dict) or not all(isinstance(k, str) and k.isidentifier() for k in options):
        raise QcsimInputError(name, options, "a table of keyword arguments for the factory")
    options = plain_value(options)
    for key, value in options.items():
        if not toml_writable(value):
            raise QcsimInputError(f"{name}.{key}", value, "numbers, text, booleans, lists or tables "
                                                           "(what a TOML file holds; it has no None)")
    return options


@dataclasses.dataclass(frozen=True)
class ControlConfig:
    """The controller table: LQ design variant, the weights of eq. 8, and the law's settings.

    `weights` define J (eq. 8) for the metrics, as printed. The LQ gain is designed with the same
    q1-q4 and `design_r` for r (default the printed 1e-8; separate so that a design can be varied
    without changing J). Assumed `design = "discrete"`, the sampled-data design at Δt; eq. 10 as
    printed is `design = "continuous"`. Why: the README, "Controllers" (every run's stability
    report in metrics.json gives the spectral radii).
    """

    design: str = "discrete"
    weights: CostWeights = CostWeights()
    settings: ControlSettings = ControlSettings()
    design_r: float = 1e-8
    options: dict = dataclasses.field(default_factory=dict)  # a user factory's keyword arguments

    @property
    def design_weights(self) -> CostWeights:
        return dataclasses.replace(self.weights, r=self.design_r)

    def __post_init__(self):
        require_text("controller.design", self.design, DESIGNS)
        for name, value, cls in (("weights", self.weights, CostWeights), ("settings", self.settings, ControlSettings)):
            if not isinstance(value, cls):
                raise QcsimInputError(f"controller.{name}", value, f"a {cls.__module__}.{cls.__name__}")
            object.__setattr__(self, name, _plain_dataclass(value))
        w = self.weights
        for name in ("q1", "q2", "q3", "q4", "r"):
            require_finite(f"controller.{name}", getattr(w, name), "a finite number > 0", lambda v: v > 0)
        require_finite("controller.design_r", self.design_r, "a finite number > 0", lambda v: v > 0)
        st = self.settings
        require_finite("controller.us_star", st.us_star, "a finite number > 0 (paper: 1.01)", lambda v: v > 0)
        for name in ("epsilon_N", "switch_gain_N", "boundary_layer"):
            require_finite(f"controller.{name}", getattr(st, name), "a finite number >= 0", lambda v: v >= 0)
        if not isinstance(st.T, (list, tuple)) or len(st.T) != 4:
            raise QcsimInputError("controller.T", st.T, "a list of four numbers [T1, T2, T3, T4]")
        for i, v in enumerate(st.T):
            require_finite(f"controller.T{i + 1}", v, "a finite number")
        require_finite("controller.T3", st.T[2], "a finite number > 0 (observer stability, section 4)", lambda v: v > 0)
        require_text("controller.observer", st.observer, ("on", "true"))  # the observer of eq. 21-22, or the true road
        require_text("controller.predictor", st.predictor, PREDICTORS)
        object.__setattr__(self, "options", checked_options("controller.options", self.options))

    @classmethod
    def from_table(cls, values: dict) -> ControlConfig:
        values = dict(values)
        weight_names = {f.name for f in dataclasses.fields(CostWeights)}
        setting_names = {f.name for f in dataclasses.fields(ControlSettings)}
        known = controller_settings() | {"options"}
        for key in values:
            if key not in known:
                raise QcsimInputError(f"controller.{key}", values[key],
                                      "controller settings are " + ", ".join(sorted(known)))
        weights = CostWeights(**{k: values[k] for k in weight_names if k in values})
        settings = {k: values[k] for k in setting_names if k in values}
        if isinstance(settings.get("T"), list):
            settings["T"] = tuple(settings["T"])
        top = {k: values[k] for k in ("design", "design_r", "options") if k in values}
        return cls(weights=weights, settings=ControlSettings(**settings), **top)


def controller_settings() -> set[str]:
    """The names of the [controller] table's own settings (the paper methods'; besides `factory`
    and a plug-in's `options`)."""
    return ({f.name for f in dataclasses.fields(CostWeights)} | {f.name for f in dataclasses.fields(ControlSettings)}
            | {"design", "design_r"})


# A run keeps its sampled signals in memory (about 20 floats a control period) and writes them to
# trajectory.csv (about 450 bytes a row): this bounds both (320 MB and 0.9 GB; 5.6 h at Δt = 0.01 s).
MAX_RUN_PERIODS = 2_000_000
DEFAULT_TRANSIENT_S = 5.0


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """Everything one run needs, checked as a whole however it was made (build_config's tables or
    RunConfig(...) directly): each refusal a QcsimInputError naming the setting. `road` is the
    road's kind plus its settings; the road is built (and a CSV road read) here, once.

    Checked beyond each part's own checks: duration_s a whole number of control periods (to 1e-9
    relative) and at most MAX_RUN_PERIODS of them; the delay shorter than the run; pole friction
    and valve lag on the 3-DOF plant only; the road within the physics' Nyquist frequency, a CSV
    road at least as long as the run, a bump inside the run and the metrics window. numpy scalars
    and arrays anywhere in the settings are taken as the Python numbers and lists they hold.

    transient_s: start of the metrics window; None (the default) takes the first quarter of the
    run, at most DEFAULT_TRANSIENT_S (5 s), or 0 on an event road (its class's `event`).
    road: a built-in kind's table, or a user's road {"kind": SPEC, "options": {...}}; metrics: users'
    metric SPECs (qcsim.sim.user_code), each loaded here. Any start in [0, duration_s)
    is taken as given: the window holds the samples t_i >= transient_s.
    """

    method: str = "C"   # A, B, C, D, or a user controller's SPEC (qcsim.sim.plugins)
    plant: str = "3dof"
    duration_s: float = 20.0
    transient_s: float | None = None
    road: dict = dataclasses.field(default_factory=lambda: {"kind": "sine"})
    rig: RigParameters = dataclasses.field(default_factory=RigParameters.default)
    noise: SensorNoise = SensorNoise()
    control: ControlConfig = ControlConfig()
    metrics: tuple = ()  # users' metric SPECs (qcsim.sim.user_code), `[metrics] extra`

    def __post_init__(self):
        if not (isinstance(self.method, str) and plugins.is_builtin(self.method)):
            object.__setattr__(self, "method", _method_or_spec(self.method))
        require_text("run.plant", self.plant, PLANTS)
        self._check_metrics()
        self._check_parts()
        self._check_options()
        self._check_duration()
        self._check_road_table()
        self._check_window()
        self._check_road()

    def _check_metrics(self) -> None:
        """Users' metric SPECs: a list of distinct SPECs, each loaded (a file path made absolute)."""
        if not isinstance(self.metrics, (list, tuple)):
            raise QcsimInputError("metrics.extra", self.metrics, 'a list of metric SPECs, e.g. ["my_pkg.m:peak"]')
        # a Python function (the API) stands for itself under a SPEC of this process (plugins.spec_of)
        specs = tuple(user_code.check_metric(plugins.spec_of(spec, user_code.METRICS) if callable(spec) else spec)
                      for spec in self.metrics)
        if len(set(specs)) != len(specs):
            raise QcsimInputError("metrics.extra", list(self.metrics), "each metric SPEC once")
        object.__setattr__(self, "metrics", specs)

    def _check_parts(self) -> None:
        """rig, noise and control of their dataclasses, numpy values made plain."""
        for name, cls, table in (("rig", RigParameters, "rig"), ("noise", SensorNoise, "noise"),
                                 ("control", ControlConfig, "controller")):
            value = getattr(self, name)
            if not isinstance(value, cls):
                raise QcsimInputError(name, value, f"a {cls.__module__}.{cls.__name__} (or a [{table}] table "
                                                   "through qcsim.config)")
            object.__setattr__(self, name, _plain_dataclass(value))

    def _check_options(self) -> None:
        """`[controller] options` are a plug-in's keyword arguments (qcsim.sim.plugins.check_options):
        a paper method takes none."""
        options = self.control.options
        if not self.builtin:
            plugins.check_options(self.method, options)
        elif options:
            name = next(iter(options))
            raise QcsimInputError(f"controller.options.{name}", options[name],
                                  f"options for a plug-in controller (a SPEC); method {self.method} takes none "
                                  "(its settings are the [controller] table's own)")

    def _check_duration(self) -> None:
        object.__setattr__(self, "duration_s", plain_value(self.duration_s))
        require_finite("run.duration_s", self.duration_s, "a finite number of seconds > 0", lambda v: v > 0)
        dt = self.rig.control_period_s
        periods = self.duration_s / dt
        if periods > MAX_RUN_PERIODS:
            limit = MAX_RUN_PERIODS * dt
            raise QcsimInputError("run.duration_s", self.duration_s,
                                  f"at most {limit:g} s ({MAX_RUN_PERIODS} control periods of "
                                  f"{dt:g} s: the samples of a longer run would take "
                                  f"{periods * 160 / 1e9:.3g} GB of memory)")
        _require_whole_periods(self.duration_s, dt)
        if self.plant != "3dof" and (self.rig.has_pole_friction or self.rig.valve_time_constant_s > 0):
            raise QcsimInputError("run.plant", self.plant, "3dof for pole friction or valve lag (the MuJoCo rig models "
                                                          "them; the analytic 2-DOF model does not)")
        if self.rig.delay_s >= self.duration_s:
            raise QcsimInputError("rig.delay_s", self.rig.delay_s,
                                  f"a delay shorter than the run ({self.duration_s} s)")

    def _check_road_table(self) -> None:
        if not isinstance(self.road, dict):
            raise QcsimInputError("road", self.road, "a table of road settings")
        if callable(self.road.get("kind")):  # a road factory given as a Python object (the API)
            object.__setattr__(self, "road", {**self.road, "kind": plugins.spec_of(self.road["kind"], user_code.ROADS)})
        for key in self.road:
            if not isinstance(key, str):
                raise QcsimInputError(f"road.{key!r}", self.road[key], "road settings named by text (str keys)")
        object.__setattr__(self, "road", plain_value(self.road))  # a copy: the caller's dict may change later
        kind = self.road.get("kind", "sine")
        if isinstance(kind, str) and kind in ROADS:
            return
        if not isinstance(kind, str) or not kind.strip():
            require_text("road.kind", kind, tuple(ROADS))
        # a user's road: its SPEC (loaded, a file path made absolute) and its factory's options
        road = {"kind": plugins.normalise(kind, user_code.ROADS)}
        for key, value in self.road.items():
            if key not in ("kind", "options"):
                raise QcsimInputError(f"road.{key}", value, "a user's road takes kind (its SPEC) and options (a table)")
        if "options" in self.road:
            road["options"] = checked_options("road.options", self.road["options"])
        object.__setattr__(self, "road", road)

    def _check_window(self) -> None:
        if self.transient_s is None:  # an event road's window holds the event: it starts at 0
            kind = self.road.get("kind", "sine")
            event = kind in ROADS and ROADS[kind].event
            default = 0.0 if event else min(DEFAULT_TRANSIENT_S, self.duration_s / 4)
            object.__setattr__(self, "transient_s", default)
        object.__setattr__(self, "transient_s", plain_value(self.transient_s))
        require_finite("run.transient_s", self.transient_s, "a finite number of seconds")
        if not 0 <= self.transient_s < self.duration_s:
            raise QcsimInputError("run.transient_s", self.transient_s,
                                  f"0 <= transient < duration ({self.duration_s} s)")

    def _check_road(self) -> None:
        """Build the road now, before any run starts, and check it against the run."""
        settings = dict(self.road)
        kind = settings.pop("kind", "sine")
        if kind in ROADS:
            road = make_road(kind, **settings)
        else:  # checked on the run's control ticks, before any run
            ticks = np.arange(round(self.duration_s / self.rig.control_period_s) + 1) * self.rig.control_period_s
            road = user_code.make_road(kind, settings.get("options", {}), ticks)
        road_rate_warnings(road, self.rig)  # refuses content beyond the physics' Nyquist frequency
        if self.duration_s > road.end_s + 1e-12:
            raise QcsimInputError("run.duration_s", self.duration_s, f"at most the road file's length, {road.end_s} s")
        road.check_window(self.window_s)
        object.__setattr__(self, "_road", road)

    @property
    def label(self) -> str:
        """The method's letter, or the user factory's NAME: what tables, legends and folders show."""
        return plugins.label(self.method)

    @property
    def builtin(self) -> bool:
        """A paper method (A-D), run by the built-in pipeline; else a user's controller."""
        return plugins.is_builtin(self.method)

    def make_road(self):
        """The road of these settings, built once per config, when it was checked (a CSV road is read once)."""
        return self._road

    @property
    def window_s(self) -> tuple[float, float]:
        return (float(self.transient_s), float(self.duration_s))


def _require_whole_periods(duration_s: float, dt: float) -> None:
    """A run is a whole number of control periods Δt (to 1e-9 relative, floating point's slack):
    another duration would run to the nearest whole one while its metrics said otherwise."""
    periods = duration_s / dt
    if round(periods) >= 1 and abs(periods - round(periods)) <= 1e-9 * periods:
        return
    nearest = " or ".join(f"{n * dt:.10g} s" for n in (math.floor(periods), math.ceil(periods)) if n >= 1)
    raise QcsimInputError("run.duration_s", duration_s,
                          f"a whole number of control periods of {dt:g} s (the nearest: {nearest})")


def _method_or_spec(method) -> str:
    """A paper method's letter, or a user controller's SPEC (normalised and loaded: qcsim.sim.plugins)."""
    if isinstance(method, str) and len(method.strip()) > 1:
        return plugins.normalise(method)
    words = ", ".join(f'"{m}"' for m in METHODS)
    got = "" if isinstance(method, str) else f" (got {type(method).__name__}; write the word in quotes)"
    raise QcsimInputError("run.method", method, f"one of the words {words}, or a controller SPEC "
                          f"(module:NAME, file.py:NAME, or an entry point's name){got}")


def road_rate_warnings(road, rig: RigParameters) -> list[str]:
    """Refuse a road faster than the physics can resolve; warn when the controller cannot see it.

    The physics samples the road every timestep h (Nyquist 1/(2h)); the controller samples the
    rig every Δt (Nyquist 1/(2Δt)): content above either is aliased.
    """
    f = road.max_frequency_hz
    if f is None:
        return []
    physics = 0.5 / rig.timestep_s
    if f >= physics:
        raise QcsimInputError(f"road.{road.frequency_setting}", getattr(road, road.frequency_setting),
                              f"road content below the physics Nyquist frequency {physics:g} Hz "
                              f"(this road reaches {f:g} Hz; timestep {rig.timestep_s:g} s)")
    control = 0.5 / rig.control_period_s
    if f >= control:
        return [f"the road reaches {f:g} Hz, above the controller's Nyquist frequency {control:g} Hz "
                f"(control period {rig.control_period_s:g} s): the controller sees it aliased"]
    return []


def settings_tables(config: RunConfig) -> dict:
    """The run's effective settings, in full, in the TOML layout `build_config` reads back."""
    road_table = config.make_road().settings()
    rig = {k: v for k, v in dataclasses.asdict(config.rig).items() if v is not None}
    control = config.control
    controller = {"design": control.design, "design_r": control.design_r,
                  **dataclasses.asdict(control.weights), **dataclasses.asdict(control.settings)}
    controller["T"] = list(controller["T"])
    options = control.options if config.builtin else plugins.effective_options(config.method, control.options)
    if options:  # every option in effect, the factory's defaults included: the file reruns the run
        controller["options"] = dict(options)
    tables = {"run": {"method": config.method, "plant": config.plant, "duration_s": config.duration_s,
                      "transient_s": config.transient_s},
              "road": road_table, "rig": rig, "noise": dataclasses.asdict(config.noise), "controller": controller}
    if config.metrics:  # only then: a run without users' metrics writes the settings it always did
        tables["metrics"] = {"extra": list(config.metrics)}
    return tables


def parse_toml(path: pathlib.Path, name: str) -> dict:
    """Read a TOML file; anything that is not UTF-8 TOML text is a one-line error naming `name`."""
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError:
        raise QcsimInputError(name, str(path), "a TOML text file (this one is not UTF-8 text)") from None
    except OSError as e:
        raise QcsimInputError(name, str(path), f"a readable file ({e.strerror})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise QcsimInputError(name, str(path), f"valid TOML ({e})") from None


def load_toml(path: str | pathlib.Path) -> dict:
    """A settings file's tables, read and checked as `checked_tables` checks a dict (the same code)."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise QcsimInputError("config", str(path), "an existing TOML file")
    return checked_tables(parse_toml(path, "config"))


def checked_tables(data, name: str = "config") -> dict:
    """Settings tables (a TOML file's, or a dict from Python), checked and copied: a table whose
    keys are among TABLES, each holding a table keyed by text. numpy scalars and arrays become the
    Python numbers and lists they hold (so settings.toml and metrics.json are plain), tuples lists.
    Each value is checked where it is used (build_config, then RunConfig and its parts)."""
    if not isinstance(data, dict):
        raise QcsimInputError(name, data, f"a table of the tables {TABLE_WORDS}")
    out = {}
    for table, values in data.items():
        if table not in TABLES or not isinstance(values, dict):
            raise QcsimInputError(f"{name}.{table}", values, f"tables {TABLE_WORDS}")
        for key, value in values.items():
            if not isinstance(key, str):
                raise QcsimInputError(f"{table}.{key!r}", value, f"{table} settings named by text (str keys)")
        out[str(table)] = plain_value(values)
    return out


def config_from(settings: dict | str | os.PathLike | RunConfig | None = None, overrides: dict | None = None
                ) -> RunConfig:
    """A validated RunConfig from settings tables (a dict, or None for the defaults), a TOML file's
    path or a RunConfig (returned as it is, or with `overrides`' run table applied): the one
    dispatch of the Python API and the Gymnasium environments, whose checks are build_config's."""
    if isinstance(settings, RunConfig):
        return settings if not overrides else dataclasses.replace(settings, **overrides.get("run", {}))
    if isinstance(settings, (str, os.PathLike)):
        return build_config(load_toml(settings), overrides)
    if settings is None or isinstance(settings, dict):
        return build_config(settings, overrides)
    raise QcsimInputError("settings", settings, "a dict of settings tables, a TOML file's path or a RunConfig")


def build_config(file_data: dict | None = None, overrides: dict | None = None) -> RunConfig:
    """The one way settings tables become a validated RunConfig, for every door: `qcsim run
    --config` and its flags, the Python API's dicts and files, sweep rows, the Gymnasium
    environments. file_data, overrides: tables in the TOML layout (overrides win), each checked by
    `checked_tables`; every setting is then checked by its dataclass and the run by RunConfig."""
    merged: dict = {table: {} for table in TABLES}
    for source in (file_data, overrides):
        for table, values in checked_tables({} if source is None else source).items():
            merged[table].update(values)
    run = merged["run"]
    controller = dict(merged["controller"])
    if "factory" in controller:  # `[controller] factory = SPEC` is the run's method
        factory = controller.pop("factory")
        if not isinstance(factory, str):
            raise QcsimInputError("controller.factory", factory, "a SPEC in quotes: module:NAME, file.py:NAME or an "
                                                                 "entry point's name")
        if run.get("method", factory) != factory:
            raise QcsimInputError("controller.factory", factory,
                                  f"either run.method ({run['method']!r}) or a factory, not both")
        run["method"] = factory
    run_fields = {"method", "plant", "duration_s", "transient_s"}
    for key in run:
        if key not in run_fields:
            raise QcsimInputError(f"run.{key}", run[key], "run settings are " + ", ".join(sorted(run_fields)))
    road = {"kind": "sine", **merged["road"]}
    rig = RigParameters.default().replace(**_known("rig", RigParameters, merged["rig"]))
    noise = _dataclass_from("noise", SensorNoise, merged["noise"])
    control = ControlConfig.from_table(controller)
    for key in merged["metrics"]:
        if key != "extra":
            raise QcsimInputError(f"metrics.{key}", merged["metrics"][key], "metrics settings are extra")
    metrics = merged["metrics"].get("extra", ())
    return RunConfig(road=road, rig=rig, noise=noise, control=control, metrics=metrics, **run)


def side_by_side(tables: dict) -> dict:
    """The settings tables of one of several methods run side by side on shared settings (a sweep's
    rows, `qcsim run --method A --controller SPEC`, frequency-response): a paper method's get no
    `[controller] options`, which are the plug-ins' (still checked as every door checks them);
    a plug-in's are as given. `tables` itself is left as it is."""
    controller = tables.get("controller")
    if not isinstance(controller, dict) or "options" not in controller:
        return tables
    run = tables.get("run") if isinstance(tables.get("run"), dict) else {}
    method = run.get("method", controller.get("factory", "C"))
    if not (isinstance(method, str) and plugins.is_builtin(method)):
        return tables
    checked_options("controller.options", controller["options"])
    return {**tables, "controller": {k: v for k, v in controller.items() if k != "options"}}


def warnings_for(config: RunConfig) -> list[str]:
    """What a run of `config` should tell its user before it starts (see road_rate_warnings)."""
    return road_rate_warnings(config.make_road(), config.rig)


def result_warnings(config: RunConfig, metrics: dict) -> list[str]:
    """What a finished run should tell its user: a rough road whose suspension RMS is far beyond the
    bump-spring gap a, where the rig works mostly on its bump springs (k1 + k1')."""
    susp = (metrics.get("rms") or {}).get("susp")
    a = config.rig.a_m
    if not config.make_road().gap_warning or susp is None or a <= 0 or susp <= GAP_WARNING_FACTOR * a:
        return []
    return [f"the suspension travel RMS {1e3 * susp:.3g} mm is {susp / a:.1f} times the bump-spring gap "
            f"a = {1e3 * a:.3g} mm: this road drives the rig mostly on its bump springs (a slower speed or a "
            "smoother road class stays in the linear range)"]


def _known(table, cls, values) -> dict:
    """`values`, every key a field of `cls` (else a one-line error naming table.key)."""
    known = {f.name for f in dataclasses.fields(cls)}
    for key in values:
        if key not in known:
            raise QcsimInputError(f"{table}.{key}", values[key], f"{table} settings are " + ", ".join(sorted(known)))
    return values


def _dataclass_from(table, cls, values):
    return cls(**_known(table, cls, values))
