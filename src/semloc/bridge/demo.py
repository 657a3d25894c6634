"""A stand-in robot for trying ``semloc monitor`` and ``semloc teleop`` without a robot.

    python -m semloc.bridge.demo --listen tcp/127.0.0.1:7447 [--map worlds/uc3m.yaml]

It runs the real filter (``semloc.pipeline`` around ``semloc.core``'s
SemanticLocalizer, one step per event) on synthetic teleoperated runs of the
map (``semloc.sim.events``: a synthetic detector and scene recognizer along a
random walk, a new seed when a run ends), publishes every step through a
real :class:`~semloc.bridge.Bridge` and prints the teleop commands it
receives. Only the observations are made up; every number shown is the
filter's.
"""
from __future__ import annotations

import argparse
import sys
import time
from typing import Iterator, Optional

from semloc.core.maps import WorldMap
from semloc.pipeline.pipeline import FrameResult, Pipeline
from semloc.pipeline.segment import PipelineConfig
from semloc.sim.events import SynthConfig, synth_events


def core_results(world: WorldMap, seed: int = 0, steps_per_run: int = 300,
                 config: Optional[SynthConfig] = None) -> Iterator[FrameResult]:
    """Endless pipeline results on synthetic runs of ``world`` (seeds ``seed``, ``seed + 1``, ...).

    Each synthetic event is one observation, so the pipeline steps once per
    event (``step_policy="frame"``); each run starts from global localization
    (learned scene labels are kept) and its times continue the previous run's.
    """
    pipe = Pipeline(world, config=PipelineConfig(step_policy="frame"), load_models=False)
    t0 = 0.0
    run = 0
    while True:
        events = synth_events(world, seed + run, steps=steps_per_run, config=config)
        for ev in events:
            res = pipe.localize(ev["detections"], ev.get("scene"), ev.get("heading"), t0 + ev["t"],
                                truth=ev.get("truth"))
            if res.stepped:
                yield res
        t0 += events[-1]["t"] if events else 1.0
        run += 1
        pipe.reset()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m semloc.bridge.demo", description=__doc__.splitlines()[0])
    ap.add_argument("--listen", action="append", default=None, metavar="ENDPOINT",
                    help="Zenoh endpoint to listen on (default tcp/127.0.0.1:7447)")
    ap.add_argument("--config", metavar="FILE.json5", help="Zenoh config (e.g. firmware_config/zenoh/robot.json5)")
    ap.add_argument("--robot", default="mobe", help="robot name (default mobe)")
    ap.add_argument("--map", default=None, metavar="MAP.yaml", help="the map (default worlds/uc3m.yaml)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the first synthetic run (default 0)")
    ap.add_argument("--rate", type=float, default=10.0, help="steps per second (default 10)")
    ap.add_argument("--duration", type=float, default=0.0, help="stop after S seconds (default: run until Ctrl-C)")
    args = ap.parse_args(argv)
    from semloc.cli import CLIError
    from semloc.cli.demo import default_world
    from semloc.core import MapError, load_map

    from .bridge import Bridge
    from .session import make_config

    if not args.rate > 0:
        ap.error(f"--rate {args.rate}: must be positive")
    try:
        world = load_map(args.map or default_world())
        listen = args.listen if args.listen is not None else (None if args.config else ["tcp/127.0.0.1:7447"])
        bridge = Bridge(args.robot, config=make_config(args.config, listen=listen), world=world,
                        on_cmd_vel=lambda v, w: print(f"cmd_vel linear_x={v:+.3f} angular_z={w:+.3f}", flush=True))
    except (CLIError, MapError, ValueError) as exc:
        print(f"semloc.bridge.demo: {exc}", file=sys.stderr)
        return 2
    print(f"demo robot {args.robot!r} publishing on {listen or args.config}", file=sys.stderr, flush=True)
    t_end = time.monotonic() + args.duration if args.duration > 0 else None
    try:
        for res in core_results(world, seed=args.seed):
            bridge.publish_result(res)
            bridge.publish_status(rates={"pipeline": args.rate})
            if t_end is not None and time.monotonic() >= t_end:
                break
            time.sleep(1.0 / args.rate)
    except KeyboardInterrupt:
        pass
    finally:
        bridge.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
