"""report.md: assumptions, the printed settings run as printed, Tables 1-2, figures, verdicts, tuning."""

from __future__ import annotations

from qcsim.rig.params import RigParameters
from qcsim.studies import paper
from qcsim.studies.reproduce.spec import ROADS
from qcsim.studies.reproduce.tables import tables_markdown

def report_markdown(summary, tables, results) -> str:
    """report.md: its sections in order (each function below is one), joined by newlines."""
    from qcsim.sim.config import ControlConfig

    import mujoco

    from qcsim.controllers.laws import ControlSettings
    from qcsim.rig.model import build_model

    control, rig, law = ControlConfig(), RigParameters.default(), ControlSettings()
    integrator = mujoco.mjtIntegrator(build_model(rig).opt.integrator).name.removeprefix("mjINT_")
    lines = [*_heading(summary, rig, integrator), *_assumptions(summary, control, rig, law),
             *_printed_settings(summary), *_tables(tables), *_transmissibility(summary), *_verdicts(summary),
             *_tuned(summary)]
    return "\n".join(lines) + "\n"


def _heading(summary, rig, integrator) -> list:
    """The title and what was simulated: the rig, its integrator and step, the runs' window, the wall time."""
    return ["# Reproduction of Yoshimura, Kume, Kurimoto and Hino (2001), Tables 1-2 and Figures 2-7", "",
            f"Simulated: the 3-DOF MuJoCo rig (eq. 2-4, {integrator} at {1e3 * rig.timestep_s:g} ms), "
            f"{summary['duration_s']:g} s per run, "
            f"metrics over {summary['window_s'][0]:g}-{summary['window_s'][1]:g} s; methods A (sliding mode, "
            f"proposed), B (LQ), C (passive), D (conventional sliding mode); Δt = {rig.control_period_s:g} s, "
            f"d = {rig.delay_s:g} s. "
            f"Wall time: {summary['seconds']:.1f} s.", ""]


def _assumptions(summary, control, rig, law) -> list:
    """"Assumptions": every setting the paper does not print, or prints and the reproduction changes."""
    targets = {road: paper.TABLES[road]["C"]["acc_z1"] for road in ROADS}
    cal = summary["calibration"]
    return ["## Assumptions (every one labelled Assumed)", "",
            f"- **Road amplitudes** (not printed): the amplitude at which the passive rig has the paper's passive "
            f"body-acceleration RMS, found by Brent's method. Sine 4 Hz: {1e3 * cal['sine']['amplitude_m']:.4g} mm "
            f"(acc RMS {cal['sine']['achieved_acc_rms']:.5g} against {targets['sine']:g} m/s²). "
            "Random (flat PSD to 5 Hz, seed 0): "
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
            f"- **Method D's law:** u = u_E,lin − k_sw·sign(s) with k_sw = {law.switch_gain_N:g} N. "
            "u_E,lin is the equivalent "
            "control of the linear design model; with eq. 12's F, D diverges.",
            "- **Table 1's passive suspension entry:** the paper prints 1.89×10⁻² m, but q1·ż1² alone already "
            "makes its J. The ratio is given against both, and 1.89×10⁻³ is Assumed.",
            f"- **Observer T, u_s*, ε:** the paper's values {tuple(law.T)}, {law.us_star:g}, {law.epsilon_N:g}. "
            "Their tuned "
            "counterparts are below.", ""]


def _printed_settings(summary) -> list:
    """"The printed settings run as printed": each printed variant stable or diverged, and when."""
    lines = ["## The printed settings run as printed", "",
             "Each of the two Assumed changes undone in turn (road/method/variant):", ""]
    for key, value in summary["printed_settings"].items():
        state = (f"diverged at {value['diverged_at_s']:.2f} s" if value["diverged"] else
                 f"ran without diverging (acc RMS {value['acc_z1_rms_m_per_s2']:.3g} m/s²)")
        lines.append(f"- {key}: {state}")
    return lines


def _tables(tables) -> list:
    """Tables 1-2, each with its road's figures."""
    lines = []
    for road_name in ROADS:
        spec = ROADS[road_name]
        lines += ["", f"## {spec['table']}: {road_name} road", "", tables_markdown(road_name, tables[road_name]), ""]
        for fig, name in zip(spec["figs"], spec["fig_files"], strict=True):
            lines.append(f"![{fig}]({name})")
        lines.append("")
    return lines


def _transmissibility(summary) -> list:
    """"Transmissibility": the model's curves, and the engine's stepped sines' agreement when they ran."""
    from qcsim.studies.reproduce.spec import TRANSMISSIBILITY_FIGURE

    lines = ["", "## Transmissibility (not in the paper)", "",
             "Road → body acceleration, suspension travel and tyre deflection of B and C, from the sampled, delayed "
             "linear loop (observer, predictor and delay line included)."]
    agreement = summary.get("transmissibility_agreement")
    if agreement is None:
        lines[-1] += (" `qcsim reproduce --explain` and `qcsim frequency-response` add the engine's stepped sines "
                      "for every method.")
    else:
        lines[-1] += (" The markers are the engine's stepped sines for every method (A and D: their describing "
                      "functions at that road amplitude); frequency_response.csv holds the numbers. Engine against "
                      "model, worst over the three outputs and the frequencies: "
                      + "; ".join(f"{m} gain {100 * max(v['gain_rel'] for v in outs.values()):.2g} %, phase "
                                  f"{max(v['phase_deg'] for v in outs.values()):.2g}°" for m, outs in agreement.items())
                      + ".")
    lines += ["", f"![transmissibility]({TRANSMISSIBILITY_FIGURE})"]
    return lines


def _verdicts(summary) -> list:
    """Where the recording is, then "Verdicts on the paper's claims" (and on users' controllers)."""
    lines = ["", "All runs of both roads are in the Rerun recording `reproduce.rrd` (`qcsim view reproduce.rrd`; "
             "a tab per road, entity paths `sine/A/...`, `random/A/...`).", "",
             "## Verdicts on the paper's claims", "", "| claim | verdict | numbers (Sim) |", "|---|---|---|"]
    for v in summary["verdicts"]:
        if "user_controller" in v:  # a comparison, not one of the paper's claims
            verdict = "yes" if v["reproduced"] else "**no**"
        else:
            verdict = "reproduced" if v["reproduced"] else "**not reproduced**"
        lines.append(f"| {v['claim']} | {verdict} | {v['numbers']} |")
    return lines


def _tuned(summary) -> list:
    """"Tuned in simulation": each tuning's settings beside the paper's, its objective and its time."""
    lines = ["", "## Tuned in simulation (`qcsim tune`, sine road, Method A)", "",
             f"Differential evolution, each generation of candidates one batch; every candidate a "
             f"{summary['tune_run_s'][1]:g} s run, its objective over {summary['tune_run_s'][0]:g}-"
             f"{summary['tune_run_s'][1]:g} s.", "",
             "| setting | Paper | tuned (Sim) | objective: start → best | evaluations | time |",
             "|---|---|---|---|---|---|"]
    for tuned in summary["tuned"].values():
        names = ", ".join(tuned["names"])
        lines.append(f"| {names} | {', '.join(f'{v:.4g}' for v in tuned['start'])} | "
                     f"{', '.join(f'{v:.4g}' for v in tuned['best'])} | {tuned['objective']}: "
                     f"{tuned['start_score']:.4g} → {tuned['best_score']:.4g} | {tuned['evaluations']} | "
                     f"{tuned['seconds']:.1f} s |")
    return lines
