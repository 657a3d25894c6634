"""``semloc simulate``: a simulated teleoperated RGB-D recording (MCAP, ROS 1).

    semloc simulate --world worlds/uc3m.yaml --duration 120 --seed 7 --out rec.mcap

The robot walks the world's adjacency graph like a teleoperator would, driving
through the world's layout (rooms, doors, object positions), and every frame is
rendered as an Asus Xtion would see it from the robot's true pose
(docs/simulate.md).
"""
from __future__ import annotations

import math

from semloc.cli import CLIError
from semloc.cli.common import load_world, progress


#: Longest recording simulate makes (a day at 30 Hz would be 2.6 M frames).
MAX_FRAMES = 10_000_000


def _positive(kind):
    def parse(text):
        try:
            v = kind(text)
        except ValueError:
            raise ValueError(f"not a number: {text[:40]!r}") from None
        if not (v > 0) or (isinstance(v, float) and not math.isfinite(v)):
            raise ValueError(f"must be positive: {text[:40]!r}")
        return v

    parse.__name__ = kind.__name__
    return parse


def add_arguments(p):
    p.add_argument("--world", required=True, metavar="MAP.yaml", help="the world to drive through (a semloc map)")
    p.add_argument("--duration", type=_positive(float), default=120.0, metavar="SECONDS",
                   help="length of the recording in seconds (default 120)")
    p.add_argument("--seed", type=int, default=0, help="random seed: fixes the walk, the rooms, the objects and "
                   "every noise; the same seed gives the same file (default 0)")
    p.add_argument("--out", required=True, metavar="OUT.mcap", help="the MCAP file to write")
    p.add_argument("--resolution", choices=["qvga", "vga"], default="qvga", type=str.lower,
                   help="image size: qvga = 320x240 (default), vga = 640x480")
    p.add_argument("--fps", type=_positive(float), default=30.0, help="frame rate in Hz (default 30)")
    p.add_argument("--raw", action="store_true",
                   help="write uncompressed sensor_msgs/Image (rgb8, 16UC1) instead of JPEG colour and "
                        "compressedDepth PNG depth")
    p.add_argument("--kidnap-at", type=float, metavar="SECONDS",
                   help="kidnap the robot (carry it to a random node of another room) at this time")
    p.add_argument("--start-node", metavar="ID", help="the node the walk starts at (default: random)")
    p.add_argument("--scene-of", action="append", metavar="ID=SCENE", default=[],
                   help="the true scene of a supernode that has no preset scene and whose id names none "
                        "(repeatable), e.g. --scene-of room7=office")
    p.add_argument("--marks", choices=["none", "rooms", "scenes"], default="rooms",
                   help="room marks on /semloc/room_mark (semloc/RoomMark) whenever the robot enters a room, as a "
                        "teleoperator would mark them: rooms = the room (supernode id) only (default; the scene "
                        "is left to the recognizer), scenes = also its true scene type, none = no marks")
    p.add_argument("--walk", choices=["random", "cover"], default="random",
                   help="what the teleoperator drives: random = a random walk over the map's edges (default), "
                        "cover = a covering tour (every edge driven, every object viewed), then random")
    p.add_argument("--jpeg-quality", type=int, default=80, metavar="Q", help="JPEG quality 1-100 (default 80, as image_transport)")


def _node_id(world, text):
    for cand in ([int(text)] if len(text) < 20 and text.lstrip("-").isdigit() else []) + [text]:
        if cand in world.node_index:
            return world.node_index[cand]
    raise CLIError(f"--start-node {text[:60]!r}: no such node in the world (ids: {world.node_ids[0]!r} ... "
                   f"{world.node_ids[-1]!r})")


def run(args) -> int:
    from semloc.sim.record import RESOLUTIONS, simulate
    from semloc.sim.render import CLASSES, SCENES, true_scene
    from semloc.util import check_output_file

    check_output_file(args.out, "--out")  # before any work: a missing or read-only directory, a full disk
    world = load_world(args.world)
    scene_of = {}
    for item in args.scene_of:
        if "=" not in item:
            raise CLIError(f"--scene-of {item[:60]!r}: expected ID=SCENE, e.g. --scene-of room7=office")
        sid, scene = (x.strip() for x in item.split("=", 1))
        if sid not in {str(s) for s in world.supernode_ids}:
            raise CLIError(f"--scene-of {item[:60]!r}: no supernode {sid[:40]!r} in {args.world}")
        if scene not in SCENES:
            raise CLIError(f"--scene-of {item[:60]!r}: unknown scene {scene[:40]!r} (known: {', '.join(SCENES)})")
        key = next(s for s in world.supernode_ids if str(s) == sid)
        scene_of[key] = scene
    for m in range(world.M):
        try:
            sc = true_scene(world, m, scene_of)
        except ValueError as exc:
            raise CLIError(f"{args.world}: {exc}") from None
        if sc not in SCENES:
            raise CLIError(f"{args.world}: supernode {world.supernode_ids[m]!r} has scene {sc!r}, which the "
                           f"renderer cannot draw (known: {', '.join(SCENES)})")
    unknown = sorted({str(n.object) for n in world.nodes} - set(CLASSES))
    if unknown:
        raise CLIError(f"{args.world}: object class{'es' if len(unknown) > 1 else ''} {', '.join(unknown)} cannot be "
                       f"rendered (the simulator draws: {', '.join(CLASSES)})")
    if args.fps > 1000 or args.duration * args.fps > MAX_FRAMES:
        raise CLIError(f"--duration {args.duration:g} at --fps {args.fps:g}: more than {MAX_FRAMES} frames "
                       f"(at most {MAX_FRAMES} frames, 1000 Hz)")
    if args.kidnap_at is not None and not (0 <= args.kidnap_at < args.duration):
        raise CLIError(f"--kidnap-at {args.kidnap_at:g}: must be within the recording (0 to {args.duration:g} s)")
    if not 1 <= args.jpeg_quality <= 100:
        raise CLIError(f"--jpeg-quality {args.jpeg_quality}: must be 1-100")
    start = _node_id(world, args.start_node) if args.start_node is not None else None
    w, h = RESOLUTIONS[args.resolution]

    def bar(frames):
        return progress(frames, total=len(frames), desc="simulate", unit="frame")

    summary = simulate(world, args.out, duration=args.duration, seed=args.seed, width=w, height=h,
                       fps=args.fps, raw=args.raw, kidnap_at=args.kidnap_at, start=start, scene_of=scene_of,
                       jpeg_quality=args.jpeg_quality, progress=bar, marks=args.marks, walk=args.walk)
    print(f"{summary}  [{summary.frames / max(summary.seconds, 1e-9):.0f} frames/s]")
    return 0
