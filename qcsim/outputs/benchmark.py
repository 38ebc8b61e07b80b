"""The benchmark's files from plain data (qcsim.studies.benchmark makes it): leaderboard.csv (long
form: controller, scenario, metric, value), leaderboard.json, leaderboard.md, and the Pareto
figures (matplotlib, no display: PNG with an SVG beside it), one panel per scenario group with one
point per controller and the front drawn. Written into the command's temporary folder
(qcsim.outputs.folders.output_dir), so they appear complete or not at all."""

from __future__ import annotations

import csv
import math
import pathlib

from qcsim.outputs.figures import new_figure, save, style
from qcsim.outputs.folders import write_json


def _value_text(value) -> str:
    """A value as the Markdown tables show it: 4 significant digits; "—" for none."""
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    return f"{value:.4g}" if isinstance(value, (int, float)) else str(value)


def write_leaderboard_csv(path, rows) -> None:
    """leaderboard.csv: a header, then (controller, scenario, metric, value) rows; floats as repr
    (every bit), booleans true/false, none empty."""
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(("controller", "scenario", "metric", "value"))
        for controller, scenario, metric, value in rows:
            text = ("" if value is None else "true" if value is True else "false" if value is False
                    else repr(float(value)) if isinstance(value, (int, float)) else str(value))
            writer.writerow((controller, scenario, metric, text))


def write_leaderboard_json(path, document: dict) -> None:
    """leaderboard.json: the document as it is (JSON null for a diverged run's scores)."""
    write_json(path, document)


def leaderboard_markdown(document: dict) -> str:
    """leaderboard.md: the overall ranking, each group's, the divergences, every run's scores per group."""
    ranking = document["ranking"]
    criteria = document["criteria"]
    lines = ["# Suspension benchmark", "",
             f"{len(document['controllers'])} controllers on {len(document['scenarios'])} scenarios"
             f"{' (the --quick set)' if document.get('quick') else ''}; "
             f"{document['seconds']:.1f} s.", "", "## Ranking rule", "", ranking["rule"], "", "## Overall", "",
             "| place | controller | score (mean rank) |", "|---|---|---|"]
    lines += [f"| {p['place']} | {p['controller']} | {p['score']:.3f} |" for p in ranking["overall"]]
    for group, entry in ranking["groups"].items():
        lines += ["", f"## Group {group}", "", "Scenarios: " + ", ".join(entry["scenarios"]) + ".", "",
                  "| place | controller | score | " + " | ".join(f"mean rank: {c}" for c, _ in criteria)
                  + " | diverged in |", "|---|---|---|" + "---|" * len(criteria) + "---|"]
        for p in entry["places"]:
            lines.append(f"| {p['place']} | {p['controller']} | {p['score']:.3f} | "
                         + " | ".join(f"{p['mean_ranks'][c]:.2f}" for c, _ in criteria)
                         + f" | {', '.join(p['diverged_in']) or '—'} |")
    diverged = [r for r in document["runs"] if r["diverged"]]
    lines += ["", "## Divergences", ""]
    if diverged:
        lines += ["| controller | scenario | at (s) | why |", "|---|---|---|---|"]
        lines += [f"| {r['controller']} | {r['scenario']} | {_value_text(r['diverged_at_s'])} | "
                  f"{(r['diverged_reason'] or '').replace('|', '/')} |" for r in diverged]
    else:
        lines.append("None: every run finished.")
    units = document["units"]
    for group, entry in ranking["groups"].items():
        lines += ["", f"## Scores: {group}", "",
                  "| scenario | controller | " + " | ".join(f"{m} ({units[m]})" for m in document["scores"]) + " |",
                  "|---|---|" + "---|" * len(document["scores"])]
        for r in document["runs"]:
            if r["scenario"] in entry["scenarios"]:
                cells = (["diverged"] * len(document["scores"]) if r["diverged"]
                         else [_value_text(r["scores"][m]) for m in document["scores"]])
                lines.append(f"| {r['scenario']} | {r['controller']} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_leaderboard_markdown(path, document: dict) -> None:
    pathlib.Path(path).write_text(leaderboard_markdown(document))


def pareto_figure(panels: dict, path=None, *, x_label: str, y_label: str, title: str):
    """One panel per group: {group: {"points": {controller: (x, y)}, "front": [controllers],
    "left_out": [controllers]}}; the front as a staircase (the region it dominates is up and to
    the right). Saved at `path` (PNG and SVG) if given; returns the Figure."""
    n = len(panels)
    columns = min(n, 3)
    rows = math.ceil(n / columns)
    fig = new_figure(figsize=(4.6 * columns, 3.9 * rows + 0.6), layout="constrained")
    fig.suptitle(f"{title} (the Pareto front: outlined points, dashed)")
    names = sorted({c for panel in panels.values() for c in panel["points"]})
    styles = {c: style(c, i) for i, c in enumerate(names)}
    for k, (group, panel) in enumerate(panels.items()):
        ax = fig.add_subplot(rows, columns, k + 1)
        points = panel["points"]
        front = [points[c] for c in panel["front"]]
        if len(front) > 1:
            xs, ys = [front[0][0]], [front[0][1]]
            for x, y in front[1:]:
                xs += [x, x]
                ys += [ys[-1], y]
            ax.plot(xs, ys, color="0.3", linewidth=1.0, linestyle="--", zorder=1, label="Pareto front")
        for c, (x, y) in points.items():
            on_front = c in panel["front"]
            ax.scatter([x], [y], s=46 if on_front else 28, color=styles[c]["color"], zorder=2,
                       edgecolors="black" if on_front else "none")
            ax.annotate(c, (x, y), textcoords="offset points", xytext=(4, 3), fontsize=7)
        subtitle = group + (f"\n(diverged, no point: {', '.join(panel['left_out'])})" if panel["left_out"] else "")
        ax.set_title(subtitle, fontsize=9)
        ax.set_xlabel(x_label, fontsize=8)
        ax.set_ylabel(y_label, fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, alpha=0.3)
    if path is not None:
        save(fig, path)
    return fig
