"""Rerun recordings of qcsim runs. This is the only module of qcsim that imports `rerun`.

Entity paths (M is the method, A, B, C or D; several methods share one recording):

    rig/guide_poles                       the two guide poles (static line strips)
    M/rig/car_body, M/rig/wheel, M/rig/vibrator_table
                                          Boxes3D whose centres follow z1, z2, w'
    M/rig/suspension_spring, M/rig/tire_spring, M/rig/support_spring
                                          LineStrips3D (zig-zags) whose ends follow the masses
    M/rig/bump_springs                    LineStrips3D, grey while idle, red while engaged (|z1 − z2| > a)
    M/rig/pneumatic_force                 Arrows3D on the car body, length u·ARROW_M_PER_N, up for +u
    M/rig/road                            Boxes3D, the road level w under the table
    M/series/<signal>                     Scalars on the timeline "time" (seconds): acc_z1, vel_z1, z1,
                                          susp, tire, u_command, u_applied, road_w, and with a
                                          controller w_hat, s, u_E (units in each series name)
    M/psd/acc_z1                          BarChart (static): the Welch PSD of body acceleration in dB above
                                          PSD_FLOOR_M2_PER_S4_PER_HZ (psd_decibels; the viewer's plots
                                          have no log axis), against frequency in Hz up to PSD_MAX_HZ;
                                          psd.csv of the run holds the values in (m/s²)²/Hz
    M/metrics                             TextDocument: the run's metrics table (as in metrics.json)
    metrics                               TextDocument: every method's metrics in one table

`qcsim reproduce` puts both roads in one recording, each under its own prefix (`sine/A/...`,
`random/A/...`, `sine/rig/guide_poles`), with one blueprint tab per road.
Each method's rig stands METHOD_SPACING_M further along x, so the rigs stand side by side in the 3D
view. Displacements are drawn DISPLACEMENT_SCALE times larger than life (millimetres on a
one-metre rig would not be seen); the series hold the true values.
The geometry comes from the MJCF (`qcsim.rig.model.rig_geometry`). The blueprint (`blueprint()`)
lays the views out like the paper's figures: body acceleration (Fig. 2/5) and the road against its
estimate (Fig. 4/7) over the last SERIES_WINDOW_S seconds before the time cursor, the spectral
density (Fig. 3/6) in dB, the 3D rig, and one table of every method's metrics.
"""

from __future__ import annotations

import os
import pathlib
import shutil

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from qcsim.controllers.methods import METHODS
from qcsim.errors import MissingViewer  # noqa: F401 - the callers' name for it

DISPLACEMENT_SCALE = 20.0
SERIES_WINDOW_S = 2.0  # the time series' opening window: 8 periods of the 4 Hz road
PSD_FLOOR_M2_PER_S4_PER_HZ = 1e-8  # 0 dB of the PSD bars: 80 dB below a 1 (m/s²)²/Hz peak
PSD_MAX_HZ = 20.0  # the PSD bars stop here, past the paper's figures and the wheel's resonance
SPAWN_PORT = 9876  # the Rerun viewer's own default
ARROW_M_PER_N = 2e-3
METHOD_SPACING_M = 0.8
# The paper's methods' colours: qcsim.controllers.methods' (the figures' colours, as RGB).
METHOD_COLORS = {letter: m.rgb for letter, m in METHODS.items()}
SERIES = {  # trajectory column -> (series entity, name with unit)
    "acc_z1_m_per_s2": ("acc_z1", "body acceleration z̈1 [m/s²]"),
    "vel_z1_m_per_s": ("vel_z1", "body velocity ż1 [m/s]"),
    "z1_m": ("z1", "body displacement z1 [m]"),
    "susp_m": ("susp", "suspension z1 − z2 [m]"),
    "tire_m": ("tire", "tire deflection z2 − w [m]"),
    "u_command_N": ("u_command", "u commanded [N]"),
    "u_applied_N": ("u_applied", "u applied [N]"),
    "road_w_m": ("road_w", "road w [m]"),
    "w_hat_m": ("w_hat", "road estimate ŵ [m]"),
    "s": ("s", "sliding variable s [N]"),
    "u_E_N": ("u_E", "equivalent control u_E [N]"),
}


def has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


class Recording:
    """A RecordingStream to any of: a file, a spawned viewer, running viewers' or servers' URLs (a tee).

    `rrd_path` is written as given: the callers hand it a temporary path and move it into place
    when the outputs it belongs with are complete (qcsim.outputs.folders).
    """

    def __init__(self, *, rrd_path=None, spawn=False, connect_urls=(), application_id="qcsim"):
        if spawn and not has_display():
            raise MissingViewer("--spawn needs a display (DISPLAY or WAYLAND_DISPLAY is not set): "
                                "use --serve-web for a browser, or save with --rrd FILE and open it with "
                                "`qcsim view FILE`")
        self.stream = rr.RecordingStream(application_id)
        sinks = [] if rrd_path is None else [rr.FileSink(str(rrd_path))]
        urls = list(connect_urls)
        if spawn:  # a viewer of its own, fed through one more sink (set_sinks replaces, so all go at once)
            self.stream.spawn(port=SPAWN_PORT, connect=False)
            urls.append(f"rerun+http://127.0.0.1:{SPAWN_PORT}/proxy")
        sinks += [rr.GrpcSink(url) for url in urls]
        if sinks:
            self.stream.set_sinks(*sinks)

    def close(self) -> None:
        self.stream.flush()
        self.stream.disconnect()


def check_viewer_url(url: str, *, timeout_s: float = 2.0) -> None:
    """A `--connect` address: rerun+http(s)://HOST:PORT/proxy with a viewer listening there.

    Checked with one TCP connection before the run, so a wrong address is one line at once and not
    a gRPC error after the run.
    """
    import socket
    import urllib.parse

    from qcsim.errors import QcsimInputError

    allowed = "an address like rerun+http://127.0.0.1:9876/proxy"
    try:
        parts = urllib.parse.urlsplit(url)
        port = parts.port
    except ValueError:
        raise QcsimInputError("--connect", url, allowed) from None
    if parts.scheme not in ("rerun+http", "rerun+https", "rerun") or not parts.hostname or port is None:
        raise QcsimInputError("--connect", url, allowed)
    try:
        socket.create_connection((parts.hostname, port), timeout=timeout_s).close()
    except OSError as e:
        raise QcsimInputError("--connect", url, f"the address of a running Rerun viewer (nothing answers there: "
                                                f"{e.strerror or e})") from None


def _zigzag(bottom, top, *, coils=6, width=0.04):
    """(n, 2·coils + 2, 3) zig-zag points from bottom (n, 3) to top (n, 3) along z."""
    n = bottom.shape[0]
    k = 2 * coils + 2
    frac = np.linspace(0.0, 1.0, k)
    pts = bottom[:, None, :] + (top - bottom)[:, None, :] * frac[None, :, None]
    offset = np.zeros(k)
    offset[1:-1] = np.where(np.arange(k - 2) % 2 == 0, width, -width)
    pts[:, :, 0] += offset[None, :]
    return pts.reshape(n, k, 3)


def log_static_rig(rec, geometry, n_methods: int, prefix: str = "") -> None:
    """The guide poles of every rig (static)."""
    strips = []
    for i in range(n_methods):
        x0 = i * METHOD_SPACING_M
        strips += [[[x0 + x, 0.0, 0.0], [x0 + x, 0.0, geometry.pole_height_m]] for x in geometry.pole_x_m]
    rec.log(f"{prefix}rig/guide_poles", rr.LineStrips3D(strips, colors=[(160, 160, 170)], radii=0.01), static=True)


def log_run(rec, method: str, index: int, trajectory, geometry, metrics: dict, psd, prefix: str = "",
            n_methods: int = 1, rows=()) -> None:
    """Send one run's whole trajectory as columns, then its PSD and metrics table (`rows`: its
    (name, unit, value text) rows, qcsim.sim.results.metric_rows), under prefix + method.

    The PSD bars of the `n_methods` runs of a recording stand side by side within each frequency bin
    (run `index` in its own slot of the bin), so no method's bars hide another's."""
    c = trajectory.columns
    # Whole nanoseconds: Rerun truncates float seconds (2.11 s would become 2.109999999 s).
    time = [rr.TimeColumn("time", duration=np.round(c["time_s"] * 1e9).astype("timedelta64[ns]"))]
    n = len(c["time_s"])
    color = METHOD_COLORS.get(method, (120, 120, 120))
    root = f"{prefix}{method}"
    base = f"{root}/rig"
    x0 = index * METHOD_SPACING_M
    scale = DISPLACEMENT_SCALE
    wp = c["w_prime_m"]
    z = {"car_body": geometry.heights_m[0] + scale * c["z1_m"],
         "wheel": geometry.heights_m[1] + scale * c["z2_m"],
         "vibrator_table": geometry.heights_m[2] + scale * wp}
    half = dict(zip(("car_body", "wheel", "vibrator_table"), geometry.half_sizes_m, strict=True))
    centers = {}
    for name, height in z.items():
        centers[name] = np.column_stack([np.full(n, x0), np.zeros(n), height])
        rec.log(f"{base}/{name}", rr.Boxes3D(half_sizes=[half[name]], colors=[color]), static=True)
        rec.send_columns(f"{base}/{name}", indexes=time, columns=rr.Boxes3D.columns(centers=centers[name]))

    ground = np.column_stack([np.full(n, x0), np.zeros(n), np.zeros(n)])
    def top(part):
        return centers[part] + [0, 0, half[part][2]]
    def bottom(part):
        return centers[part] - [0, 0, half[part][2]]
    engaged = np.abs(c["susp_m"]) > geometry.gap_m
    bump_colors = np.where(engaged[:, None], np.array([230, 30, 30]), np.array([150, 150, 150])).astype(np.uint8)
    springs = {  # entity: (lower end, upper end, zig-zag settings, per-time colours)
        "suspension_spring": (top("wheel"), bottom("car_body"), {}, np.tile([230, 150, 40], (n, 1)).astype(np.uint8)),
        "tire_spring": (top("vibrator_table"), bottom("wheel"), {}, np.tile([230, 150, 40], (n, 1)).astype(np.uint8)),
        "support_spring": (ground, bottom("vibrator_table"), {}, np.tile([230, 150, 40], (n, 1)).astype(np.uint8)),
        "bump_springs": (top("wheel") + [0.12, 0, 0], bottom("car_body") + [0.12, 0, 0],
                         {"coils": 3, "width": 0.02}, bump_colors),
    }
    for name, (lower, upper, shape, colors) in springs.items():
        # Static styling only: a static component would shadow the moving one of the same name.
        rec.log(f"{base}/{name}", rr.LineStrips3D.from_fields(radii=0.006), static=True)
        columns = rr.LineStrips3D.columns(strips=_zigzag(lower, upper, **shape), colors=colors)
        rec.send_columns(f"{base}/{name}", indexes=time, columns=columns.partition(np.ones(n, dtype=int)))
    vectors = np.column_stack([np.zeros(n), np.zeros(n), ARROW_M_PER_N * c["u_applied_N"]])
    rec.log(f"{base}/pneumatic_force", rr.Arrows3D.from_fields(colors=[(250, 200, 0)], radii=0.012), static=True)
    rec.send_columns(f"{base}/pneumatic_force", indexes=time,
                     columns=rr.Arrows3D.columns(origins=centers["car_body"] + [0.25, 0, 0], vectors=vectors))
    road = np.column_stack([np.full(n, x0), np.zeros(n), 0.02 + scale * c["road_w_m"]])
    rec.log(f"{base}/road", rr.Boxes3D(half_sizes=[[0.25, 0.2, 0.005]], colors=[(60, 60, 60)]), static=True)
    rec.send_columns(f"{base}/road", indexes=time, columns=rr.Boxes3D.columns(centers=road))

    for column, (entity, label) in SERIES.items():
        if column in c:
            path = f"{root}/series/{entity}"
            rec.log(path, rr.SeriesLines(names=f"{method}: {label}", colors=[color]), static=True)
            rec.send_columns(path, indexes=time, columns=rr.Scalars.columns(scalars=c[column]))
    if len(psd):
        freq, density = psd
        shown = freq <= PSD_MAX_HZ
        bin_Hz = freq[1] - freq[0]
        slot_Hz = 0.9 * bin_Hz / n_methods
        left = freq[shown] - 0.45 * bin_Hz + index * slot_Hz
        rec.log(f"{root}/psd/acc_z1", rr.BarChart(psd_decibels(density[shown]), abscissa=left + 0.5 * slot_Hz,
                                                    color=color, widths=np.full(len(left), slot_Hz)), static=True)
    rec.log(f"{root}/metrics", rr.TextDocument(metrics_markdown(method, metrics, rows), media_type="text/markdown"),
            static=True)


def psd_decibels(density):
    """The PSD on a logarithmic scale for a bar chart (Rerun's plots have no log axis): decibels above
    PSD_FLOOR_M2_PER_S4_PER_HZ, 10·log10(S / floor), with anything below the floor drawn at 0 dB."""
    return np.maximum(10.0 * np.log10(np.maximum(density, PSD_FLOOR_M2_PER_S4_PER_HZ) / PSD_FLOOR_M2_PER_S4_PER_HZ),
                      0.0)


def metrics_table_markdown(runs) -> str:
    """The metrics of several (label, metrics, rows) runs as one Markdown table, a column per method
    (SI units; `rows`: the run's (name, unit, value text) rows, qcsim.sim.results.metric_rows): all
    of it fits one view, where a tab per method showed one method at a time."""
    rows = [r for _, _, r in runs]
    lines = ["| metric | unit | " + " | ".join(label for label, _, _ in runs) + " |",
             "|---|---|" + "---|" * len(runs)]
    for i, (name, unit, _) in enumerate(rows[0]):
        lines.append(f"| {name} | {unit} | " + " | ".join(r[i][2] if i < len(r) else "—" for r in rows) + " |")
    first = runs[0][1]
    lines.append(f"\nwindow {first['window_s'][0]}–{first['window_s'][1]} s; diverged: "
                 + ", ".join(f"{label} {metrics['diverged']}" for label, metrics, _ in runs))
    return "\n".join(lines)


def metrics_markdown(method: str, metrics: dict, rows) -> str:
    """The metrics of one run as a Markdown table (SI units; `rows` as in metrics_table_markdown)."""
    lines = [f"### Method {method}", "", "| metric | value | unit |", "|---|---|---|"]
    lines += [f"| {name} | {value} | {unit} |" for name, unit, value in rows]
    lines.append(f"\nwindow {metrics['window_s'][0]}–{metrics['window_s'][1]} s; diverged: {metrics['diverged']}")
    return "\n".join(lines)


def _layout(methods, prefix="", name=None):
    """The paper's figure panels beside the 3D rig and every method's metrics, for the runs under `prefix`.

    The time series open on the SERIES_WINDOW_S seconds before the time cursor (a whole 25 s run in
    one panel is a solid band at 4 Hz); they scroll with it, and zooming out shows all of the run.
    """
    methods = list(methods)
    middle = 0.5 * (len(methods) - 1) * METHOD_SPACING_M
    roots = [f"/{prefix}{m}" for m in methods]
    def series(entity):
        return [f"+ {r}/series/{entity}" for r in roots]
    window = rrb.TimeAxis(view_range=rr.TimeRange(start=rr.TimeRangeBoundary.cursor_relative(seconds=-SERIES_WINDOW_S),
                                                  end=rr.TimeRangeBoundary.cursor_relative(seconds=0.0)))
    legend = rrb.PlotLegend(corner=rrb.components.Corner2D.RightTop, visible=True)
    return rrb.Horizontal(
        rrb.Vertical(
            rrb.Spatial3DView(name="Rig (displacements ×20)", origin="/",
                              contents=[f"+ /{prefix}rig/**"] + [f"+ {r}/rig/**" for r in roots],
                              eye_controls=rrb.EyeControls3D(
                                  position=[middle, -0.7 - 0.75 * len(methods), 0.95],
                                  look_target=[middle, 0.0, 0.45], eye_up=[0, 0, 1])),
            rrb.TextDocumentView(name="metrics (SI units)", origin=f"/{prefix}metrics"),
            row_shares=[1, 1],
        ),
        rrb.Vertical(
            rrb.TimeSeriesView(name=f"Fig. 2/5: body acceleration z̈1 [m/s²], last {SERIES_WINDOW_S:g} s",
                               contents=series("acc_z1"), axis_x=window, plot_legend=legend),
            rrb.BarChartView(name=f"Fig. 3/6: PSD of z̈1 [dB above {PSD_FLOOR_M2_PER_S4_PER_HZ:g} (m/s²)²/Hz] "
                                  "against frequency [Hz]",
                             contents=[f"+ {r}/psd/**" for r in roots], plot_legend=legend),
            rrb.TimeSeriesView(name=f"Fig. 4/7: road w and estimate ŵ [m], last {SERIES_WINDOW_S:g} s",
                               contents=series("road_w") + series("w_hat"), axis_x=window, plot_legend=legend),
        ),
        column_shares=[1, 1],
        name=name,
    )


def blueprint(groups) -> rrb.Blueprint:
    """groups: [(prefix, methods), ...]; one group is the layout itself, several are tabs."""
    layouts = [_layout(methods, prefix, name=prefix.rstrip("/") or None) for prefix, methods in groups]
    return rrb.Blueprint(layouts[0] if len(layouts) == 1 else rrb.Tabs(*layouts),
                         rrb.BlueprintPanel(state="hidden"), rrb.SelectionPanel(state="hidden"),
                         # Following: the cursor opens at the end of the runs, after their transients.
                         rrb.TimePanel(state="collapsed", timeline="time", play_state="following"))


def record_runs(rec, runs, geometry, *, prefix: str = "", send_blueprint: bool = True) -> None:
    """Log several (method, trajectory, metrics, psd, rows) runs side by side under `prefix`, and
    their metrics as one table at `prefix`metrics (`rows`: the run's metrics table rows,
    qcsim.sim.results.metric_rows: the caller's, so that this module needs nothing of qcsim.sim)."""
    log_static_rig(rec, geometry, len(runs), prefix)
    for index, (method, trajectory, metrics, psd, rows) in enumerate(runs):
        log_run(rec, method, index, trajectory, geometry, metrics, psd, prefix, n_methods=len(runs), rows=rows)
    rec.log(f"{prefix}metrics", rr.TextDocument(metrics_table_markdown([(r[0], r[2], r[4]) for r in runs]),
                                                media_type="text/markdown"), static=True)
    if send_blueprint:
        rec.send_blueprint(blueprint([(prefix, [r[0] for r in runs])]))


def record(groups: dict, recording: Recording) -> None:
    """Log finished runs (qcsim.sim.results.RunResult) side by side into an open Recording:
    {prefix: [results]}, one blueprint tab per prefix ("" for a single group)."""
    geometry = next(iter(groups.values()))[0].geometry  # the rig drawn (RunResult.geometry)
    for prefix, results in groups.items():
        runs = [(r.config.label, r.trajectory, r.metrics, r.psd, r.metric_rows()) for r in results]
        record_runs(recording.stream, runs, geometry, prefix=prefix, send_blueprint=False)
    recording.stream.send_blueprint(blueprint([(p, [r.config.label for r in rs]) for p, rs in groups.items()]))


# Run in a child Python by check_recording_file: Rerun's reader (rerun_bindings.RrdReaderInternal,
# the engine of rerun.chunk.RrdReader, without importing the whole SDK, which takes most of the time) decodes every
# message of every store. It runs apart because a corrupt payload can make its Rust code panic and
# abort the whole process, which no `except` would catch. Exit 3 with the reason on stdout: refused.
_VERIFY_RECORDING = """
import sys, warnings
sys.path = [p for p in sys.path if p not in ('', '.')]
warnings.simplefilter('ignore')
from rerun_bindings import RrdReaderInternal
try:
    reader = RrdReaderInternal(sys.argv[1])
    entries = reader.store_entries()
    if not any(e.kind == 'recording' for e in entries):
        print('it holds no recording')
        sys.exit(3)
    for entry in entries:
        reader.store(store=entry)  # its footer and manifest: the file was written to its end
        for chunk in reader.stream(store=entry):  # every chunk decoded
            pass
except Exception as e:
    print((str(e).splitlines() or [type(e).__name__])[0])
    sys.exit(3)
"""
VERIFY_TIMEOUT_S = 120.0
_APPLICATION_IDS = """
import json, sys, warnings
sys.path = [p for p in sys.path if p not in ('', '.')]
warnings.simplefilter('ignore')
from rerun_bindings import RrdReaderInternal
print(json.dumps([e.application_id for e in RrdReaderInternal(sys.argv[1]).store_entries()]))
"""


def application_ids(path) -> list[str] | None:
    """The application ids of the stores a recording holds, read by Rerun's own reader in a child
    process (a corrupt file can abort the reader: never this process); None if it cannot be read."""
    import json
    import subprocess
    import sys

    try:
        out = subprocess.run([sys.executable, "-c", _APPLICATION_IDS, os.path.abspath(path)], capture_output=True,
                             text=True, errors="replace", timeout=VERIFY_TIMEOUT_S, stdin=subprocess.DEVNULL,
                             env={**os.environ, "RUST_BACKTRACE": "0"})
        ids = json.loads(out.stdout) if out.returncode == 0 else None
    except (subprocess.TimeoutExpired, ValueError):
        return None
    return ids if isinstance(ids, list) and all(isinstance(i, str) for i in ids) else None


def check_recording_file(path) -> pathlib.Path:
    """FILE of `qcsim view`: an existing, complete Rerun recording, read to its end by Rerun's own
    reader before any viewer sees it (_VERIFY_RECORDING; about 0.05 s for a small recording, 0.09 s
    for the reproduction's 7 MB). Refused, as one QcsimInputError: a missing file or a folder, a
    file that is not a recording, a truncated one (no footer, or a message cut off), one whose
    messages do not decode (corrupt bytes: most, not all, are caught, as the format has no
    checksum over every byte), one without a recording store. Returns the path made absolute, so
    that no program reads it as an option (a file named `--version`)."""
    import subprocess
    import sys

    from qcsim.errors import QcsimInputError

    path = pathlib.Path(path)
    if not path.is_file():
        raise QcsimInputError("FILE", str(path), "an existing .rrd recording")
    absolute = path.resolve()
    with open(absolute, "rb") as f:
        if f.read(4) != b"RRF2":
            raise QcsimInputError("FILE", str(path), "a Rerun recording (.rrd); this file is not one")
    try:
        check = subprocess.run([sys.executable, "-c", _VERIFY_RECORDING, str(absolute)], capture_output=True,
                               text=True, errors="replace", timeout=VERIFY_TIMEOUT_S, stdin=subprocess.DEVNULL,
                               env={**os.environ, "RUST_BACKTRACE": "0"})
    except subprocess.TimeoutExpired:
        raise QcsimInputError("FILE", str(path),
                              f"a Rerun recording its reader checks within {VERIFY_TIMEOUT_S:g} s") from None
    if check.returncode != 0:
        said = check.stdout.strip() or _panic_message(check.stderr) or f"its reader ended with code {check.returncode}"
        said = said.replace(f"Failed to read RRD file at {absolute}: ", "")
        if "without footer" in said:  # the reader's own words suggest an API call; say what it means
            said = "it ends without its footer (cut short, or written by an older Rerun)"
        raise QcsimInputError("FILE", str(path), f"a complete, readable Rerun recording (.rrd); Rerun's reader "
                                                 f"refuses this one: {said}")
    return absolute


def _panic_message(stderr: str) -> str:
    """The line after Rust's "thread ... panicked at FILE:" line: what went wrong."""
    lines = [line.strip() for line in stderr.splitlines() if line.strip()]
    for i, line in enumerate(lines[:-1]):
        if " panicked at " in line:
            return f"it panicked: {lines[i + 1]}"
    return lines[-1] if lines else ""


def view(path) -> int:
    """Open a saved recording in the native viewer (needs a display); returns the viewer's exit code.
    The recording is checked first (check_recording_file) and passed as an absolute path."""
    import subprocess
    import sys

    path = check_recording_file(path)
    if not has_display():
        raise MissingViewer("no display (DISPLAY or WAYLAND_DISPLAY is not set): serve it to a browser with "
                            f"`qcsim view --web {path}`, or open it on a machine with one")
    if shutil.which("rerun") is None and not _module_available("rerun_cli"):
        raise MissingViewer("the Rerun viewer is not installed (pip install rerun-sdk)")
    code = subprocess.run([sys.executable, "-m", "rerun", str(path)], check=False).returncode
    if code != 0:
        print(f"qcsim: error: the Rerun viewer exited with code {code} on {path}", file=sys.stderr)
    return 0 if code == 0 else 1


def _module_available(name: str) -> bool:
    import importlib.util

    return importlib.util.find_spec(name) is not None
