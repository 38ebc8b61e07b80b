"""The Rerun web viewer for machines without a display, served on loopback by rerun-sdk itself.

rerun-sdk ships the web viewer (its page and WebAssembly) and a gRPC server that holds the
recording for browsers that connect late; `python -m rerun --serve-web` starts both. qcsim starts
that server as a child process bound to 127.0.0.1 only, so a lab server exposes nothing to its
network: from a desk, tunnel both ports (`WebViewer.tunnel_hint`). The SDK's in-process
`rr.serve_grpc` cannot be used here: it listens on every interface.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.parse

from qcsim.errors import MissingViewer, QcsimInputError
from qcsim.lifetime import signal_on_parent_death

HOST = "127.0.0.1"
START_TIMEOUT_S = 30.0


def rerun_command() -> list[str]:
    """The Rerun viewer's program: rerun-sdk's binary itself where it ships one (so that the server
    is qcsim's own child, not a wrapper's), else `python -m rerun`."""
    import importlib.util

    spec = importlib.util.find_spec("rerun_cli")
    if spec is not None and spec.origin and "RERUN_CLI_PATH" not in os.environ:
        binary = os.path.join(os.path.dirname(spec.origin), "rerun.exe" if sys.platform.startswith("win") else "rerun")
        if os.access(binary, os.X_OK):
            return [binary]
    return [sys.executable, "-m", "rerun"]


def free_port() -> int:
    """A TCP port on loopback that nothing listens on now (the kernel's choice)."""
    with socket.socket() as s:
        s.bind((HOST, 0))
        return s.getsockname()[1]


def check_port(flag: str, port) -> int:
    """A port the user asked for: a whole number 1–65535 that is free on loopback; None picks one."""
    if port is None:
        return free_port()
    if isinstance(port, bool) or not isinstance(port, int) or not 1 <= port <= 65535:
        raise QcsimInputError(flag, port, "a TCP port number from 1 to 65535")
    with socket.socket() as s:
        try:
            s.bind((HOST, port))
        except OSError as e:
            raise QcsimInputError(flag, port, f"a free port on {HOST} (this one: {e.strerror or e})") from None
    return port


def _listening(port: int) -> bool:
    try:
        socket.create_connection((HOST, port), timeout=0.5).close()
        return True
    except OSError:
        return False


class WebViewer:
    """The web viewer on `web_port` and its gRPC data server on `grpc_port`, both on 127.0.0.1.

    With `rrd`, the server holds that recording; without, it waits for a stream (`grpc_url`, the
    address `qcsim.outputs.recording.Recording(connect_urls=[...])` sends to). Use as a context
    manager: the server and its children end with the block.
    """

    def __init__(self, rrd=None, *, web_port: int | None = None, grpc_port: int | None = None):
        self.rrd = rrd
        self.web_port = check_port("--web-port", web_port)
        self.grpc_port = check_port("--grpc-port", grpc_port)
        if self.web_port == self.grpc_port:
            raise QcsimInputError("--web-port", web_port, "a port other than --grpc-port's")
        self.process: subprocess.Popen | None = None

    @property
    def grpc_url(self) -> str:
        return f"rerun+http://{HOST}:{self.grpc_port}/proxy"

    @property
    def url(self) -> str:
        """The page to open: the viewer, told where its data is."""
        return f"http://{HOST}:{self.web_port}/?url={urllib.parse.quote(self.grpc_url, safe='')}"

    @property
    def tunnel_hint(self) -> str:
        return f"ssh -L {self.web_port}:{HOST}:{self.web_port} -L {self.grpc_port}:{HOST}:{self.grpc_port} HOST"

    def start(self) -> WebViewer:
        command = [*rerun_command(), "--serve-web", "--bind", HOST, "--port", str(self.grpc_port),
                   "--web-viewer-port", str(self.web_port)]
        if self.rrd is not None:  # absolute: a file named `--version` is a file, not an option
            command.append(os.path.abspath(self.rrd))
        # Its log goes to a file, not a pipe: a pipe nobody reads would stall a server that runs for days.
        self._log = tempfile.TemporaryFile()  # noqa: SIM115 - open while the server runs; close() closes it
        # Its own process group (a wrapper's child ends with it), and a signal from the kernel should
        # qcsim die without a word (kill -9): the server never outlives qcsim.
        self.process = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=self._log, stderr=self._log,
                                        start_new_session=True, preexec_fn=signal_on_parent_death)
        deadline = time.monotonic() + START_TIMEOUT_S
        while not (_listening(self.web_port) and _listening(self.grpc_port)):
            if self.process.poll() is not None:
                raise MissingViewer(f"the Rerun web viewer did not start: {self._last_error()}")
            if time.monotonic() > deadline:
                self.stop()
                raise MissingViewer(f"the Rerun web viewer did not listen on ports {self.web_port} and "
                                   f"{self.grpc_port} within {START_TIMEOUT_S:g} s")
            time.sleep(0.1)
        return self

    def wait(self) -> int:
        """Serve until Ctrl-C (returns 0) or until the server ends by itself (returns 1)."""
        try:
            code = self.process.wait()
        except KeyboardInterrupt:
            return 0
        print(f"qcsim: error: the Rerun web viewer ended with code {code}: {self._last_error()}", file=sys.stderr)
        return 1

    def stop(self) -> None:
        if self.process is None or self.process.poll() is not None:
            return
        for sig, grace_s in ((signal.SIGTERM, 10.0), (signal.SIGKILL, 10.0)):
            try:
                os.killpg(self.process.pid, sig)
            except ProcessLookupError:
                return
            try:
                self.process.wait(timeout=grace_s)
                return
            except subprocess.TimeoutExpired:
                continue

    def close(self) -> None:
        self.stop()
        if self.process is not None:
            self._log.close()

    def _last_error(self) -> str:
        if self.process.poll() is None:
            return "it is still running"
        self._log.seek(0)
        text = re.sub(r"\x1b\[[0-9;]*m", "", self._log.read().decode(errors="replace"))  # no colour codes
        lines = [line for line in text.splitlines() if line.strip()]
        return lines[-1].strip() if lines else f"exit code {self.process.returncode}, nothing on stderr"

    def __enter__(self) -> WebViewer:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()
