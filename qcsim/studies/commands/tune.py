"""`qcsim tune`: u_s*, ε and the observer T tuned in simulation (qcsim.studies.tune)."""

from __future__ import annotations

import json

from qcsim.studies.commands.flags import number, whole, require_count

NAME = "tune"
HELP = "tune u_s*, ε (min J) and the observer T (min RMS of w − ŵ) in simulation"


def add_arguments(parser) -> None:
    """`qcsim tune`'s flags."""
    parser.add_argument("--what", choices=("sliding", "observer", "both"), default="both")
    parser.add_argument("--road", default="sine", choices=("sine", "random"), help="road (default sine)")
    parser.add_argument("--amplitude", type=number, metavar="M",
                        help="road amplitude (sine) or RMS (random), m (default: calibrated as in reproduce)")
    parser.add_argument("--duration", type=number, metavar="S", help="seconds per run (default 12)")
    parser.add_argument("--transient", type=number, metavar="S", help="window start (default 4)")
    parser.add_argument("--max-evals", type=whole, default=24, metavar="N",
                        help="runs per tuning, in generations of 8 (default 24)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def run(args) -> int:
    """The tunings asked for (qcsim.studies.tune), printed as text or JSON."""
    from qcsim.studies import tune

    require_count("--max-evals", args.max_evals)
    config = tune.tuning_config(args.road, amplitude_m=args.amplitude,
                                duration_s=tune.DURATION_S if args.duration is None else args.duration,
                                transient_s=tune.TRANSIENT_S if args.transient is None else args.transient)
    results = {}
    from tqdm import tqdm

    from qcsim.outputs.terminal import report, show_progress

    parts = [p for p in ("sliding", "observer") if args.what in (p, "both")]
    with tqdm(total=len(parts) * args.max_evals, desc="tune", disable=not show_progress(), leave=False) as bar:
        for part in parts:
            tuner = tune.tune_sliding if part == "sliding" else tune.tune_observer
            results[part] = tuner(config, max_evals=args.max_evals, progress=bar)
    if args.json:
        print(json.dumps({k: v.as_dict() for k, v in results.items()}, indent=2))
        return 0
    for r in results.values():
        report(f"{r.target}: {', '.join(r.names)}: paper {tuple(round(v, 5) for v in r.start)} -> tuned "
              f"{tuple(round(v, 5) for v in r.best)}; {r.objective} {r.start_score:.5g} -> {r.best_score:.5g} "
              f"({r.evaluations} evaluations, {r.seconds:.1f} s)")
    return 0
