"""Helpers shared by the CLI commands (argument types, map loading, output)."""
from __future__ import annotations

import json
import os
import sys
from typing import Optional

from semloc.cli import CLIError


def parse_param_overrides(items, table=None, flag: str = "--param") -> dict:
    """``--param kappa=3 --param feedback=true`` → {"kappa": 3.0, "feedback": True}, each value
    parsed and checked by its parameter table (default :class:`semloc.core.Params`)."""
    from semloc.core.params import ParamError, Params
    from semloc.util import short_repr

    table = table or Params
    out = {}
    for item in items or []:
        if "=" not in item:
            raise CLIError(f"{flag} {short_repr(item)}: expected NAME=VALUE, e.g. {flag} {table.names()[0]}=...")
        k, v = item.split("=", 1)
        try:
            out[k.strip()] = table.parse_text(k.strip(), v.strip())
        except ParamError as exc:
            raise CLIError(f"{flag} {short_repr(item)}: {exc}") from None
    return out


def add_map_arguments(p, required=True):
    p.add_argument("--map", required=required, metavar="MAP.yaml", help="the hierarchical map (docs/map-format.md)")
    p.add_argument("--param", action="append", metavar="NAME=VALUE",
                   help="override a docs/model.md parameter of the map (repeatable), e.g. --param alpha=0.05")


def load_world(path: str, overrides=None):
    """Load a map and apply ``--param`` overrides; errors become CLIError."""
    from semloc.core import MapError, ParamError, load_map

    try:
        world = load_map(path)
        if overrides:
            world.params = world.params.updated(overrides)
    except (MapError, ParamError) as exc:
        raise CLIError(str(exc)) from None
    return world


class JsonlWriter:
    """Writes one JSON object per line to ``fh`` (None: nowhere), flushed line by line.

    Open ``fh`` with :func:`semloc.util.atomic_output` so that the target is
    replaced only when the run succeeds (docs/reliability.md)."""

    def __init__(self, fh):
        self.fh = fh
        self.lines = 0

    def write(self, obj: dict) -> None:
        if self.fh is not None:
            self.fh.write(json.dumps(obj, allow_nan=False, separators=(",", ":")) + "\n")
            self.fh.flush()
            self.lines += 1


def open_input(path: str, flag: str):
    """A binary stream of an input file, ``-`` = stdin; pipes and FIFOs
    (``<(cmd)``) work. A missing file or a directory is a CLIError naming ``flag``."""
    if path == "-":
        return sys.stdin.buffer
    if os.path.isdir(path):
        raise CLIError(f"{flag} {path}: is a directory, not a file")
    try:
        return open(path, "rb")
    except OSError as exc:
        raise CLIError(f"{flag} {path}: {exc.strerror or exc}") from None


def progress(iterable=None, total=None, desc=None, disable=None, unit="step"):
    """A tqdm progress bar on stderr (hidden when stderr is not a terminal unless SEMLOC_PROGRESS=1)."""
    from tqdm import tqdm

    if disable is None:
        disable = not (sys.stderr.isatty() or os.environ.get("SEMLOC_PROGRESS") == "1")
    return tqdm(iterable, total=total, desc=desc, disable=disable, unit=unit, file=sys.stderr, dynamic_ncols=True)
