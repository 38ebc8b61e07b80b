"""`qcsim view --web FILE` and `qcsim run --serve-web`: the Rerun web viewer on loopback, without a display.

Each test starts qcsim as a process (it serves until Ctrl-C), reads the address it prints, fetches
the page and the viewer's WebAssembly over HTTP, and receives the recording from its gRPC server
with a headless Rerun client (`rerun --connect URL --save FILE`), as a browser's viewer would.
"""

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.parse
import urllib.request
import warnings

import pytest
from rerun.chunk import RrdReader

from conftest import run_cli

HEADLESS = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}


@contextlib.contextmanager
def _serving(args, cwd):
    """qcsim ARGS in a process group of its own; yields (process, page URL, lines printed before it)."""
    proc = subprocess.Popen([sys.executable, "-m", "qcsim", *args], cwd=cwd, env=HEADLESS, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        lines = []
        while not any("to a browser at" in line for line in lines):
            line = proc.stdout.readline()
            assert line, f"qcsim ended before serving: {proc.stderr.read()}"
            lines.append(line)
        url = lines[-1].split("to a browser at ")[1].strip()
        yield proc, url, lines
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)


def _stop(proc) -> int:
    """Ctrl-C, as a user would; qcsim must stop its server and exit."""
    os.killpg(proc.pid, signal.SIGINT)
    return proc.wait(timeout=30)


def _ports(url):
    web = urllib.parse.urlsplit(url)
    grpc = urllib.parse.urlsplit(urllib.parse.parse_qs(web.query)["url"][0])
    assert web.hostname == grpc.hostname == "127.0.0.1"  # loopback only
    return web.port, grpc.port


def _listens(port) -> bool:
    try:
        socket.create_connection(("127.0.0.1", port), timeout=1).close()
        return True
    except OSError:
        return False


def _check_page(url):
    """The viewer's page, its script and its WebAssembly are served."""
    with urllib.request.urlopen(url, timeout=10) as r:
        assert r.status == 200 and "Rerun" in r.read().decode()
    root = url.split("?")[0].rstrip("/")
    with urllib.request.urlopen(f"{root}/re_viewer.js", timeout=10) as r:
        assert r.status == 200
    with urllib.request.urlopen(f"{root}/re_viewer_bg.wasm", timeout=30) as r:
        assert r.status == 200 and len(r.read()) > 1_000_000


def _received(url, tmp_path, expected) -> set:
    """The entity paths a Rerun client receives from the page's data address (waits until `expected` arrive)."""
    query = urllib.parse.parse_qs(urllib.parse.urlsplit(url).query)["url"][0]
    saved = tmp_path / "received.rrd"
    client = subprocess.Popen([sys.executable, "-m", "rerun", "--connect", query, "--save", str(saved)],
                              env=HEADLESS, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              start_new_session=True)
    paths = set()
    try:
        deadline = time.monotonic() + 30
        while not expected <= paths and time.monotonic() < deadline:
            time.sleep(0.5)
            with warnings.catch_warnings(), contextlib.suppress(Exception):  # a file still being written
                warnings.simplefilter("ignore")
                paths = {chunk.entity_path for chunk in RrdReader(saved).stream()}
    finally:
        os.killpg(client.pid, signal.SIGKILL)
        client.wait(timeout=30)
    return paths


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("web")
    proc = run_cli("run", "--method", "B,C", "--duration", "1", "--transient", "0.5", "--out", tmp / "out",
                   "--rrd", tmp / "bc.rrd", cwd=tmp)
    assert proc.returncode == 0, proc.stderr
    return tmp / "bc.rrd"


@pytest.mark.slow
def test_view_web_serves_the_page_and_the_recording(recording, tmp_path):
    with _serving(["view", "--web", str(recording)], tmp_path) as (proc, url, _):
        web_port, grpc_port = _ports(url)
        _check_page(url)
        expected = {"/B/series/acc_z1", "/C/series/acc_z1", "/C/rig/car_body", "/rig/guide_poles"}
        assert expected <= _received(url, tmp_path, expected)
        assert _stop(proc) == 0
    assert not _listens(web_port) and not _listens(grpc_port)  # nothing outlives qcsim


@pytest.mark.slow
def test_run_serve_web_streams_the_run_and_writes_its_outputs(tmp_path):
    args = ["run", "--method", "C", "--duration", "1", "--transient", "0.5", "--out", "out", "--serve-web"]
    with _serving(args, tmp_path) as (proc, url, _):
        web_port, grpc_port = _ports(url)
        _check_page(url)
        expected = {"/C/series/acc_z1", "/C/rig/car_body", "/C/metrics"}
        assert expected <= _received(url, tmp_path, expected)
        assert (tmp_path / "out" / "metrics.json").is_file()  # the outputs are written as without the flag
        proc.terminate()  # `kill PID` stops the server as Ctrl-C does: nothing left listening
        assert proc.wait(timeout=30) == 0
    assert not _listens(web_port) and not _listens(grpc_port)


def test_web_flags_are_checked_before_anything_runs(tmp_path, recording):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        proc = run_cli("view", "--web", str(recording), "--web-port", port, cwd=tmp_path)
        assert proc.returncode == 2 and f"--web-port={port}" in proc.stderr and "free port" in proc.stderr
    for args, flag in ((["view", str(recording), "--grpc-port", "5000"], "--grpc-port"),
                       (["run", "--web-port", "5000", "--out", "o"], "--web-port"),
                       (["view", "--web", str(recording), "--web-port", "70000"], "--web-port")):
        proc = run_cli(*args, cwd=tmp_path)
        assert proc.returncode == 2 and flag in proc.stderr and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    proc = run_cli("view", "--web", str(tmp_path / "missing.rrd"), cwd=tmp_path)
    assert proc.returncode == 2 and "FILE" in proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # nothing written


def test_kill_9_of_qcsim_ends_its_server_too(recording, tmp_path):
    """No handler sees SIGKILL: the server must end by itself (the kernel's parent-death signal)."""
    with _serving(["view", "--web", str(recording)], tmp_path) as (proc, url, _):
        web_port, grpc_port = _ports(url)
        proc.kill()  # qcsim alone, not its group: the server is in a session of its own
        proc.wait(timeout=30)
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and (_listens(web_port) or _listens(grpc_port)):
            time.sleep(0.1)
        assert not _listens(web_port) and not _listens(grpc_port), "the server outlived qcsim by 5 s"
