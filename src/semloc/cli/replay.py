"""``semloc replay``: the full pipeline on a recording (MCAP or ROS 1 bag).

    semloc replay rec.mcap --map worlds/uc3m.yaml --out run.jsonl
    semloc replay run.bag --map worlds/uc3m.yaml      # a rosbag record of the robot
    semloc replay rec.mcap --map worlds/uc3m.yaml --detector onnx --model yolov8n.onnx --class-map coco

Prints the docs/model.md §10 figures against the recording's ground truth.
``--detector`` chooses the detector backend (docs/perception.md, "Bring your
own detector"); the scene model of ``--models`` runs with any of them.
"""
from __future__ import annotations

import json
import os

from semloc.cli import CLIError
from semloc.cli.common import add_map_arguments, load_world, parse_param_overrides, progress

#: --flag -> DetectorConfig row (semloc.perception.detectors)
DETECTOR_FLAGS = {"detector": "detector", "model": "model", "class_map": "class_map", "conf": "conf_threshold",
                  "nms": "nms_threshold", "input_size": "input_size", "probs": "probs", "detections_in": "events"}


def add_detector_arguments(p):
    """--detector and its settings, documented from the one table (DetectorConfig)."""
    from semloc.perception.detectors import DETECTORS, DetectorConfig

    def h(row):
        spec = DetectorConfig.row(row)
        d = spec.default
        return spec.help.replace("%", "%%") + (f" (default {d})" if d not in ("", None) else "")

    p.add_argument("--detector", choices=[d for d in DETECTORS if d != "topic"], default=None,
                   help=h("detector") + "; topic is ROS only (recognition_node ~detector:=topic)")
    p.add_argument("--model", metavar="M.onnx", help=h("model"))
    p.add_argument("--class-map", metavar="MAP.yaml", help=h("class_map"))
    p.add_argument("--conf", type=float, metavar="P", help=h("conf_threshold"))
    p.add_argument("--nms", type=float, metavar="IOU", help=h("nms_threshold"))
    p.add_argument("--input-size", metavar="N|WxH", help=h("input_size"))
    p.add_argument("--probs", choices=DetectorConfig.row("probs").choices, help=h("probs"))
    p.add_argument("--detections-in", metavar="DETS.jsonl", help=h("events"))


def detector_of(args, models_dir=None):
    """The detector the arguments name (None: the default svm of --models); CLIError on a bad setting."""
    from semloc.perception import PerceptionError
    from semloc.perception.detectors import make_detector

    opts = {row: getattr(args, flag) for flag, row in DETECTOR_FLAGS.items() if getattr(args, flag, None) is not None}
    name = opts.pop("detector", None)
    if name is None and not opts:
        return None
    if name is None:
        name = "onnx" if "model" in opts else ("events" if "events" in opts else "svm")
    try:
        return make_detector(name, models_dir=models_dir, **opts)
    except PerceptionError as exc:
        raise CLIError(str(exc)) from None


def add_arguments(p):
    p.add_argument("recording", metavar="REC", help="an MCAP recording (ROS 1 profile, e.g. from `semloc simulate`) "
                                                    "or a ROS 1 bag (rosbag record); the format is read from the file")
    add_map_arguments(p)
    p.add_argument("--models", metavar="DIR", help="trained models (default: the shipped models); with another "
                                                   "detector than svm only its scene model is used")
    add_detector_arguments(p)
    p.add_argument("--out", metavar="RUN.jsonl", help="one record per observation step (semloc localize's format + perception fields)")
    p.add_argument("--events-out", metavar="EVENTS.jsonl", help="also write the detections as a `semloc localize` event log")
    p.add_argument("--detections-out", metavar="DETS.jsonl",
                   help="also write every frame's detections (the input of --detector events)")
    p.add_argument("--no-semantic", action="store_true", help="the HMM alone")
    p.add_argument("--rate", type=float, default=0.0, help="replay speed: 0 = as fast as possible (default), 1 = recorded speed")
    p.add_argument("--setting", action="append", metavar="NAME=VALUE",
                   help="pipeline setting (docs/pipeline.md), e.g. --setting step_policy=frame")
    p.add_argument("--start-offset", type=float, default=0.0, metavar="SECONDS",
                   help="skip this many seconds after the recording's first frame (default 0)")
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
    outputs = [(f, p) for f, p in (("--out", args.out), ("--events-out", args.events_out),
                                   ("--detections-out", args.detections_out)) if p]
    for flag, path in outputs:
        check_output_file(path, flag)
    if len({os.path.abspath(p) for _, p in outputs if p != "-"}) < len([p for _, p in outputs if p != "-"]):
        raise CLIError(f"{', '.join(f for f, _ in outputs)} must name different files")
    if os.path.isdir(args.recording):
        raise CLIError(f"recording {args.recording} is a directory, not an MCAP file")
    if not os.path.exists(args.recording):
        raise CLIError(f"recording {args.recording} does not exist")
    world = load_world(args.map, parse_param_overrides(args.param))
    config = PipelineConfig().updated(parse_param_overrides(args.setting, PipelineConfig, "--setting"))
    detector = detector_of(args, args.models)
    try:
        result = replay_recording(args.recording, world, models_dir=args.models, semantic=not args.no_semantic,
                                  config=config, rate=args.rate, out=args.out, events_out=args.events_out,
                                  max_frames=args.max_frames, detector=detector, detections_out=args.detections_out,
                                  start_offset=args.start_offset,
                                  progress=lambda it, total: progress(it, total=total, desc="replay", unit="frame"))
    except (ModelError, DriverError, PipelineInputError) as exc:
        raise CLIError(str(exc)) from None
    fig = result.figures
    if args.json:
        print(json.dumps(fig, indent=2))
        return 0
    sa = fig["scene_accuracy_frames"]
    print(f"semloc replay: {result.frames} frames in {result.seconds:.1f} s ({fig['fps']:.1f} FPS), "
          f"{fig['steps']} observation steps, on {args.map}, detector {fig['detector']}")
    rec = fig["recording"]
    if rec["problems"]:
        print(f"recording damaged: {rec['damaged_chunks']} chunk(s) skipped, {rec['bad_frames']} bad frame(s)"
              + (", cut short" if rec["truncated"] else "") + " (warnings above); figures over what it holds")
    print(format_figures(fig))
    if sa["frames"]:
        print(f"scene accuracy over {sa['frames']} frames: P0 {100 * sa['p0']:.1f} %, "
              f"P(ξ|O) {100 * sa['reclassified']:.1f} %")
        from semloc.report import poor_scene_warning

        warn = poor_scene_warning(sa["p0"], "frames")
        if warn:
            print("WARNING: " + warn)
    print("scene labels: " + ", ".join(f"{sid}={lab or '?'}" for sid, lab in zip(world.supernode_ids, result.labels)))
    if args.out:
        print(f"records written to {args.out}")
    return 0
