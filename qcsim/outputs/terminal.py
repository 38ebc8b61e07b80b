"""What the commands tell their user on the terminal, through the standard `logging` module (the
logger `qcsim`): report lines (INFO, on stdout, as written), warnings (WARNING, on stderr, as
`qcsim: warning: ...`), debug information (DEBUG, on stderr, as `qcsim: debug: ...`: the settings
file used, timings), and whether progress bars show.

`qcsim -q` (`set_verbosity(-1)`) keeps warnings and errors only, and no progress bar; `qcsim -v`
(`set_verbosity(1)`) adds the debug lines. Errors are the command line's own (qcsim.cli), never
hidden. A program that embeds qcsim may configure the `qcsim` logger itself instead.
"""

from __future__ import annotations

import logging
import sys

LOGGER = logging.getLogger("qcsim")
# The verbosity set by the command line: -1 quiet, 0 normal, 1 verbose; None until it is set (the
# first report line then sets the normal one).
_VERBOSITY: list[int | None] = [None]


class _TerminalHandler(logging.Handler):
    """INFO to stdout as written; other levels to stderr with `qcsim: LEVEL: `. The streams are
    looked up when a line is written (a test or a notebook may have replaced them since)."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            message = record.getMessage()
            if record.levelno == logging.INFO:
                print(message, file=sys.stdout, flush=True)
            else:
                print(f"qcsim: {record.levelname.lower()}: {message}", file=sys.stderr, flush=True)
        except Exception:  # noqa: BLE001 - logging's own rule: a line that cannot be written is no crash
            self.handleError(record)


def set_verbosity(verbosity: int | None) -> int | None:
    """-1 quiet (warnings and errors only, no progress bars), 0 normal (report lines), 1 verbose
    (debug lines too): the `qcsim` logger's level and its one terminal handler. None is the state
    before any was set (normal, set again by the next line written). Returns the previous one."""
    previous = _VERBOSITY[0]
    _VERBOSITY[0] = verbosity
    if verbosity is None:
        return previous
    LOGGER.setLevel(logging.WARNING if verbosity < 0 else logging.DEBUG if verbosity > 0 else logging.INFO)
    for handler in [h for h in LOGGER.handlers if isinstance(h, _TerminalHandler)]:
        LOGGER.removeHandler(handler)
    LOGGER.addHandler(_TerminalHandler())
    LOGGER.propagate = False  # the lines are written once, by this handler
    return previous


def _configured() -> None:
    if _VERBOSITY[0] is None:
        set_verbosity(0)


def report(text: str) -> None:
    """A report line of a command (stdout); `-q` hides it."""
    _configured()
    LOGGER.info(text)


def warn(text: str) -> None:
    """A warning of a command (stderr, `qcsim: warning: ...`); shown with `-q` too."""
    _configured()
    LOGGER.warning(text)


def debug(text: str) -> None:
    """A debug line (stderr, `qcsim: debug: ...`), shown with `-v` only."""
    _configured()
    LOGGER.debug(text)


def quiet() -> bool:
    """Whether the command line asked for quiet (`-q`): no progress bars, no report lines."""
    return (_VERBOSITY[0] or 0) < 0


def show_progress() -> bool:
    """Whether a progress bar shows: on a terminal (stderr), and not quiet."""
    return sys.stderr.isatty() and not quiet()
