"""semloc router: run a Zenoh router that robots, monitors and teleops meet at.

    semloc router --listen tcp/0.0.0.0:7447
    semloc router --config firmware_config/zenoh/router-secure.json5

A thin command over Zenoh's router mode (eclipse-zenoh's Python package,
``mode: "router"``): it opens a router session with the given configuration
and keeps it open until Ctrl-C or SIGTERM. It routes; it computes nothing.
A ``zenohd`` built elsewhere takes the same configuration files
(``zenohd -c firmware_config/zenoh/router.json5``). See docs/bridge.md, "A fleet
through routers".
"""
from __future__ import annotations

import signal
import sys
import threading
import time

from semloc.cli import CLIError

DEFAULT_LISTEN = "tcp/0.0.0.0:7447"


def add_arguments(p):
    p.add_argument("--config", metavar="FILE.json5",
                   help="Zenoh router config, e.g. firmware_config/zenoh/router.json5 or router-secure.json5 "
                        "(its mode is forced to router)")
    p.add_argument("--listen", action="append", metavar="ENDPOINT",
                   help=f"endpoint to listen on (repeatable; replaces the config's listen.endpoints; "
                        f"default without --config: {DEFAULT_LISTEN})")
    p.add_argument("--connect", action="append", metavar="ENDPOINT",
                   help="another router to connect to (repeatable; replaces connect.endpoints)")
    p.add_argument("--duration", type=float, default=0.0, metavar="S",
                   help="exit after S seconds (default 0: until Ctrl-C or SIGTERM)")
    p.add_argument("--stats", type=float, default=0.0, metavar="S",
                   help="every S seconds print the sessions connected to stderr (default 0: never)")


def open_router(config=None, listen=None, connect=None):
    """An open router session (``zenoh.Session``) from a config file and/or endpoints."""
    from semloc.bridge.session import make_config, open_session

    if config is None and listen is None:
        listen = [DEFAULT_LISTEN]
    try:
        cfg = make_config(config, mode="router", listen=listen, connect=connect)
        return open_session(cfg, "the router")
    except ValueError as exc:
        raise CLIError(str(exc)) from None


def _sessions(session) -> str:
    info = session.info
    return f"{len(list(info.peers_zid()))} peer(s), {len(list(info.routers_zid()))} router(s)"


def run(args) -> int:
    if args.duration < 0 or args.stats < 0:
        raise CLIError("--duration and --stats must not be negative")
    session = open_router(args.config, args.listen, args.connect)
    stop = threading.Event()
    previous = signal.signal(signal.SIGTERM, lambda *_: stop.set())  # SIGTERM ends it like Ctrl-C
    where = ", ".join(args.listen) if args.listen else (args.config or DEFAULT_LISTEN)
    print(f"semloc router: zid {session.zid()} listening on {where}", file=sys.stderr, flush=True)
    t_end = time.monotonic() + args.duration if args.duration > 0 else None
    next_stats = time.monotonic() + args.stats if args.stats > 0 else None
    try:
        while not stop.is_set():
            now = time.monotonic()
            if t_end is not None and now >= t_end:
                break
            if next_stats is not None and now >= next_stats:
                print(f"semloc router: {_sessions(session)}", file=sys.stderr, flush=True)
                next_stats = now + args.stats
            stop.wait(0.2)
    except KeyboardInterrupt:
        pass
    finally:
        signal.signal(signal.SIGTERM, previous)
        session.close()
    print("semloc router: closed", file=sys.stderr, flush=True)
    return 0
