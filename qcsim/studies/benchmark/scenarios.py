"""The benchmark's scenarios: data, the built-in file (scenarios.toml beside this module) and a
user's (`--scenarios FILE`), in one format.

    [scenario.NAME]                 # NAME: letters, digits, _ and - (a folder of settings/)
    group = "iso8608_C"             # its ranking, Pareto points and recording (default: NAME)
    quick = true                    # in the --quick set (with its first seed only; default false)
    seeds = [0, 1, 2]               # one scenario NAME_sSEED per seed (road.seed = SEED)
    calibrated = "sine"             # a paper road of `qcsim reproduce` (sine or random), below
    run = { duration_s = 25.0, transient_s = 5.0 }
    road = { kind = "iso8608", road_class = "C", speed_m_per_s = 20.0 }
    rig = { m1_kg = 40.0 }          # and noise, controller: a run's tables, as a sweep's [base]

run.method and controller.factory are refused: the benchmark sets them, every controller in turn.
`calibrated`: the road is the reproduction's (qcsim.studies.reproduce.spec.ROADS, no [road]
table) at the amplitude where the passive rig (Method C) has the paper's passive body-acceleration
RMS (qcsim.studies.calibrate), calibrated with the scenario's own run, rig and noise tables: with
`qcsim reproduce`'s 25 s and 5 s, its amplitudes exactly. The calibration runs once per benchmark
(about 10 s for both roads on two busy cores), only when a chosen scenario needs it.

Every scenario is checked as a run of Method C (build_config, the one check of settings), before
anything runs: a bad file is one line naming the setting. A user's scenario may not reuse a
built-in one's name.
"""

from __future__ import annotations

import dataclasses
import os
import pathlib
import re

from qcsim.errors import QcsimInputError
from qcsim.sim.config import TABLES, build_config, checked_tables, parse_toml

BUILTIN_FILE = pathlib.Path(__file__).with_name("scenarios.toml")
SCENARIO_KEYS = ("group", "quick", "seeds", "calibrated")
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]{0,63}")


@dataclasses.dataclass(frozen=True)
class Scenario:
    """One road every controller runs on: `tables` a run's settings tables without run.method
    (for a `calibrated` one, without its road until calibrate() sets it)."""

    name: str
    group: str
    quick: bool
    tables: dict
    calibrated: str | None = None
    source: str = "built-in"

    def config_tables(self, controller: str) -> dict:
        """The settings tables of this scenario's run of `controller` (a method letter or a SPEC)."""
        run = {**self.tables.get("run", {}), "method": controller}
        return {**self.tables, "run": run}


def load_scenarios(path=None, *, name: str = "--scenarios") -> list[Scenario]:
    """The scenarios of a file (default: the built-in one), every one checked."""
    if path is not None and not isinstance(path, (str, os.PathLike)):
        raise QcsimInputError(name, path, "the path of a scenario TOML file ([scenario.NAME] tables)")
    path = pathlib.Path(BUILTIN_FILE if path is None else path)
    if not path.is_file():
        raise QcsimInputError(name, str(path), "an existing scenario TOML file ([scenario.NAME] tables)")
    return scenarios_from_tables(parse_toml(path, name), "built-in" if path == BUILTIN_FILE else str(path))


def scenarios_from_tables(data, source: str = "yours") -> list[Scenario]:
    """Scenarios from a scenario file's tables (as tomllib reads them), each checked (module docstring)."""
    if not isinstance(data, dict) or set(data) - {"scenario"} or not isinstance(data.get("scenario", {}), dict):
        raise QcsimInputError("scenarios", source, "a file of [scenario.NAME] tables and nothing else")
    if not data.get("scenario"):
        raise QcsimInputError("scenarios", source, "at least one [scenario.NAME] table")
    out = []
    for name, table in data["scenario"].items():
        out += _expand(name, table, source)
    return out


def _expand(name, table, source: str) -> list[Scenario]:
    where = f"scenario.{name}"
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise QcsimInputError("scenario", name, "a name of letters, digits, _ and - (it names a folder)")
    if not isinstance(table, dict):
        raise QcsimInputError(where, table, "a table of group, quick, seeds, calibrated and a run's tables")
    for key in table:
        if key not in SCENARIO_KEYS and key not in TABLES:
            raise QcsimInputError(f"{where}.{key}", table[key], "scenario keys are " + ", ".join(
                (*SCENARIO_KEYS, *TABLES)))
    group = table.get("group", name)
    if not isinstance(group, str) or not _NAME.fullmatch(group):
        raise QcsimInputError(f"{where}.group", group, "a name of letters, digits, _ and - (it names a recording)")
    quick = table.get("quick", False)
    if not isinstance(quick, bool):
        raise QcsimInputError(f"{where}.quick", quick, "true or false")
    tables = checked_tables({k: v for k, v in table.items() if k in TABLES}, where)
    if "method" in tables.get("run", {}) or "factory" in tables.get("controller", {}):
        raise QcsimInputError(f"{where}.run.method", tables.get("run", {}).get("method"),
                              "no method or factory: the benchmark runs every controller on each scenario")
    calibrated = table.get("calibrated")
    if calibrated is not None:
        from qcsim.studies.reproduce.spec import ROADS

        if calibrated not in ROADS:
            raise QcsimInputError(f"{where}.calibrated", calibrated, "one of the paper's roads: " + ", ".join(ROADS))
        if "road" in tables:
            raise QcsimInputError(f"{where}.road", tables["road"], "no [road] with calibrated (the road is the "
                                                                   "paper's, at its calibrated amplitude)")
        tables["road"] = dict(ROADS[calibrated]["road"])  # checked at its uncalibrated amplitude
    seeds = table.get("seeds")
    if seeds is not None and (not isinstance(seeds, list) or not seeds or len(set(seeds)) != len(seeds)
                              or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds)):
        raise QcsimInputError(f"{where}.seeds", seeds, "a list of distinct whole numbers (the road's seeds)")
    variants = [(name, tables)] if seeds is None else [
        (f"{name}_s{seed}", {**tables, "road": {**tables.get("road", {}), "seed": seed}}) for seed in seeds]
    out = []
    for i, (variant, settings) in enumerate(variants):
        build_config(settings, {"run": {"method": "C"}})  # every setting checked, as a run's
        if calibrated is not None:
            settings = {k: v for k, v in settings.items() if k != "road"}
        out.append(Scenario(variant, group, quick and i == 0, settings, calibrated, source))
    return out


def choose(scenarios: list[Scenario], *, quick: bool = False, only=()) -> list[Scenario]:
    """The scenarios to run: the --quick set or all, then those named in `only` (scenario or group
    names; each must name one)."""
    chosen = [s for s in scenarios if s.quick] if quick else list(scenarios)
    if only:
        names = {s.name for s in scenarios} | {s.group for s in scenarios}
        for word in only:
            if word not in names:
                raise QcsimInputError("--scenario", word, "a scenario's or group's name: " + ", ".join(
                    sorted({s.group for s in scenarios})))
        chosen = [s for s in chosen if s.name in only or s.group in only]
        if not chosen:
            raise QcsimInputError("--scenario", ",".join(only), "scenarios in the chosen set (--quick has fewer)")
    return chosen


def merged(builtin: list[Scenario], yours: list[Scenario]) -> list[Scenario]:
    """The built-in scenarios, then the user's; a name twice is refused, ignoring case (a scenario
    names a folder of settings/, a group a recording, and on macOS's and Windows' file systems x
    and X are one file), as the controllers' names are."""
    seen = {s.name.casefold(): s for s in builtin}
    groups = {s.group.casefold(): s.group for s in builtin}
    for s in yours:
        if s.name.casefold() in seen:
            other = seen[s.name.casefold()].name
            raise QcsimInputError(f"scenario.{s.name}", s.source, "a name of its own, ignoring case (a built-in or "
                                                                  f"earlier scenario is {other})")
        if groups.setdefault(s.group.casefold(), s.group) != s.group:
            raise QcsimInputError(f"scenario.{s.name}.group", s.group, "a group's name as it is spelt elsewhere "
                                                                       f"({groups[s.group.casefold()]}): groups "
                                                                       "differ by more than case")
        seen[s.name.casefold()] = s
    return [*builtin, *yours]


def calibrate(scenarios: list[Scenario], *, nthread: int = 2) -> tuple[list[Scenario], dict]:
    """Each `calibrated` scenario with its road at the reproduction's calibrated amplitude, the
    calibrations done together (qcsim.studies.calibrate.calibrate_amplitudes, lockstep batches):
    scenarios sharing a paper road and its run, rig and noise share one calibration.
    Returns the scenarios and {key: Calibration as a dict}."""
    from qcsim.studies.calibrate import AMPLITUDE_FIELD, calibrate_amplitudes
    from qcsim.studies.reproduce.spec import ROADS

    keys, jobs = [], []
    for s in scenarios:
        key = _calibration_key(s)
        if s.calibrated is not None and key not in keys:
            tables = {**s.tables, "run": {**s.tables.get("run", {}), "method": "C"},
                      "road": dict(ROADS[s.calibrated]["road"])}
            keys.append(key)
            jobs.append((build_config(tables), ROADS[s.calibrated]["paper"]["C"]["acc_z1"]))
    done = dict(zip(keys, calibrate_amplitudes(jobs, nthread=nthread), strict=True)) if jobs else {}
    out = []
    for s in scenarios:
        if s.calibrated is None:
            out.append(s)
            continue
        road = dict(ROADS[s.calibrated]["road"])
        road[AMPLITUDE_FIELD[road["kind"]]] = done[_calibration_key(s)].amplitude_m
        out.append(dataclasses.replace(s, tables={**s.tables, "road": road}))
    return out, {f"{s.name}": dataclasses.asdict(done[_calibration_key(s)]) for s in scenarios if s.calibrated}


def _calibration_key(s: Scenario) -> str:
    import json

    return json.dumps([s.calibrated, {k: v for k, v in s.tables.items() if k != "road"}], sort_keys=True)
