"""`qcsim sweep`: many runs from a sweep TOML, in batches (qcsim.studies.sweep)."""

from __future__ import annotations

import sys

from qcsim.outputs.terminal import report
from qcsim.studies.commands.flags import whole, require_count

NAME = "sweep"
HELP = "many runs from a sweep TOML (grid and Monte Carlo), in batches"


def add_arguments(parser) -> None:
    """`qcsim sweep`'s flags."""
    parser.add_argument("--config", required=True, metavar="FILE.toml",
                        help="the sweep (format: qcsim/studies/sweep/plan.py)")
    parser.add_argument("--out", default="runs/sweep", metavar="DIR", help="output directory (default runs/sweep)")
    parser.add_argument("--workers", type=whole, default=2, metavar="N", help="local worker processes (default 2)")
    parser.add_argument("--scheduler", metavar="ADDRESS", help="run on a Dask cluster, e.g. tcp://127.0.0.1:8786")
    parser.add_argument("--resume", action="store_true", help="continue DIR: skip the rows already in results.csv")


def run(args) -> int:
    """The plan and folder checked, then the sweep (Ctrl-C keeps the finished rows); exit 1 if rows failed."""
    from qcsim.studies.sweep import completed_rows, load_plan, prepare_sweep, run_sweep

    require_count("--workers", args.workers)
    plan = load_plan(args.config)  # every row checked before any run starts
    target = prepare_sweep(plan, args.out, resume=args.resume)  # the folder too
    from qcsim.studies.commands.cluster import dask_executor

    with dask_executor(args.scheduler) as executor:
        try:
            summary = run_sweep(plan, target, executor=executor, workers=args.workers, resume=args.resume,
                                command_line=args.argv)
        except KeyboardInterrupt:
            kept = len(completed_rows(target.path / "results.csv", plan))
            print(f"qcsim: interrupted; {kept} of {len(plan.rows)} rows kept in {args.out}/results.csv "
                  "(--resume continues)", file=sys.stderr)
            return 130
    for method, stats in summary["by_method"].items():
        acc, j = stats["rms_acc_z1"], stats["J"]
        line = f"{method}: {stats['rows']} rows, {stats['diverged']} diverged"
        if acc:
            line += (f"; acc_z1 RMS mean {acc['mean']:.4g}, std {acc['std']:.3g}, worst {acc['worst']:.4g} m/s^2; "
                     f"J mean {j['mean']:.4g}, worst {j['worst']:.4g}")
        report(line)
    if summary["failed_rows"]:
        print(f"qcsim: {len(summary['failed_rows'])} rows failed (see {args.out}/failures.csv)", file=sys.stderr)
        return 1
    report(f"wrote {args.out}: results.csv, results.parquet, summary.json, distribution.png")
    return 0
