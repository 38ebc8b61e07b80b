"""`qcsim view`: a saved recording in the Rerun viewer, or served to a browser (qcsim.outputs.recording,
qcsim.outputs.web_viewer)."""

from __future__ import annotations

from qcsim.errors import QcsimInputError
from qcsim.studies.commands.flags import announce, add_port_flags

NAME = "view"
HELP = "open a saved .rrd recording in the Rerun viewer, or serve it to a browser"


def add_arguments(parser) -> None:
    """`qcsim view`'s flags."""
    parser.add_argument("file", metavar="FILE", help="a recording written with --rrd")
    parser.add_argument("--web", action="store_true", help="serve the Rerun web viewer with FILE on 127.0.0.1 "
                                                           "(no display needed); prints the address; Ctrl-C stops")
    add_port_flags(parser)


def run(args) -> int:
    """The recording opened in the Rerun viewer, or served to a browser (--web)."""
    from qcsim.outputs.recording import check_recording_file, view

    if not args.web:
        if args.web_port is not None or args.grpc_port is not None:
            raise QcsimInputError("--web-port" if args.web_port is not None else "--grpc-port",
                                  args.web_port if args.web_port is not None else args.grpc_port,
                                  "used with --web only")
        return view(args.file)
    from qcsim.outputs.web_viewer import WebViewer

    path = check_recording_file(args.file)
    with WebViewer(path.resolve(), web_port=args.web_port, grpc_port=args.grpc_port) as server:
        announce(server, f"serving {path}")
        return server.wait()
