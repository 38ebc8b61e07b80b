"""The `qcsim` command line: a thin dispatcher to the subcommands of qcsim.studies.commands (`run`,
`reproduce`, `tune`, `sweep`, `benchmark`, `frequency-response`, `identify`, `view`, `bench`; each brings its own
flags and work).

Bad input is one line on stderr naming the parameter, its value and what is allowed, exit 2.
Every output path is checked before anything runs (qcsim.outputs.folders). Exit codes: EXIT_CODES.
"""

from __future__ import annotations

import argparse
import contextlib
import sys

from qcsim.errors import QcsimInputError
from qcsim.studies.commands import command_modules

EXIT_CODES = {0: "success", 1: "a run diverged, sweep rows failed, or identify's fit does not explain the data "
                 "(the outputs say which and when)",
              2: "bad input: a setting, file or path (one line names it; nothing was run or changed)",
              70: "an internal error of qcsim (one line; QCSIM_DEBUG=1 shows the traceback)",
              130: "interrupted (Ctrl-C or SIGTERM); nothing half-written"}


class UsageError(Exception):
    """A command line argparse cannot parse (printed as one line, exit 2)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise UsageError(f"{message} (see `{self.prog} --help`)")


def _parser() -> argparse.ArgumentParser:
    """`qcsim` and a subparser per command of qcsim.studies.commands.COMMANDS, with its own flags."""
    from qcsim import __version__

    epilog = "exit codes: " + "; ".join(f"{k} {v}" for k, v in EXIT_CODES.items())
    parser = _Parser(prog="qcsim", description="Quarter-car active-suspension rig simulator "
                     "(Yoshimura et al., sliding mode control), MuJoCo engine.", epilog=epilog)
    parser.add_argument("--version", action="version", version=f"qcsim {__version__}")
    _add_verbosity_flags(parser, default=False)
    sub = parser.add_subparsers(dest="command", required=True)
    for name, module in command_modules().items():
        command = sub.add_parser(name, help=module.HELP)
        module.add_arguments(command)
        _add_verbosity_flags(command, default=argparse.SUPPRESS)  # after the command too; it keeps the first's
    return parser


def _add_verbosity_flags(parser, *, default) -> None:
    """-q/--quiet and -v/--verbose, before the command (`qcsim -q run ...`) or after it (`qcsim run -q
    ...`); qcsim.outputs.terminal writes with the `logging` level they choose."""
    parser.add_argument("-q", "--quiet", action="store_true", default=default,
                        help="warnings and errors only: no report lines, no progress bars")
    parser.add_argument("-v", "--verbose", action="store_true", default=default,
                        help="debug lines too (the settings file used, timings), on stderr")


def _verbosity(args) -> int:
    """-1 (-q), 0, or 1 (-v); both at once is a usage error."""
    if args.quiet and args.verbose:
        raise UsageError("-q/--quiet and -v/--verbose: one or the other (see `qcsim --help`)")
    return -1 if args.quiet else 1 if args.verbose else 0


# When this command's first Ctrl-C or SIGTERM came (empty: none): an error after it is its effect.
_INTERRUPTED: list[float] = []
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

    first = _INTERRUPTED
    first.clear()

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
        return _run_command(args)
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
        if _INTERRUPTED or _caused_by_interrupt(e):  # Ctrl-C that a library turned into its own error (an import)
            print("qcsim: interrupted; nothing half-written was left", file=sys.stderr)
            return 130
        if os.environ.get("QCSIM_DEBUG"):
            raise
        from qcsim.errors import describe_exception  # numpy-free: an import that failed may be why

        print(f"qcsim: internal error: {describe_exception(e, 1000)} (QCSIM_DEBUG=1 shows the traceback)",
              file=sys.stderr)
        return 70


def _run_command(args) -> int:
    """The parsed command run at the verbosity of -q/-v, the previous one restored after it."""
    from qcsim.outputs import terminal

    previous = terminal.set_verbosity(_verbosity(args))
    try:
        return _timed(args)
    finally:  # main() may run inside another program, or a test: its next command starts from there again
        terminal.set_verbosity(previous)


def _timed(args) -> int:
    """The command run; with -v, what it read (the settings file) and how long it took."""
    import pathlib
    import time

    from qcsim import __version__
    from qcsim.outputs import terminal

    terminal.debug(f"qcsim {__version__}, command {args.command}, arguments {args.argv}")
    config = getattr(args, "config", None)
    if isinstance(config, str):
        terminal.debug(f"settings file: {pathlib.Path(config).expanduser().resolve()}")
    start = time.perf_counter()
    from qcsim.sim.threads import single_blas_thread

    with single_blas_thread():  # the whole command: qcsim runs threads of its own (qcsim.sim.threads)
        code = command_modules()[args.command].run(args)
    terminal.debug(f"{args.command} finished with exit code {code} in {time.perf_counter() - start:.3f} s")
    return code


def _caused_by_interrupt(error: BaseException) -> bool:
    seen = set()
    while error is not None and id(error) not in seen:
        if isinstance(error, KeyboardInterrupt):
            return True
        seen.add(id(error))
        error = error.__cause__ or error.__context__
    return False


if __name__ == "__main__":
    entry()
