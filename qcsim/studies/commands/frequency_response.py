"""`qcsim frequency-response`: the transmissibility of the sampled-loop model and of the engine
(qcsim.studies.frequency)."""

from __future__ import annotations

import sys


from qcsim.studies.commands.flags import number, method_list

NAME = "frequency-response"
HELP = "transmissibility road → z̈1, z1 − z2, tyre: model and engine"


def add_arguments(parser) -> None:
    """`qcsim frequency-response`'s flags."""
    parser.add_argument("--method", default="A,B,C,D", help="methods, comma-separated (default A,B,C,D)")
    parser.add_argument("--controller", action="append", default=[], metavar="SPEC",
                        help="a controller of your own too")
    parser.add_argument("--amplitude", type=number, default=1e-4, metavar="M",
                        help="stepped-sine road amplitude, metres (default 1e-4, below the bump-spring gap)")
    parser.add_argument("--frequencies", metavar="HZ,...", help="stepped-sine frequencies, comma-separated "
                                                                 "(default 16 from 0.5 to 20 Hz)")
    parser.add_argument("--sine-duration", type=number, metavar="S",
                        help="each stepped sine's simulated seconds (default 24)")
    parser.add_argument("--fit-window", type=number, metavar="S",
                        help="gain and phase fitted over the last S seconds of each stepped sine (default 8)")
    parser.add_argument("--config", metavar="FILE.toml", help="the rig and controller settings ([rig], [controller])")
    parser.add_argument("--out", default="runs/frequency_response", metavar="DIR", help="output directory")


def run(args) -> int:
    """Every input checked before any run; a stepped sine that diverges is named with its method,
    frequency, time and reason (the outputs mark it `diverged`), exit 1."""
    import numpy as np

    from qcsim.errors import require_finite
    from qcsim.outputs.folders import check_output_dir, output_dir
    from qcsim.sim.config import load_toml
    from qcsim.studies import frequency

    require_finite("--amplitude", args.amplitude, "a finite road amplitude > 0 and <= 0.5 m", lambda v: 0 < v <= 0.5)
    methods = method_list(args.method) + list(args.controller)
    file_data = load_toml(args.config) if args.config else {}
    base = {k: v for k, v in file_data.items() if k in ("rig", "controller", "noise")}
    names = ("frequency_response.csv", "frequency_response.png", "frequency_response.svg", "frequency_response.json")
    # Every setting checked before any run.
    sines = {"duration_s": frequency.ENGINE_DURATION_S if args.sine_duration is None else args.sine_duration,
             "fit_s": frequency.ENGINE_FIT_S if args.fit_window is None else args.fit_window}
    require_finite("--sine-duration", sines["duration_s"], "a finite number of seconds > 0", lambda v: v > 0)
    require_finite("--fit-window", sines["fit_s"], f"a finite number of seconds > 0 and below the stepped sines' "
                   f"{sines['duration_s']:g} s", lambda v: 0 < v < sines["duration_s"])
    configs = [frequency.engine_configs({**base, "run": {"method": method}}, frequency.FREQUENCIES_HZ[:1],
                                        args.amplitude, **sines)[0] for method in methods]
    freqs = frequency.FREQUENCIES_HZ
    if args.frequencies is not None:  # given, even empty: '' is a mistake, not "the defaults"
        freqs = frequency.parse_frequencies(args.frequencies, 0.5 / configs[0].rig.control_period_s)
    out = check_output_dir(args.out, command="frequency-response", names=names)
    from tqdm import tqdm

    from qcsim.outputs import terminal

    with tqdm(total=len(methods) * len(freqs), desc="frequency-response", unit="sine",
              disable=not terminal.show_progress(), leave=False) as bar:
        doc = frequency.frequency_response(methods, base_tables=base, amplitude_m=args.amplitude,
                                           frequencies_hz=freqs, engine_duration_s=sines["duration_s"],
                                           engine_fit_s=sines["fit_s"], progress=bar)
    with output_dir(out, extra={"command_line": args.argv}) as tmp:
        frequency.write_outputs(tmp, doc)
    at = int(np.argmin(np.abs(np.array(freqs) - 4.0)))
    for label, gains in doc["engine"].items():
        model = doc["model"].get(label)
        engine = abs(gains["acc_z1"][at])
        line = f"{label}: |z̈1/w| at {freqs[at]:g} Hz " + (f"{engine:.4g} (m/s²)/m on the engine" if np.isfinite(engine)
                                                           else "not measured on the engine (the run diverged)")
        if label in doc["unstable_model"]:
            line += f"; the sampled-loop model is unstable (spectral radius {doc['unstable_model'][label]:.4g})"
        elif model:
            line += f", {abs(model['acc_z1'][at]):.4g} in the sampled-loop model"
        elif label in doc["no_model"]:
            line += f"; no model curve or margins: {doc['no_model'][label]}"
        terminal.report(line)
    for label, outputs in frequency.agreement(doc).items():
        terminal.report(f"{label}: engine against model, worst over outputs and frequencies: gain "
              f"{100 * max(v['gain_rel'] for v in outputs.values()):.2g} %, phase "
              f"{max(v['phase_deg'] for v in outputs.values()):.2g}°")
    for label, m in doc["margins"].items():
        if m is not None:
            terminal.report(f"{label}: loop cut at the actuator's input: " + "; ".join(filter(None, (
                m["gain_margin"] is not None and f"gain margin {m['gain_margin']:.4g} ({m['gain_margin_dB']:.3g} dB) "
                                                f"at {m['phase_crossover_hz']:.4g} Hz",
                m["phase_margin_deg"] is not None and f"phase margin {m['phase_margin_deg']:.4g}° "
                                                      f"at {m['gain_crossover_hz']:.4g} Hz")))
                  or "no margin defined (no crossing)")
    terminal.report(f"wrote {out.path}: frequency_response.csv, .png, .svg, .json")
    for label, runs in doc["diverged"].items():
        if runs:
            print(f"qcsim: method {label} DIVERGED at " + "; ".join(  # a run's outcome, shown with -q too
                f"{d['frequency_hz']:g} Hz (t = {d['diverged_at_s']:.3f} s: {d['reason']})" for d in runs),
                  file=sys.stderr)
    return 1 if any(doc["diverged"].values()) else 0
