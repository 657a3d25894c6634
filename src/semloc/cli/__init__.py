"""The ``semloc`` command.

Each sub-command lives in its own module ``semloc.cli.<name>`` exposing
``add_arguments(parser)`` and ``run(args) -> int``; modules are imported only
when their command runs, so ``semloc localize`` never pays for OpenCV or Zenoh.
"""
from __future__ import annotations

import argparse
import importlib
import sys

# name -> (module, one-line help)
COMMANDS = {
    "localize": ("semloc.cli.localize", "run the filter on a JSON Lines event log from any detector"),
    "simulate": ("semloc.cli.simulate", "render a simulated teleoperated RGB-D recording (MCAP)"),
    "train": ("semloc.cli.train", "train the object and scene recognizers from recordings"),
    "replay": ("semloc.cli.replay", "run the full pipeline on an MCAP recording"),
    "report": ("semloc.cli.report", "make the HTML/PNG report from a run's JSON Lines"),
    "demo": ("semloc.cli.demo", "the paper's experiment end to end (what `make demo` runs)"),
    "experiment": ("semloc.cli.experiment", "experiments beyond the paper (kidnap, levels, noise, ...)"),
    "monitor": ("semloc.cli.monitor", "live monitor of robots over Zenoh (terminal and web page)"),
    "teleop": ("semloc.cli.teleop", "keyboard teleoperation over Zenoh"),
    "router": ("semloc.cli.router", "a Zenoh router that robots, monitors and teleops meet at"),
}


from semloc.errors import SemlocError


class CLIError(SemlocError):
    """An error the user can fix: printed without a traceback, exit code 2."""


def build_parser(wanted: str | None = None) -> argparse.ArgumentParser:
    from semloc import __version__

    parser = argparse.ArgumentParser(prog="semloc", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"semloc {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module, helptext) in COMMANDS.items():
        p = sub.add_parser(name, help=helptext, description=helptext)
        # Load the module's arguments only for the command being run (or for
        # its --help); the top-level --help lists every command cheaply.
        if name == wanted:
            mod = importlib.import_module(module)
            mod.add_arguments(p)
            p.set_defaults(_run=mod.run)
    return parser


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(argv[0] if argv else None)
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    try:
        return int(args._run(args) or 0)
    except SemlocError as exc:  # CLIError and every layer's error: one line, no traceback
        print(f"semloc {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"semloc {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
