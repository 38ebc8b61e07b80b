"""Rerun recordings: read back with the pinned Rerun's own reader, they hold the documented entity
paths and the simulation's values (float64 series exactly, float32 geometry to float32 precision)."""

import contextlib
import os
import subprocess
import sys

import numpy as np
import pyarrow as pa
import pytest
from rerun.chunk import RrdReader

from conftest import run_cli

from qcsim.sim.config import build_config
from qcsim.outputs.recording import record
from qcsim.sim.batch import run
from qcsim.outputs.recording import (DISPLACEMENT_SCALE, METHOD_SPACING_M, PSD_FLOOR_M2_PER_S4_PER_HZ, PSD_MAX_HZ,
                                     SERIES, Recording)

RIG_PARTS = ("car_body", "wheel", "vibrator_table", "suspension_spring", "tire_spring", "support_spring",
             "bump_springs", "pneumatic_force", "road")


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    path = tmp_path_factory.mktemp("rrd") / "runs.rrd"
    results = [run(build_config({"run": {"method": m, "duration_s": 3.0, "transient_s": 1.0},
                                 "road": {"kind": "sine", "amplitude_m": 3e-3}})) for m in ("A", "C")]
    rec = Recording(rrd_path=path)
    record({"": results}, rec)
    rec.close()
    reader = RrdReader(path)
    chunks = {}
    for chunk in reader.stream():
        chunks.setdefault(chunk.entity_path, []).append(chunk.to_record_batch())
    return path, results, reader, chunks


def _column(batches, name):
    """All rows of one column across an entity's temporal chunks, flattened."""
    rows = [b for b in batches if name in b.schema.names and "time" in b.schema.names]
    return pa.concat_arrays([b.column(name).combine_chunks() if hasattr(b.column(name), "combine_chunks")
                             else b.column(name) for b in rows])


def test_documented_entity_paths(recorded):
    _, results, _, chunks = recorded
    expected = {"/rig/guide_poles"}
    for method, result in zip("AC", results, strict=True):
        expected |= {f"/{method}/rig/{part}" for part in RIG_PARTS}
        expected |= {f"/{method}/series/{entity}" for column, (entity, _) in SERIES.items()
                     if column in result.trajectory.columns}
        expected |= {f"/{method}/psd/acc_z1", f"/{method}/metrics"}
    assert expected <= set(chunks)
    assert "/A/series/w_hat" in chunks and "/C/series/w_hat" not in chunks  # the passive run has no observer


@pytest.mark.parametrize("method, index", [("A", 0), ("C", 1)])
def test_logged_values_equal_the_simulation(recorded, method, index):
    _, results, _, chunks = recorded
    columns = results[index].trajectory.columns
    times = _column(chunks[f"/{method}/series/acc_z1"], "time").cast(pa.int64()).to_numpy()
    np.testing.assert_array_equal(times, np.round(columns["time_s"] * 1e9).astype(np.int64))
    for column, (entity, _) in SERIES.items():
        if column in columns:
            logged = _column(chunks[f"/{method}/series/{entity}"], "Scalars:scalars").flatten().to_numpy()
            np.testing.assert_array_equal(logged, columns[column])  # float64 series: exact
    centers = np.array(_column(chunks[f"/{method}/rig/car_body"], "Boxes3D:centers").flatten().to_pylist())
    expected = np.column_stack([np.full(len(times), index * METHOD_SPACING_M), np.zeros(len(times)),
                                0.75 + DISPLACEMENT_SCALE * columns["z1_m"]])
    np.testing.assert_allclose(centers, expected.astype(np.float32), rtol=0, atol=1e-7)  # float32 storage


def test_psd_bars_are_the_welch_estimate_in_decibels_side_by_side(recorded):
    _, results, _, chunks = recorded
    freq, density = results[0].psd
    shown = freq <= PSD_MAX_HZ
    bars = {}
    for method in "AC":
        batch = chunks[f"/{method}/psd/acc_z1"][0]
        bars[method] = {name: np.array(batch.column(f"BarChart:{name}").to_pylist()[0][0]["buffer"])
                        for name in ("values", "abscissa")}  # row 0, tensor 0
    expected_dB = 10 * np.log10(np.maximum(density[shown], PSD_FLOOR_M2_PER_S4_PER_HZ) / PSD_FLOOR_M2_PER_S4_PER_HZ)
    np.testing.assert_allclose(bars["A"]["values"], np.maximum(expected_dB, 0), rtol=0, atol=1e-12)
    assert bars["A"]["values"].max() > 40  # the 4 Hz peak stands far above the 0 dB floor
    bin_Hz = freq[1] - freq[0]  # each method in its own slot of every bin, none beyond the bin
    assert np.all(np.abs(bars["A"]["abscissa"] - freq[shown]) < 0.5 * bin_Hz)
    assert np.all(bars["C"]["abscissa"] - bars["A"]["abscissa"] > 0.3 * bin_Hz)


def test_one_metrics_table_holds_every_method(recorded):
    _, results, _, chunks = recorded
    text = chunks["/metrics"][0].column("TextDocument:text").to_pylist()[0][0]
    header = text.splitlines()[0]
    assert header.split("|")[3:5] == [" A ", " C "]
    for row in ("RMS acc_z1", "J (eq. 8)", "a_w (ISO 2631-1)", "VDV", "MTVV", "comfort"):
        assert f"| {row} |" in text
    assert f"{results[1].metrics['rms']['acc_z1']:.4g}" in text


def test_bump_springs_change_colour_while_engaged(recorded):
    _, results, _, chunks = recorded
    colors = _column(chunks["/C/rig/bump_springs"], "LineStrips3D:colors").flatten().to_numpy()
    engaged = np.abs(results[1].trajectory.columns["susp_m"]) > results[1].params.a_m
    assert engaged.any() and (~engaged).any()
    assert len(np.unique(colors[engaged])) == 1 and len(np.unique(colors[~engaged])) == 1
    assert colors[engaged][0] != colors[~engaged][0]


def test_blueprint_is_in_the_recording(recorded):
    _, _, reader, _ = recorded
    assert len(reader.blueprints()) == 1 and len(reader.recordings()) == 1


def _qcsim(*args, cwd, env=None):
    return run_cli(*args, cwd=cwd, env=env)


def test_cli_rrd_headless_and_multi_method(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    proc = _qcsim("run", "--method", "B,C", "--duration", "2", "--transient", "1", "--out", str(tmp_path / "out"),
                  "--rrd", str(tmp_path / "r.rrd"), cwd=tmp_path, env=env)
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "r.rrd"]  # no temporary left behind
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [".qcsim.lock", "B", "C", "qcsim-manifest.json"]
    paths = {chunk.entity_path for chunk in RrdReader(tmp_path / "r.rrd").stream()}
    assert {"/B/series/acc_z1", "/C/series/acc_z1", "/B/rig/car_body", "/C/rig/car_body"} <= paths


def test_spawn_and_view_without_a_display_are_clear_errors(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    proc = _qcsim("run", "--spawn", "--duration", "1", "--transient", "0.5", "--out", str(tmp_path / "out"),
                  cwd=tmp_path, env=env)
    assert proc.returncode == 2 and "needs a display" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not any(tmp_path.iterdir())
    proc = _qcsim("view", str(tmp_path / "missing.rrd"), cwd=tmp_path, env=env)
    assert proc.returncode == 2 and "FILE" in proc.stderr


@pytest.mark.slow
def test_connect_streams_to_a_running_viewer_server(tmp_path):
    """A headless Rerun server on loopback (`rerun --save`) receives what --connect streams, and --rrd's
    file gets the same at the same time (a tee, not one sink replacing the other)."""
    import socket
    import time

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    saved = tmp_path / "received.rrd"
    # Its own process group: `python -m rerun` starts the viewer binary as a child, and both must end.
    server = subprocess.Popen([sys.executable, "-m", "rerun", "--bind", "127.0.0.1", "--port", str(port),
                               "--save", str(saved)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              start_new_session=True)
    try:
        deadline = time.monotonic() + 30
        while True:  # wait until the server listens
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)
        proc = _qcsim("run", "--method", "C", "--duration", "1", "--transient", "0.5", "--out", str(tmp_path / "out"),
                      "--connect", f"rerun+http://127.0.0.1:{port}/proxy", "--rrd", "also.rrd", cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr
        time.sleep(1.0)
    finally:
        import signal

        os.killpg(server.pid, signal.SIGTERM)
        server.wait(timeout=30)
        time.sleep(0.5)
        with contextlib.suppress(ProcessLookupError):  # nothing of the group may outlive the test
            os.killpg(server.pid, signal.SIGKILL)
    import warnings

    with warnings.catch_warnings():  # a streamed file has no footer; the reader says so, then scans it
        warnings.simplefilter("ignore")
        paths = {chunk.entity_path for chunk in RrdReader(saved).stream()}
    assert {"/C/series/acc_z1", "/C/rig/car_body", "/rig/guide_poles"} <= paths
    assert paths == {chunk.entity_path for chunk in RrdReader(tmp_path / "also.rrd").stream()}
