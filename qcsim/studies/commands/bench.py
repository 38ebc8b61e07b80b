"""`qcsim bench`: throughput of the closed loop against raw MuJoCo rollout and scipy (qcsim.studies.bench)."""

from __future__ import annotations

import json

from qcsim.errors import QcsimInputError
from qcsim.studies.commands.flags import number, whole, require_count

NAME = "bench"
HELP = "throughput of the closed loop against raw MuJoCo rollout and scipy"


def add_arguments(parser) -> None:
    """`qcsim bench`'s flags."""
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--duration", type=number, default=20.0, metavar="S", help="simulated seconds (default 20)")
    parser.add_argument("--repeats", type=whole, default=3, metavar="N",
                        help="timings per contender, interleaved, the best kept (default 3)")
    parser.add_argument("--batch-repeats", type=whole, default=2, metavar="N",
                        help="timings of the large batch and its floor, interleaved, the best kept (default 2)")
    parser.add_argument("--batch-rigs", type=whole, default=1000, metavar="N",
                        help="rigs in the batch benchmark (default 1000; 0 skips it)")
    parser.add_argument("--batch-duration", type=number, default=10.0, metavar="S",
                        help="seconds per batch run (default 10)")
    parser.add_argument("--threads", type=whole, default=2, metavar="N",
                        help="MuJoCo threads for the batch (default 2)")
    parser.add_argument("--small-batch-rigs", type=whole, default=200, metavar="N",
                        help="rigs in the small batch benchmark, 5 s each (default 200; 0 skips it)")
    parser.add_argument("--env-rigs", type=whole, default=32, metavar="N",
                        help="rigs in the Gymnasium vector-env benchmark, 5 s each or --duration if shorter "
                             "(default 32; 0 skips it; needs the gym extra)")


def run(args) -> int:
    """Every count and duration checked, then the benchmarks (qcsim.studies.bench), printed as text or JSON."""
    from qcsim.studies.bench import run_benchmark, format_benchmark

    from qcsim.errors import require_finite

    require_finite("--duration", args.duration, "a finite number of seconds > 0 and <= 3600", lambda v: 0 < v <= 3600)
    require_finite("--batch-duration", args.batch_duration, "a finite number of seconds > 0 and <= 3600",
                   lambda v: 0 < v <= 3600)
    for flag, value, low in (("--repeats", args.repeats, 1), ("--batch-repeats", args.batch_repeats, 1),
                             ("--batch-rigs", args.batch_rigs, 0),
                             ("--threads", args.threads, 1), ("--small-batch-rigs", args.small_batch_rigs, 0),
                             ("--env-rigs", args.env_rigs, 0)):
        require_count(flag, value, low)
    from tqdm import tqdm

    from qcsim.outputs.terminal import report, show_progress

    batch_timings = len({1, args.threads}) + 2 * args.batch_repeats - 1  # the runs and their floors
    steps = 3 * args.repeats + 1 + (batch_timings + 2 if args.batch_rigs > 0 else 0)
    from qcsim.sim.overlap import PATHS_TAKEN

    paths_before = PATHS_TAKEN.copy()
    with tqdm(total=steps, desc="bench", disable=not show_progress(), leave=False) as bar:
        result = run_benchmark(duration_s=args.duration, repeats=args.repeats, progress=bar)
        if args.batch_rigs > 0:
            from qcsim.studies.bench import run_closed_loop_benchmark

            result.update(run_closed_loop_benchmark(single_duration_s=args.duration, batch_rigs=args.batch_rigs,
                                                    batch_duration_s=args.batch_duration, nthread=args.threads,
                                                    progress=bar, small_batch_rigs=args.small_batch_rigs,
                                                    repeats=args.repeats, batch_repeats=args.batch_repeats))
        if args.env_rigs > 0:
            import importlib.util

            if importlib.util.find_spec("gymnasium") is None:
                raise QcsimInputError("--env-rigs", args.env_rigs, "0, or install the gym extra: "
                                                                   "pip install 'qcsim[gym]'") from None
            from qcsim.studies.bench import run_env_benchmark

            result.update(run_env_benchmark(rigs=args.env_rigs, duration_s=min(5.0, args.duration),
                                            nthread=args.threads, repeats=args.repeats))
    from qcsim.sim.threads import thread_counts

    result["threads"] = {**thread_counts(), "rollout": {"single_run": "the calling thread (nthread 0)",
                                                        "batch_and_vector_env": args.threads},
                         # the paths of the runs the overlapped path could serve (qcsim.sim.overlap)
                         "overlap_paths": dict(PATHS_TAKEN - paths_before)}
    if args.json:  # the data itself, not a report: -q does not hide it
        print(json.dumps(result, indent=2))
    else:
        report(format_benchmark(result))
    return 0
