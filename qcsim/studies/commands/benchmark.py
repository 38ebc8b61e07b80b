"""`qcsim benchmark`: every built-in, shipped and given controller on the standard scenarios, a
leaderboard, Pareto figures and recordings (qcsim.studies.benchmark)."""

from __future__ import annotations

import sys

from qcsim.studies.commands.flags import require_count, whole

NAME = "benchmark"
HELP = "every controller on a standard set of roads: a leaderboard, Pareto figures, recordings"


def add_arguments(parser) -> None:
    """`qcsim benchmark`'s flags."""
    parser.add_argument("--controller", action="append", default=[], metavar="SPEC",
                        help="a controller of your own beside the built-in and shipped ones: package.module:NAME, "
                             "path/to/file.py:NAME or an entry point's NAME; repeatable")
    parser.add_argument("--method", default="A,B,C,D", metavar="A,B,C,D",
                        help="the built-in methods, comma-separated (default A,B,C,D)")
    parser.add_argument("--no-shipped", action="store_true",
                        help="leave out the controllers that ship with qcsim (qcsim.controllers.literature)")
    parser.add_argument("--quick", action="store_true", help="the reduced set (well under a minute)")
    parser.add_argument("--scenarios", metavar="FILE.toml",
                        help="scenarios of your own beside the built-in ones (format: docs/benchmark.md)")
    parser.add_argument("--scenario", action="append", default=[], metavar="NAME",
                        help="run only this scenario or group (repeatable)")
    parser.add_argument("--workers", type=whole, metavar="N", help="local worker processes (default: every core)")
    parser.add_argument("--scheduler", metavar="ADDRESS", help="run on a Dask cluster, e.g. tcp://127.0.0.1:8786")
    parser.add_argument("--out", default="runs/benchmark", metavar="DIR",
                        help="output directory (default runs/benchmark)")


def run(args) -> int:
    """Everything checked, then the runs and the files; the overall ranking on the terminal. Exit 1
    if a controller of the user's diverged somewhere (leaderboard.md says where)."""
    from qcsim.studies.benchmark import benchmark
    from qcsim.outputs import terminal
    from qcsim.studies.commands.cluster import dask_executor

    if args.workers is not None:
        require_count("--workers", args.workers)
    with dask_executor(args.scheduler) as executor:
        document = benchmark(args.out, methods=args.method, controllers=args.controller, quick=args.quick,
                             scenarios_file=args.scenarios, only=args.scenario, shipped=not args.no_shipped,
                             workers=args.workers, executor=executor, command_line=args.argv)
    overall = document["ranking"]["overall"]
    terminal.report(f"benchmark: {len(document['controllers'])} controllers on {len(document['scenarios'])} scenarios "
          f"in {document['seconds']:.1f} s; overall: "
          + ", ".join(f"{p['place']}. {p['controller']} ({p['score']:.2f})" for p in overall))
    yours = {c["name"] for c in document["controllers"] if c["source"] == "yours"}
    code = 0
    for r in document["runs"]:
        if r["diverged"] and r["controller"] in yours:
            print(f"qcsim: controller {r['controller']} DIVERGED on {r['scenario']} "  # shown with -q too
                  f"at t = {r['diverged_at_s']:.3f} s: {r['diverged_reason']}", file=sys.stderr)
            code = 1
    terminal.report(f"wrote {args.out}: leaderboard.md, leaderboard.csv, leaderboard.json, Pareto figures, "
                    "recordings, settings/")
    return code
