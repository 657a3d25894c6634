"""``semloc map``: maps from a teleoperated tour (docs/mapping.md).

    semloc map build tour.mcap [tour2.bag ...] --out built.yaml --template worlds/uc3m.yaml
    semloc map show built.yaml --out built.png [--truth worlds/uc3m.yaml]
    semloc map compare built.yaml worlds/uc3m.yaml [--json]
    semloc map evaluate --out-dir eval/        # the figures of docs/mapping.md (held-out seeds 300-319)
"""
from __future__ import annotations

import argparse
import json
import os

from semloc.cli import CLIError
from semloc.cli.common import load_world, parse_param_overrides, progress


def _names(text):
    names = [x.strip() for x in text.split(",") if x.strip()]
    if not names:
        raise argparse.ArgumentTypeError(f"an empty list of names: {text!r}")
    files = [x for x in names if "/" in x or x.lower().endswith((".yaml", ".yml"))]
    if files:
        raise argparse.ArgumentTypeError(f"class names (A,B,...), not a file: {files[0]!r} (a map's vocabularies: "
                                         "--template MAP.yaml)")
    return names


def add_arguments(p):
    from semloc.cli.replay import add_detector_arguments

    root = p.prog

    class _Action(type(p)):  # errors as `semloc map: error: ...` like every command's (one line, exit 2)
        def error(self, message):
            self.exit(2, f"{root}: error: {message} (see {self.prog} --help)\n")

    sub = p.add_subparsers(dest="map_command", metavar="ACTION", parser_class=_Action)
    b = sub.add_parser("build", help="build a map from recordings of a tour (MCAP or ROS 1 bag)",
                       description="build a map from recordings of a teleoperated tour (docs/mapping.md)")
    b.add_argument("tours", nargs="+", metavar="TOUR", help="recordings in order (MCAP or ROS 1 bag); the first "
                                                             "one's odometry frame is the map's frame")
    b.add_argument("--out", required=True, metavar="MAP.yaml", help="the map to write (format 2, positions)")
    b.add_argument("--template", metavar="MAP.yaml", help="take the object and scene vocabularies from this map")
    b.add_argument("--objects", type=_names, metavar="A,B,...", help="object classes (comma-separated; "
                                                                      "default: the template's, else the models')")
    b.add_argument("--scenes", type=_names, metavar="A,B,...", help="scene names (comma-separated)")
    b.add_argument("--marks", action="append", metavar="MARKS.yaml", default=[],
                   help="room marks of a tour as time intervals (docs/mapping.md); repeat once per TOUR in "
                        "order; without it the recording's /semloc/room_mark messages are used")
    b.add_argument("--models", metavar="DIR", help="trained models (default: the shipped ones)")
    add_detector_arguments(b)
    b.add_argument("--setting", action="append", metavar="NAME=VALUE",
                   help="mapping setting (docs/mapping.md), e.g. --setting gate=0.8")
    b.add_argument("--pipeline-setting", action="append", metavar="NAME=VALUE",
                   help="view segmentation setting (docs/pipeline.md), e.g. --pipeline-setting view_gap_s=0.5 "
                        "(min_view_frames is map building's own: --setting min_view_frames=N)")
    b.add_argument("--name", help="the map's name (default: the output file's stem)")
    b.add_argument("--max-frames", type=int, metavar="N", help="use at most N frames of each recording")
    b.add_argument("--json", action="store_true", help="print the summary as JSON")

    s = sub.add_parser("show", help="draw a map on its positions (PNG)", description="draw a map on its positions")
    s.add_argument("map", metavar="MAP.yaml")
    s.add_argument("--out", required=True, metavar="MAP.png")
    s.add_argument("--truth", metavar="TRUE.yaml", help="draw the true map beside it (the built one aligned)")

    c = sub.add_parser("compare", help="score a built map against the true one",
                       description="score a built map against the true one (docs/mapping.md \"Compare\")")
    c.add_argument("built", metavar="BUILT.yaml")
    c.add_argument("truth", metavar="TRUE.yaml")
    c.add_argument("--match", type=float, default=None, metavar="M", help="match distance (default 0.5 m)")
    c.add_argument("--no-align", action="store_true", help="the maps share a frame: do not align them")
    c.add_argument("--per-room", action="store_true", help="diagnostic: align every built room on its own "
                                                            "(drift between rooms taken out)")
    c.add_argument("--scale", action="store_true", help="diagnostic: fit a scale too (odometry scale error)")
    c.add_argument("--json", action="store_true")

    e = sub.add_parser("evaluate", help="the held-out evaluation of docs/mapping.md (seeds 300-319)",
                       description="build maps of simulated tours and score them (docs/mapping.md \"Figures\")")
    from semloc.mapping.evaluate import add_arguments as eval_args

    eval_args(e)


def run(args) -> int:
    action = getattr(args, "map_command", None)
    if action is None:
        raise CLIError("give an action: build, show, compare or evaluate (see semloc map --help)")
    return {"build": _build, "show": _show, "compare": _compare, "evaluate": _evaluate}[action](args)


def _build(args) -> int:
    from semloc.core import MapError
    from semloc.core.maps import save_map
    from semloc.core.params import ParamError
    from semloc.drivers import DriverError
    from semloc.mapping import MappingConfig, MappingError
    from semloc.mapping.builder import refuse_pipeline_min_view
    from semloc.mapping.tour import build_map, vocabulary
    from semloc.perception import PerceptionError
    from semloc.pipeline import PipelineConfig
    from semloc.util import check_output_file

    from semloc.cli.replay import detector_of

    check_output_file(args.out, "--out")
    if len(args.marks) > len(args.tours):
        raise CLIError(f"--marks given {len(args.marks)} times for {len(args.tours)} tour(s): one per TOUR at most")
    for t in args.tours:
        if os.path.isdir(t):
            raise CLIError(f"tour {t} is a directory, not a recording")
        if not os.path.exists(t):
            raise CLIError(f"tour {t} does not exist")
    if args.max_frames is not None and args.max_frames < 1:
        raise CLIError(f"--max-frames {args.max_frames}: must be at least 1")
    try:
        cfg = MappingConfig().updated(parse_param_overrides(args.setting, MappingConfig, "--setting"))
        povr = parse_param_overrides(args.pipeline_setting, PipelineConfig, "--pipeline-setting")
        refuse_pipeline_min_view(povr, "--pipeline-setting ", "--setting min_view_frames=N")
        pcfg = PipelineConfig().updated(povr)
        detector = detector_of(args, args.models)
        objects, scenes = vocabulary(args.template, args.objects, args.scenes, args.models, detector)
        name = args.name or os.path.splitext(os.path.basename(args.out))[0]
        world, summary = build_map(args.tours, objects, scenes, detector=detector, models_dir=args.models,
                                   marks=args.marks, config=cfg, pipeline=pcfg, max_frames=args.max_frames,
                                   name=name, progress=lambda it, total, desc: progress(it, total=total, desc=desc,
                                                                                        unit="frame"))
        save_map(world, args.out)
    except (MappingError, MapError, ParamError, DriverError, PerceptionError) as exc:
        raise CLIError(str(exc)) from None
    if args.json:
        print(json.dumps(summary, indent=2, default=str))
        return 0
    print(format_summary(summary))
    print(f"map written to {args.out}")
    return 0


def format_summary(s: dict) -> str:
    tours = s.get("tours") or []
    lines = []
    for t in tours:
        reg = t.get("registration")
        extra = f"; registered: {reg['inliers']} objects agree, rms {reg['rms']:.2f} m" if reg else ""
        sc = t.get("odometry_scale")
        if sc:
            extra += (f"; odometry scale {sc['scale']:.4f} (from depth)" if sc["applied"] else
                      f"; odometry scale not corrected (estimate {sc['estimate']:.4f} from {sc['runs']} runs)")
        rate = (f"; {t['frames_skipped']} skipped to keep to max_rate_hz, docs/model.md §16" if t.get("frames_skipped")
                else "")
        lines.append(f"{t['path']}: {t['frames']} frames ({t['frames_no_pose']} without odometry, skipped{rate}), "
                     f"{t['views']} views, {t['marks']} room marks{extra}")
    per = ", ".join(f"{c} {n}" for c, n in sorted(s["per_class"].items()))
    beside = (f"; {s['nodes_seen_beside']} kept by the frames that saw them beside another object"
              if s.get("nodes_seen_beside") else "")
    pooled = (f"; {s['views_pooled']} views pooled from a detector flipping between classes"
              if s.get("views_pooled") else "")
    pooled += (f"; {s['views_short_joined']} short views joined the stop beside them"
               if s.get("views_short_joined") else "")
    pooled += (f"; {s['nodes_context_relabelled']} node{'s' if s['nodes_context_relabelled'] != 1 else ''} "
               f"given the class its room's other objects make likelier"
               if s.get("nodes_context_relabelled") else "")
    pooled += (f"; {s['nodes_passage_relabelled']} read as a door the robot never drove through, given the class "
               f"its frames also read" if s.get("nodes_passage_relabelled") else "")
    lines.append(f"nodes: {s['nodes']} ({per}); {s['instances_dropped']} candidates seen too little, dropped{beside}"
                 f"{pooled}")
    lines.append(f"rooms: {s['rooms']}; doors: {s['doors']}; edges: {s['edges']}; detector {s.get('detector')}")
    wl = s.get("walls")
    if wl:
        vp = f" ({wl['frames_vanishing']} by vanishing points)" if wl.get("frames_vanishing") else ""
        lines.append(f"wall headings: {wl['frames']} frames gave the walls' direction{vp}; {wl['stops_with_walls']} of "
                     f"{wl['stops']} stops have one, {wl['stops_used']} used" if wl["on"] else
                     "wall headings: off (--setting walls=true to use them)")
        wo = wl.get("odometry") or {}
        if wl["on"] and wo.get("on"):
            lines.append(f"wall odometry: {wo['frames_used']} frames corrected the heading, {wo['frames_rejected']} "
                         f"outside the gate, {wo['relocks']} relocks")
    used = s["frames"] - s["frames_no_pose"] - s.get("frames_skipped", 0)
    lines.append(f"frames used: {used} of {s['frames']}; detections located "
                 f"{s['detections_located']}, not located {s['detections_unlocated']}; views without a "
                 f"position {s['views_unlocated']}; drift corrections {s['corrections']}")
    return "\n".join(lines)


def _show(args) -> int:
    from semloc.mapping import MappingError
    from semloc.mapping.show import map_figure, maps_figure
    from semloc.report.figures import png_bytes
    from semloc.util import atomic_write, check_output_file

    check_output_file(args.out, "--out")
    world = load_world(args.map)
    try:
        if args.truth:
            from semloc.mapping.compare import compare_maps

            truth = load_world(args.truth)
            fig = maps_figure(world, truth, compare_maps(world, truth))
        else:
            fig = map_figure(world)
    except MappingError as exc:
        raise CLIError(str(exc)) from None
    atomic_write(args.out, png_bytes(fig))
    print(f"semloc map show: {world.N} nodes, {world.M} rooms, {len(world.edges)} edges drawn to {args.out}")
    return 0


def _compare(args) -> int:
    from semloc.mapping import MappingError
    from semloc.mapping.compare import MATCH_M, compare_maps, format_comparison

    built, truth = load_world(args.built), load_world(args.truth)
    m = MATCH_M if args.match is None else args.match
    if not (m > 0):
        raise CLIError(f"--match {args.match}: must be a positive distance (m)")
    try:
        r = compare_maps(built, truth, match_m=m, align=not args.no_align, per_room=args.per_room,
                         scale=args.scale)
    except MappingError as exc:
        raise CLIError(str(exc)) from None
    if args.json:
        print(json.dumps(r, indent=2, default=str))
    else:
        print(format_comparison(r))
    return 0


def _evaluate(args) -> int:
    from semloc.core.params import ParamError
    from semloc.mapping import MappingError
    from semloc.mapping.evaluate import run as eval_run

    try:
        return eval_run(args)
    except (MappingError, ParamError) as exc:
        raise CLIError(str(exc)) from None
