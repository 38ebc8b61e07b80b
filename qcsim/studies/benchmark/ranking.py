"""Scores to leaderboard: the long-form rows, the ranking rule and the Pareto fronts (plain data in
and out; the files are qcsim.outputs.benchmark's).

The ranking rule (RANKING_RULE, written into leaderboard.md and .json):
  1. In each scenario, the controllers are ranked on each of the three CRITERIA (comfort: ISO 2631-1
     a_w; road holding: the dynamic tyre load ratio; travel: the suspension's RMS), lower is better.
     Values equal to the 4 significant digits the tables show are a tie and share the better rank
     (1, 2, 2, 4). A run that diverged has no scores: it ranks after every run that did not, tied
     with the other diverged ones, on all three criteria.
  2. A controller's scenario score is the mean of its three ranks; its group score the mean of its
     scenario scores over the group's scenarios.
  3. The overall score is the mean of the group scores (each group weighs the same, however many
     scenarios it has). Places follow the scores, lower first; equal scores (to 1e-9) share a place,
     listed by name.
Pareto (per group): a controller's point is the geometric mean, over the group's scenarios, of each
of the two scores (scale-free across roads of different roughness); a controller with a diverged
run in the group has no point (the figures say so). The front is the points no other point beats
on both scores (minimising both).
"""

from __future__ import annotations

import math

# The scores of the leaderboard, each a metric of qcsim.sim.metrics.METRICS by its name.
SCORES = ("iso2631_a_w_m_per_s2", "iso2631_vdv_m_per_s1_75", "dynamic_tyre_load_ratio", "susp_rms_m", "susp_peak_m",
          "bump_spring_time_fraction", "force_rms_N", "force_peak_N", "mean_power_W", "energy_J")
# What the ranking weighs: (criterion, score).
CRITERIA = (("comfort", "iso2631_a_w_m_per_s2"), ("road holding", "dynamic_tyre_load_ratio"),
            ("travel", "susp_rms_m"))
PARETO = {"comfort_road_holding": ("iso2631_a_w_m_per_s2", "dynamic_tyre_load_ratio"),
          "comfort_travel": ("iso2631_a_w_m_per_s2", "susp_rms_m")}
RANKING_RULE = (
    "In each scenario every controller is ranked on comfort (ISO 2631-1 a_w), road holding (dynamic tyre load "
    "ratio) and travel (suspension RMS), lower is better; values equal to 4 significant digits tie and share the "
    "better rank (1, 2, 2, 4); a diverged run ranks after every run that did not, tied with the other diverged "
    "ones. A scenario score is the mean of the three ranks, a group score the mean over the group's scenarios, "
    "the overall score the mean of the group scores (each group weighs the same). Lower is better; equal scores "
    "(to 1e-9) share a place.")
SCORE_TOLERANCE = 1e-9


def _shown(value: float) -> float:
    """The value to the 4 significant digits the tables show (ties are judged on it)."""
    return float(f"{value:.4g}")


def competition_ranks(values: dict) -> dict:
    """{name: rank} of {name: value or None}: lower is better, ties (to 4 significant digits)
    share the better rank (1, 2, 2, 4), None (diverged) ranks after every value, all tied."""
    shown = {k: _shown(v) for k, v in values.items() if v is not None}
    ranks = {k: 1 + sum(1 for other in shown.values() if other < v) for k, v in shown.items()}
    ranks.update({k: len(shown) + 1 for k, v in values.items() if v is None})
    return ranks


def scenario_ranks(rows: list[dict], controllers, scenario: str) -> dict:
    """{controller: {criterion: rank}} in one scenario; rows: the runs ({controller, scenario, scores})."""
    runs = {r["controller"]: r for r in rows if r["scenario"] == scenario}
    out = {c: {} for c in controllers if c in runs}
    for criterion, score in CRITERIA:
        ranks = competition_ranks({c: None if runs[c]["diverged"] else runs[c]["scores"][score] for c in out})
        for c in out:
            out[c][criterion] = ranks[c]
    return out


def places(scores: dict) -> list[dict]:
    """[{controller, score, place}] by score, lower first; equal scores (SCORE_TOLERANCE) share a place."""
    order = sorted(scores, key=lambda c: (scores[c], c))
    out = []
    for i, c in enumerate(order):
        tied = out and abs(scores[c] - out[-1]["score"]) <= SCORE_TOLERANCE
        out.append({"controller": c, "score": scores[c], "place": out[-1]["place"] if tied else i + 1})
    return out


def ranking(rows: list[dict], controllers, scenario_groups: dict) -> dict:
    """The per-group and overall rankings (RANKING_RULE). scenario_groups: {scenario: group} in order."""
    groups: dict = {}
    for scenario, group in scenario_groups.items():
        groups.setdefault(group, []).append(scenario)
    per_group, group_scores = {}, {}
    for group, scenarios in groups.items():
        ranks = {s: scenario_ranks(rows, controllers, s) for s in scenarios}
        mean_ranks = {c: {criterion: _mean([ranks[s][c][criterion] for s in scenarios])
                          for criterion, _ in CRITERIA} for c in controllers}
        scores = {c: _mean([_mean(list(ranks[s][c].values())) for s in scenarios]) for c in controllers}
        diverged = {c: [s for s in scenarios if _run(rows, c, s)["diverged"]] for c in controllers}
        per_group[group] = {"scenarios": scenarios, "places": [
            {**p, "mean_ranks": mean_ranks[p["controller"]], "diverged_in": diverged[p["controller"]]}
            for p in places(scores)]}
        group_scores[group] = scores
    overall = {c: _mean([group_scores[g][c] for g in groups]) for c in controllers}
    return {"rule": RANKING_RULE, "groups": per_group, "overall": places(overall)}


def pareto_points(rows: list[dict], controllers, scenarios, x: str, y: str) -> dict:
    """{controller: (x, y)}: the geometric means over `scenarios` of scores x and y, for each
    controller without a diverged run there (module docstring)."""
    out = {}
    for c in controllers:
        runs = [_run(rows, c, s) for s in scenarios]
        if any(r["diverged"] for r in runs):
            continue
        xs, ys = [r["scores"][x] for r in runs], [r["scores"][y] for r in runs]
        if all(v is not None and v > 0 for v in xs + ys):
            out[c] = (_geometric_mean(xs), _geometric_mean(ys))
    return out


def pareto_front(points: dict) -> list[str]:
    """The names of the points no other point beats on both coordinates (lower is better), by x."""
    front = [c for c, (x, y) in points.items()
             if not any(ox <= x and oy <= y and (ox, oy) != (x, y) for o, (ox, oy) in points.items() if o != c)]
    return sorted(front, key=lambda c: points[c])


def long_rows(rows: list[dict]) -> list[tuple]:
    """leaderboard.csv's rows: (controller, scenario, metric, value), every score then diverged and
    diverged_at_s; a diverged run's scores are empty."""
    out = []
    for r in rows:
        out += [(r["controller"], r["scenario"], name, r["scores"].get(name)) for name in SCORES]
        out += [(r["controller"], r["scenario"], "diverged", r["diverged"]),
                (r["controller"], r["scenario"], "diverged_at_s", r["diverged_at_s"])]
    return out


def _run(rows, controller, scenario) -> dict:
    return next(r for r in rows if r["controller"] == controller and r["scenario"] == scenario)


def _mean(values) -> float:
    return math.fsum(values) / len(values)


def _geometric_mean(values) -> float:
    return math.exp(_mean([math.log(v) for v in values]))
