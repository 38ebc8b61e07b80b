"""Tables 1-2: the paper's numbers beside the simulation's (Paper, Sim, ratio), as JSON, CSV, Markdown."""

from __future__ import annotations

import csv

from qcsim.outputs.folders import write_json
from qcsim.controllers.methods import LETTERS as METHODS
from qcsim.sim.metrics import METRICS
from qcsim.studies import paper
from qcsim.studies.reproduce.spec import ROADS

# ISO 2631-1 comfort rows after the paper's (qcsim.sim.comfort; the paper has no such numbers).
COMFORT_ROWS = {"a_w": "a_w_m_per_s2", "vdv": "vdv_m_per_s1_75"}
ROWS = (*paper.ROWS, *COMFORT_ROWS)
METRIC_BY_NAME = {m.name: m for m in METRICS}
ROW_LABELS = {**paper.ROW_LABELS, "a_w": "a_w ISO 2631-1 Wk-weighted z̈1 [m/s²]", "vdv": "VDV ISO 2631-1 [m/s^1.75]"}


# Each table row's metric (qcsim.sim.metrics.METRICS, by name).
ROW_METRICS = {**{row: "J" if row == "J" else f"rms_{row}" for row in paper.ROWS},
               **{row: f"iso2631_{key}" for row, key in COMFORT_ROWS.items()}}


def _sim_value(result, row):
    return METRIC_BY_NAME[ROW_METRICS[row]].value(result.metrics)

def table_rows(road_name: str, results: dict) -> list[dict]:
    """One dict per (row, method): Paper, Sim, ratio Sim/Paper, with labels. `results` holds the
    paper's methods A-D and any user controllers (by label; no Paper value: "—")."""
    published = ROADS[road_name]["paper"]
    rows = []
    for row in ROWS:
        for method in [*METHODS, *(m for m in results if m not in METHODS)]:
            p = published.get(method, {}).get(row)
            sim = None if results[method].metrics["diverged"] else _sim_value(results[method], row)
            entry = {"row": row, "method": method, "paper": p, "sim": sim,
                     "ratio": (sim / p) if (p not in (None, 0) and sim is not None) else None,
                     "paper_label": "Paper" if p is not None else "—", "sim_label": "Sim", "note": ""}
            if road_name == "sine" and method == "C" and row == "susp":
                assumed = paper.TABLE_1_C_SUSP_ASSUMED
                entry.update(assumed=assumed, ratio_assumed=sim / assumed if sim is not None else None,
                             note="Paper prints 1.89e-2, inconsistent with its J; Assumed 1.89e-3")
            rows.append(entry)
    return rows

def _fmt(v):
    return "—" if v is None else f"{v:.3g}"

def write_tables(folder, road_name, rows, road_settings):
    spec = ROADS[road_name]
    base = folder / spec["file"]
    write_json(base.with_suffix(".json"), {"table": spec["table"], "road": road_settings, "rows": rows})
    fields = ["row", "method", "paper", "sim", "ratio", "paper_label", "sim_label", "assumed", "ratio_assumed", "note"]
    with open(base.with_suffix(".csv"), "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        for entry in rows:
            writer.writerow({k: ("" if entry.get(k) is None else entry.get(k, "")) for k in fields})
    base.with_suffix(".md").write_text(tables_markdown(road_name, rows) + "\n")

def tables_markdown(road_name, rows) -> str:
    spec = ROADS[road_name]
    by = {(e["row"], e["method"]): e for e in rows}
    methods = list(dict.fromkeys(e["method"] for e in rows))
    head = "| row | " + " | ".join(f"{m} Paper | {m} Sim | {m} ratio" for m in methods) + " |"
    lines = [f"**{spec['table']}** ({road_name} road): RMS over the window, SI units. "
             "Paper = the paper's Table; Sim = this simulation; ratio = Sim/Paper.", "", head,
             "|" + "---|" * (1 + 3 * len(methods))]
    for row in ROWS:
        cells = []
        for m in methods:
            e = by[row, m]
            paper_cell = _fmt(e["paper"])
            ratio_cell = _fmt(e["ratio"])
            if "assumed" in e:
                paper_cell += f" (Assumed {e['assumed']:.3g})"
                ratio_cell += f" ({_fmt(e['ratio_assumed'])})"
            cells += [paper_cell, _fmt(e["sim"]), ratio_cell]
        lines.append(f"| {ROW_LABELS[row]} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
