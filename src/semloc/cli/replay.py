"""``semloc replay``: the full pipeline on an MCAP recording.

    semloc replay rec.mcap --map worlds/uc3m.yaml --out run.jsonl

Prints the docs/model.md §10 figures against the recording's ground truth.
"""
from __future__ import annotations

import json
import os

from semloc.cli import CLIError
from semloc.cli.common import add_map_arguments, load_world, parse_param_overrides, progress


def add_arguments(p):
    p.add_argument("recording", metavar="REC.mcap", help="an MCAP recording (ROS 1 profile), e.g. from `semloc simulate`")
    add_map_arguments(p)
    p.add_argument("--models", metavar="DIR", help="trained models (default: the shipped models)")
    p.add_argument("--out", metavar="RUN.jsonl", help="one record per observation step (semloc localize's format + perception fields)")
    p.add_argument("--events-out", metavar="EVENTS.jsonl", help="also write the detections as a `semloc localize` event log")
    p.add_argument("--no-semantic", action="store_true", help="the HMM alone")
    p.add_argument("--rate", type=float, default=0.0, help="replay speed: 0 = as fast as possible (default), 1 = recorded speed")
    p.add_argument("--setting", action="append", metavar="NAME=VALUE",
                   help="pipeline setting (docs/pipeline.md), e.g. --setting step_policy=frame")
    p.add_argument("--max-frames", type=int, metavar="N", help="stop after N frames")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")


def run(args) -> int:
    import math

    from semloc.core import format_figures
    from semloc.drivers import DriverError
    from semloc.perception.model_io import ModelError
    from semloc.pipeline import PipelineConfig, PipelineInputError
    from semloc.pipeline.replay import replay_recording
    from semloc.util import check_output_file

    if not (math.isfinite(args.rate) and args.rate >= 0):
        raise CLIError(f"--rate {args.rate}: must be a number >= 0 (0 = as fast as possible)")
    if args.max_frames is not None and args.max_frames < 1:
        raise CLIError(f"--max-frames {args.max_frames}: must be at least 1")
    for flag, path in (("--out", args.out), ("--events-out", args.events_out)):
        if path:
            check_output_file(path, flag)
    if args.out and args.events_out and os.path.abspath(args.out) == os.path.abspath(args.events_out):
        raise CLIError(f"--out and --events-out name the same file {args.out}")
    if os.path.isdir(args.recording):
        raise CLIError(f"recording {args.recording} is a directory, not an MCAP file")
    if not os.path.exists(args.recording):
        raise CLIError(f"recording {args.recording} does not exist")
    world = load_world(args.map, parse_param_overrides(args.param))
    config = PipelineConfig().updated(parse_param_overrides(args.setting, PipelineConfig, "--setting"))
    try:
        result = replay_recording(args.recording, world, models_dir=args.models, semantic=not args.no_semantic,
                                  config=config, rate=args.rate, out=args.out, events_out=args.events_out,
                                  max_frames=args.max_frames,
                                  progress=lambda it, total: progress(it, total=total, desc="replay", unit="frame"))
    except (ModelError, DriverError, PipelineInputError) as exc:
        raise CLIError(str(exc)) from None
    fig = result.figures
    if args.json:
        print(json.dumps(fig, indent=2))
        return 0
    sa = fig["scene_accuracy_frames"]
    print(f"semloc replay: {result.frames} frames in {result.seconds:.1f} s ({fig['fps']:.1f} FPS), "
          f"{fig['steps']} observation steps, on {args.map}")
    rec = fig["recording"]
    if rec["problems"]:
        print(f"recording damaged: {rec['damaged_chunks']} chunk(s) skipped, {rec['bad_frames']} bad frame(s)"
              + (", cut short" if rec["truncated"] else "") + " (warnings above); figures over what it holds")
    print(format_figures(fig))
    if sa["frames"]:
        print(f"scene accuracy over {sa['frames']} frames: P0 {100 * sa['p0']:.1f} %, "
              f"P(ξ|O) {100 * sa['reclassified']:.1f} %")
    print("scene labels: " + ", ".join(f"{sid}={lab or '?'}" for sid, lab in zip(world.supernode_ids, result.labels)))
    if args.out:
        print(f"records written to {args.out}")
    return 0
