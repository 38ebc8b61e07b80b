"""`qcsim benchmark`: every controller on every scenario, scored, ranked and written.

The controllers: the built-in methods chosen (default A, B, C, D), every controller that ships
with qcsim (the entry points of group qcsim.controllers whose module is in
qcsim.controllers.literature, found when the benchmark runs: `shipped_controllers`), and the
user's SPECs. The scenarios: qcsim.studies.benchmark.scenarios.

How it runs: every (scenario, controller) run's settings are written out as TOML text first
(settings/SCENARIO/CONTROLLER.toml, the effective settings in full); the runs are built from that
very text, in batches of one kind (the built-in methods together, each SPEC apart) and one timing,
run on local worker processes (every core by default), in this process (workers = 1), or on a Dask
cluster. Each batch keeps its runs' samples (record=True): the metrics are then those of the
samples' path, as `qcsim run --config` computes them, bit for bit (a batch is its single runs, bit
for bit). The running sums of sweeps (record=False) agree only to rounding (~1e-15), so they are
not used here; keeping the samples costs about 20 floats a control period a run (0.4 MB for 25 s)
and the trajectories travel back from the workers, which the recordings need anyway. Runs on the
paper's roads wait for their calibration (qcsim.studies.benchmark.scenarios.calibrate), done in this
process while the other batches run.

Writes into DIR (atomically, qcsim.outputs.folders): leaderboard.csv, leaderboard.json,
leaderboard.md, pareto_comfort_road_holding.png and pareto_comfort_travel.png (and .svg), one
Rerun recording per scenario group (benchmark_GROUP.rrd, a tab per scenario) and settings/.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import importlib.metadata
import os
import time

from qcsim.errors import QcsimInputError
from qcsim.sim import plugins
from qcsim.sim.threads import available_cores
from qcsim.sim.config import METHODS
from qcsim.studies.benchmark import ranking
from qcsim.studies.benchmark.scenarios import calibrate, choose, load_scenarios, merged

SHIPPED_MODULE = "qcsim.controllers.literature"
OUTPUT_NAMES = ("leaderboard.csv", "leaderboard.json", "leaderboard.md", "settings",
                *[f"pareto_{name}.{ext}" for name in ranking.PARETO for ext in ("png", "svg")])
BATCH_SIZE = 16  # runs per batch: enough to share a road's evaluation, small enough to spread over cores


@dataclasses.dataclass(frozen=True)
class Contender:
    """A controller of the benchmark: its name (the leaderboard's, a settings file's), its method
    letter or SPEC, and where it comes from (built-in, shipped, yours)."""

    name: str
    spec: str
    source: str


def shipped_controllers() -> list[str]:
    """The entry-point names of the controllers that ship with qcsim (group qcsim.controllers, module
    in qcsim.controllers.literature), by name: found now, so a merged or installed one is included."""
    found = importlib.metadata.entry_points(group=plugins.ENTRY_POINT_GROUP)
    return sorted({ep.name for ep in found
                   if ep.module == SHIPPED_MODULE or ep.module.startswith(SHIPPED_MODULE + ".")})


def contenders(methods=METHODS, controllers=(), *, shipped: bool = True) -> list[Contender]:
    """The built-in methods, the shipped controllers and the user's (SPECs, or factories from
    Python), each loaded; names distinct (ignoring case: they name files)."""
    if isinstance(methods, str):
        methods = [m.strip() for m in methods.split(",") if m.strip()]
    if not isinstance(methods, (list, tuple)):
        raise QcsimInputError("methods", methods, "method letters: a list, or text such as \"A,B,C,D\"")
    if not isinstance(controllers, (list, tuple)):
        raise QcsimInputError("controllers", controllers, "a list of factories or SPECs")
    for m in methods:
        if m not in METHODS:
            raise QcsimInputError("--method", m, "letters of " + ", ".join(METHODS) + ", comma-separated")
    out = [Contender(m, m, "built-in") for m in dict.fromkeys(methods)]
    if shipped:
        out += [Contender(name, plugins.normalise(name), "shipped") for name in shipped_controllers()]
    for given in controllers:
        spec = plugins.normalise(plugins.spec_of(given))
        if any(c.spec == spec for c in out):
            continue  # a shipped controller named again
        out.append(Contender(plugins.label(spec), spec, "yours"))
    names = [c.name.lower() for c in out]
    if len(set(names)) != len(names):
        twice = next(c.name for c in out if names.count(c.name.lower()) > 1)
        raise QcsimInputError("--controller", twice, "controllers whose names differ (ignoring case) from each "
                                                     "other's and from A, B, C, D (each names a settings file)")
    if not out:
        raise QcsimInputError("--method", ",".join(methods), "at least one controller")
    return out


def _run_texts(texts: list[str], nthread: int) -> list:
    """Worker: runs from settings files' texts (TOML, as `qcsim run --config` reads them) as one
    batch; their RunResults (module-level: picklable for processes and Dask)."""
    import tomllib

    from qcsim.sim.batch import run_batch
    from qcsim.sim.config import build_config, checked_tables

    configs = [build_config(checked_tables(tomllib.loads(text))) for text in texts]
    return run_batch(configs, nthread=nthread, record=True)


def _timing(config) -> tuple:
    return (config.duration_s, config.rig.timestep_s, config.rig.control_period_s, config.rig.delay_periods)


def _settings_text(scenario, contender):
    """The effective settings of one run as a settings file's text, and its RunConfig (checked)."""
    from qcsim.outputs.toml_writer import to_toml
    from qcsim.sim.config import build_config, settings_tables

    config = build_config(scenario.config_tables(contender.spec))
    text = to_toml(settings_tables(config), f"{contender.name} on the {scenario.name} scenario of `qcsim benchmark`: "
                                            "`qcsim run --config` on this file reruns it exactly.")
    return text, config


def _batches(jobs, batch_size: int) -> list[list]:
    """jobs [(key, text, config)] → batches of one kind (built-in methods, or one SPEC) and one timing."""
    kinds: dict = {}
    for job in jobs:
        config = job[2]
        kinds.setdefault(("" if config.builtin else config.method, _timing(config)), []).append(job)
    return [members[i:i + batch_size] for members in kinds.values() for i in range(0, len(members), batch_size)]


def benchmark(out_dir, *, methods=METHODS, controllers=(), quick: bool = False, scenarios_file=None, only=(),
              shipped: bool = True, workers: int | None = None, executor=None, batch_size: int = BATCH_SIZE,
              command_line=None, progress: bool = True) -> dict:
    """Run the benchmark and write DIR; returns the leaderboard document (leaderboard.json).

    methods: built-in method letters (a list, or "A,B,C,D"); controllers: the user's SPECs or
    factories; shipped: include the controllers that ship with qcsim; quick: the --quick set;
    scenarios_file: a file of the user's scenarios, beside the built-in ones; only: scenario or
    group names to keep; workers: local processes (default: every core; 1 runs here); executor: a
    concurrent.futures executor instead (a Dask client's). Everything is checked before any run.
    """
    from qcsim.outputs.folders import check_output_dir

    t_start = time.perf_counter()
    who = contenders(methods, controllers, shipped=shipped)
    chosen = _scenarios(scenarios_file, quick=quick, only=only)
    if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
        raise QcsimInputError("batch_size", batch_size, "a whole number >= 1")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise QcsimInputError("--workers", workers, "a whole number >= 1")
    ready = [s for s in chosen if s.calibrated is None]
    jobs = [((s.name, c.name), *_settings_text(s, c)) for s in ready for c in who]  # every run checked now
    groups = list(dict.fromkeys(s.group for s in chosen))
    names = (*OUTPUT_NAMES, *[f"benchmark_{g}.rrd" for g in groups])
    target = check_output_dir(out_dir, command="benchmark", names=names)
    try:
        results, calibrations, chosen = _run_all(chosen, who, jobs, workers=workers, executor=executor,
                                                 batch_size=batch_size, progress=progress)
        document = _document(chosen, who, results, calibrations, quick=quick,
                             seconds=time.perf_counter() - t_start)
        _write(target, document, results, chosen, who, command_line)
    finally:
        target.release()
    return document


def _scenarios(scenarios_file, *, quick: bool, only) -> list:
    builtin = load_scenarios()
    yours = load_scenarios(scenarios_file) if scenarios_file is not None else []
    if isinstance(only, str):
        only = [only]
    if not isinstance(only, (list, tuple)) or not all(isinstance(o, str) for o in only):
        raise QcsimInputError("only", only, "scenario or group names (a list of text)")
    return choose(merged(builtin, yours), quick=quick, only=list(only))


def _run_all(chosen, who, jobs, *, workers, executor, batch_size, progress):
    """Every run: the scenarios that need no calibration first (on the workers), the calibration
    here meanwhile, then the paper roads' runs. Returns ({(scenario, controller): (text, result)},
    calibrations, the scenarios with their calibrated roads)."""
    from tqdm import tqdm

    from qcsim.lifetime import close_workers, signals_held, worker_started
    from qcsim.outputs.terminal import show_progress

    workers = workers or available_cores()  # the cores this process may use (its affinity)
    own = executor is None and workers > 1
    if own:
        executor = concurrent.futures.ProcessPoolExecutor(max_workers=workers, initializer=worker_started,
                                                           initargs=(os.getpid(),))
    nthread = 1 if executor is not None else 2
    total = len(chosen) * len(who)
    bar = tqdm(total=total, desc="benchmark", disable=not (progress and show_progress()))
    results: dict = {}
    futures: dict = {}
    interrupted = False

    def submit(batch):
        texts = [text for _, text, _ in batch]
        if executor is None:
            _take(batch, _run_texts(texts, nthread))
        else:
            with signals_held():  # local workers are forked here
                futures[executor.submit(_run_texts, texts, nthread)] = batch

    def _take(batch, out):
        for (key, text, _), result in zip(batch, out, strict=True):
            results[key] = (text, result)
        bar.update(len(batch))

    try:
        for batch in _batches(jobs, batch_size):
            submit(batch)
        chosen, calibrations = calibrate(chosen, nthread=1 if futures else 2)
        late = [((s.name, c.name), *_settings_text(s, c)) for s in chosen if s.calibrated for c in who]
        for batch in _batches(late, batch_size):
            submit(batch)
        for future in concurrent.futures.as_completed(futures):
            _take(futures[future], future.result())
    except KeyboardInterrupt:
        interrupted = True
        raise
    finally:
        bar.close()
        if own:
            close_workers(executor, interrupted=interrupted)
    return results, calibrations, chosen


def _row(scenario, contender, result) -> dict:
    from qcsim.sim.config import result_warnings, warnings_for
    from qcsim.sim.metrics import METRICS

    by_name = {m.name: m for m in METRICS}
    m = result.metrics
    return {"controller": contender.name, "scenario": scenario.name, "group": scenario.group,
            "scores": {name: by_name[name].value(m) for name in ranking.SCORES},
            "diverged": m["diverged"], "diverged_at_s": m["diverged_at_s"], "diverged_reason": m["diverged_reason"],
            "warnings": warnings_for(result.config) + result_warnings(result.config, m)}


def _document(chosen, who, results, calibrations, *, quick, seconds) -> dict:
    """leaderboard.json: what ran, every run's scores, the ranking and the Pareto points."""
    from qcsim.sim.metrics import METRICS

    units = {m.name: m.unit for m in METRICS}
    rows = [_row(s, c, results[s.name, c.name][1]) for s in chosen for c in who]
    names = [c.name for c in who]
    groups = {s.name: s.group for s in chosen}
    pareto = {}
    for figure, (x, y) in ranking.PARETO.items():
        pareto[figure] = {}
        for group in dict.fromkeys(groups.values()):
            scenarios = [s for s, g in groups.items() if g == group]
            points = ranking.pareto_points(rows, names, scenarios, x, y)
            pareto[figure][group] = {"x": x, "y": y, "points": {c: list(p) for c, p in points.items()},
                                     "front": ranking.pareto_front(points),
                                     "left_out": [c for c in names if c not in points]}
    return {"quick": quick, "seconds": seconds,
            "controllers": [dataclasses.asdict(c) for c in who],
            "scenarios": {s.name: {"group": s.group, "quick": s.quick, "source": s.source,
                                   "road": results[s.name, who[0].name][1].config.make_road().label(),
                                   "settings": f"settings/{s.name}"} for s in chosen},
            "calibration": calibrations, "scores": list(ranking.SCORES), "units": units,
            "criteria": [list(c) for c in ranking.CRITERIA], "runs": rows,
            "ranking": ranking.ranking(rows, names, groups), "pareto": pareto}


PARETO_TITLES = {"comfort_road_holding": ("comfort against road holding", "a_w (m/s²), geometric mean",
                                          "dynamic tyre load ratio, geometric mean"),
                 "comfort_travel": ("comfort against travel", "a_w (m/s²), geometric mean",
                                    "suspension RMS (m), geometric mean")}


def _write(target, document, results, chosen, who, command_line) -> None:
    """Every file, through the output folder's temporary folder (complete, or nothing)."""
    from qcsim.outputs import benchmark as writers
    from qcsim.outputs.folders import output_dir
    from qcsim.outputs.recording import Recording, record

    with output_dir(target, extra={"command_line": command_line}) as tmp:
        for s in chosen:
            (tmp / "settings" / s.name).mkdir(parents=True)
            for c in who:
                (tmp / "settings" / s.name / f"{c.name}.toml").write_text(results[s.name, c.name][0])
        writers.write_leaderboard_csv(tmp / "leaderboard.csv", ranking.long_rows(document["runs"]))
        writers.write_leaderboard_json(tmp / "leaderboard.json", document)
        writers.write_leaderboard_markdown(tmp / "leaderboard.md", document)
        for figure, panels in document["pareto"].items():
            title, x_label, y_label = PARETO_TITLES[figure]
            writers.pareto_figure({g: {**p, "points": {c: tuple(v) for c, v in p["points"].items()}}
                                   for g, p in panels.items()}, tmp / f"pareto_{figure}.png",
                                  x_label=x_label, y_label=y_label, title=f"Benchmark: {title}")
        for group in dict.fromkeys(s.group for s in chosen):
            recording = Recording(rrd_path=tmp / f"benchmark_{group}.rrd", application_id="qcsim-benchmark")
            try:
                record({f"{s.name}/": [results[s.name, c.name][1] for c in who] for s in chosen if s.group == group},
                       recording)
            finally:
                recording.close()
