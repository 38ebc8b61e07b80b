"""The `qcsim` command line: `qcsim run`, `reproduce`, `tune`, `sweep`, `view`, `bench`.

Bad input is one line on stderr naming the parameter, its value and what is allowed, exit 2.
Every output path is checked before anything runs (qcsim.outputs.folders). Exit codes: EXIT_CODES.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import re
import sys

from qcsim.errors import QcsimInputError

EXIT_CODES = {0: "success", 1: "a run diverged, or sweep rows failed (the outputs say which and when)",
              2: "bad input: a setting, file or path (one line names it; nothing was run or changed)",
              70: "an internal error of qcsim (one line; QCSIM_DEBUG=1 shows the traceback)",
              130: "interrupted (Ctrl-C or SIGTERM); nothing half-written"}


class UsageError(Exception):
    """A command line argparse cannot parse (printed as one line, exit 2)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise UsageError(f"{message} (see `{self.prog} --help`)")


def _number(text: str) -> float:
    """A number flag's value: a plain decimal number (no `1_0`, no digits of other scripts, no nan)."""
    from qcsim.rig.csv_input import NUMBER_RULE, parse_number

    value = parse_number(text)
    if value is None:
        raise argparse.ArgumentTypeError(f"{text!r} is not one of the {NUMBER_RULE}")
    return value


def _whole(text: str) -> int:
    """A count or port flag's value: ASCII digits with an optional sign."""
    if not re.fullmatch(r"[+-]?[0-9]+", text.strip()):
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number written in digits 0-9")
    return int(text)




def _parser() -> argparse.ArgumentParser:
    from qcsim import __version__

    epilog = "exit codes: " + "; ".join(f"{k} {v}" for k, v in EXIT_CODES.items())
    parser = _Parser(prog="qcsim", description="Quarter-car active-suspension rig simulator "
                     "(Yoshimura et al., sliding mode control), MuJoCo engine.", epilog=epilog)
    parser.add_argument("--version", action="version", version=f"qcsim {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="simulate one run and write metrics.json and trajectory.csv")
    run.add_argument("--method", help="A sliding mode, B LQ, C passive, D conventional sliding mode (default C); "
                                      "several, comma-separated (A,B,C), run side by side into DIR/<method>/")
    run.add_argument("--controller", action="append", default=[], metavar="SPEC",
                     help="a controller of your own: package.module:NAME, path/to/file.py:NAME or an installed "
                          "entry point's NAME (group qcsim.controllers); repeatable, and runs beside --method's")
    run.add_argument("--road", help="sine, random, iso8608, bump or csv (default sine), or a road of your own: "
                                    "package.module:NAME, path/to/file.py:NAME or an entry point (group qcsim.roads)")
    run.add_argument("--metric", action="append", default=[], metavar="SPEC",
                     help="a metric of your own, beside the built-in ones: package.module:NAME, path/to/file.py:NAME "
                          "or an entry point (group qcsim.metrics); repeatable")
    run.add_argument("--amplitude", type=_number, metavar="M",
                     help="sine amplitude, random-road RMS or bump height, metres")
    run.add_argument("--frequency", type=_number, metavar="HZ", help="sine frequency, hertz (default 4)")
    run.add_argument("--bandwidth", type=_number, metavar="HZ", help="random-road bandwidth, hertz (default 5)")
    run.add_argument("--seed", type=_whole, metavar="N", help="random or ISO 8608 road seed")
    run.add_argument("--iso-class", metavar="C", help="ISO 8608 road class A-H")
    run.add_argument("--speed", type=_number, metavar="M_PER_S", help="ISO 8608 driving speed, m/s")
    run.add_argument("--road-file", metavar="CSV", help="CSV road of t_s, w_m rows")
    run.add_argument("--duration", type=_number, metavar="S", help="simulated time, seconds (default 20)")
    run.add_argument("--transient", type=_number, metavar="S",
                     help="metrics window starts here, seconds (default: a quarter of the run, at most 5)")
    run.add_argument("--plant", help="3dof (MuJoCo rig, default) or 2dof (reduced model, scipy)")
    run.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                     help="rig parameter override, e.g. m1_kg=40 (repeatable; names as in [rig])")
    run.add_argument("--control", action="append", default=[], metavar="NAME=VALUE",
                     help="controller setting, e.g. design=continuous, design_r=1e-8, us_star=1.01, "
                          "predictor=rectangle, observer=true, T=0,0,0.007,0.012 (repeatable)")
    run.add_argument("--stability", action="store_true",
                     help="print the closed-loop stability report of the LQ designs")
    run.add_argument("--config", metavar="FILE.toml", help="settings file ([run], [road], [rig], [noise], [controller])")
    run.add_argument("--out", default="runs/latest", metavar="DIR",
                     help="output folder: new, empty, or one qcsim wrote (default runs/latest)")
    _add_viewer_flags(run)

    rep = sub.add_parser("reproduce", help="the paper's Tables 1-2 and Figures 2-7, a report, recordings")
    rep.add_argument("--out", default="runs/reproduce", metavar="DIR", help="output directory (default runs/reproduce)")
    rep.add_argument("--duration", type=_number, default=25.0, metavar="S", help="simulated seconds per run (default 25)")
    rep.add_argument("--transient", type=_number, default=5.0, metavar="S", help="metrics window start (default 5)")
    rep.add_argument("--controller", action="append", default=[], metavar="SPEC",
                     help="a controller of your own beside A-D on both roads (one more column in every table and "
                          "figure, and verdicts against A, B, C); repeatable")
    rep.add_argument("--explain", action="store_true",
                     help="also fit the rig to the paper's passive rows, run an ablation of every claim and add "
                          "\"What it would take\" to report.md (minutes, not seconds)")
    rep.add_argument("--tune-evals", type=_whole, default=16, metavar="N",
                     help="runs for each of the two tunings, in generations of 8 (default 16)")

    tune = sub.add_parser("tune", help="tune u_s*, ε (min J) and the observer T (min RMS of w − ŵ) in simulation")
    tune.add_argument("--what", choices=("sliding", "observer", "both"), default="both")
    tune.add_argument("--road", default="sine", choices=("sine", "random"), help="road (default sine)")
    tune.add_argument("--amplitude", type=_number, metavar="M",
                      help="road amplitude (sine) or RMS (random), m (default: calibrated as in reproduce)")
    tune.add_argument("--duration", type=_number, metavar="S", help="seconds per run (default 12)")
    tune.add_argument("--transient", type=_number, metavar="S", help="window start (default 4)")
    tune.add_argument("--max-evals", type=_whole, default=24, metavar="N", help="runs per tuning, in generations of 8 (default 24)")
    tune.add_argument("--json", action="store_true", help="print one JSON object")

    sweep = sub.add_parser("sweep", help="many runs from a sweep TOML (grid and Monte Carlo), in batches")
    sweep.add_argument("--config", required=True, metavar="FILE.toml", help="the sweep (format: qcsim/studies/sweep/plan.py)")
    sweep.add_argument("--out", default="runs/sweep", metavar="DIR", help="output directory (default runs/sweep)")
    sweep.add_argument("--workers", type=_whole, default=2, metavar="N", help="local worker processes (default 2)")
    sweep.add_argument("--scheduler", metavar="ADDRESS", help="run on a Dask cluster, e.g. tcp://127.0.0.1:8786")
    sweep.add_argument("--resume", action="store_true", help="continue DIR: skip the rows already in results.csv")

    freq = sub.add_parser("frequency-response", help="transmissibility road → z̈1, z1 − z2, tyre: model and engine")
    freq.add_argument("--method", default="A,B,C,D", help="methods, comma-separated (default A,B,C,D)")
    freq.add_argument("--controller", action="append", default=[], metavar="SPEC", help="a controller of your own too")
    freq.add_argument("--amplitude", type=_number, default=1e-4, metavar="M",
                      help="stepped-sine road amplitude, metres (default 1e-4, below the bump-spring gap)")
    freq.add_argument("--frequencies", metavar="HZ,...", help="stepped-sine frequencies, comma-separated "
                                                               "(default 16 from 0.5 to 20 Hz)")
    freq.add_argument("--config", metavar="FILE.toml", help="the rig and controller settings ([rig], [controller])")
    freq.add_argument("--out", default="runs/frequency_response", metavar="DIR", help="output directory")

    ident = sub.add_parser("identify", help="fit rig parameters to a measured run (system identification)")
    ident.add_argument("--data", required=True, metavar="FILE.csv",
                       help="a measured run with the columns of trajectory.csv: time_s, road_w_m, u_command_N, "
                            "z1_m, z2_m, and optionally w_prime_m, acc_z1_m_per_s2")
    ident.add_argument("--fit", required=True, metavar="NAMES", help="rig parameters to fit, comma-separated, "
                                                                     "e.g. c_Ns_per_m,delay_s,pole_friction_z1_N")
    ident.add_argument("--config", metavar="FILE.toml", help="the rig to start from ([rig] table; default the MJCF's)")
    ident.add_argument("--param", action="append", default=[], metavar="NAME=VALUE", help="a starting rig value")
    ident.add_argument("--max-iter", type=_whole, default=50, metavar="N", help="least-squares iterations (default 50)")
    ident.add_argument("--out", default="runs/identify", metavar="DIR", help="output directory (default runs/identify)")

    view = sub.add_parser("view", help="open a saved .rrd recording in the Rerun viewer, or serve it to a browser")
    view.add_argument("file", metavar="FILE", help="a recording written with --rrd")
    view.add_argument("--web", action="store_true", help="serve the Rerun web viewer with FILE on 127.0.0.1 "
                                                         "(no display needed); prints the address; Ctrl-C stops")
    _add_port_flags(view)

    bench = sub.add_parser("bench", help="throughput of the closed loop against raw MuJoCo rollout and scipy")
    bench.add_argument("--json", action="store_true", help="print one JSON object")
    bench.add_argument("--duration", type=_number, default=20.0, metavar="S", help="simulated seconds (default 20)")
    bench.add_argument("--repeats", type=_whole, default=3, metavar="N", help="timings per contender (default 3)")
    bench.add_argument("--batch-rigs", type=_whole, default=1000, metavar="N",
                       help="rigs in the batch benchmark (default 1000; 0 skips it)")
    bench.add_argument("--batch-duration", type=_number, default=10.0, metavar="S",
                       help="seconds per batch run (default 10)")
    bench.add_argument("--threads", type=_whole, default=2, metavar="N", help="MuJoCo threads for the batch (default 2)")
    bench.add_argument("--small-batch-rigs", type=_whole, default=200, metavar="N",
                       help="rigs in the small batch benchmark, 5 s each (default 200; 0 skips it)")
    bench.add_argument("--env-rigs", type=_whole, default=32, metavar="N",
                       help="rigs in the Gymnasium vector-env benchmark, 5 s each or --duration if shorter (default 32; 0 skips it; "
                            "needs the gym extra)")
    return parser


def _add_viewer_flags(parser) -> None:
    parser.add_argument("--rrd", metavar="FILE", help="save a Rerun recording (headless)")
    parser.add_argument("--spawn", action="store_true", help="open the Rerun viewer and stream to it")
    parser.add_argument("--connect", metavar="URL", help="stream to a running Rerun viewer, "
                        "e.g. rerun+http://127.0.0.1:9876/proxy")
    parser.add_argument("--serve-web", action="store_true",
                        help="serve the Rerun web viewer on 127.0.0.1 and stream the run to it (no display needed); "
                             "prints the address; keeps serving after the run until Ctrl-C")
    _add_port_flags(parser)


def _add_port_flags(parser) -> None:
    parser.add_argument("--web-port", type=_whole, metavar="PORT", help="the web viewer's port (default: a free one)")
    parser.add_argument("--grpc-port", type=_whole, metavar="PORT",
                        help="the port the page loads the recording from (default: a free one)")


def _require_count(flag: str, value: int, low: int = 1) -> None:
    if value < low:
        raise QcsimInputError(flag, value, f"a whole number >= {low}")


def _methods(text) -> list[str]:
    if text is None:
        text = "C"
    if not isinstance(text, str):
        raise QcsimInputError("run.method", text, 'a method word in quotes: "A", "B", "C" or "D"')
    methods = [m.strip() for m in text.split(",")]
    if len(set(methods)) != len(methods):
        raise QcsimInputError("method", text, "each method at most once")
    return methods


def _run_overrides(args) -> dict:
    """Flags → the nested layout of a TOML config."""
    run = {k: v for k, v in (("plant", args.plant), ("duration_s", args.duration),
                             ("transient_s", args.transient)) if v is not None}
    return {"run": run, "rig": _rig_overrides(args.param), "controller": _control_overrides(args.control)}


def _rig_overrides(items) -> dict:
    """--param NAME=VALUE flags → the [rig] table."""
    rig = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep:
            raise QcsimInputError("param", item, "NAME=VALUE, e.g. m1_kg=40")
        number = None if value.lower() == "none" else _strict(value)
        if number is None and value.lower() != "none":
            raise QcsimInputError(f"param {name}", value, "a plain decimal number (or none)")
        rig[name] = number
    return rig


_TEXT_SETTINGS = {"design", "observer", "predictor"}


def _strict(text: str) -> float | None:
    from qcsim.rig.csv_input import parse_number

    return parse_number(text)


def _control_overrides(items) -> dict:
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep:
            raise QcsimInputError("control", item, "NAME=VALUE, e.g. design=continuous")
        if name in _TEXT_SETTINGS:
            out[name] = value
            continue
        numbers = [_strict(v) for v in value.split(",")] if name == "T" else [_strict(value)]
        if None in numbers:
            raise QcsimInputError(f"controller.{name}", value, "a plain decimal number (T: four comma-separated numbers)")
        out[name] = numbers if name == "T" else numbers[0]
    return out


_ROAD_FLAGS = ("amplitude", "frequency", "bandwidth", "seed", "iso-class", "speed", "road-file")


def _apply_road_flags(args, road: dict) -> None:
    """The road flags into the road's settings, each by its road class's `command_line_flags()`
    (qcsim.rig.roads); a flag the road kind has no setting for is refused, and so is a missing
    setting the kind cannot do without (a CSV road's file)."""
    from qcsim.rig.roads import ROADS

    kind = road.get("kind", "sine")
    cls = ROADS.get(kind)
    flags = cls.command_line_flags() if cls is not None else {}
    for flag in _ROAD_FLAGS:
        value = getattr(args, flag.replace("-", "_"))
        if value is None:
            continue
        if flag not in flags:
            raise QcsimInputError(f"--{flag}", value, f"not a setting of the {kind} road")
        road[flags[flag]] = value
    for flag, field in flags.items():  # a setting without a default comes from its flag or the file
        if cls is not None and field not in road and _required(cls, field):
            raise QcsimInputError(f"--{flag}", None, f"a CSV file is required for --road {kind}"
                                  if field == "path" else f"--{flag} is required for --road {kind}")


def _required(cls, field: str) -> bool:
    import dataclasses

    return any(f.name == field and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
               for f in dataclasses.fields(cls))


def _cmd_run(args) -> int:
    from qcsim.sim.config import build_config, load_toml, warnings_for
    from qcsim.outputs.folders import check_output_dir, check_output_file, output_dir, output_file
    from qcsim.outputs.run_files import RUN_FILES, write_run_files
    from qcsim.sim.batch import run

    file_data = load_toml(args.config) if args.config else {}
    file_road = file_data.pop("road", {})
    kind = args.road or file_road.get("kind", "sine")
    # The file's road settings apply only to the file's road kind.
    road = {**file_road, "kind": kind} if file_road.get("kind", "sine") == kind else {"kind": kind}
    _apply_road_flags(args, road)
    overrides = _run_overrides(args)
    overrides["road"] = road
    if args.metric:  # beside the file's [metrics] extra
        overrides["metrics"] = {"extra": [*file_data.get("metrics", {}).get("extra", []), *args.metric]}
    if args.method or args.controller:  # the flags choose the methods; else the file's (default C)
        methods = (_methods(args.method) if args.method else []) + list(args.controller)
    else:
        methods = [None]
    configs = []
    for method in methods:
        if method is not None:
            overrides["run"]["method"] = method
        configs.append(build_config(file_data, overrides))  # every setting checked before any run
    labels = [c.label for c in configs]
    if len(set(labels)) != len(labels):
        raise QcsimInputError("--controller", ",".join(labels), "controllers with different names (each gets DIR/NAME/)")
    # Every output checked before any run: nothing runs that could not be written.
    names = RUN_FILES if len(configs) == 1 else tuple(f"{label}/{name}" for label in labels for name in RUN_FILES)
    out = check_output_dir(args.out, command="run", names=names)
    rrd = check_output_file(args.rrd, out=out, reserved=RUN_FILES if len(configs) == 1 else labels) if args.rrd else None
    _check_viewer_flags(args)
    for config in configs:
        for warning in warnings_for(config):
            print(f"qcsim: warning: method {config.label}: {warning}", file=sys.stderr)
    with contextlib.ExitStack() as stack:
        server = None
        if args.serve_web:  # up before the runs, so the address is on screen while they run
            from qcsim.outputs.web_viewer import WebViewer

            server = stack.enter_context(WebViewer(web_port=args.web_port, grpc_port=args.grpc_port))
            _announce(server, "the runs will stream")
        results = [run(config) for config in configs]
        urls = ([args.connect] if args.connect else []) + ([server.grpc_url] if server else [])
        with output_file(rrd if rrd is not None and rrd.inside is None else None) as (rrd_tmp, commit_rrd):
            with output_dir(out, extra={"command_line": args.argv}) as tmp:
                for result in results:
                    write_run_files(result, tmp if len(results) == 1 else tmp / result.config.label)
                if args.rrd or args.spawn or urls:
                    from qcsim.outputs.recording import Recording, record

                    path = None if rrd is None else (tmp / rrd.inside if rrd.inside else rrd_tmp)
                    if path is not None:
                        path.parent.mkdir(parents=True, exist_ok=True)  # a subfolder of the outputs
                    recording = Recording(rrd_path=path, spawn=args.spawn, connect_urls=urls)
                    try:
                        record({"": results}, recording)
                    finally:
                        recording.close()
            commit_rrd()  # the recording only after the outputs: both complete, or neither
        code = 0
        for config, result in zip(configs, results):
            if result.stability is not None:
                _print_stability(result.stability, config.control.design, verbose=args.stability)
            code = max(code, _report(config, result.metrics))
        print(f"wrote {out.path}" + (f" and {rrd.path}" if rrd is not None and rrd.inside is None else ""),
              flush=True)
        if server is not None:
            print(f"serving the runs at {server.url} until Ctrl-C", flush=True)
            served = server.wait()
            code = max(code, served)
    return code


def _check_viewer_flags(args) -> None:
    """--spawn needs a display; --connect needs a viewer listening at a well-formed address."""
    from qcsim.errors import MissingViewer
    from qcsim.outputs.recording import check_viewer_url, has_display

    if args.spawn and not has_display():
        raise MissingViewer("--spawn needs a display (DISPLAY or WAYLAND_DISPLAY is not set): "
                            "use --serve-web for a browser, or save with --rrd FILE and open it with `qcsim view FILE`")
    if args.connect:
        check_viewer_url(args.connect)
    if not args.serve_web:
        for flag, value in (("--web-port", args.web_port), ("--grpc-port", args.grpc_port)):
            if value is not None:
                raise QcsimInputError(flag, value, "used with --serve-web only")


def _report(config, m) -> int:
    if m["diverged"]:
        print(f"qcsim: method {config.label} DIVERGED at t = {m['diverged_at_s']:.3f} s: {m['diverged_reason']}",
              file=sys.stderr)
        return 1
    from qcsim.sim.config import result_warnings
    from qcsim.sim.metrics import METRICS, value_text

    def words(metrics) -> str:  # every metric the run has (qcsim.sim.metrics.METRICS), units in ASCII
        return ", ".join(f"{metric.label.removeprefix('event: ')} {value_text(value)}" + ("" if metric.unit == "—" else " " + metric.unit
                         .replace("²", "^2")) for metric, value in ((x, x.value(m)) for x in metrics) if value is not None)

    print(f"method {config.label} on {config.plant}, window {m['window_s'][0]}-{m['window_s'][1]} s: "
          + words([x for x in METRICS if x.path[0] != "event"]))
    if "event" in m:
        print("  " + words([x for x in METRICS if x.path[0] == "event"]))
    if m.get("extra"):
        print("  yours: " + ", ".join(f"{name} {value_text(value)}" for name, value in m["extra"].items()))

    for warning in result_warnings(config, m):
        print(f"qcsim: warning: method {config.label}: {warning}", file=sys.stderr)
    return 0


def _cmd_reproduce(args) -> int:
    from qcsim.sim.config import RunConfig
    from qcsim.studies.reproduce import reproduce

    _require_count("--tune-evals", args.tune_evals)
    RunConfig(duration_s=args.duration, transient_s=args.transient)  # validates both, before any run
    from qcsim.sim import plugins

    specs = [plugins.normalise(spec) for spec in args.controller]  # each loads, before any run
    summary = reproduce(args.out, duration_s=args.duration, transient_s=args.transient, tune_evals=args.tune_evals,
                        command_line=args.argv, controllers=specs, explain=args.explain)
    claims = [v for v in summary["verdicts"] if "user_controller" not in v]
    done = sum(v["reproduced"] for v in claims)
    print(f"reproduced {done} of {len(claims)} claims; wrote {args.out} "
          f"(report.md, tables, figures, recordings) in {summary['seconds']:.1f} s")
    for label in dict.fromkeys(v["user_controller"] for v in summary["verdicts"] if "user_controller" in v):
        mine = [v for v in summary["verdicts"] if v.get("user_controller") == label]
        print(f"{label}: better in {sum(v['reproduced'] for v in mine)} of {len(mine)} comparisons with A, B and C "
              "(report.md, \"Verdicts\")")
    code = 0
    for label, roads in summary.get("user_controllers", {}).items():
        for road, m in roads.items():
            if m["diverged"]:
                print(f"qcsim: controller {label} DIVERGED on the {road} road at t = {m['diverged_at_s']:.3f} s: "
                      f"{m['diverged_reason']}", file=sys.stderr)
                code = 1
    return code


def _cmd_tune(args) -> int:
    from qcsim.studies import tune

    _require_count("--max-evals", args.max_evals)
    config = tune.tuning_config(args.road, amplitude_m=args.amplitude,
                                duration_s=tune.DURATION_S if args.duration is None else args.duration,
                                transient_s=tune.TRANSIENT_S if args.transient is None else args.transient)
    results = {}
    from tqdm import tqdm

    parts = [p for p in ("sliding", "observer") if args.what in (p, "both")]
    with tqdm(total=len(parts) * args.max_evals, desc="tune", disable=not sys.stderr.isatty(), leave=False) as bar:
        for part in parts:
            tuner = tune.tune_sliding if part == "sliding" else tune.tune_observer
            results[part] = tuner(config, max_evals=args.max_evals, progress=bar)
    if args.json:
        print(json.dumps({k: v.as_dict() for k, v in results.items()}, indent=2))
        return 0
    for r in results.values():
        print(f"{r.target}: {', '.join(r.names)}: paper {tuple(round(v, 5) for v in r.start)} -> tuned "
              f"{tuple(round(v, 5) for v in r.best)}; {r.objective} {r.start_score:.5g} -> {r.best_score:.5g} "
              f"({r.evaluations} evaluations, {r.seconds:.1f} s)")
    return 0


def _cmd_sweep(args) -> int:
    from qcsim.studies.sweep import completed_rows, load_plan, prepare_sweep, run_sweep

    _require_count("--workers", args.workers)
    plan = load_plan(args.config)  # every row checked before any run starts
    target = prepare_sweep(plan, args.out, resume=args.resume)  # the folder too
    executor = client = None
    if args.scheduler:
        try:
            from dask.distributed import Client
        except ImportError:
            raise QcsimInputError("--scheduler", args.scheduler, "needs Dask: pip install 'dask[distributed]'") from None
        try:
            client = Client(args.scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError) as e:
            raise QcsimInputError("--scheduler", args.scheduler, f"the address of a running Dask scheduler ({e})") from None
        executor = client.get_executor()
    try:
        summary = run_sweep(plan, target, executor=executor, workers=args.workers, resume=args.resume,
                            command_line=args.argv)
    except KeyboardInterrupt:
        kept = len(completed_rows(target.path / "results.csv", plan))
        print(f"qcsim: interrupted; {kept} of {len(plan.rows)} rows kept in {args.out}/results.csv "
              "(--resume continues)", file=sys.stderr)
        return 130
    finally:
        if client is not None:
            client.close()
    for method, stats in summary["by_method"].items():
        acc, j = stats["rms_acc_z1"], stats["J"]
        line = f"{method}: {stats['rows']} rows, {stats['diverged']} diverged"
        if acc:
            line += (f"; acc_z1 RMS mean {acc['mean']:.4g}, std {acc['std']:.3g}, worst {acc['worst']:.4g} m/s^2; "
                     f"J mean {j['mean']:.4g}, worst {j['worst']:.4g}")
        print(line)
    if summary["failed_rows"]:
        print(f"qcsim: {len(summary['failed_rows'])} rows failed (see {args.out}/failures.csv)", file=sys.stderr)
        return 1
    print(f"wrote {args.out}: results.csv, results.parquet, summary.json, distribution.png")
    return 0


def _cmd_frequency_response(args) -> int:
    """Every input checked before any run; a stepped sine that diverges is named with its method,
    frequency, time and reason (the outputs mark it `diverged`), exit 1."""
    import numpy as np

    from qcsim.errors import require_finite
    from qcsim.outputs.folders import check_output_dir, output_dir
    from qcsim.sim.config import load_toml
    from qcsim.studies import frequency

    require_finite("--amplitude", args.amplitude, "a finite road amplitude > 0 and <= 0.5 m", lambda v: 0 < v <= 0.5)
    methods = _methods(args.method) + list(args.controller)
    file_data = load_toml(args.config) if args.config else {}
    base = {k: v for k, v in file_data.items() if k in ("rig", "controller", "noise")}
    names = ("frequency_response.csv", "frequency_response.png", "frequency_response.svg", "frequency_response.json")
    configs = [frequency.engine_configs({**base, "run": {"method": method}}, frequency.FREQUENCIES_HZ[:1],
                                        args.amplitude)[0] for method in methods]  # every setting checked before any run
    freqs = frequency.FREQUENCIES_HZ
    if args.frequencies is not None:  # given, even empty: '' is a mistake, not "the defaults"
        freqs = frequency.parse_frequencies(args.frequencies, 0.5 / configs[0].rig.control_period_s)
    out = check_output_dir(args.out, command="frequency-response", names=names)
    doc = frequency.frequency_response(methods, base_tables=base, amplitude_m=args.amplitude, frequencies_hz=freqs)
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
        print(line)
    for label, outputs in frequency.agreement(doc).items():
        print(f"{label}: engine against model, worst over outputs and frequencies: gain "
              f"{100 * max(v['gain_rel'] for v in outputs.values()):.2g} %, phase "
              f"{max(v['phase_deg'] for v in outputs.values()):.2g}°")
    print(f"wrote {out.path}: frequency_response.csv, .png, .svg, .json")
    for label, runs in doc["diverged"].items():
        if runs:
            print(f"qcsim: method {label} DIVERGED at " + "; ".join(
                f"{d['frequency_hz']:g} Hz (t = {d['diverged_at_s']:.3f} s: {d['reason']})"
                for d in runs), file=sys.stderr)
    return 1 if any(doc["diverged"].values()) else 0


def _cmd_identify(args) -> int:
    from qcsim.outputs.folders import check_output_dir, output_dir
    from qcsim.sim.config import build_config, load_toml
    from qcsim.studies import identify as ident

    _require_count("--max-iter", args.max_iter)
    names = ident.check_fit([n.strip() for n in args.fit.split(",") if n.strip()])
    file_data = load_toml(args.config) if args.config else {}
    base = build_config({"rig": file_data.get("rig", {})}, {"rig": _rig_overrides(args.param)}).rig
    data = ident.read_data(args.data)
    out = check_output_dir(args.out, command="identify", names=ident.OUTPUT_NAMES)
    result = ident.identify(data, names, base=base, max_iter=args.max_iter)
    with output_dir(out, extra={"command_line": args.argv}) as tmp:
        ident.write_outputs(tmp, data, result, command_line=args.argv)
    for name in result.names:
        if result.estimates[name] is None:
            print(f"{name}: not identifiable from these data (nothing measured depends on it)")
        else:
            low, high = result.intervals[name]
            print(f"{name} = {result.estimates[name]:.6g}  (95 % interval {low:.6g} to {high:.6g})")
    print("residual RMS: " + ", ".join(f"{k} {v:.3g} ({100 * result.relative_residual[k]:.2g} % of its RMS)"
                                       for k, v in result.residual_rms.items()))
    for warning in result.warnings:
        print(f"qcsim: warning: {warning}", file=sys.stderr)
    print(f"wrote {out.path}: identify.json, fit.csv, identify.png")
    return 0


def _cmd_view(args) -> int:
    from qcsim.outputs.recording import check_recording_file, view

    if not args.web:
        if args.web_port is not None or args.grpc_port is not None:
            raise QcsimInputError("--web-port" if args.web_port is not None else "--grpc-port",
                                  args.web_port if args.web_port is not None else args.grpc_port, "used with --web only")
        return view(args.file)
    from qcsim.outputs.web_viewer import WebViewer

    path = check_recording_file(args.file)
    with WebViewer(path.resolve(), web_port=args.web_port, grpc_port=args.grpc_port) as server:
        _announce(server, f"serving {path}")
        return server.wait()


def _announce(server, what: str) -> None:
    """The address of a served web viewer, first thing on stdout, so that a user (or a script) can open it."""
    print(f"{what} to a browser at {server.url}", flush=True)
    print(f"  (loopback only; from another machine: {server.tunnel_hint}; Ctrl-C stops)", flush=True)


def _print_stability(report: dict, chosen: str, *, verbose: bool) -> None:
    for variant in ("continuous", "discrete"):
        entry = report[variant]
        line = (f"LQ {variant} design (r = {report['design_r']:g}, predictor {report['predictor']}, observer "
                f"{report['observer']}): spectral radius reduced {entry['reduced']['spectral_radius']:.4f}, "
                f"3-DOF {entry['3dof']['spectral_radius']:.4f}")
        unstable = not (entry["reduced"]["stable"] and entry["3dof"]["stable"])
        if verbose:
            print(line + (" UNSTABLE" if unstable else " stable"))
        if unstable and variant == chosen:
            print(f"qcsim: warning: the {variant} LQ design is UNSTABLE on the sampled, delayed loop: " + line,
                  file=sys.stderr)
    if verbose:
        for note in report.get("not_in_the_linear_loop", []):
            print(f"  not in this linear analysis: {note}")


def _cmd_bench(args) -> int:
    from qcsim.studies.bench import run_benchmark, format_benchmark

    from qcsim.errors import require_finite

    require_finite("--duration", args.duration, "a finite number of seconds > 0 and <= 3600", lambda v: 0 < v <= 3600)
    require_finite("--batch-duration", args.batch_duration, "a finite number of seconds > 0 and <= 3600",
                   lambda v: 0 < v <= 3600)
    for flag, value, low in (("--repeats", args.repeats, 1), ("--batch-rigs", args.batch_rigs, 0),
                             ("--threads", args.threads, 1), ("--small-batch-rigs", args.small_batch_rigs, 0),
                             ("--env-rigs", args.env_rigs, 0)):
        _require_count(flag, value, low)
    from tqdm import tqdm

    steps = 3 * args.repeats + 1 + (len({1, args.threads}) + 3 if args.batch_rigs > 0 else 0)
    with tqdm(total=steps, desc="bench", disable=not sys.stderr.isatty(), leave=False) as bar:
        result = run_benchmark(duration_s=args.duration, repeats=args.repeats, progress=bar)
        if args.batch_rigs > 0:
            from qcsim.studies.bench import run_closed_loop_benchmark

            result.update(run_closed_loop_benchmark(single_duration_s=args.duration, batch_rigs=args.batch_rigs,
                                                    batch_duration_s=args.batch_duration, nthread=args.threads,
                                                    progress=bar, small_batch_rigs=args.small_batch_rigs,
                                                    repeats=args.repeats))
        if args.env_rigs > 0:
            import importlib.util

            if importlib.util.find_spec("gymnasium") is None:
                raise QcsimInputError("--env-rigs", args.env_rigs, "0, or install the gym extra: "
                                                                   "pip install 'qcsim[gym]'") from None
            from qcsim.studies.bench import run_env_benchmark

            result.update(run_env_benchmark(rigs=args.env_rigs, duration_s=min(5.0, args.duration), nthread=args.threads))
    print(json.dumps(result, indent=2) if args.json else format_benchmark(result))
    return 0


# Signals within this long of the first are ignored: they would cut its clean-up short. One after it
# raises again (the first may have gone unseen, raised where Python drops exceptions: a fork hook).
SIGNAL_GRACE_S = 1.0


@contextlib.contextmanager
def _signals_as_one_interrupt(*, exiting: bool = False):
    """Ctrl-C (SIGINT) and `kill PID` (SIGTERM) end a command alike: a KeyboardInterrupt (temporary
    outputs removed, workers and a served web viewer stopped, exit 130); repeats within
    SIGNAL_GRACE_S are ignored. The previous handlers come back afterwards (main() may run inside
    another program), or, if the process is `exiting`, every later signal is ignored: the command's
    work is done, and Python's own handler would only raise in its shutdown."""
    import signal
    import threading
    import time

    first = []

    def interrupt(signum, frame):
        now = time.monotonic()
        if first and now - first[0] < SIGNAL_GRACE_S:
            return
        first[:] = [now]
        raise KeyboardInterrupt

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {sig: signal.signal(sig, interrupt) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, signal.SIG_IGN if exiting else handler)


def entry() -> None:
    """The `qcsim` program: main() with sys.argv, then exit with its code."""
    sys.exit(main(exiting=True))


def main(argv=None, *, exiting: bool = False) -> int:
    """Run one command; returns its exit code (EXIT_CODES). Never lets a traceback reach the user
    for input they can get wrong; set QCSIM_DEBUG=1 to see the traceback of an internal error.
    exiting: the process ends after this (the `qcsim` program; see _signals_as_one_interrupt)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    with _signals_as_one_interrupt(exiting=exiting):  # first, before the heavy imports: they are Ctrl-C's too
        try:
            return _main(argv)
        finally:
            from qcsim.outputs.folders import release_all

            release_all()  # a folder checked but never written (an error, Ctrl-C) is given back as it was


def _main(argv) -> int:
    import os

    from qcsim.errors import MissingViewer

    try:
        try:
            args = _parser().parse_args(argv)
        except SystemExit as e:  # argparse's --help and --version, and only theirs
            return e.code if isinstance(e.code, int) else 0
        args.argv = argv
        commands = {"run": _cmd_run, "reproduce": _cmd_reproduce, "tune": _cmd_tune, "sweep": _cmd_sweep,
                    "bench": _cmd_bench, "view": _cmd_view, "identify": _cmd_identify,
                    "frequency-response": _cmd_frequency_response}
        return commands[args.command](args)
    except (QcsimInputError, UsageError, MissingViewer) as e:
        print(f"qcsim: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("qcsim: interrupted; nothing half-written was left", file=sys.stderr)
        return 130
    except OSError as e:
        where = f" {e.filename}" if e.filename else ""
        print(f"qcsim: error: cannot write or read{where}: {e.strerror or e}", file=sys.stderr)
        return 2
    except (Exception, SystemExit, GeneratorExit) as e:  # noqa: BLE001 - the last line of defence against a traceback
        # (a SystemExit here is no --help: qcsim never exits by one, and users' code is caught where it runs)
        if os.environ.get("QCSIM_DEBUG"):
            raise
        from qcsim.sim.plugins import describe_exception

        print(f"qcsim: internal error: {describe_exception(e, 1000)} (QCSIM_DEBUG=1 shows the traceback)", file=sys.stderr)
        return 70


if __name__ == "__main__":
    entry()
