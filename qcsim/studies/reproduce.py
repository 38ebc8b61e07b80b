"""`qcsim reproduce`: the paper's Tables 1-2 and Figures 2-7 beside the paper's own, and a report.

What it runs, on the 3-DOF MuJoCo rig with the default settings (README, "Controllers"):
  1. Calibrates each road's amplitude (qcsim.studies.calibrate: passive acc RMS = the paper's, Assumed).
  2. Methods A, B, C, D on the 4 Hz sine and on the 5 Hz random road (seed 0).
  3. The printed LQ setting (r = 1e-8, both designs) for A and B: stable or diverged, and when.
  4. `qcsim tune` on the sine road: u_s*, ε and T beside the paper's.
The runs go in batches (qcsim.sim.batch, bit for bit the single runs): both roads' calibrations in
lockstep, then every method and printed variant in one batch, then each tuning generation.
Writes into DIR (atomically): table1_sine.{md,csv,json}, table2_random.{md,csv,json},
fig2-fig7 PNGs, reproduce.rrd (every run, a blueprint tab per road), summary.json, report.md.
Every number is labelled Paper, Sim or Assumed.
"""

from __future__ import annotations

import csv
import dataclasses
import sys
import time

import numpy as np
from tqdm import tqdm

from qcsim.outputs import figures
from qcsim.studies import paper
from qcsim.sim.batch import run_batch
from qcsim.studies.calibrate import AMPLITUDE_FIELD, calibrate_amplitudes
from qcsim.sim.config import build_config, settings_tables, to_toml
from qcsim.sim.experiments import record
from qcsim.sim.metrics import window_mask
from qcsim.outputs.folders import check_output_dir, output_dir, write_json
from qcsim.rig.params import RigParameters
from qcsim.outputs.recording import Recording
from qcsim.studies.tune import DURATION_S as TUNE_DURATION_S, TRANSIENT_S as TUNE_TRANSIENT_S, tune_observer, tune_sliding

METHODS = ("A", "B", "C", "D")
ROADS = {
    "sine": {"table": "Table 1", "file": "table1_sine", "paper": paper.TABLE_1_SINE,
             "road": paper.ROADS["sine"], "figs": ("Fig. 2", "Fig. 3", "Fig. 4"),
             "fig_files": ("fig2_sine_acceleration.png", "fig3_sine_spectral_density.png", "fig4_sine_road_estimate.png")},
    "random": {"table": "Table 2", "file": "table2_random", "paper": paper.TABLE_2_RANDOM,
               "road": paper.ROADS["random"], "figs": ("Fig. 5", "Fig. 6", "Fig. 7"),
               "fig_files": ("fig5_random_acceleration.png", "fig6_random_spectral_density.png",
                             "fig7_random_road_estimate.png")},
}

# The two Assumed departures from the printed rig and design, each undone in turn (run as printed).
PRINTED_VARIANTS = {
    "continuous": {"controller": {"design": "continuous"}},  # eq. 10 as printed
    "undamped_table": {"rig": {"c3_table_Ns_per_m": 0.0}},   # eq. 4 as printed
}

MUCH_BETTER = 0.8  # "much better" (section 6): at least 20 % lower
NTHREAD = 2  # MuJoCo threads for the batches (the 2-core machines this runs on)


def _progress(total, desc):
    return tqdm(total=total, desc=desc, disable=not sys.stderr.isatty(), leave=False)


def _sim_value(result, row):
    return result.metrics["J"] if row == "J" else result.metrics["rms"][row]


def table_rows(road_name: str, results: dict) -> list[dict]:
    """One dict per (row, method): Paper, Sim, ratio Sim/Paper, with labels."""
    published = ROADS[road_name]["paper"]
    rows = []
    for row in paper.ROWS:
        for method in METHODS:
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
    head = "| row | " + " | ".join(f"{m} Paper | {m} Sim | {m} ratio" for m in METHODS) + " |"
    lines = [f"**{spec['table']}** ({road_name} road): RMS over the window, SI units. "
             "Paper = the paper's Table; Sim = this simulation; ratio = Sim/Paper.", "", head,
             "|" + "---|" * (1 + 3 * len(METHODS))]
    for row in paper.ROWS:
        cells = []
        for m in METHODS:
            e = by[row, m]
            paper_cell = _fmt(e["paper"])
            ratio_cell = _fmt(e["ratio"])
            if "assumed" in e:
                paper_cell += f" (Assumed {e['assumed']:.3g})"
                ratio_cell += f" ({_fmt(e['ratio_assumed'])})"
            cells += [paper_cell, _fmt(e["sim"]), ratio_cell]
        lines.append(f"| {paper.ROW_LABELS[row]} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def observer_phase(result, frequency_hz: float, window_s) -> dict:
    """Amplitude ratio and phase lag of ŵ against w at the road frequency (least-squares phasors)."""
    c = result.trajectory.columns
    mask = window_mask(c["time_s"], window_s)
    t = c["time_s"][mask]
    basis = np.column_stack([np.sin(2 * np.pi * frequency_hz * t), np.cos(2 * np.pi * frequency_hz * t)])
    phasor = lambda x: complex(np.linalg.lstsq(basis, x, rcond=None)[0] @ np.array([1, 1j]))  # sin + j·cos
    ratio = phasor(c["w_hat_m"][mask]) / phasor(c["road_w_m"][mask])
    return {"amplitude_ratio": abs(ratio), "phase_lag_deg": float(-np.degrees(np.angle(ratio)))}


def _ordered(values: dict) -> tuple[bool, str]:
    """Whether the values are strictly increasing in the given order; a diverged run breaks any claim."""
    text = ", ".join(f"{k} {'diverged' if v is None else format(v, '.3g')}" for k, v in values.items())
    numbers = list(values.values())
    ok = None not in numbers and all(x < y for x, y in zip(numbers, numbers[1:]))
    return ok, text


def verdicts(results: dict, phase: dict | None) -> list[dict]:
    value = lambda road, m, row: None if results[road][m].metrics["diverged"] else _sim_value(results[road][m], row)
    out = []
    for road_name in results:
        for row in ("acc_z1", "vel_z1", "z1", "susp", "tire", "J"):
            ok, text = _ordered({m: value(road_name, m, row) for m in "ABC"})
            out.append({"claim": f"A < B < C for {row} on the {road_name} road", "reproduced": ok, "numbers": text})
        # The weaker half of the claim, that both active suspensions beat the passive one (section 6).
        a, b, c = (value(road_name, m, "acc_z1") for m in "ABC")
        _, text = _ordered({"A": a, "B": b, "C": c})
        out.append({"claim": f"A and B both below C for acc_z1 on the {road_name} road",
                    "reproduced": None not in (a, b, c) and a < c and b < c, "numbers": text})
    ok, text = _ordered({m: value("random", m, "u") for m in "AB"})
    out.append({"claim": "A's u below B's on the random road", "reproduced": ok,
                "numbers": f"u [N]: {text} (Paper {paper.TABLE_2_RANDOM['A']['u']:g} N, {paper.TABLE_2_RANDOM['B']['u']:g} N)"})
    if phase is None:
        out.append({"claim": "on the sine road ŵ has w's amplitude, with a slight phase shift (Fig. 4)",
                    "reproduced": False, "numbers": "Method A diverged on the sine road"})
    else:
        out.append({"claim": "on the sine road ŵ has w's amplitude, with a slight phase shift (Fig. 4)",
                    "reproduced": abs(phase["amplitude_ratio"] - 1) < 0.1 and 0 < phase["phase_lag_deg"] < 20,
                    "numbers": f"amplitude ratio {phase['amplitude_ratio']:.3f}, lag {phase['phase_lag_deg']:.1f}° "
                               "(rule: ratio within 10 %, lag between 0 and 20°)"})
    for road_name in results:
        a, d = value(road_name, "A", "acc_z1"), value(road_name, "D", "acc_z1")
        _, text = _ordered({"A": a, "D": d})
        out.append({"claim": f"A much better than the conventional sliding mode D ({road_name} road, z̈1)",
                    "reproduced": None not in (a, d) and a <= MUCH_BETTER * d,
                    "numbers": text + f" m/s² (rule: A at least {1 - MUCH_BETTER:.0%} below D)"})
    return out


# What `qcsim reproduce` writes at the top of its folder (checked against the user's files first).
OUTPUT_NAMES = (*[f"{spec['file']}.{ext}" for spec in ROADS.values() for ext in ("md", "csv", "json")],
                *[name for spec in ROADS.values() for name in spec["fig_files"]],
                "reproduce.rrd", "summary.json", "report.md", "settings")


def reproduce(out_dir, *, duration_s: float = 25.0, transient_s: float = 5.0, tune_evals: int = 16,
              command_line=None) -> dict:
    """Run everything and write DIR; returns the summary written to summary.json.

    DIR is checked before anything runs (new, empty, or written by qcsim: qcsim.outputs.folders).
    settings/ROAD_METHOD.toml holds each run's effective settings (`qcsim run --config` reruns it).
    """
    target = check_output_dir(out_dir, command="reproduce", names=OUTPUT_NAMES)
    t_start = time.perf_counter()
    run_cfg = {"duration_s": duration_s, "transient_s": transient_s}
    with _progress(4 + 2 * tune_evals, "reproduce") as bar:
        # 1. Both roads' amplitudes, their Brent steps batched together.
        jobs = [(build_config({"run": {**run_cfg, "method": "C"}, "road": dict(spec["road"])}),
                 spec["paper"]["C"]["acc_z1"]) for spec in ROADS.values()]
        calibrations = dict(zip(ROADS, calibrate_amplitudes(jobs, nthread=NTHREAD)))
        bar.update(2)
        road_settings = {name: {**spec["road"], AMPLITUDE_FIELD[spec["road"]["kind"]]: calibrations[name].amplitude_m}
                         for name, spec in ROADS.items()}
        # 2. Every method and every printed-settings variant on both roads: one batch.
        keys, configs = [], []
        for road_name, road in road_settings.items():
            for method in METHODS:
                keys.append((road_name, method, None))
                configs.append(build_config({"run": {**run_cfg, "method": method}, "road": road}))
            for method in "AB":
                for variant, overrides in PRINTED_VARIANTS.items():
                    keys.append((road_name, method, variant))
                    configs.append(build_config({"run": {**run_cfg, "method": method}, "road": road, **overrides}))
        results, printed = {name: {} for name in ROADS}, {}
        for (road_name, method, variant), result in zip(keys, run_batch(configs, nthread=NTHREAD)):
            if variant is None:
                results[road_name][method] = result
            else:
                printed[road_name, method, variant] = result.metrics
        bar.update(2)
        # 3. The paper's experimental tuning, in simulation, on the sine road.
        tune_base = build_config({"run": {"method": "A", "duration_s": TUNE_DURATION_S, "transient_s": TUNE_TRANSIENT_S},
                                  "road": road_settings["sine"]})
        tuned = {"sliding": tune_sliding(tune_base, max_evals=tune_evals, progress=bar, nthread=NTHREAD),
                 "observer": tune_observer(tune_base, max_evals=tune_evals, progress=bar, nthread=NTHREAD)}

    window = (transient_s, duration_s)
    sine_a = results["sine"]["A"]
    phase = None if sine_a.metrics["diverged"] else observer_phase(sine_a, 4.0, window)
    claims = verdicts(results, phase)
    with output_dir(target, extra={"command_line": command_line}) as tmp:
        tables = {}
        (tmp / "settings").mkdir()
        for road_name, runs in results.items():
            for method, result in runs.items():
                (tmp / "settings" / f"{road_name}_{method}.toml").write_text(to_toml(
                    settings_tables(result.config), f"Method {method} on the {road_name} road of `qcsim reproduce`: "
                    "`qcsim run --config` on this file reruns it exactly."))
        for road_name, spec in ROADS.items():
            rows = table_rows(road_name, results[road_name])
            tables[road_name] = rows
            write_tables(tmp, road_name, rows, road_settings[road_name])
            runs = {m: results[road_name][m] for m in "ABC"}
            f_time, f_psd, f_road = spec["fig_files"]
            span = (duration_s - 2.0, duration_s) if road_name == "sine" else (duration_s - 5.0, duration_s)
            figures.time_response(runs, tmp / f_time, figure=spec["figs"][0], road=road_name, span_s=span)
            figures.spectral_density(runs, tmp / f_psd, figure=spec["figs"][1], road=road_name)
            figures.road_estimate(results[road_name]["A"], tmp / f_road, figure=spec["figs"][2], road=road_name,
                                  span_s=(duration_s - 1.0, duration_s) if road_name == "sine" else span)

        recording = Recording(rrd_path=tmp / "reproduce.rrd", application_id="qcsim-reproduce")
        try:
            record({f"{road}/": [results[road][m] for m in METHODS] for road in ROADS}, recording)
        finally:
            recording.close()
        seconds = time.perf_counter() - t_start
        summary = {"duration_s": duration_s, "window_s": list(window), "seconds": seconds,
                   "calibration": {k: dataclasses.asdict(v) for k, v in calibrations.items()},
                   "printed_settings": {f"{road}/{method}/{variant}": {"diverged": m["diverged"],
                                                                      "diverged_at_s": m["diverged_at_s"],
                                                                      "acc_z1_rms_m_per_s2": m["rms"]["acc_z1"]}
                                        for (road, method, variant), m in printed.items()},
                   "observer_phase_sine": phase, "verdicts": claims,
                   "tuned": {k: v.as_dict() for k, v in tuned.items()}, "tune_run_s": [TUNE_TRANSIENT_S, TUNE_DURATION_S]}
        write_json(tmp / "summary.json", summary)
        (tmp / "report.md").write_text(report_markdown(summary, tables, results))
    return summary


def report_markdown(summary, tables, results) -> str:
    from qcsim.sim.config import ControlConfig

    import mujoco

    from qcsim.controllers.laws import ControlSettings
    from qcsim.rig.model import build_model

    control, rig, law = ControlConfig(), RigParameters.default(), ControlSettings()
    integrator = mujoco.mjtIntegrator(build_model(rig).opt.integrator).name.removeprefix("mjINT_")
    targets = {road: paper.TABLES[road]["C"]["acc_z1"] for road in ROADS}
    cal = summary["calibration"]
    lines = ["# Reproduction of Yoshimura, Kume, Kurimoto and Hino (2001), Tables 1-2 and Figures 2-7", "",
             f"Simulated: the 3-DOF MuJoCo rig (eq. 2-4, {integrator} at {1e3 * rig.timestep_s:g} ms), "
             f"{summary['duration_s']:g} s per run, "
             f"metrics over {summary['window_s'][0]:g}-{summary['window_s'][1]:g} s; methods A (sliding mode, "
             f"proposed), B (LQ), C (passive), D (conventional sliding mode); Δt = {rig.control_period_s:g} s, "
             f"d = {rig.delay_s:g} s. "
             f"Wall time: {summary['seconds']:.1f} s.", "",
             "## Assumptions (every one labelled Assumed)", "",
             f"- **Road amplitudes** (not printed): the amplitude at which the passive rig has the paper's passive "
             f"body-acceleration RMS, found by Brent's method. Sine 4 Hz: {1e3 * cal['sine']['amplitude_m']:.4g} mm "
             f"(acc RMS {cal['sine']['achieved_acc_rms']:.5g} against {targets['sine']:g} m/s²). Random (flat PSD to 5 Hz, seed 0): "
             f"RMS {1e3 * cal['random']['amplitude_m']:.4g} mm (acc RMS {cal['random']['achieved_acc_rms']:.5g} "
             f"against {targets['random']:g} m/s²).",
             f"- **LQ design variant: {control.design}** (sampled-data: the discrete-time Riccati equation on the "
             "zero-order-hold model at Δt, same weights), in relative coordinates. Eq. 10 as printed (continuous) "
             f"puts a pole too fast to be sampled at {rig.control_period_s:g} s: with the delay, that loop is "
             "unstable (the runs below, and the README's \"Controllers\").",
             f"- **LQ weight r for the design: {control.design_r:g}**, as printed; J below uses the printed weights.",
             f"- **Table damping c3 = {rig.c3_table_Ns_per_m:g} N s/m** (3 % of critical for m3 on k2' + K). "
             "Eq. 4 has none, which leaves m3's table mode all but undamped, and that is the mode the printed gain "
             "destabilises on the 3-DOF rig (the models README).",
             f"- **Method D's law:** u = u_E,lin − k_sw·sign(s) with k_sw = {law.switch_gain_N:g} N. u_E,lin is the equivalent "
             "control of the linear design model; with eq. 12's F, D diverges.",
             "- **Table 1's passive suspension entry:** the paper prints 1.89×10⁻² m, but q1·ż1² alone already "
             "makes its J. The ratio is given against both, and 1.89×10⁻³ is Assumed.",
             f"- **Observer T, u_s*, ε:** the paper's values {tuple(law.T)}, {law.us_star:g}, {law.epsilon_N:g}. Their tuned "
             "counterparts are below.", "",
             "## The printed settings run as printed", "",
             "Each of the two Assumed changes undone in turn (road/method/variant):", ""]
    for key, value in summary["printed_settings"].items():
        state = (f"diverged at {value['diverged_at_s']:.2f} s" if value["diverged"] else
                 f"ran without diverging (acc RMS {value['acc_z1_rms_m_per_s2']:.3g} m/s²)")
        lines.append(f"- {key}: {state}")
    for road_name in ROADS:
        spec = ROADS[road_name]
        lines += ["", f"## {spec['table']}: {road_name} road", "", tables_markdown(road_name, tables[road_name]), ""]
        for fig, name in zip(spec["figs"], spec["fig_files"]):
            lines.append(f"![{fig}]({name})")
        lines.append("")

    lines += ["", "All runs of both roads are in the Rerun recording `reproduce.rrd` (`qcsim view reproduce.rrd`; "
              "a tab per road, entity paths `sine/A/...`, `random/A/...`).", "", "## Verdicts on the paper's claims", "", "| claim | verdict | numbers (Sim) |", "|---|---|---|"]
    for v in summary["verdicts"]:
        lines.append(f"| {v['claim']} | {'reproduced' if v['reproduced'] else '**not reproduced**'} | {v['numbers']} |")
    lines += ["", "## Tuned in simulation (`qcsim tune`, sine road, Method A)", "",
              f"Differential evolution, each generation of candidates one batch; every candidate a "
              f"{summary['tune_run_s'][1]:g} s run, its objective over {summary['tune_run_s'][0]:g}-"
              f"{summary['tune_run_s'][1]:g} s.", "",
              "| setting | Paper | tuned (Sim) | objective: start → best | evaluations | time |", "|---|---|---|---|---|---|"]
    for tuned in summary["tuned"].values():
        names = ", ".join(tuned["names"])
        lines.append(f"| {names} | {', '.join(f'{v:.4g}' for v in tuned['start'])} | "
                     f"{', '.join(f'{v:.4g}' for v in tuned['best'])} | {tuned['objective']}: "
                     f"{tuned['start_score']:.4g} → {tuned['best_score']:.4g} | {tuned['evaluations']} | "
                     f"{tuned['seconds']:.1f} s |")
    return "\n".join(lines) + "\n"
