"""Recordings of a tour in, a map out (what ``semloc map build`` runs; docs/mapping.md).

    world, summary = build_map(["tour.mcap"], objects, scenes)
    save_map(world, "built.yaml")

Each recording (MCAP or ROS 1 bag, read by semloc.drivers) goes through the pipeline's recognizer (any
detector backend: the shipped svm by default) frame by frame into its own :class:`MapBuilder`; the first
recording's odometry frame is the map's frame, and every later one is registered onto the map so far
before its instances are merged (docs/model.md §16).
"""
from __future__ import annotations

import os
from typing import Callable, Optional, Sequence

from semloc.core.maps import WorldMap
from semloc.mapping.builder import MapBuilder, MappingConfig, MappingError
from semloc.pipeline.segment import PipelineConfig

__all__ = ["build_map", "default_mount", "tour_marks", "vocabulary"]


def default_mount():
    """The camera mount of semloc.core.geometry's defaults (the simulator's robot)."""
    from semloc.core.geometry import CameraMount

    return CameraMount()


def vocabulary(template: Optional[str] = None, objects: Optional[Sequence[str]] = None,
               scenes: Optional[Sequence[str]] = None, models_dir: Optional[str] = None,
               detector=None) -> tuple[list, list]:
    """The objects and scenes of the map to build: the flags first, then the template map's, then the
    recognizer's own (docs/mapping.md "Vocabularies")."""
    obj, sc = (list(objects) if objects else None), (list(scenes) if scenes else None)
    if template and (obj is None or sc is None):
        from semloc.core import load_map

        t = load_map(template)
        obj = obj or list(t.objects)
        sc = sc or list(t.scenes)
    if obj is None or sc is None:
        from semloc.perception.recognizer import Recognizer

        r = Recognizer.load(models_dir, detector)
        obj = obj or list(r.classes)
        sc = sc or list(r.scenes)
    for what, names in (("objects", obj), ("scenes", sc)):
        if len(set(names)) != len(names):
            raise MappingError(f"--{what} lists a name twice: {', '.join(names)}")
    return obj, sc


def tour_marks(path: str, marks_yaml: Optional[str], scenes: Sequence[str]) -> list:
    """The room marks of one recording: those of ``marks_yaml`` (seconds from the recording's first
    message) when given, else the recording's own ``/semloc/room_mark`` messages. Checked against ``scenes``
    (MarkError names an unknown scene and lists the known ones)."""
    from semloc.drivers import marks as mk

    if marks_yaml:
        marks = mk.load_marks_yaml(marks_yaml, t0=mk.recording_start(path))
    else:
        marks = mk.read_marks(path)
    mk.check_marks(marks, list(scenes))
    return marks


def _recognize_and_add(b: MapBuilder, rec, det, frame) -> None:
    """One frame of a tour: its detections (the recognizer's, or an external detector's), its odometry pose and,
    with ``walls``, the walls' direction, into the builder ``b``."""
    from semloc.perception.walls import frame_walls

    dets = None
    if det.external:
        dets = det.detections_for(getattr(frame, "stamp_ns", None), frame.seq, frame.t)
    r = rec.recognize(frame.color, frame.depth, frame.intrinsics, detections=dets)
    pose = None
    if frame.odom_xy is not None and frame.odom_heading is not None:
        pose = (frame.odom_xy[0], frame.odom_xy[1], frame.odom_heading)
    wall, source = None, None
    if b.cfg.walls and pose is not None:
        wall, source = frame_walls(frame.depth, frame.intrinsics, r.detections, frame.color, b.cfg.wall_vanishing)
    b.add_frame(frame.t, r.detections, pose, frame.seq, wall=wall, wall_source=source or "depth")


def build_map(paths: Sequence[str], objects: Sequence[str], scenes: Sequence[str], detector=None,
              models_dir: Optional[str] = None, marks: Optional[Sequence[Optional[str]]] = None,
              config: Optional[MappingConfig] = None, pipeline: PipelineConfig = PipelineConfig(),
              progress: Optional[Callable] = None, max_frames: Optional[int] = None,
              name: Optional[str] = None, read_recorded_marks: bool = True, mount="default") -> tuple:
    """Build the map of the tour ``paths`` (in order). ``marks``: a marks YAML per recording (None: use the
    recording's recorded marks, if any). Returns (WorldMap, summary dict). MappingError / DriverError /
    PerceptionError name the bad input."""
    from semloc.drivers import recording_driver
    from semloc.perception.recognizer import Recognizer

    if not paths:
        raise MappingError("no recording given")
    for p in paths:
        if not os.path.exists(p):
            raise MappingError(f"{p}: no such recording")
    mount = default_mount() if mount == "default" else mount
    rec = Recognizer.load(models_dir, detector).for_world(list(objects), list(scenes), "the map being built")
    det = rec.detector

    main: Optional[MapBuilder] = None
    per_tour = []
    marks = list(marks or [])
    for k, path in enumerate(paths):
        b = MapBuilder(objects, scenes, config, pipeline=pipeline, mount=mount, cooccurrence=rec.Cm)
        yaml_marks = marks[k] if k < len(marks) else None
        if yaml_marks or read_recorded_marks:
            for m in tour_marks(path, yaml_marks, scenes):
                b.add_mark(m)
        with recording_driver(path, rate=0) as drv:
            drv.start()
            frames = iter(drv)
            if progress is not None:
                frames = progress(frames, total=drv.frame_count(), desc=os.path.basename(path))
            n = 0
            for frame in frames:
                if b.takes(frame.t):
                    _recognize_and_add(b, rec, det, frame)
                else:  # max_rate_hz: not recognized at all; add_frame counts it as skipped
                    b.add_frame(frame.t, [], None, frame.seq)
                n += 1
                if max_frames and n >= max_frames:
                    break
        b.flush()
        try:
            b.world()
        except MappingError as exc:
            raise MappingError(f"{path}: {exc}") from None
        info = {"path": path,
                **{key: b.counts[key] for key in ("frames", "frames_skipped", "frames_no_pose", "views")},
                "marks": len(b.marks)}
        sc = b.scales().get(b.tour)
        if sc is not None:
            info["odometry_scale"] = {"scale": round(sc["scale"], 5), "estimate": round(sc["estimate"], 5),
                                      "applied": sc["applied"], "runs": sc["runs"],
                                      "motion_m2": round(sc["motion_m2"], 2)}
        if main is None:
            main = b
        else:
            reg = main.merge(b)
            info["registration"] = {"inliers": reg["inliers"], "rms": reg["rms"], "yaw": reg["yaw"],
                                    "t": [float(reg["t"][0]), float(reg["t"][1])]}
            if reg["inliers"] < 3:
                raise MappingError(f"{path}: cannot register this tour onto the previous ones (only "
                                   f"{reg['inliers']} of its objects agree in class and place; does it cover "
                                   f"the same rooms?)")
        per_tour.append(info)
    world: WorldMap = main.world(name=name)
    summary = main.summary()
    summary["tours"] = per_tour
    summary["detector"] = det.name
    return world, summary
