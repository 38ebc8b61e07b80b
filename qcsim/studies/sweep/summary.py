"""A sweep's results read back: complete rows only, statistics per method, box plots (the Parquet
copy: qcsim.outputs.tables)."""

from __future__ import annotations

import csv
import pathlib

import numpy as np

from typing import TYPE_CHECKING

from qcsim.sim.metrics import BRIEF_METRICS

if TYPE_CHECKING:
    from qcsim.studies.sweep.plan import SweepPlan

def valid_rows(results_csv: pathlib.Path, plan: SweepPlan | None) -> tuple[list, list[dict]]:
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
                    for key in _metric_columns(header):
                        float(row[key])
            except (KeyError, TypeError, ValueError):
                continue
            if complete and row_id not in seen and (ids is None or row_id in ids):
                seen.add(row_id)
                rows.append(row)
    return header, rows

def _metric_columns(header) -> list[str]:
    """The metric columns of a results.csv header: every brief metric's (qcsim.sim.metrics), then the
    users' metrics' (the columns after them)."""
    names = [m.name for m in BRIEF_METRICS]
    header = list(header)
    last = header.index(names[-1]) if names[-1] in header else len(header)
    return names + header[last + 1:]


def _read(results_csv):
    """Rows sorted by row id: batches finish in any order, the statistics must not depend on it."""
    return sorted(valid_rows(pathlib.Path(results_csv), None)[1], key=lambda r: int(r["row"]))

def summarise(results_csv) -> dict:
    """Per method (run.method, else "all"): rows, diverged, and mean, std, worst (max) of every metric
    column (the brief metrics of qcsim.sim.metrics.METRICS: each RMS, J, the ISO 2631-1 a_w and VDV)."""
    header, rows = valid_rows(pathlib.Path(results_csv), None)
    rows = sorted(rows, key=lambda r: int(r["row"]))  # as _read: the statistics must not depend on the order
    groups: dict[str, list] = {}
    for r in rows:
        groups.setdefault(r.get("run.method") or "all", []).append(r)
    summary = {"rows": len(rows), "by_method": {}}
    for method, members in sorted(groups.items()):
        ok = [r for r in members if r["diverged"] == "False"]
        stats = {"rows": len(members), "diverged": len(members) - len(ok)}
        for key in _metric_columns(header):
            values = np.array([float(r[key]) for r in ok])
            stats[key] = ({"mean": float(values.mean()), "std": float(values.std()), "worst": float(values.max())}
                          if len(values) else None)
        summary["by_method"][method] = stats
    return summary

def plot_distributions(results_csv, path) -> None:
    """Box plots of body-acceleration RMS and J per method (diverged rows left out)."""
    from qcsim.outputs.figures import new_figure

    rows = [r for r in _read(results_csv) if r["diverged"] == "False"]
    groups: dict[str, list] = {}
    for r in rows:
        groups.setdefault(r.get("run.method") or "all", []).append(r)
    names = sorted(groups)
    fig = new_figure(figsize=(9, 3.6))
    axes = fig.subplots(1, 2)
    for ax, key, label in ((axes[0], "rms_acc_z1", "body acceleration RMS [m/s²]"), (axes[1], "J", "J (eq. 8)")):
        if names:  # none when every row failed or diverged: empty axes, not an error
            ax.boxplot([[float(r[key]) for r in groups[n]] for n in names], tick_labels=names)
        ax.set_ylabel(label)
        ax.set_xlabel("method")
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"distribution over {len(rows)} rows")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
