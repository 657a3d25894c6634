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

    table = table or Params
    out = {}
    for item in items or []:
        if "=" not in item:
            raise CLIError(f"{flag} {item!r}: expected NAME=VALUE, e.g. {flag} {table.names()[0]}=...")
        k, v = item.split("=", 1)
        try:
            out[k.strip()] = table.parse_text(k.strip(), v.strip())
        except ParamError as exc:
            raise CLIError(f"{flag} {item!r}: {exc}") from None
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
    """Writes one JSON object per line, flushed, so a fault leaves complete lines."""

    def __init__(self, path: Optional[str]):
        self.path = path
        if path in (None, ""):
            self.fh = None
        elif path == "-":
            self.fh = sys.stdout
        else:
            d = os.path.dirname(os.path.abspath(path))
            os.makedirs(d, exist_ok=True)
            try:
                self.fh = open(path, "w", encoding="utf-8")
            except OSError as exc:
                raise CLIError(f"--out {path}: {exc.strerror}") from None

    def write(self, obj: dict) -> None:
        if self.fh is not None:
            self.fh.write(json.dumps(obj, allow_nan=False, separators=(",", ":")) + "\n")
            self.fh.flush()

    def close(self) -> None:
        if self.fh not in (None, sys.stdout):
            self.fh.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def progress(iterable=None, total=None, desc=None, disable=None, unit="step"):
    """A tqdm progress bar on stderr (hidden when stderr is not a terminal unless SEMLOC_PROGRESS=1)."""
    from tqdm import tqdm

    if disable is None:
        disable = not (sys.stderr.isatty() or os.environ.get("SEMLOC_PROGRESS") == "1")
    return tqdm(iterable, total=total, desc=desc, disable=disable, unit=unit, file=sys.stderr, dynamic_ncols=True)
