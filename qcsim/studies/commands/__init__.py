"""The subcommands of `qcsim`, one module each (the only list of them: COMMANDS, in the order of
`qcsim --help`). A command module holds NAME (the subcommand), HELP (its line in `qcsim --help`),
`add_arguments(parser)` (its flags, on an argparse parser) and `run(args) -> int` (the exit code,
qcsim.cli.EXIT_CODES; bad input raises qcsim.errors.QcsimInputError). It imports nothing heavy at
import time (numpy, MuJoCo, scipy come in `run`), so that `qcsim --help` and a refused flag are quick.

A new study is one module here (its command line) beside its own module under qcsim/studies/, and
its name in COMMANDS.
"""

from __future__ import annotations

import importlib

COMMANDS = ("run", "reproduce", "tune", "sweep", "benchmark", "frequency_response", "identify", "view", "bench")


def command_modules() -> dict:
    """{NAME: module} of every command, in COMMANDS' order."""
    modules = [importlib.import_module(f"{__name__}.{name}") for name in COMMANDS]
    return {module.NAME: module for module in modules}
