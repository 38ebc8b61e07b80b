"""Running a sweep's plan: batches on local processes or Dask, rows streamed to results.csv, the
folder's manifest and fingerprint, resume, failures, Ctrl-C (the file format: qcsim.studies.sweep.plan)."""

from __future__ import annotations

import concurrent.futures
import csv
import io
import os
import json
import pathlib

from qcsim.errors import QcsimInputError
from qcsim.lifetime import close_workers, signals_held, worker_started
from qcsim.outputs.terminal import show_progress
from qcsim.outputs.folders import Appender, OutputDir, check_output_dir, output_dir, start_in_place, write_json
from qcsim.sim.metrics import BRIEF_METRICS
from qcsim.studies.sweep.plan import SweepPlan, _config_for, row_options
from qcsim.outputs.tables import write_parquet
from qcsim.studies.sweep.summary import plot_distributions, summarise, valid_rows

# A row's results: the diverged flag, and every brief metric of qcsim.sim.metrics.METRICS by its name.
RESULT_FIELDS = ("diverged", "diverged_at_s", "diverged_reason", *[m.name for m in BRIEF_METRICS])

OUTPUT_NAMES = ("results.csv", "failures.csv", "results.parquet", "summary.json", "distribution.png", "sweep.toml")

def _run_rows(base: dict, rows: list, nthread: int) -> list[dict]:
    """Worker: one batch of rows → their result dicts (module-level: picklable for processes and Dask)."""
    from qcsim.sim.batch import run_batch

    configs = [_config_for(base, settings) for _, settings in rows]
    out = []
    for (row_id, settings), config, result in zip(rows, configs, run_batch(configs, nthread=nthread, record=False),
                                                  strict=True):
        m = result.metrics
        # every option in effect a column (a paper method's row has none: its option cells are empty)
        settings = {k: "" if config.builtin and k.startswith("controller.options") else _cell(v)
                    for k, v in settings.items()}
        options = {k: json.dumps(v) if isinstance(v, list) else _cell(v) for k, v in row_options(config).items()}
        out.append({"row": row_id, **settings, **options, "diverged": m["diverged"],
                    "diverged_at_s": m["diverged_at_s"],
                    "diverged_reason": m["diverged_reason"],
                    **{metric.name: metric.value(m) for metric in BRIEF_METRICS},
                    **(m.get("extra") or {})})  # users' metrics (qcsim.sim.user_code), a column each
    return out

def _cell(value):
    """A results.csv cell: a number, boolean or text as it is, a table as JSON (not a Python repr)."""
    return json.dumps(value) if isinstance(value, dict) else value


def completed_rows(results_csv: pathlib.Path, plan: SweepPlan | None = None) -> set[int]:
    return {int(r["row"]) for r in valid_rows(results_csv, plan)[1]}

def prepare_sweep(plan: SweepPlan, out_dir, *, resume: bool = False) -> OutputDir:
    """Check the sweep's folder before any run and take its lock: new, empty, or this sweep's own
    (module docstring); to resume, its results.csv must be as the sweep left it."""
    if isinstance(out_dir, OutputDir):
        return out_dir
    target = check_output_dir(out_dir, command="sweep", names=OUTPUT_NAMES)
    try:
        _check_sweep_folder(target, plan, resume)
    except BaseException:
        target.release()
        raise
    return target


def _check_sweep_folder(target: OutputDir, plan: SweepPlan, resume: bool) -> None:
    manifest = target.manifest
    if manifest is None:
        return
    if "results.csv" in target.listed and not resume:
        raise QcsimInputError("--out", str(target.path), "a folder without a sweep's results, or --resume to "
                                                         "continue it; nothing was changed")
    if resume and manifest.get("plan_fingerprint") != plan.fingerprint:
        raise QcsimInputError("--resume", str(target.path), "the same sweep plan as the folder's (the sweep file "
                                                            "changed: other rows, settings or draws); nothing "
                                                            "was changed")

def run_sweep(plan: SweepPlan, out_dir, *, executor=None, workers: int | None = None, resume: bool = False,
              progress: bool = True, command_line=None) -> dict:
    """Run the plan's rows in batches; results stream into out_dir/results.csv. Returns the summary.

    out_dir: a path (checked by `prepare_sweep`) or the OutputDir it returned.
    """
    target = prepare_sweep(plan, out_dir, resume=resume)
    try:
        return _run_in(target, plan, executor=executor, workers=workers, progress=progress,
                       extra={"command_line": command_line, "plan_fingerprint": plan.fingerprint})
    finally:
        target.release()


def _run_in(target: OutputDir, plan: SweepPlan, *, executor, workers, progress, extra) -> dict:
    """The sweep in its locked folder: results.csv and sweep.toml in place (a crash keeps every
    completed row), the rest committed at the end."""
    from tqdm import tqdm

    out = target.path
    results_csv = out / "results.csv"
    fields = ["row", *plan.setting_paths, *plan.option_columns, *RESULT_FIELDS]
    header, kept = valid_rows(results_csv, plan) if "results.csv" in target.owned else ([], [])
    done = {int(r["row"]) for r in kept}
    first = []  # rows run here, before the header: they name the users' metrics' columns
    if _config_for(plan.base, {}).metrics:
        if header[:len(fields)] == fields and header[len(fields):]:
            fields = header
        else:  # a new results.csv: its first batch names the columns (a resumed one without them starts over)
            kept, done = [], set()
            first = _run_rows(plan.base, plan.rows[:plan.batch_size], plan.nthread)
            fields += list(dict.fromkeys(k for row in first for k in row if k not in fields))
    if header != fields:
        kept = []
        done = set()
    # The completed rows as a new file (rows cut short by a kill dropped), appended to from here on.
    start_in_place(target, {"results.csv": _csv_text(fields, kept, header=True), "sweep.toml": plan.text},
                   growing=("results.csv",), extra=extra)
    done |= {int(r["row"]) for r in first}
    todo = [r for r in plan.rows if r[0] not in done]
    batches = [todo[i:i + plan.batch_size] for i in range(0, len(todo), plan.batch_size)]
    own = executor is None
    if own:
        executor = concurrent.futures.ProcessPoolExecutor(max_workers=workers or 1, initializer=worker_started,
                                                           initargs=(os.getpid(),))
    failures = []
    bar = tqdm(total=len(plan.rows), initial=len(done), desc="sweep", disable=not (progress and show_progress()))
    interrupted = False
    try:
        with Appender(target, "results.csv", extra=extra) as results:
            if first:
                results.append(_csv_text(fields, [{k: ("" if row.get(k) is None else row.get(k)) for k in fields}
                                                  for row in first]))
                bar.update(len(first))
            with signals_held():  # local workers are forked here
                futures = {executor.submit(_run_rows, plan.base, batch, plan.nthread): batch for batch in batches}
            for future in concurrent.futures.as_completed(futures):
                batch = futures[future]
                try:
                    rows = future.result()
                except Exception as e:  # a failed batch: name its rows, keep going
                    failures += [(row_id, f"{type(e).__name__}: {e}") for row_id, _ in batch]
                    bar.update(len(batch))
                    continue
                results.append(_csv_text(fields, [{k: ("" if row.get(k) is None else row.get(k)) for k in fields}
                                                  for row in rows]))
                bar.update(len(rows))
    except KeyboardInterrupt:
        interrupted = True
        raise
    finally:
        bar.close()
        if own:  # completed rows are on disk already
            close_workers(executor, interrupted=interrupted)
    summary = summarise(results_csv)
    summary["failed_rows"] = [row for row, _ in failures]
    # An earlier try's failures.csv goes with the commit when every row has now completed.
    with output_dir(target, extra=extra, kept=("results.csv", "sweep.toml")) as tmp:
        if failures:
            with (tmp / "failures.csv").open("w", newline="") as f:
                csv.writer(f).writerows([("row", "error"), *failures])
        write_json(tmp / "summary.json", summary)
        write_parquet(results_csv, tmp / "results.parquet")
        plot_distributions(results_csv, tmp / "distribution.png")
    return summary

def _csv_text(fields, rows, *, header: bool = False) -> str:
    out = io.StringIO(newline="")
    writer = csv.DictWriter(out, fieldnames=fields)
    if header:
        writer.writeheader()
    writer.writerows(rows)
    return out.getvalue()
