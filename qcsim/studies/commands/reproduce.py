"""`qcsim reproduce`: the paper's tables and figures, a report and recordings (qcsim.studies.reproduce)."""

from __future__ import annotations

import sys

from qcsim.outputs.terminal import report
from qcsim.studies.commands.flags import number, whole, require_count

NAME = "reproduce"
HELP = "the paper's Tables 1-2 and Figures 2-7, a report, recordings"


def add_arguments(parser) -> None:
    """`qcsim reproduce`'s flags."""
    parser.add_argument("--out", default="runs/reproduce", metavar="DIR",
                        help="output directory (default runs/reproduce)")
    parser.add_argument("--duration", type=number, default=25.0, metavar="S",
                        help="simulated seconds per run (default 25)")
    parser.add_argument("--transient", type=number, default=5.0, metavar="S", help="metrics window start (default 5)")
    parser.add_argument("--controller", action="append", default=[], metavar="SPEC",
                        help="a controller of your own beside A-D on both roads (one more column in every table and "
                             "figure, and verdicts against A, B, C); repeatable")
    parser.add_argument("--metric", action="append", default=[], metavar="SPEC",
                        help="a metric of your own for every method's run on both roads (summary.json's "
                             "user_metrics); repeatable")
    parser.add_argument("--explain", action="store_true",
                        help="also fit the rig to the paper's passive rows, run an ablation of every claim and add "
                             "\"What it would take\" to report.md (minutes, not seconds)")
    parser.add_argument("--tune-evals", type=whole, default=16, metavar="N",
                        help="runs for each of the two tunings, in generations of 8 (default 16)")


def run(args) -> int:
    """The settings and users' controllers checked, then the reproduction; exit 1 if a user's controller diverged."""
    from qcsim.sim.config import RunConfig
    from qcsim.studies.reproduce import reproduce

    require_count("--tune-evals", args.tune_evals)
    RunConfig(duration_s=args.duration, transient_s=args.transient)  # validates both, before any run
    from qcsim.sim import plugins

    specs = [plugins.normalise(spec) for spec in args.controller]  # each loads, before any run
    summary = reproduce(args.out, duration_s=args.duration, transient_s=args.transient, tune_evals=args.tune_evals,
                        command_line=args.argv, controllers=specs, explain=args.explain, metrics=args.metric)
    claims = [v for v in summary["verdicts"] if "user_controller" not in v]
    done = sum(v["reproduced"] for v in claims)
    report(f"reproduced {done} of {len(claims)} claims; wrote {args.out} "
          f"(report.md, tables, figures, recordings) in {summary['seconds']:.1f} s")
    for label in dict.fromkeys(v["user_controller"] for v in summary["verdicts"] if "user_controller" in v):
        mine = [v for v in summary["verdicts"] if v.get("user_controller") == label]
        report(f"{label}: better in {sum(v['reproduced'] for v in mine)} of {len(mine)} comparisons with A, B and C "
              "(report.md, \"Verdicts\")")
    code = 0
    for label, roads in summary.get("user_controllers", {}).items():
        for road, m in roads.items():
            if m["diverged"]:
                print(f"qcsim: controller {label} DIVERGED on the {road} road at t = {m['diverged_at_s']:.3f} s: "
                      f"{m['diverged_reason']}", file=sys.stderr)
                code = 1
    return code
