"""What the commands share: the types of number and count flags, the checks of method lists and
NAME=VALUE rig overrides, the viewer and port flags, and the announcement of a served web viewer."""

from __future__ import annotations

import argparse
import re

from qcsim.errors import QcsimInputError


def number(text: str) -> float:
    """A number flag's value: a plain decimal number (no `1_0`, no digits of other scripts, no nan)."""
    from qcsim.rig.csv_input import NUMBER_RULE, parse_number

    value = parse_number(text)
    if value is None:
        raise argparse.ArgumentTypeError(f"{text!r} is not one of the {NUMBER_RULE}")
    return value


def whole(text: str) -> int:
    """A count or port flag's value: ASCII digits with an optional sign."""
    if not re.fullmatch(r"[+-]?[0-9]+", text.strip()):
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number written in digits 0-9")
    return int(text)


def add_viewer_flags(parser) -> None:
    """The recording and viewer flags of a command that records (`qcsim run`)."""
    parser.add_argument("--rrd", metavar="FILE", help="save a Rerun recording (headless)")
    parser.add_argument("--spawn", action="store_true", help="open the Rerun viewer and stream to it")
    parser.add_argument("--connect", metavar="URL", help="stream to a running Rerun viewer, "
                        "e.g. rerun+http://127.0.0.1:9876/proxy")
    parser.add_argument("--serve-web", action="store_true",
                        help="serve the Rerun web viewer on 127.0.0.1 and stream the run to it (no display needed); "
                             "prints the address; keeps serving after the run until Ctrl-C")
    add_port_flags(parser)


def add_port_flags(parser) -> None:
    """The web viewer's two ports (`--web-port`, `--grpc-port`)."""
    parser.add_argument("--web-port", type=whole, metavar="PORT", help="the web viewer's port (default: a free one)")
    parser.add_argument("--grpc-port", type=whole, metavar="PORT",
                        help="the port the page loads the recording from (default: a free one)")


def require_count(flag: str, value: int, low: int = 1) -> None:
    """A count flag of at least `low`, or a QcsimInputError naming the flag."""
    if value < low:
        raise QcsimInputError(flag, value, f"a whole number >= {low}")


def method_list(text) -> list[str]:
    """A --method value (default C) as its list of methods, each at most once."""
    if text is None:
        text = "C"
    if not isinstance(text, str):
        raise QcsimInputError("run.method", text, 'a method word in quotes: "A", "B", "C" or "D"')
    methods = [m.strip() for m in text.split(",")]
    if len(set(methods)) != len(methods):
        raise QcsimInputError("method", text, "each method at most once")
    return methods


def rig_overrides(items) -> dict:
    """--param NAME=VALUE flags → the [rig] table."""
    rig = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep:
            raise QcsimInputError("param", item, "NAME=VALUE, e.g. m1_kg=40")
        parsed = None if value.lower() == "none" else strict(value)
        if parsed is None and value.lower() != "none":
            raise QcsimInputError(f"param {name}", value, "a plain decimal number (or none)")
        rig[name] = parsed
    return rig


def strict(text: str) -> float | None:
    """A NAME=VALUE value as a number (qcsim.rig.csv_input's rule), or None."""
    from qcsim.rig.csv_input import parse_number

    return parse_number(text)


def announce(server, what: str) -> None:
    """The address of a served web viewer, first thing on stdout, so that a user (or a script) can open it."""
    print(f"{what} to a browser at {server.url}", flush=True)
    print(f"  (loopback only; from another machine: {server.tunnel_hint}; Ctrl-C stops)", flush=True)
