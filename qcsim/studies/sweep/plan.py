"""Sweeps and Monte Carlo: many runs from one TOML file, in batches, on local processes or Dask.

File layout (every setting path is TABLE.FIELD of a run config: run.method, road.seed,
rig.m1_kg, controller.us_star, ...; the tables as in `qcsim run --config`):

    [base]                                  # the run every row starts from
    run = { duration_s = 10.0, transient_s = 2.0 }
    road = { kind = "random", rms_m = 0.001 }
    [grid]                                  # every combination of these values
    "run.method" = ["A", "B", "C", "D"]
    [random]                                # Monte Carlo: `samples` draws, the same for every grid point
    samples = 200
    seed = 0
    "road.seed" = { integers = [0, 1000000] }
    "rig.m1_kg" = { uniform = [0.8, 1.2], relative = true }     # ±20 % of the base value
    [sweep]
    batch_size = 100                        # rigs stepped together (memory: see qcsim.sim.batch)
    nthread = 1                             # MuJoCo threads per batch

Rows = grid points × samples. Each batch's rows are appended to results.csv as soon as it is done
(flushed), so Ctrl-C or a failed batch keeps everything completed; `--resume` skips the rows
already there. Failed rows are listed in failures.csv with the error.

The output folder (qcsim.outputs.folders) is new, empty, or a sweep's own: its manifest holds the
fingerprint of the expanded plan (every row's settings), and `--resume` refuses a folder whose
plan differs. A row of results.csv that does not parse (a line cut short by a kill) is dropped and
run again. sweep.toml is the sweep file as given, so `qcsim sweep --config sweep.toml` reruns it."""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import pathlib

import numpy as np

from qcsim.errors import QcsimInputError, require_seed
from qcsim.outputs.toml_writer import to_toml, toml_writable
from qcsim.sim.config import TABLES, build_config, checked_tables, parse_toml, plain_value, side_by_side

SECTIONS = ("base", "grid", "random", "sweep")
SWEEP_SETTINGS = {"batch_size": 1, "nthread": 0}  # each a whole number >= this

@dataclasses.dataclass(frozen=True)
class SweepPlan:
    base: dict
    rows: list          # [(row_id, {path: value})]
    setting_paths: tuple
    batch_size: int
    nthread: int
    text: str = ""      # the sweep file as given
    option_columns: tuple = ()  # "controller.options.NAME" of every plug-in option in effect not in setting_paths

    @property
    def fingerprint(self) -> str:
        """SHA-256 of the expanded plan: the base run and every row's settings (the batching aside)."""
        doc = json.dumps({"base": self.base, "rows": self.rows}, sort_keys=True, default=repr)
        return hashlib.sha256(doc.encode()).hexdigest()

def _split(path: str):
    if not isinstance(path, str):
        raise QcsimInputError("setting", path, "TABLE.FIELD in quotes, with TABLE one of " + ", ".join(TABLES))
    table, _, field = path.partition(".")
    if table not in TABLES or not field:
        raise QcsimInputError("setting", path, "TABLE.FIELD with TABLE one of " + ", ".join(TABLES))
    if table == "controller" and field.startswith("options."):
        name = field.removeprefix("options.")
        if not name.isidentifier():
            raise QcsimInputError("setting", path, "controller.options.NAME with NAME a keyword argument of the "
                                                   "plug-in's factory (a Python identifier)")
    return table, field

OPTIONS_PREFIX = "controller.options."


def _tables_for(base: dict, settings: dict) -> dict:
    """A row's settings tables: the base's with the row's settings set (`controller.options.NAME`
    into the controller's options table). A row running a paper method gets no options: they are
    the plug-ins' of the sweep (qcsim.sim.plugins), which a paper method does not take."""
    tables = {t: dict(base.get(t, {})) for t in TABLES}
    for path, value in settings.items():
        table, field = _split(path)
        if table == "controller" and field.startswith("options."):
            options = tables["controller"].get("options", {})
            if isinstance(options, dict):  # else build_config refuses the table itself
                tables["controller"]["options"] = {**options, field.removeprefix("options."): value}
        else:
            tables[table][field] = value
    return side_by_side(tables)


def _config_for(base: dict, settings: dict):
    return build_config(_tables_for(base, settings))


def row_options(config) -> dict:
    """{"controller.options.NAME": value} of every option in effect in a row's run (its factory's
    defaults included; none for a paper method): results.csv's option columns."""
    from qcsim.sim import plugins

    if config.builtin:
        return {}
    return {OPTIONS_PREFIX + k: v for k, v in plugins.effective_options(config.method, config.control.options).items()}


def _check_options_used(base: dict, paths, configs) -> None:
    """Options, swept or in [base], need a row that runs a plug-in controller (a paper method takes none)."""
    if any(not c.builtin for c in configs):
        return
    for path in paths:
        if path.startswith(OPTIONS_PREFIX) or path == "controller.options":
            raise QcsimInputError(path, "", "a plug-in controller's option; no row of this sweep runs one "
                                            "(run.method: a SPEC)")
    options = base.get("controller", {}).get("options")
    if options:
        raise QcsimInputError("base.controller.options", options, "options for a plug-in controller; no row of this "
                                                                 "sweep runs one (run.method: a SPEC)")

def load_plan(path) -> SweepPlan:
    """Parse and validate a sweep file completely (every row's config is built) before any run."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise QcsimInputError("config", str(path), "an existing sweep TOML file")
    return plan_from_tables(parse_toml(path, "config"), path.read_text())


def plan_from_tables(data: dict, text: str | None = None) -> SweepPlan:
    """A sweep plan from the tables of a sweep file (as `tomllib` reads them, or a dict from Python),
    validated completely before anything runs or is written: the sections and their keys, every
    grid value and draw, and every row's run through `build_config` (the one check of settings).
    numpy values are taken as the Python numbers and lists they hold.
    text: the file as written (kept as sweep.toml); None renders the checked tables as TOML."""
    if not isinstance(data, dict):
        raise QcsimInputError("sweep", data, "tables [base], [grid], [random], [sweep]")
    data = plain_value(data)
    for key in data:
        if key not in SECTIONS:
            raise QcsimInputError(f"sweep.{key}", data[key], "tables [base], [grid], [random], [sweep]")
    for name in SECTIONS:
        if not isinstance(data.get(name, {}), dict):
            raise QcsimInputError(f"sweep.{name}", data[name], f"a table [{name}]")
    base = checked_tables(data.get("base", {}), "base")
    grid = data.get("grid", {})
    for setting, values in grid.items():
        _split(setting)
        if not isinstance(values, list) or not values:
            raise QcsimInputError(f"grid.{setting}", values, "a non-empty list of values")
        for value in values:
            if not toml_writable(value):  # sweep.toml and results.csv keep every value
                raise QcsimInputError(f"grid.{setting}", value, "numbers, text or booleans (a TOML file has no "
                                                                "None: leave a setting out for its default)")
    random_table = dict(data.get("random", {}))
    samples = random_table.pop("samples", 1 if not random_table or random_table.keys() <= {"seed"} else None)
    seed = random_table.pop("seed", 0)
    if samples is None or isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise QcsimInputError("random.samples", samples, "a whole number >= 1")
    require_seed("random.seed", seed)
    for setting in random_table:
        if setting in grid:
            raise QcsimInputError(f"random.{setting}", random_table[setting], "a setting of [grid] or of [random], "
                                                                              "not both")
    rng = np.random.default_rng(seed)
    base_config = _config_for(base, {})
    draws = {}
    for setting, spec in random_table.items():
        draws[setting] = _draw(setting, spec, samples, rng, _base_value(base_config, *_split(setting)))
    sweep = data.get("sweep", {})
    for name, value in sweep.items():
        if name not in SWEEP_SETTINGS:
            raise QcsimInputError(f"sweep.{name}", value, "sweep settings are " + ", ".join(SWEEP_SETTINGS))
    batch_size, nthread = sweep.get("batch_size", 100), sweep.get("nthread", 1)
    for name, value in (("batch_size", batch_size), ("nthread", nthread)):
        if isinstance(value, bool) or not isinstance(value, int) or value < SWEEP_SETTINGS[name]:
            raise QcsimInputError(f"sweep.{name}", value, f"a whole number >= {SWEEP_SETTINGS[name]}")
    paths = tuple(grid) + tuple(draws)
    rows = []
    for point in itertools.product(*grid.values()) if grid else [()]:
        for i in range(samples):
            settings = dict(zip(grid, point, strict=True))
            settings.update({k: v[i] for k, v in draws.items()})
            rows.append((len(rows), settings))
    from qcsim.sim.batch import check_batchable

    # Every row valid and batchable.
    configs = [_config_for(base, settings) for _, settings in rows]
    check_batchable(configs, name="sweep")
    _check_options_used(base, paths, configs)
    columns = tuple(dict.fromkeys(k for c in configs for k in row_options(c) if k not in paths))
    return SweepPlan(base, rows, paths, batch_size, nthread, to_toml(data) if text is None else text, columns)

def _base_value(config, table, field):
    """The base run's value of a setting (given in [base] or a default), for relative draws."""
    if table == "road":
        return getattr(config.make_road(), field, None)
    if table == "controller" and field.startswith("options."):
        return row_options(config).get(f"controller.{field}")
    if table == "controller":
        control = config.control
        for holder in (control, control.weights, control.settings):
            if hasattr(holder, field):
                return getattr(holder, field)
        return None
    holder = config if table == "run" else getattr(config, table)
    return getattr(holder, field if table != "run" else field, None)

def _draw(setting, spec, n, rng, base_value):
    if not isinstance(spec, dict) or len([k for k in spec if k != "relative"]) != 1:
        raise QcsimInputError(f"random.{setting}", spec, "{ uniform = [low, high] } or { integers = [low, high] }")
    kind = next(k for k in spec if k != "relative")
    bounds = spec[kind]
    if (kind not in ("uniform", "integers") or not isinstance(bounds, list) or len(bounds) != 2
            or not all(isinstance(b, (int, float)) and not isinstance(b, bool) and math.isfinite(b) for b in bounds)
            or not bounds[0] < bounds[1] or not isinstance(spec.get("relative", False), bool)):
        raise QcsimInputError(f"random.{setting}", spec, "uniform or integers with [low, high], low < high, finite; "
                                                         "relative = true or false")
    if kind == "integers":
        return [int(v) for v in rng.integers(int(bounds[0]), int(bounds[1]), n)]
    values = rng.uniform(bounds[0], bounds[1], n)
    if spec.get("relative"):
        if not isinstance(base_value, (int, float)) or isinstance(base_value, bool):
            raise QcsimInputError(f"random.{setting}", spec, "relative = true needs a numeric base value")
        values = values * base_value
    return [float(v) for v in values]
