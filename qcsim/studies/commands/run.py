"""`qcsim run`: one run (or several side by side, each into DIR/<method>/) written as RUN_FILES
(qcsim.outputs.run_files), with its recording on request (qcsim.outputs.recording).

The steps, each before the next: the settings (file, then flags) become RunConfigs (every setting
checked); every output is checked (folder, recording, viewer); the runs run; their files and the
recording are written together (both complete, or neither); the metrics are reported."""

from __future__ import annotations

import contextlib
import sys
import time

from qcsim.errors import QcsimInputError
from qcsim.outputs.terminal import debug, report, warn
from qcsim.studies.commands.flags import add_viewer_flags, announce, method_list, number, rig_overrides, strict, whole

NAME = "run"
HELP = "simulate one run and write metrics.json and trajectory.csv"


def add_arguments(parser) -> None:
    """`qcsim run`'s flags, in the order of its help."""
    _add_what_flags(parser)
    _add_road_flags(parser)
    _add_setting_flags(parser)
    parser.add_argument("--out", default="runs/latest", metavar="DIR",
                        help="output folder: new, empty, or one qcsim wrote (default runs/latest)")
    add_viewer_flags(parser)


def _add_what_flags(parser) -> None:
    """What runs: methods, users' controllers, the road kind, users' metrics."""
    parser.add_argument("--method", help="A sliding mode, B LQ, C passive, D conventional sliding mode (default C); "
                                         "several, comma-separated (A,B,C), run side by side into DIR/<method>/")
    parser.add_argument("--controller", action="append", default=[], metavar="SPEC",
                        help="a controller of your own: package.module:NAME, path/to/file.py:NAME or an installed "
                             "entry point's NAME (group qcsim.controllers); repeatable, and runs beside --method's")
    parser.add_argument("--road", help="sine, random, iso8608, bump, chirp or csv (default sine), or a road of your "
                                       "own: package.module:NAME, path/to/file.py:NAME or an entry point "
                                       "(group qcsim.roads)")
    parser.add_argument("--metric", action="append", default=[], metavar="SPEC",
                        help="a metric of your own, beside the built-in ones: package.module:NAME, "
                             "path/to/file.py:NAME or an entry point (group qcsim.metrics); repeatable")


def _add_road_flags(parser) -> None:
    """The road's settings (each road kind takes its own: _apply_road_flags)."""
    parser.add_argument("--amplitude", type=number, metavar="M",
                        help="sine amplitude, random-road RMS or bump height, metres")
    parser.add_argument("--frequency", type=number, metavar="HZ", help="sine frequency, hertz (default 4)")
    parser.add_argument("--bandwidth", type=number, metavar="HZ", help="random-road bandwidth, hertz (default 5)")
    parser.add_argument("--seed", type=whole, metavar="N", help="random or ISO 8608 road seed")
    parser.add_argument("--iso-class", metavar="C", help="ISO 8608 road class A-H")
    parser.add_argument("--speed", type=number, metavar="M_PER_S", help="ISO 8608 driving speed, m/s")
    parser.add_argument("--road-file", metavar="CSV", help="CSV road of t_s, w_m rows")


def _add_setting_flags(parser) -> None:
    """The run's, rig's and controller's settings, and the settings file."""
    parser.add_argument("--duration", type=number, metavar="S", help="simulated time, seconds (default 20)")
    parser.add_argument("--transient", type=number, metavar="S",
                        help="metrics window starts here, seconds (default: a quarter of the run, at most 5)")
    parser.add_argument("--plant", help="3dof (MuJoCo rig, default) or 2dof (reduced model, scipy)")
    parser.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                        help="rig parameter override, e.g. m1_kg=40 (repeatable; names as in [rig])")
    parser.add_argument("--control", action="append", default=[], metavar="NAME=VALUE",
                        help="controller setting, e.g. design=continuous, design_r=1e-8, us_star=1.01, "
                             "predictor=rectangle, observer=true, T=0,0,0.007,0.012 (repeatable)")
    parser.add_argument("--stability", action="store_true",
                        help="print the closed-loop stability report of the LQ designs")
    parser.add_argument("--config", metavar="FILE.toml",
                        help="settings file ([run], [road], [rig], [noise], [controller])")


def _run_overrides(args) -> dict:
    """Flags → the nested layout of a TOML config (a plug-in's --control options aside: _with_options)."""
    run = {k: v for k, v in (("plant", args.plant), ("duration_s", args.duration),
                             ("transient_s", args.transient)) if v is not None}
    return {"run": run, "rig": rig_overrides(args.param), "controller": _control_overrides(args.control)[0]}


_TEXT_SETTINGS = {"design", "observer", "predictor"}


def _control_overrides(items) -> tuple[dict, dict]:
    """--control NAME=VALUE flags → (the [controller] table's own settings, {NAME: VALUE text} of
    the other names: a plug-in's options, read by its factory's defaults in _with_options)."""
    from qcsim.sim.config import controller_settings

    out, options = {}, {}
    own = controller_settings()
    for item in items:
        name, sep, value = item.partition("=")
        if not sep:
            raise QcsimInputError("control", item, "NAME=VALUE, e.g. design=continuous")
        if name not in own:
            options[name] = value
            continue
        if name in _TEXT_SETTINGS:
            out[name] = value
            continue
        numbers = [strict(v) for v in value.split(",")] if name == "T" else [strict(value)]
        if None in numbers:
            raise QcsimInputError(f"controller.{name}", value,
                                  "a plain decimal number (T: four comma-separated numbers)")
        out[name] = numbers if name == "T" else numbers[0]
    return out, options


def _with_options(methods: list, file_data: dict, option_texts: dict) -> list[dict]:
    """Each method's [controller] options: a plug-in gets the file's options and those of the
    --control flags its factory takes (each value read by the kind of its default:
    qcsim.sim.plugins.option_from_text); a paper method none when a plug-in runs beside it (they
    are the plug-in's). A --control NAME that is neither a controller setting nor an option of a
    plug-in here is refused, naming what is allowed."""
    from qcsim.sim import plugins
    from qcsim.sim.config import controller_settings

    file_controller = file_data.get("controller", {})
    if not option_texts and "options" not in file_controller:
        return [{} for _ in methods]
    chosen = [m if m is not None else file_data.get("run", {}).get("method", file_controller.get("factory", "C"))
              for m in methods]
    # a SPEC loaded here; a paper method's letter, or what is neither (build_config refuses it in its own words): None
    specs = [plugins.normalise(m) if isinstance(m, str) and len(m.strip()) > 1 else None for m in chosen]
    tables = []
    for spec in specs:
        if spec is None:  # a paper method (or a method build_config refuses in its own words)
            dropped = any(s is not None for s in specs) and "options" in file_controller
            tables.append({"drop_options": dropped})
            continue
        taken = plugins.factory_options(spec)
        given = {name: plugins.option_from_text(spec, name, text) for name, text in option_texts.items()
                 if name in taken.defaults or taken.any_name}
        tables.append({"options": {**file_controller.get("options", {}), **given}} if given else {})
    for name, text in option_texts.items():
        if not any(spec is not None and (name in (t := plugins.factory_options(spec)).defaults or t.any_name)
                   for spec in specs):
            takes = "; ".join(f"{plugins.label(s)} takes {plugins.factory_options(s).names()}"
                              for s in specs if s is not None)
            plug_ins = f"an option of a plug-in controller here ({takes})" if takes else \
                "an option of a plug-in controller (--controller SPEC; none runs here)"
            raise QcsimInputError(f"controller.{name}", text, "a controller setting ("
                                  + ", ".join(sorted(controller_settings())) + f") or {plug_ins}")
    return tables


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
    """Whether the road class `cls` has no default for `field`."""
    import dataclasses

    return any(f.name == field and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
               for f in dataclasses.fields(cls))


def run(args) -> int:
    """The settings, then the outputs checked; the runs; their files (and recording); the report."""
    from qcsim.sim import batch
    from qcsim.sim.config import warnings_for

    configs = _configs(args)
    out, rrd = _check_outputs(args, configs)
    for config in configs:
        for warning in warnings_for(config):
            warn(f"method {config.label}: {warning}")
    with contextlib.ExitStack() as stack:
        server = None
        if args.serve_web:  # up before the runs, so the address is on screen while they run
            from qcsim.outputs.web_viewer import WebViewer

            server = stack.enter_context(WebViewer(web_port=args.web_port, grpc_port=args.grpc_port))
            announce(server, "the runs will stream")
        results = []
        for config in configs:
            start = time.perf_counter()
            results.append(batch.run(config))
            debug(f"method {config.label}: {config.duration_s:g} s simulated in {time.perf_counter() - start:.3f} s")
        urls = ([args.connect] if args.connect else []) + ([server.grpc_url] if server else [])
        _write(args, results, out, rrd, urls)
        code = 0
        for config, result in zip(configs, results, strict=True):
            if result.stability is not None:
                _print_stability(result.stability, config.control.design, verbose=args.stability)
            code = max(code, _report(config, result.metrics))
        report(f"wrote {out.path}" + (f" and {rrd.path}" if rrd is not None and rrd.inside is None else ""))
        if server is not None:
            print(f"serving the runs at {server.url} until Ctrl-C", flush=True)
            served = server.wait()
            code = max(code, served)
    return code


def _configs(args) -> list:
    """The runs' RunConfigs: the settings file, then the flags; one per method or controller, each
    with its own name (every setting checked before any run)."""
    from qcsim.sim.config import build_config, load_toml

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
        methods = (method_list(args.method) if args.method else []) + list(args.controller)
    else:
        methods = [None]
    configs = []
    for method, extra in zip(methods, _with_options(methods, file_data, _control_overrides(args.control)[1]),
                             strict=True):
        if method is not None:
            overrides["run"]["method"] = method
        data = file_data
        if extra.get("drop_options"):  # the file's options are the plug-in's beside this paper method
            data = {**file_data, "controller": {k: v for k, v in file_data["controller"].items() if k != "options"}}
        merged = {**overrides, "controller": {**overrides["controller"], **extra}} if "options" in extra else overrides
        configs.append(build_config(data, merged))  # every setting checked before any run
    labels = [c.label for c in configs]
    if len(set(labels)) != len(labels):
        raise QcsimInputError("--controller", ",".join(labels),
                              "controllers with different names (each gets DIR/NAME/)")
    return configs


def _check_outputs(args, configs) -> tuple:
    """Every output checked before any run, so that nothing runs that could not be written: the
    folder (qcsim.outputs.folders.OutputDir), the recording file (or None) and the viewer flags."""
    from qcsim.outputs.folders import check_output_dir, check_output_file
    from qcsim.outputs.run_files import RUN_FILES

    labels = [c.label for c in configs]
    names = RUN_FILES if len(configs) == 1 else tuple(f"{label}/{name}" for label in labels for name in RUN_FILES)
    out = check_output_dir(args.out, command="run", names=names)
    rrd = (check_output_file(args.rrd, out=out, reserved=RUN_FILES if len(configs) == 1 else labels)
           if args.rrd else None)
    _check_viewer_flags(args)
    return out, rrd


def _write(args, results, out, rrd, urls) -> None:
    """The runs' files into the folder and, if asked for, their recording (a file, a spawned viewer,
    viewers at `urls`): the recording file only after the folder, so both are complete or neither."""
    from qcsim.outputs import run_files
    from qcsim.outputs.folders import output_dir, output_file

    with output_file(rrd if rrd is not None and rrd.inside is None else None) as (rrd_tmp, commit_rrd):
        with output_dir(out, extra={"command_line": args.argv}) as tmp:
            for result in results:
                run_files.write_run_files(result, tmp if len(results) == 1 else tmp / result.config.label)
            if args.rrd or args.spawn or urls:
                path = None if rrd is None else (tmp / rrd.inside if rrd.inside else rrd_tmp)
                _record(args, results, path, urls)
        commit_rrd()


def _record(args, results, path, urls) -> None:
    """The runs into a Recording: the file at `path` (or none), a spawned viewer, viewers at `urls`."""
    from qcsim.outputs.recording import Recording, record

    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)  # a subfolder of the outputs
    recording = Recording(rrd_path=path, spawn=args.spawn, connect_urls=urls)
    try:
        record({"": results}, recording)
    finally:
        recording.close()


def _check_viewer_flags(args) -> None:
    """--spawn needs a display; --connect needs a viewer listening at a well-formed address."""
    from qcsim.errors import MissingViewer

    if args.spawn or args.connect:  # only then Rerun is loaded (0.4 s of a command's start)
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
    """One run's metrics (and its warnings) on the terminal; 1 if it diverged."""
    if m["diverged"]:
        print(f"qcsim: method {config.label} DIVERGED at t = {m['diverged_at_s']:.3f} s: {m['diverged_reason']}",
              file=sys.stderr)
        return 1
    from qcsim.sim.config import result_warnings
    from qcsim.sim.metrics import METRICS, value_text

    def words(metrics) -> str:  # every metric the run has (qcsim.sim.metrics.METRICS), units in ASCII
        return ", ".join(f"{metric.label.removeprefix('event: ')} {value_text(value)}"
                         + ("" if metric.unit == "—" else " " + metric.unit.replace("²", "^2"))
                         for metric, value in ((x, x.value(m)) for x in metrics) if value is not None)

    report(f"method {config.label} on {config.plant}, window {m['window_s'][0]}-{m['window_s'][1]} s: "
          + words([x for x in METRICS if x.path[0] != "event"]))
    if "event" in m:
        report("  " + words([x for x in METRICS if x.path[0] == "event"]))
    if m.get("extra"):
        report("  yours: " + ", ".join(f"{name} {value_text(value)}" for name, value in m["extra"].items()))

    for warning in result_warnings(config, m):
        warn(f"method {config.label}: {warning}")
    return 0


def _print_stability(report: dict, chosen: str, *, verbose: bool) -> None:
    """The stability report of both LQ designs (with --stability), and a warning if the chosen one is unstable."""
    for variant in ("continuous", "discrete"):
        entry = report[variant]
        line = (f"LQ {variant} design (r = {report['design_r']:g}, predictor {report['predictor']}, observer "
                f"{report['observer']}): spectral radius reduced {entry['reduced']['spectral_radius']:.4f}, "
                f"3-DOF {entry['3dof']['spectral_radius']:.4f}")
        unstable = not (entry["reduced"]["stable"] and entry["3dof"]["stable"])
        if verbose:
            report(line + (" UNSTABLE" if unstable else " stable"))
        if unstable and variant == chosen:
            warn(f"the {variant} LQ design is UNSTABLE on the sampled, delayed loop: " + line)
    if verbose:
        for note in report.get("not_in_the_linear_loop", []):
            report(f"  not in this linear analysis: {note}")
