"""A stand-in robot for trying ``semloc monitor`` and ``semloc teleop`` without a robot.

    python -m semloc.bridge.demo --listen tcp/127.0.0.1:7447 [--map worlds/uc3m.yaml]
    python -m semloc.bridge.demo --connect tcp/ROUTER:7447 --robot mobe2   # through a router

It runs the real filter (:class:`semloc.pipeline.Pipeline` over
:mod:`semloc.core`) on a synthetic event stream (:mod:`semloc.sim.events`:
a teleoperated walk with a simulated detector and scene recognizer),
publishes every step through a real :class:`~semloc.bridge.Bridge` and logs
teleop commands. Only the detections are synthetic; every posterior is the
core's.
"""
from __future__ import annotations

import argparse
import itertools
import os
import sys
import time
from typing import Iterator

from semloc.core import WorldMap, load_map, parse_event
from semloc.pipeline import FrameResult, Pipeline, PipelineConfig


def default_world() -> WorldMap:
    """The paper's environment (worlds/uc3m.yaml, shipped with the package)."""
    from semloc.data import world_path

    return load_map(world_path("uc3m"))


def synthetic_steps(world: WorldMap, seed: int = 0, dt: float = 1 / 30) -> Iterator[FrameResult]:
    """Endless step results of the real pipeline on synthetic events of ``world``
    (one event per step, ``dt`` seconds apart; a new walk, seed + 1, when one ends)."""
    from semloc.sim.events import synth_events

    pipe = Pipeline(world, load_models=False, config=PipelineConfig(step_policy="frame"))
    k = 0
    for s in itertools.count(seed):
        for obj in synth_events(world, seed=s, steps=200):
            ev = parse_event(obj, world)
            res = pipe.localize(ev.detections, ev.scene, ev.heading, t=k * dt, truth=ev.truth, seq=k)
            k += 1
            if res.stepped:
                yield res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m semloc.bridge.demo", description=__doc__.splitlines()[0])
    ap.add_argument("--listen", action="append", default=None, metavar="ENDPOINT",
                    help="Zenoh endpoint to listen on (default tcp/127.0.0.1:7447)")
    ap.add_argument("--connect", action="append", default=None, metavar="ENDPOINT",
                    help="Zenoh router (or peer) to connect to (repeatable); with --connect and no --listen "
                         "the robot listens on nothing")
    ap.add_argument("--config", metavar="FILE.json5", help="Zenoh config (e.g. firmware_config/zenoh/robot.json5)")
    ap.add_argument("--robot", default="mobe", help="robot name (default mobe)")
    ap.add_argument("--map", default=None, metavar="MAP.yaml", help="the map to localize in (default: worlds/uc3m.yaml)")
    ap.add_argument("--rate", type=float, default=10.0, help="steps per second (default 10)")
    ap.add_argument("--duration", type=float, default=0.0, help="stop after S seconds (default: run until Ctrl-C)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the first synthetic walk (default 0)")
    ap.add_argument("--timestamping", action="store_true",
                    help="stamp every sample with this session's clock (Zenoh timestamping), for latency measurements")
    args = ap.parse_args(argv)
    from .bridge import Bridge
    from .session import make_config

    if not args.rate > 0:
        ap.error(f"--rate {args.rate}: must be positive")
    if args.listen is not None:
        listen = args.listen
    elif args.config:
        listen = None
    else:
        listen = [] if args.connect else ["tcp/127.0.0.1:7447"]
    try:
        world = load_map(args.map) if args.map else default_world()
        cfg = make_config(args.config, listen=listen, connect=args.connect,
                          overrides={"timestamping/enabled": True} if args.timestamping else None)
        bridge = Bridge(args.robot, config=cfg, world=world,
                        on_cmd_vel=lambda v, w: print(f"cmd_vel linear_x={v:+.3f} angular_z={w:+.3f}", flush=True))
    except ValueError as exc:  # a bad map, config or endpoint: one line, no traceback
        print(f"semloc.bridge.demo: {exc}", file=sys.stderr)
        return 2
    where = ", ".join([*(listen or []), *(f"-> {e}" for e in args.connect or [])]) or args.config
    print(f"demo robot {args.robot!r} publishing on {where}", file=sys.stderr, flush=True)
    t_end = time.monotonic() + args.duration if args.duration > 0 else None
    period = 1.0 / args.rate
    nxt = time.monotonic()
    try:
        for res in synthetic_steps(world, seed=args.seed, dt=period):
            bridge.publish_result(res)
            bridge.publish_status(rates={"pipeline": args.rate})
            now = time.monotonic()
            if t_end is not None and now >= t_end:
                break
            nxt = max(nxt + period, now)  # hold the rate; a late step is not made up for later
            time.sleep(nxt - now)
    except KeyboardInterrupt:
        pass
    finally:
        bridge.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
