"""`qcsim reproduce --explain`: the rig fitted to the paper's passive rows, an ablation of every
claim over variants of the rig and the loop, and what each claim would take to hold.

1. Fit. The unknowns of the paper's rig (the two road amplitudes, c, the two pole frictions, c3)
   fitted to all ten passive rows of Tables 1-2 (z̈1, ż1, z1, z1 − z2, z2 − w on both roads; Table
   1's suspension entry as Assumed, 1.89e-3 m) by `mujoco.minimize.least_squares` on the log
   ratios Sim/Paper, each candidate's two passive runs one batch. The valve lag τ acts only
   through u, and u = 0 in the passive rows: it is not identifiable from them, and said so.
2. Ablation. Methods A-D on both roads under each variant of VARIANTS; a variant that changes the
   passive rig gets its road amplitudes recalibrated (the passive z̈1 RMS the paper's, as in the
   reproduction; RMS is nearly proportional to amplitude, so a few scaling steps converge).
3. Verdicts. The reproduction's claims (qcsim.studies.reproduce.claims) judged under every
   variant: for each, the variants under which it holds and those under which it does not.
"""

from __future__ import annotations

import math

import numpy as np

from qcsim.rig.roads import MAX_ROAD_M
from qcsim.sim.config import METHODS, build_config
from qcsim.studies import paper
from qcsim.studies.calibrate import AMPLITUDE_FIELD
from qcsim.studies.reproduce.claims import observer_phase, verdicts
from qcsim.studies.reproduce.spec import NTHREAD, ROADS

PASSIVE_ROWS = ("acc_z1", "vel_z1", "z1", "susp", "tire")
FIT_NAMES = ("sine_amplitude_m", "random_rms_m", "c_Ns_per_m", "pole_friction_z1_N", "pole_friction_z2_N",
             "c3_table_Ns_per_m")
FIT_BOUNDS = {"sine_amplitude_m": (1e-4, 2e-2), "random_rms_m": (1e-4, 2e-2), "c_Ns_per_m": (0.0, 2000.0),
              "pole_friction_z1_N": (0.0, 100.0), "pole_friction_z2_N": (0.0, 100.0),
              "c3_table_Ns_per_m": (0.0, 1000.0)}
RECALIBRATION_STEPS = 3  # amplitude ← amplitude · target / achieved (module docstring)
MAX_RECALIBRATION_STEP = 3.0  # friction's stiction can make a step overshoot: bound each one

# name: (settings tables over the defaults, whether the passive rig changes: recalibrate the roads)
VARIANTS = {
    "default": ({}, False),
    "true road (no observer)": ({"controller": {"observer": "true"}}, False),
    "no delay": ({"rig": {"delay_s": 0.0}}, False),
    "no bump springs": ({"rig": {"k1_bump_N_per_m": 0.0}}, True),
    "reduced 2-DOF model": ({"run": {"plant": "2dof"}}, True),
    "control period 5 ms": ({"rig": {"control_period_s": 0.005}}, False),
    "pole friction 5 N": ({"rig": {"pole_friction_z1_N": 5.0, "pole_friction_z2_N": 5.0}}, True),
    "pole friction 20 N": ({"rig": {"pole_friction_z1_N": 20.0, "pole_friction_z2_N": 20.0}}, True),
    "valve lag 20 ms": ({"rig": {"valve_time_constant_s": 0.02}}, False),
    "sensor noise": ({"noise": {"pos_m": 1e-5, "vel_m_per_s": 1e-4, "acc_m_per_s2": 1e-2, "seed": 0}}, False),
}


def paper_passive(road: str, row: str) -> float:
    """The paper's passive row, Table 1's suspension entry as Assumed."""
    return paper.TABLE_1_C_SUSP_ASSUMED if (road, row) == ("sine", "susp") else paper.TABLES[road]["C"][row]


def _merge(*tables_list) -> dict:
    out: dict = {}
    for tables in tables_list:
        for table, values in tables.items():
            out[table] = {**out.get(table, {}), **values}
    return out


def _road(name: str, amplitude: float) -> dict:
    road = dict(ROADS[name]["road"])
    road[AMPLITUDE_FIELD[road["kind"]]] = amplitude
    return road


def _run_all(tables_list, *, record: bool):
    """Configs (as tables) run in as few batches as their timing allows; 2-DOF runs one by one."""
    from qcsim.sim.batch import run_batch
    from qcsim.sim.batch import run

    configs = [build_config(t) for t in tables_list]
    results = [None] * len(configs)
    groups: dict = {}
    for k, c in enumerate(configs):
        key = (None if c.plant != "3dof"
               else (c.duration_s, c.rig.timestep_s, c.rig.control_period_s, c.rig.delay_periods))
        groups.setdefault(key, []).append(k)
    for key, members in groups.items():
        if key is None:
            for k in members:
                results[k] = run(configs[k])
        else:
            batch = run_batch([configs[k] for k in members], nthread=NTHREAD, record=record)
            for k, r in zip(members, batch, strict=True):
                results[k] = r
    return results


def fit_to_paper(amplitudes: dict, run_table: dict, *, max_iter: int = 30) -> dict:
    """Step 1 of the module docstring; amplitudes: the reproduction's calibrated ones (the start)."""
    from mujoco import minimize

    from qcsim.rig.params import RigParameters
    from qcsim.studies.identify import at_bounds, confidence_intervals, forward_jacobian

    rig0 = RigParameters.default()
    x0 = np.array([amplitudes["sine"], amplitudes["random"], rig0.c_Ns_per_m, 0.5, 0.5, rig0.c3_table_Ns_per_m])
    low = np.array([FIT_BOUNDS[n][0] for n in FIT_NAMES])
    high = np.array([FIT_BOUNDS[n][1] for n in FIT_NAMES])
    typical = np.array([x0[0], x0[1], rig0.c_Ns_per_m, 1.0, 1.0, rig0.c3_table_Ns_per_m])

    def tables_of(x):
        rig = {"c_Ns_per_m": float(x[2]), "pole_friction_z1_N": float(x[3]), "pole_friction_z2_N": float(x[4]),
               "c3_table_Ns_per_m": float(x[5])}
        return [{"run": {**run_table, "method": "C"}, "road": _road(name, float(x[j])), "rig": rig}
                for j, name in enumerate(ROADS)]

    def rows_of(results):
        return {name: r.metrics for name, r in zip(ROADS, results, strict=True)}

    def residual(x):  # x (6, k) → (10, k): log(Sim/Paper) of every passive row
        cols = np.atleast_2d(np.asarray(x).T)
        results = _run_all([t for col in cols for t in tables_of(col)], record=False)
        out = []
        for k in range(len(cols)):
            metrics = rows_of(results[2 * k:2 * k + 2])
            out.append([math.log(metrics[road]["rms"][row] / paper_passive(road, row))
                        if not metrics[road]["diverged"] else 10.0 for road in ROADS for row in PASSIVE_ROWS])
        return np.array(out).T

    x, trace = minimize.least_squares(x0, residual, bounds=(low, high), max_iter=max_iter, verbose=0, x_scale=typical)
    r, jac = forward_jacobian(residual, x, 1e-5 * typical)
    estimates, intervals, identifiable = confidence_intervals(FIT_NAMES, x, r, jac, typical)
    fitted = rows_of(_run_all(tables_of(x), record=False))
    rows = {road: {row: {"paper": paper_passive(road, row), "fitted": fitted[road]["rms"][row],
                         "ratio": fitted[road]["rms"][row] / paper_passive(road, row)} for row in PASSIVE_ROWS}
            for road in ROADS}
    return {"names": list(FIT_NAMES), "x": [float(v) for v in x], "estimates": estimates, "intervals": intervals,
            "identifiable": identifiable, "at_bound": at_bounds(FIT_NAMES, x, low, high), "iterations": len(trace),
            "rows": rows,
            "rms_log_residual": float(np.sqrt(np.mean(np.square(r)))),
            "valve_time_constant_s": "not identifiable from the passive rows: the valve acts only through u, "
                                     "and u = 0 there"}


def frequency_ratios(m: dict) -> dict:
    """The acc/vel and vel/disp RMS ratios of a sine-road row set, rad/s (a pure 4 Hz response: 25.1 for both)."""
    return {"acc_over_vel_rad_per_s": m["acc_z1"] / m["vel_z1"], "vel_over_disp_rad_per_s": m["vel_z1"] / m["z1"]}


def _recalibrate(variants: dict, amplitudes: dict, run_table: dict) -> dict:
    """Road amplitudes per variant that changes the passive rig (module docstring, step 2)."""
    amps = {name: dict(amplitudes) for name in variants}
    todo = [name for name, (_, changes) in variants.items() if changes]
    for _ in range(RECALIBRATION_STEPS if todo else 0):
        tables = [_merge(variants[name][0],
                         {"run": {**run_table, "method": "C"}, "road": _road(road, amps[name][road])})
                  for name in todo for road in ROADS]
        results = _run_all(tables, record=False)
        for i, (name, road) in enumerate((n, r) for n in todo for r in ROADS):
            m = results[i].metrics
            if not m["diverged"]:  # each step within a factor MAX_RECALIBRATION_STEP, at most MAX_ROAD_M
                factor = paper.TABLES[road]["C"]["acc_z1"] / m["rms"]["acc_z1"]
                factor = min(max(factor, 1 / MAX_RECALIBRATION_STEP), MAX_RECALIBRATION_STEP)
                amps[name][road] = min(amps[name][road] * factor, MAX_ROAD_M)
    return amps


def explain(amplitudes: dict, run_table: dict, *, fit_iterations: int = 30, progress=None,
            variants: dict | None = None) -> dict:
    """Steps 1-3 of the module docstring; returns the document written to explain.json.

    variants: the ablation's variants, {name: (tables, whether the passive rig changes)} as in
    VARIANTS (default: all of VARIANTS); the fitted rig is always added."""
    fit = fit_to_paper(amplitudes, run_table, max_iter=fit_iterations)
    _tick(progress)
    x = dict(zip(FIT_NAMES, fit["x"], strict=True))
    variants = dict(VARIANTS if variants is None else variants)
    variants["fitted rig"] = ({"rig": {k: x[k] for k in FIT_NAMES[2:]}}, False)
    amps = _recalibrate(variants, amplitudes, run_table)
    amps["fitted rig"] = {"sine": x["sine_amplitude_m"], "random": x["random_rms_m"]}
    _tick(progress)
    keys, tables = [], []
    for name, (overrides, _) in variants.items():
        for road in ROADS:
            for method in METHODS:
                keys.append((name, road, method))
                tables.append(_merge(overrides, {"run": {**run_table, "method": method},
                                                 "road": _road(road, amps[name][road])}))
    results = dict(zip(keys, _run_all(tables, record=True), strict=True))
    _tick(progress)
    out = {"fit": fit, "variants": {}, "frequency_ratios": {
        "paper": frequency_ratios(paper.TABLE_1_SINE["C"])}}
    by_claim: dict = {}
    for name in variants:
        runs = {road: {m: results[name, road, m] for m in METHODS} for road in ROADS}
        sine_a = runs["sine"]["A"]
        phase = None if sine_a.metrics["diverged"] else observer_phase(sine_a, 4.0, sine_a.config.window_s)
        claims = verdicts(runs, phase)
        out["variants"][name] = {
            "overrides": variants[name][0], "amplitudes_m": amps[name],
            "rows": {road: {m: {"diverged": r.metrics["diverged"], "acc_z1": r.metrics["rms"]["acc_z1"],
                                "J": r.metrics["J"]} for m, r in runs[road].items()} for road in ROADS},
            "verdicts": claims}
        out["frequency_ratios"][name] = None if runs["sine"]["C"].metrics["diverged"] else \
            frequency_ratios(runs["sine"]["C"].metrics["rms"])
        for v in claims:
            by_claim.setdefault(v["claim"], {"holds_under": [], "fails_under": [], "numbers": {}})
            by_claim[v["claim"]]["holds_under" if v["reproduced"] else "fails_under"].append(name)
            by_claim[v["claim"]]["numbers"][name] = v["numbers"]
    out["what_it_would_take"] = [{"claim": c, **v} for c, v in by_claim.items()]
    out["A_against_B"] = _a_against_b(out["variants"])
    out["fitted_results"] = {road: {m: results["fitted rig", road, m] for m in METHODS} for road in ROADS}
    return out


def _a_against_b(variants: dict) -> dict:
    """For every variant and road: A's z̈1 RMS and J over B's (< 1: A beats B)."""
    table, best = {}, None
    for name, v in variants.items():
        for road, rows in v["rows"].items():
            a, b = rows["A"], rows["B"]
            if a["diverged"] or b["diverged"]:
                table[f"{name} / {road}"] = None
                continue
            ratios = {"acc_z1": a["acc_z1"] / b["acc_z1"], "J": a["J"] / b["J"]}
            table[f"{name} / {road}"] = ratios
            if best is None or ratios["acc_z1"] < best[1]["acc_z1"]:
                best = (f"{name} / {road}", ratios)
    return {"ratios": table, "best": None if best is None else {"where": best[0], **best[1]}}


def _tick(progress):
    if progress is not None:
        progress.update(1)


def explain_markdown(doc: dict) -> str:
    """The report's "What it would take" section: its subsections in order (each function below is one)."""
    lines = [*_fit_markdown(doc["fit"]), *_frequency_ratios_markdown(doc["frequency_ratios"]),
             *_variants_markdown(doc["variants"]), *_claims_markdown(doc["what_it_would_take"]),
             *_a_against_b_markdown(doc["A_against_B"]), *_fitted_tables_markdown(doc["fitted_results"])]
    return "\n".join(lines) + "\n"


def _fit_markdown(fit: dict) -> list:
    """The section's heading and "The rig fitted to the paper's passive rows": the estimates, the rows."""
    lines = ["", "## What it would take", "",
             "### The rig fitted to the paper's passive rows", "",
             f"All ten passive rows of Tables 1-2 at once (Table 1's suspension as Assumed), by "
             f"`mujoco.minimize.least_squares` on log(Sim/Paper), {fit['iterations']} iterations, in the "
             f"box of FIT_BOUNDS. RMS of the log residuals {fit['rms_log_residual']:.3g}: the fitted rig misses a "
             f"typical row by a factor {math.exp(fit['rms_log_residual']):.2f}. 95 % intervals from the Jacobian, "
             "as wide as those residuals make them; an estimate on a bound of the box is marked, its interval "
             "means little.", "",
             "| parameter | fitted | 95 % interval |", "|---|---|---|"]
    for name in fit["names"]:
        value, interval = fit["estimates"][name], fit["intervals"][name]
        bound = fit["at_bound"].get(name)
        lines.append(f"| {name} | {'not identifiable' if value is None else format(value, '.4g')}"
                     f"{f' (at its {bound} bound)' if bound else ''} | "
                     f"{'—' if interval is None else f'{interval[0]:.4g} to {interval[1]:.4g}'} |")
    lines += [f"| valve_time_constant_s | — | {fit['valve_time_constant_s']} |", "",
              "| road | row | Paper | fitted rig | ratio |", "|---|---|---|---|---|"]
    for road, rows in fit["rows"].items():
        for row, v in rows.items():
            lines.append(f"| {road} | {row} | {v['paper']:.3g} | {v['fitted']:.3g} | {v['ratio']:.3f} |")
    return lines


def _frequency_ratios_markdown(ratios: dict) -> list:
    """Why the paper's passive sine rows are not a pure 4 Hz response (frequency_ratios)."""
    return ["", "The paper's passive sine rows are not a pure 4 Hz response (a pure one has both ratios "
            f"25.1 rad/s): acc/vel {ratios['paper']['acc_over_vel_rad_per_s']:.1f} and vel/disp "
            f"{ratios['paper']['vel_over_disp_rad_per_s']:.1f} rad/s. The default rig gives "
            + _ratios_text(ratios.get("default")) + ", the fitted rig " + _ratios_text(ratios.get("fitted rig"))
            + ": a rig driven by a pure 4 Hz sine stays near 25 rad/s whatever its friction and damping, so "
            "the paper's signals carry content below 4 Hz that no such rig reproduces (a drift of the "
            "table, a road that is not a pure sine, or filtering in the measurement)."]


def _variants_markdown(variants: dict) -> list:
    """"Methods A-D under each variant": z̈1 RMS and J of every run of the ablation."""
    lines = ["", "### Methods A-D under each variant (z̈1 RMS in m/s², J)", "",
             "| variant | " + " | ".join(f"{road} {m}" for road in ROADS for m in METHODS) + " |",
             "|---|" + "---|" * (len(ROADS) * len(METHODS))]
    for name, v in variants.items():
        cells = []
        for road in ROADS:
            for m in METHODS:
                r = v["rows"][road][m]
                cells.append("diverged" if r["diverged"] else f"{r['acc_z1']:.3g} ({r['J']:.2g})")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines


def _claims_markdown(what_it_would_take: list) -> list:
    """"Each claim, variant by variant": the variants under which each claim holds and does not."""
    lines = ["", "### Each claim, variant by variant", "", "| claim | holds under | does not hold under |",
             "|---|---|---|"]
    for c in what_it_would_take:
        lines.append(f"| {c['claim']} | {', '.join(c['holds_under']) or 'none'} | "
                     f"{', '.join(c['fails_under']) or 'none'} |")
    return lines


def _a_against_b_markdown(a_against_b: dict) -> list:
    """"Does any plausible rig make the sliding mode (A) beat LQ (B)?": where, or the closest (_a_against_b)."""
    best = a_against_b["best"]
    beats = [k for k, v in a_against_b["ratios"].items() if v is not None and v["acc_z1"] < 1]
    lines = ["", "### Does any plausible rig make the sliding mode (A) beat LQ (B)?", ""]
    if beats:
        lines.append(f"Yes, under {', '.join(beats)}: the best, {best['where']}, has A's z̈1 RMS "
                     f"{best['acc_z1']:.3f} of B's (J {best['J']:.3f} of B's).")
    else:
        lines.append("No. Under none of the variants does A's body acceleration fall below B's; the closest is "
                     + (f"{best['where']}, where A's z̈1 RMS is {best['acc_z1']:.3f} times B's (J {best['J']:.3f} "
                        "times)." if best else "— (every A or B run diverged)."))
    return lines


def _fitted_tables_markdown(fitted_results: dict) -> list:
    """"Tables 1-2 on the fitted rig"."""
    from qcsim.studies.reproduce.tables import table_rows, tables_markdown

    lines = ["", "### Tables 1-2 on the fitted rig", ""]
    for road in ROADS:
        lines += [tables_markdown(road, table_rows(road, fitted_results[road])), ""]
    return lines


def _ratios_text(r) -> str:
    if r is None:
        return "— (diverged)"
    return f"{r['acc_over_vel_rad_per_s']:.1f} and {r['vel_over_disp_rad_per_s']:.1f}"


def explain_document(doc: dict) -> dict:
    """explain.json: everything but the fitted rig's run objects."""
    return {k: v for k, v in doc.items() if k != "fitted_results"}
