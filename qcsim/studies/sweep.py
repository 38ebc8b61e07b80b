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
run again. sweep.toml is the sweep file as given, so `qcsim sweep --config sweep.toml` reruns it.
"""

from __future__ import annotations

import concurrent.futures
import csv
import dataclasses
import hashlib
import itertools
import json
import math
import os
import pathlib
import sys

import numpy as np

from qcsim.sim.config import build_config, parse_toml
from qcsim.errors import QcsimInputError
from qcsim.sim.metrics import RMS_COLUMNS
from qcsim.outputs.folders import MANIFEST, OutputDir, check_output_dir, manifest_document, write_json_atomic

TABLES = ("run", "road", "rig", "controller", "noise")
RESULT_FIELDS = ("diverged", "diverged_at_s", "diverged_reason", *[f"rms_{k}" for k in RMS_COLUMNS], "J")
OUTPUT_NAMES = ("results.csv", "failures.csv", "results.parquet", "summary.json", "distribution.png", "sweep.toml")


@dataclasses.dataclass(frozen=True)
class SweepPlan:
    base: dict
    rows: list          # [(row_id, {path: value})]
    setting_paths: tuple
    batch_size: int
    nthread: int
    text: str = ""      # the sweep file as given

    @property
    def fingerprint(self) -> str:
        """SHA-256 of the expanded plan: the base run and every row's settings (the batching aside)."""
        doc = json.dumps({"base": self.base, "rows": self.rows}, sort_keys=True, default=repr)
        return hashlib.sha256(doc.encode()).hexdigest()


def _split(path: str):
    table, _, field = path.partition(".")
    if table not in TABLES or not field:
        raise QcsimInputError("setting", path, "TABLE.FIELD with TABLE one of " + ", ".join(TABLES))
    return table, field


def _config_for(base: dict, settings: dict):
    tables = {t: dict(base.get(t, {})) for t in TABLES}
    for path, value in settings.items():
        table, field = _split(path)
        tables[table][field] = value
    return build_config(tables)


def load_plan(path) -> SweepPlan:
    """Parse and validate a sweep file completely (every row's config is built) before any run."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise QcsimInputError("config", str(path), "an existing sweep TOML file")
    data = parse_toml(path, "config")
    for key in data:
        if key not in ("base", "grid", "random", "sweep"):
            raise QcsimInputError(f"sweep.{key}", data[key], "tables [base], [grid], [random], [sweep]")
    base = data.get("base", {})
    grid = data.get("grid", {})
    for name, table in (("base", base), ("grid", grid), ("random", data.get("random", {})),
                        ("sweep", data.get("sweep", {}))):
        if not isinstance(table, dict):
            raise QcsimInputError(f"sweep.{name}", table, f"a table [{name}]")
    for table, values in base.items():
        if table not in TABLES or not isinstance(values, dict):
            raise QcsimInputError(f"base.{table}", values, "tables " + ", ".join(TABLES))
    for setting, values in grid.items():
        _split(setting)
        if not isinstance(values, list) or not values:
            raise QcsimInputError(f"grid.{setting}", values, "a non-empty list of values")
    random_table = dict(data.get("random", {}))
    samples = random_table.pop("samples", 1 if not random_table or random_table.keys() <= {"seed"} else None)
    seed = random_table.pop("seed", 0)
    if samples is None or isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise QcsimInputError("random.samples", samples, "a whole number >= 1")
    rng = np.random.default_rng(seed)
    base_config = _config_for(base, {})
    draws = {}
    for setting, spec in random_table.items():
        draws[setting] = _draw(setting, spec, samples, rng, _base_value(base_config, *_split(setting)))
    sweep = data.get("sweep", {})
    batch_size, nthread = sweep.get("batch_size", 100), sweep.get("nthread", 1)
    for name, value in (("sweep.batch_size", batch_size), ("sweep.nthread", nthread)):
        if isinstance(value, bool) or not isinstance(value, int) or value < (1 if "batch" in name else 0):
            raise QcsimInputError(name, value, "a whole number >= 1" if "batch" in name else "a whole number >= 0")
    paths = tuple(grid) + tuple(draws)
    rows = []
    for point in itertools.product(*grid.values()) if grid else [()]:
        for i in range(samples):
            settings = dict(zip(grid, point))
            settings.update({k: v[i] for k, v in draws.items()})
            rows.append((len(rows), settings))
    timing = None
    for row_id, settings in rows:  # every row must be a valid run, and batchable
        config = _config_for(base, settings)
        key = (config.duration_s, config.rig.timestep_s, config.rig.control_period_s, config.rig.delay_periods)
        if config.plant != "3dof":
            raise QcsimInputError("run.plant", config.plant, "3dof in sweeps (they run in batches)")
        if timing not in (None, key):
            raise QcsimInputError("sweep", "timing", "one duration, timestep, control period and delay for all rows")
        timing = key
    return SweepPlan(base, rows, paths, batch_size, nthread, path.read_text())


def _base_value(config, table, field):
    """The base run's value of a setting (given in [base] or a default), for relative draws."""
    if table == "road":
        return getattr(config.make_road(), field, None)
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
            or not all(isinstance(b, (int, float)) and math.isfinite(b) for b in bounds) or not bounds[0] < bounds[1]):
        raise QcsimInputError(f"random.{setting}", spec, "uniform or integers with [low, high], low < high, finite")
    if kind == "integers":
        return [int(v) for v in rng.integers(int(bounds[0]), int(bounds[1]), n)]
    values = rng.uniform(bounds[0], bounds[1], n)
    if spec.get("relative"):
        if not isinstance(base_value, (int, float)) or isinstance(base_value, bool):
            raise QcsimInputError(f"random.{setting}", spec, "relative = true needs a numeric base value")
        values = values * base_value
    return [float(v) for v in values]


def _run_rows(base: dict, rows: list, nthread: int) -> list[dict]:
    """Worker: one batch of rows → their result dicts (module-level: picklable for processes and Dask)."""
    from qcsim.sim.batch import run_batch

    configs = [_config_for(base, settings) for _, settings in rows]
    out = []
    for (row_id, settings), result in zip(rows, run_batch(configs, nthread=nthread, record=False)):
        m = result.metrics
        out.append({"row": row_id, **settings, "diverged": m["diverged"], "diverged_at_s": m["diverged_at_s"],
                    "diverged_reason": m["diverged_reason"],
                    **{f"rms_{k}": v for k, v in m["rms"].items()}, "J": m["J"]})
    return out


def _valid_rows(results_csv: pathlib.Path, plan: SweepPlan | None) -> tuple[list, list[dict]]:
    """(header, rows) of results.csv keeping only complete rows: every field present, a row id of
    the plan seen once, and metrics that parse (a line cut short by a kill is dropped)."""
    if not results_csv.is_file():
        return [], []
    ids = None if plan is None else {r[0] for r in plan.rows}
    with results_csv.open(newline="") as f:
        reader = csv.DictReader(f)
        header = list(reader.fieldnames or [])
        rows, seen = [], set()
        for row in reader:
            try:
                row_id = int(row["row"])
                complete = None not in row.values() and None not in row and row["diverged"] in ("True", "False")
                if complete and row["diverged"] == "False":
                    for key in ("J", *[f"rms_{k}" for k in RMS_COLUMNS]):
                        float(row[key])
            except (KeyError, TypeError, ValueError):
                continue
            if complete and row_id not in seen and (ids is None or row_id in ids):
                seen.add(row_id)
                rows.append(row)
    return header, rows


def completed_rows(results_csv: pathlib.Path, plan: SweepPlan | None = None) -> set[int]:
    return {int(r["row"]) for r in _valid_rows(results_csv, plan)[1]}


def prepare_sweep(plan: SweepPlan, out_dir, *, resume: bool = False) -> OutputDir:
    """Check the sweep's folder before any run: new, empty, or this sweep's own (module docstring)."""
    if isinstance(out_dir, OutputDir):
        return out_dir
    target = check_output_dir(out_dir, command="sweep", names=OUTPUT_NAMES)
    manifest = target.manifest
    if manifest is None:
        return target
    if manifest.get("command") != "sweep":
        raise QcsimInputError("--out", str(target.path), f"a sweep's folder (this one was written by "
                                                         f"`qcsim {manifest.get('command')}`); nothing was changed")
    if "results.csv" in target.previous and not resume:
        raise QcsimInputError("--out", str(target.path), "a folder without a sweep's results, or --resume to "
                                                         "continue it; nothing was changed")
    if resume and manifest.get("plan_fingerprint") != plan.fingerprint:
        raise QcsimInputError("--resume", str(target.path), "the same sweep plan as the folder's (the sweep file "
                                                            "changed: other rows, settings or draws); nothing "
                                                            "was changed")
    return target


def run_sweep(plan: SweepPlan, out_dir, *, executor=None, workers: int | None = None, resume: bool = False,
              progress: bool = True, command_line=None) -> dict:
    """Run the plan's rows in batches; results stream into out_dir/results.csv. Returns the summary.

    out_dir: a path (checked by `prepare_sweep`) or the OutputDir it returned.
    """
    from tqdm import tqdm

    target = prepare_sweep(plan, out_dir, resume=resume)
    out = target.path
    results_csv, failures_csv = out / "results.csv", out / "failures.csv"
    fields = ["row", *plan.setting_paths, *RESULT_FIELDS]
    extra = {"command_line": command_line, "plan_fingerprint": plan.fingerprint}
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / MANIFEST, manifest_document(target, {*target.previous, "results.csv", "sweep.toml"},
                                                        complete=False, extra=extra))
    _write_text_atomic(out / "sweep.toml", plan.text)
    header, kept = _valid_rows(results_csv, plan)
    if header != fields:
        kept = []
    if not results_csv.exists() or header != fields or len(kept) != _data_lines(results_csv):
        _rewrite_csv(results_csv, fields, kept)  # drop rows cut short, keep the complete ones
    done = {int(r["row"]) for r in kept}
    todo = [r for r in plan.rows if r[0] not in done]
    batches = [todo[i:i + plan.batch_size] for i in range(0, len(todo), plan.batch_size)]
    own = executor is None
    if own:
        executor = concurrent.futures.ProcessPoolExecutor(max_workers=workers or 1, initializer=_ignore_sigint)
    failures = []
    bar = tqdm(total=len(plan.rows), initial=len(done), desc="sweep", disable=not (progress and sys.stderr.isatty()))
    interrupted = False
    try:
        with results_csv.open("a", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=fields)
            futures = {executor.submit(_run_rows, plan.base, batch, plan.nthread): batch for batch in batches}
            for future in concurrent.futures.as_completed(futures):
                batch = futures[future]
                try:
                    rows = future.result()
                except Exception as e:  # a failed batch: name its rows, keep going
                    failures += [(row_id, f"{type(e).__name__}: {e}") for row_id, _ in batch]
                    bar.update(len(batch))
                    continue
                for row in rows:
                    writer.writerow({k: ("" if row.get(k) is None else row.get(k)) for k in fields})
                f.flush()
                os.fsync(f.fileno())
                bar.update(len(rows))
    except KeyboardInterrupt:
        interrupted = True
        raise
    finally:
        bar.close()
        if own:
            if interrupted:  # stop now: running batches are lost either way, completed rows are on disk
                for process in list((getattr(executor, "_processes", None) or {}).values()):
                    process.terminate()
            executor.shutdown(wait=not interrupted, cancel_futures=True)
    if failures:
        tmp = out / ".failures.csv.tmp"
        with tmp.open("w", newline="") as f:
            csv.writer(f).writerows([("row", "error"), *failures])
        os.replace(tmp, failures_csv)
    elif "failures.csv" in target.previous:
        failures_csv.unlink(missing_ok=True)  # qcsim's own, from an earlier try: every row has now completed
    summary = summarise(results_csv)
    summary["failed_rows"] = [row for row, _ in failures]
    write_json_atomic(out / "summary.json", summary)
    _write_parquet(results_csv, out / "results.parquet")
    plot_distributions(results_csv, out / "distribution.png")
    files = ["results.csv", "sweep.toml", "summary.json", "results.parquet", "distribution.png"]
    files += ["failures.csv"] if failures else []
    write_json_atomic(out / MANIFEST, manifest_document(target, files, complete=True, extra=extra))
    return summary


def _ignore_sigint() -> None:
    """Worker processes leave Ctrl-C to the parent, which stops them (no traceback from each)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _data_lines(path: pathlib.Path) -> int:
    with path.open(newline="") as f:
        return max(0, sum(1 for _ in csv.reader(f)) - 1)


def _rewrite_csv(path: pathlib.Path, fields, rows) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    with tmp.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)
    os.replace(tmp, path)


def _write_text_atomic(path: pathlib.Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def _read(results_csv):
    """Rows sorted by row id: batches finish in any order, the statistics must not depend on it."""
    return sorted(_valid_rows(pathlib.Path(results_csv), None)[1], key=lambda r: int(r["row"]))


def summarise(results_csv) -> dict:
    """Per method (run.method, else "all"): rows, diverged, and mean, std, worst (max) of J and each RMS."""
    rows = _read(results_csv)
    groups: dict[str, list] = {}
    for r in rows:
        groups.setdefault(r.get("run.method") or "all", []).append(r)
    summary = {"rows": len(rows), "by_method": {}}
    for method, members in sorted(groups.items()):
        ok = [r for r in members if r["diverged"] == "False"]
        stats = {"rows": len(members), "diverged": len(members) - len(ok)}
        for key in ("J", *[f"rms_{k}" for k in RMS_COLUMNS]):
            values = np.array([float(r[key]) for r in ok])
            stats[key] = ({"mean": float(values.mean()), "std": float(values.std()), "worst": float(values.max())}
                          if len(values) else None)
        summary["by_method"][method] = stats
    return summary


def _write_parquet(results_csv, path):
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    pq.write_table(pacsv.read_csv(results_csv), path)


def plot_distributions(results_csv, path) -> None:
    """Box plots of body-acceleration RMS and J per method (diverged rows left out)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in _read(results_csv) if r["diverged"] == "False"]
    groups: dict[str, list] = {}
    for r in rows:
        groups.setdefault(r.get("run.method") or "all", []).append(r)
    names = sorted(groups)
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6))
    for ax, key, label in ((axes[0], "rms_acc_z1", "body acceleration RMS [m/s²]"), (axes[1], "J", "J (eq. 8)")):
        ax.boxplot([[float(r[key]) for r in groups[n]] for n in names], tick_labels=names)
        ax.set_ylabel(label)
        ax.set_xlabel("method")
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"distribution over {len(rows)} rows")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
