"""The ``semloc`` command.

Each sub-command lives in its own module ``semloc.cli.<name>`` exposing
``add_arguments(parser)`` and ``run(args) -> int``; modules are imported only
when their command runs, so ``semloc localize`` never pays for OpenCV or Zenoh.
"""
from __future__ import annotations

import argparse
import importlib
import logging
import sys

# name -> (module, one-line help)
COMMANDS = {
    "localize": ("semloc.cli.localize", "run the filter on a JSON Lines event log from any detector"),
    "simulate": ("semloc.cli.simulate", "render a simulated teleoperated RGB-D recording (MCAP)"),
    "train": ("semloc.cli.train", "train the object and scene recognizers from recordings"),
    "replay": ("semloc.cli.replay", "run the full pipeline on a recording (MCAP or ROS 1 bag)"),
    "convert": ("semloc.cli.convert", "convert a recording between MCAP and ROS 1 bag"),
    "report": ("semloc.cli.report", "make the HTML/PNG report from a run's JSON Lines"),
    "demo": ("semloc.cli.demo", "the paper's experiment end to end (what `make demo` runs)"),
    "experiment": ("semloc.cli.experiment", "experiments beyond the paper (kidnap, levels, noise, ...)"),
    "monitor": ("semloc.cli.monitor", "live monitor of robots over Zenoh (terminal and web page)"),
    "teleop": ("semloc.cli.teleop", "keyboard teleoperation over Zenoh"),
    "router": ("semloc.cli.router", "a Zenoh router that robots, monitors and teleops meet at"),
    "map": ("semloc.cli.map", "build a map from a teleoperated tour, draw it, compare it with the true one"),
}


from semloc.errors import SemlocError


class CLIError(SemlocError):
    """An error the user can fix: printed without a traceback, exit code 2."""


class Terminated(KeyboardInterrupt):
    """SIGTERM (or SIGHUP) turned into an exception, so outputs are left as after Ctrl-C (docs/reliability.md)."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error: ``semloc <cmd>: error: ... (see semloc <cmd> --help)``, exit 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser(wanted: str | None = None) -> argparse.ArgumentParser:
    from semloc import __version__

    parser = _Parser(prog="semloc", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"semloc {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    parser.command_parsers = {}
    for name, (module, helptext) in COMMANDS.items():
        p = parser.command_parsers[name] = sub.add_parser(name, help=helptext, description=helptext)
        # Load the module's arguments only for the command being run (or for
        # its --help); the top-level --help lists every command cheaply.
        if name == wanted:
            mod = importlib.import_module(module)
            mod.add_arguments(p)
            p.set_defaults(_run=mod.run)
    return parser


def _log_handler(command: str) -> logging.Handler:
    """Warnings of the layers (a damaged recording, a v1 model file) as ``semloc <cmd>: warning: ...`` lines."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setLevel(logging.WARNING)
    class _Format(logging.Formatter):
        def format(self, record):
            return f"semloc {command}: {record.levelname.lower()}: {' '.join(record.getMessage().split())}"

    handler.setFormatter(_Format())
    logging.getLogger("semloc").addHandler(handler)
    return handler


def _on_signal(signum, frame):
    raise Terminated(signum)


def _install_signal_handlers():
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return {}
    old = {}
    for sig in (signal.SIGTERM, signal.SIGHUP):
        try:
            old[sig] = signal.signal(sig, _on_signal)
        except (ValueError, OSError):  # pragma: no cover - not the main thread of the interpreter
            pass
    return old


def main(argv=None) -> int:
    import os
    import signal

    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(argv[0] if argv else None)
    args, extra = parser.parse_known_args(argv)
    if extra:
        owner = parser.command_parsers.get(getattr(args, "command", None), parser)
        owner.error(f"unrecognized arguments: {' '.join(extra)}")
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    from semloc.util import take_kept_partials

    def say(text: str) -> None:
        kept = take_kept_partials()
        note = f" (old output untouched; the partial result is in {', '.join(kept)})" if kept else ""
        line = " ".join(text.split())
        if len(line) > 1200:  # a message quoting a huge input: keep its start and its end
            line = line[:800] + " ... " + line[-300:]
        print(f"semloc {args.command}: {line}{note}", file=sys.stderr)

    old = _install_signal_handlers()
    handler = _log_handler(args.command)
    try:
        return int(args._run(args) or 0)
    except SemlocError as exc:  # CLIError and every layer's error: one line, no traceback
        say(f"error: {exc}")
        return 2
    except Terminated as exc:
        say(f"terminated by signal {exc.signum}")
        return 128 + exc.signum
    except KeyboardInterrupt:
        say("interrupted")
        return 130
    except BrokenPipeError:  # `semloc ... | head`: the reader has gone; say nothing more
        try:
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except OSError:
            pass
        return 141
    except OSError as exc:  # an I/O failure the command did not name itself
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        say(f"error: {where}{exc.strerror or exc}")
        return 2
    except (Exception, RecursionError, MemoryError) as exc:  # a bug: still one line unless asked for the traceback
        if os.environ.get("SEMLOC_DEBUG"):
            raise
        say(f"internal error (a bug; SEMLOC_DEBUG=1 shows the traceback): {type(exc).__name__}: {str(exc)[:200]}")
        return 70
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)
        logging.getLogger("semloc").removeHandler(handler)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
