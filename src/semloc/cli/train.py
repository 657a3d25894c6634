"""semloc train: learn the object SVM, the scene SVM and the co-occurrence matrix from recordings.

    semloc train --recordings a.mcap b.mcap ... --out models/
    semloc train --evaluate held_out.mcap --models models/ [--map worlds/uc3m.yaml]
    semloc train --scenes-only TOUR.mcap ... [--marks marks.yaml ...] [--detector onnx --model M.onnx] --out models/

Recordings are MCAP files written by ``semloc simulate`` or ROS 1 bags (any
recording with ``/semloc/ground_truth``; the format is read from the file),
read through the replay drivers (semloc.drivers.recording_driver). See
docs/perception.md.
"""
from __future__ import annotations

import json
import os
import sys

from semloc.cli import CLIError
from semloc.cli.common import progress

#: The default vocabulary: the union of the bundled worlds (worlds/uc3m.yaml, worlds/building.yaml).
DEFAULT_OBJECTS = ["door", "chair", "table", "monitor", "cabinet", "shelf", "bicycle", "whiteboard", "sofa", "sink",
                   "bed"]
DEFAULT_SCENES = ["laboratory", "garage", "classroom", "office", "kitchen", "corridor"]


def add_arguments(p) -> None:
    p.add_argument("--recordings", nargs="+", metavar="REC",
                   help="labelled recordings to train on (MCAP or ROS 1 bag with /semloc/ground_truth)")
    p.add_argument("--out", metavar="DIR", default="models",
                   help="directory to write objects.slm, scenes.slm and cooccurrence.slm into (default: models)")
    p.add_argument("--map", action="append", metavar="MAP.yaml",
                   help="take the vocabulary (object classes, scenes) from this map; repeatable (union). Default: "
                        "the union of the bundled worlds. With --evaluate: report in this map's vocabulary")
    p.add_argument("--evaluate", nargs="+", metavar="REC",
                   help="do not train: evaluate the models of --models on these recordings (object precision and "
                        "recall per class, confusion matrices, scene accuracy of P0 and P(xi|O))")
    p.add_argument("--models", metavar="DIR", default=None,
                   help="models to evaluate with --evaluate (default: the shipped default models)")
    p.add_argument("--holdout-every", type=int, default=5, metavar="N",
                   help="hold out every N-th block of frames from training and report figures on them "
                        "(0: train on everything, no held-out figures; default 5)")
    p.add_argument("--block", type=int, default=90, metavar="FRAMES",
                   help="frames per hold-out block (default 90, 3 s at 30 FPS)")
    p.add_argument("--max-frames", type=int, default=0, metavar="N",
                   help="read at most N frames of each recording (0: all; for quick runs)")
    p.add_argument("--min-gt-area", type=float, default=0.01, metavar="FRAC",
                   help="ground-truth objects smaller than this fraction of the image are not counted in the "
                        "figures (default 0.01)")
    p.add_argument("--min-visible", type=float, default=0.5, metavar="FRAC",
                   help="ground-truth objects less than this fraction of which is in view (the ground truth's "
                        "'visible': cut off by the image border or hidden) are not counted; a detection on one is "
                        "neither right nor wrong (like KITTI's truncation levels; default 0.5, 0 counts all)")
    p.add_argument("--scenes-only", nargs="+", metavar="TOUR",
                   help="train only the scene model and the co-occurrence matrix, without ground-truth boxes: frames "
                        "labelled by room marks (the tour's /semloc/room_mark, or --marks), objects from the detector "
                        "(--detector; default the svm of --models). Writes scenes.slm and cooccurrence.slm "
                        "(and the svm's objects.slm) into --out")
    p.add_argument("--scene-svm-only", action="store_true",
                   help="with --recordings: train only the scene SVM, from the recordings' ground-truth scenes (no "
                        "object regions are extracted, so it is fast); objects.slm and cooccurrence.slm are copied "
                        "unchanged from --models (default: the shipped models)")
    p.add_argument("--object-svm-only", action="store_true",
                   help="with --recordings: train only the object SVM, from the recordings' ground-truth boxes; "
                        "scenes.slm and cooccurrence.slm are copied unchanged from --models (default: the shipped "
                        "models), so only the detections change (scripts/train_object_svm.sh)")
    p.add_argument("--marks", action="append", metavar="MARKS.yaml", default=[],
                   help="with --scenes-only: the room marks of a tour as time intervals (docs/mapping.md); repeat once "
                        "per TOUR in order; tours without one use their recorded marks")
    from semloc.cli.replay import add_detector_arguments

    add_detector_arguments(p)
    p.add_argument("--no-mask-objects", action="store_true",
                   help="scene features of the whole frame, objects included (the models before the objects were "
                        "masked out of them; docs/model.md §7)")
    p.add_argument("--scene-c", type=float, default=None, metavar="C",
                   help="regularisation C of the scene SVM (default %g; larger fits the training rooms more "
                        "closely)" % _default_scene_c())
    p.add_argument("--seed", type=int, default=0, help="random seed of the training (default 0)")
    p.add_argument("--json", metavar="FILE", help="also write the figures as JSON to FILE")


def _default_scene_c() -> float:
    from semloc.perception.training import TrainSettings

    return TrainSettings.scene_C


def _train_settings(args, **kw):
    """TrainSettings of the command line (``--scene-c`` checked here, before any frame is read)."""
    from semloc.perception.training import TrainSettings

    if args.scene_c is not None:
        if not 0 < args.scene_c < float("inf"):
            raise CLIError(f"--scene-c {args.scene_c}: must be a positive number")
        kw["scene_C"] = args.scene_c
    return TrainSettings(block=args.block, holdout_every=args.holdout_every, seed=args.seed, **kw)


def _vocabulary(maps):
    if not maps:
        return list(DEFAULT_OBJECTS), list(DEFAULT_SCENES)
    from semloc.cli.common import load_world

    objects, scenes = [], []
    for m in maps:
        w = load_world(m)
        objects += [c for c in w.objects if c not in objects]
        scenes += [s for s in w.scenes if s not in scenes]
    return objects, scenes


def _check_recording(path: str) -> None:
    if os.path.isdir(path):
        raise CLIError(f"recording {path}: is a directory, not an MCAP file")
    if not os.path.exists(path):
        raise CLIError(f"recording {path}: no such file")


def _frames(path: str, max_frames: int = 0):
    """(color, depth, intrinsics, truth) of every frame of a recording."""
    from semloc.drivers import DriverError, recording_driver

    _check_recording(path)
    try:
        with recording_driver(path, rate=0) as drv:
            for n, fr in enumerate(drv):
                if max_frames and n >= max_frames:
                    return
                yield fr.color, fr.depth, fr.intrinsics, fr.truth
    except DriverError as exc:
        raise CLIError(str(exc)) from None


def _count_frames(path: str) -> int | None:
    """Number of colour messages from the recording's index (for the progress bar), None when unknown."""
    from semloc.pipeline.replay import frame_count

    return frame_count(path)


def _bar(path: str, max_frames: int):
    total = _count_frames(path)
    if max_frames:
        total = min(total, max_frames) if total else max_frames
    return lambda it: progress(it, total=total, desc=os.path.basename(path), unit="frame")


def _write_json(path, obj):
    from semloc.util import OutputError, atomic_write, json_default

    if not path:
        return
    try:
        atomic_write(path, json.dumps(obj, indent=1, default=json_default))
    except OutputError as exc:
        raise CLIError(f"--json {exc}") from None


def _check_outputs(args, models: bool) -> None:
    """Refuse outputs that cannot be written before reading any frame (training takes minutes)."""
    from semloc.util import check_output_dir, check_output_file

    if args.json:
        check_output_file(args.json, "--json")
    if models:
        check_output_dir(args.out, "--out", create=False)
        for name in ("objects.slm", "scenes.slm", "cooccurrence.slm"):
            if os.path.isdir(os.path.join(args.out, name)):
                raise CLIError(f"--out {args.out}: {name} there is a directory")


def run_evaluate(args) -> int:
    from semloc.perception import ModelError, Recognizer
    from semloc.perception.training import evaluate_frames, format_figures

    _check_outputs(args, models=False)
    for path in args.evaluate:
        _check_recording(path)
    try:
        rec = Recognizer.load(args.models)
        if args.map:
            objects, scenes = _vocabulary(args.map)
            rec = rec.for_world(objects, scenes)
    except ModelError as exc:
        raise CLIError(str(exc)) from None
    out = {}
    for path in args.evaluate:
        fig = evaluate_frames(rec, _frames(path, args.max_frames), min_gt_area=args.min_gt_area,
                              progress=_bar(path, args.max_frames), min_visible=args.min_visible)
        if fig["frames"] == 0:
            raise CLIError(f"recording {path} has no frame")
        print(format_figures(fig, title=f"{path} with models {rec.path}"))
        out[path] = fig
    _write_json(args.json, out)
    return 0


def _marked_frames(path: str, marks: list, max_frames: int = 0):
    """(color, depth, intrinsics, scene, room) of every frame of a tour, scene and room from its marks."""
    from semloc.drivers import DriverError, recording_driver
    from semloc.drivers.marks import mark_at

    tour = os.path.basename(path)
    try:
        with recording_driver(path, rate=0) as drv:
            for n, fr in enumerate(drv):
                if max_frames and n >= max_frames:
                    return
                m = mark_at(marks, fr.stamp_ns * 1e-9)
                yield (fr.color, fr.depth, fr.intrinsics, m.scene if m else None,
                       f"{tour}/{m.room}" if m else None)
    except DriverError as exc:
        raise CLIError(str(exc)) from None


def run_scenes_only(args) -> int:
    """semloc train --scenes-only: the scene SVM and co-occurrence from room marks and any detector."""
    from semloc.cli.replay import detector_of
    from semloc.drivers import DriverError
    from semloc.mapping.tour import tour_marks
    from semloc.perception import ModelError, PerceptionError, Recognizer
    from semloc.perception import training as T
    from semloc.perception.recognizer import models_directory

    tours = args.scenes_only
    if len(args.marks) > len(tours):
        raise CLIError(f"--marks given {len(args.marks)} times for {len(tours)} tour(s): one per TOUR at most")
    for path in tours:
        _check_recording(path)
    _check_outputs(args, models=True)
    objects, scenes = _vocabulary(args.map)
    try:
        det = detector_of(args, args.models)
        rec = Recognizer.load(args.models, det)
    except (ModelError, PerceptionError) as exc:
        raise CLIError(str(exc)) from None
    detector = rec.detector
    classes = list(getattr(detector, "model_classes", None) or detector.classes)
    settings = _train_settings(args, scene_step=1)
    sf = _scene_features(args)
    frames, skipped, offset = [], {}, 0
    for i, path in enumerate(tours):
        try:
            marks = tour_marks(path, args.marks[i] if i < len(args.marks) else None, scenes)
        except DriverError as exc:
            raise CLIError(str(exc)) from None
        if not marks:
            raise CLIError(f"tour {path}: no room marks (record /semloc/room_mark, or give --marks MARKS.yaml)")
        T.extract_scenes(_marked_frames(path, marks, args.max_frames), detector, classes, scenes, settings,
                         scene_features=sf, frames=frames, group_offset=offset, progress=_bar(path, args.max_frames),
                         skipped=skipped)
        offset = max((f.group for f in frames), default=-1) + 1
    if skipped:
        print(f"semloc train: frames not used (no mark, or a mark without a known scene): {skipped}", file=sys.stderr)
    ssvm, counts, sh, ch, figures = _fit_scene_side(args, frames, classes, scenes, settings, sf, tours)
    sh["detector"] = detector.name
    objects_file = os.path.join(models_directory(args.models), "objects.slm") if detector.name == "svm" else None
    paths = T.save_scenes(args.out, ssvm, counts, sh, ch, objects_file, figures)
    _write_json(args.json, {"figures": figures, "models": paths})
    print(f"wrote {', '.join(paths)}; {len(frames)} marked frames of {len(tours)} tour(s), "
          f"{len({f.room for f in frames})} room instances, {len(scenes)} scenes, detector {detector.name}")
    return 0


def _fit_scene_side(args, frames, classes, scenes, settings, sf, sources, eval_counts=None, note=""):
    """(scene SVM, counts, scenes header, co-occurrence header, held-out figures or None) from scene frames:
    with hold-out blocks, a fit without them is scored on them (P(ξ | O) with ``eval_counts``, default the
    counts of that fit) and printed; then the fit on every frame."""
    from semloc.perception import ModelError
    from semloc.perception import training as T

    log = lambda s: print(s, file=sys.stderr)  # noqa: E731
    held = T.held_out_groups(frames, args.holdout_every)
    trained_on = [os.path.basename(p) for p in sources]
    try:
        figures = None
        if held:
            ssvm, counts = T.fit_scenes(frames, classes, scenes, settings, scene_features=sf, exclude_groups=held,
                                        trained_on=trained_on, log=log)[:2]
            figures = T.evaluate_scenes(ssvm, counts if eval_counts is None else eval_counts, frames, scenes, held)
            print(T.format_scene_figures(figures, f"held-out figures per room type ({len(held)} blocks of "
                                                  f"{args.block} frames{note})"))
        return (*T.fit_scenes(frames, classes, scenes, settings, scene_features=sf, trained_on=trained_on, log=log),
                figures)
    except (ModelError, ValueError) as exc:
        raise CLIError(str(exc)) from None


def _models_to_keep(args, flag: str, side: str):
    """What a training of one side (``flag``) checks before reading a frame: the recordings, the outputs, and
    that the co-occurrence matrix of --models, which it keeps, has the vocabulary's ``side`` ("scenes" or
    "object classes"). Returns (the --models recognizer, the vocabulary's objects, its scenes)."""
    from semloc.perception import ModelError, PerceptionError, Recognizer

    for path in args.recordings:
        _check_recording(path)
    _check_outputs(args, models=True)
    objects, scenes = _vocabulary(args.map)
    try:
        rec = Recognizer.load(args.models)
    except (ModelError, PerceptionError) as exc:
        raise CLIError(str(exc)) from None
    kept, wanted = (rec.model_scenes, scenes) if side == "scenes" else (rec.model_classes, objects)
    if list(kept) != list(wanted):
        raise CLIError(f"{flag} keeps the co-occurrence matrix of {rec.path}, whose {side} {kept} differ from the "
                       f"vocabulary's {wanted} (--map)")
    return rec, objects, scenes


def run_scene_svm_only(args) -> int:
    """semloc train --recordings ... --scene-svm-only: a new scene SVM beside the object SVM and
    co-occurrence matrix of --models, so only P0 changes (scripts/train_scene_svm.sh)."""
    from semloc.perception import training as T
    from semloc.perception.recognizer import FILES, models_directory

    rec, _, scenes = _models_to_keep(args, "--scene-svm-only", "scenes")
    classes = list(rec.model_classes)
    settings = _train_settings(args, scene_step=1)
    sf = _scene_features(args)
    frames, skipped, offset = [], {}, 0
    for path in args.recordings:
        T.extract_scene_truth(_frames(path, args.max_frames), classes, scenes, settings, scene_features=sf,
                              frames=frames, group_offset=offset, source=os.path.basename(path),
                              progress=_bar(path, args.max_frames), skipped=skipped)
        offset = max((f.group for f in frames), default=-1) + 1
    if skipped:
        print(f"semloc train: frames not used (no scene, or a scene outside the vocabulary): {skipped}",
              file=sys.stderr)
    ssvm, _, sh, _, figures = _fit_scene_side(args, frames, classes, scenes, settings, sf, args.recordings,
                                              eval_counts=rec.counts_all, note="; P(xi|O) with the true objects")
    sh["labels"] = "ground truth"
    d = models_directory(args.models)
    paths = T.save_scenes(args.out, ssvm, None, sh, None, os.path.join(d, FILES["objects"]), figures,
                          cooccurrence_file=os.path.join(d, FILES["cooccurrence"]))
    _write_json(args.json, {"figures": figures, "models": paths})
    print(f"wrote {', '.join(paths)}; a scene SVM from {len(frames)} frames of {len(args.recordings)} "
          f"recording(s), {len({f.room for f in frames})} room instances; objects and co-occurrence of {d}")
    return 0


def _extract(args, objects, scenes, settings, sf):
    """The training dataset of ``args.recordings`` (object regions and scene features, groups numbered across the
    recordings), saying on stderr which ground truth fell outside the vocabulary."""
    from semloc.perception import training as T

    ds, offset = None, 0
    for path in args.recordings:
        ds = T.extract(_frames(path, args.max_frames), objects, scenes, settings, progress=_bar(path, args.max_frames),
                       scene_features=sf, group_offset=offset, dataset=ds, source=os.path.basename(path))
        offset = max((f.group for f in ds.frames), default=-1) + 1
    if ds.unknown_classes:
        print(f"semloc train: ignored ground-truth objects of classes outside the vocabulary: {ds.unknown_classes}",
              file=sys.stderr)
    if ds.unknown_scenes:
        print(f"semloc train: ignored frames of scenes outside the vocabulary: {ds.unknown_scenes}", file=sys.stderr)
    return ds


def run_object_svm_only(args) -> int:
    """semloc train --recordings ... --object-svm-only: a new object SVM beside the scene SVM and co-occurrence
    matrix of --models, so only the detections change (scripts/train_object_svm.sh)."""
    from semloc.perception import ModelError, Recognizer
    from semloc.perception import training as T
    from semloc.perception.recognizer import FILES, models_directory

    rec, objects, _ = _models_to_keep(args, "--object-svm-only", "object classes")
    settings = _train_settings(args, min_gt_area=args.min_gt_area, min_visible=args.min_visible)
    sf = rec.scene_features  # the kept scene SVM's own features: its held-out P0 is the one the models give
    ds = _extract(args, objects, list(rec.model_scenes), settings, sf)
    log = lambda s: print(s, file=sys.stderr)  # noqa: E731
    held = ds.held_out(args.holdout_every)
    trained_on = [os.path.basename(p) for p in args.recordings]

    def with_scene_side(osvm, oh):
        return Recognizer(oh, osvm, rec.scenes_header, rec.scene_svm, rec.counts_all, rec.cooc_header, path=rec.path)

    try:
        figures = None
        if held:
            osvm, oh = T.fit_objects(ds, settings, exclude_groups=held, trained_on=trained_on, log=log)
            figures = T.evaluate_dataset(with_scene_side(osvm, oh), ds, held)
            print(T.format_figures(figures, f"held-out figures ({len(held)} blocks of {args.block} frames; "
                                            f"the scene side of {rec.path})"))
        osvm, oh = T.fit_objects(ds, settings, trained_on=trained_on, log=log)
    except (ModelError, ValueError) as exc:
        raise CLIError(str(exc)) from None
    d = models_directory(args.models)
    paths = T.save_objects(args.out, osvm, oh, os.path.join(d, FILES["scenes"]),
                           os.path.join(d, FILES["cooccurrence"]), figures)
    _write_json(args.json, {"figures": figures, "models": paths})
    print(f"wrote {', '.join(paths)}; an object SVM from {ds.n_frames} frames of {len(args.recordings)} "
          f"recording(s); scenes and co-occurrence of {d}")
    return 0


def _scene_features(args):
    from semloc.perception.features import SceneFeatureSettings

    return SceneFeatureSettings(mask_objects=not args.no_mask_objects)


def run(args) -> int:
    if args.evaluate:
        return run_evaluate(args)
    if args.object_svm_only and args.scene_svm_only:
        raise CLIError("--object-svm-only and --scene-svm-only each keep the other's model: give one of them "
                       "(neither trains everything)")
    if args.scenes_only:
        if args.scene_svm_only or args.object_svm_only:
            flag = "--scene-svm-only" if args.scene_svm_only else "--object-svm-only"
            raise CLIError(f"{flag} trains from --recordings with ground truth; --scenes-only from room "
                           "marks: give one of them")
        return run_scenes_only(args)
    if not args.recordings:
        raise CLIError("give --recordings REC.mcap ... to train, or --evaluate REC.mcap to evaluate models")
    if args.holdout_every < 0 or args.holdout_every == 1:
        raise CLIError(f"--holdout-every {args.holdout_every}: use 0 (no hold-out) or N >= 2")
    if args.block < 1:
        raise CLIError(f"--block {args.block}: must be at least 1 frame")
    if args.max_frames < 0:
        raise CLIError(f"--max-frames {args.max_frames}: must be 0 (all) or more")
    for v, flag in ((args.min_gt_area, "--min-gt-area"), (args.min_visible, "--min-visible")):
        if not 0 <= v <= 1:
            raise CLIError(f"{flag} {v}: must be a fraction in [0, 1]")
    if args.scene_svm_only:
        return run_scene_svm_only(args)
    if args.object_svm_only:
        return run_object_svm_only(args)
    for path in args.recordings:
        _check_recording(path)
    _check_outputs(args, models=True)
    from semloc.perception import ModelError
    from semloc.perception import training as T

    objects, scenes = _vocabulary(args.map)
    settings = _train_settings(args, min_gt_area=args.min_gt_area, min_visible=args.min_visible)
    sf = _scene_features(args)
    ds = _extract(args, objects, scenes, settings, sf)
    log = lambda s: print(s, file=sys.stderr)  # noqa: E731
    held = ds.held_out(args.holdout_every)
    trained_on = [os.path.basename(p) for p in args.recordings]
    try:
        figures = None
        if held:
            r = T.fit(ds, settings, scene_features=sf, exclude_groups=held, trained_on=trained_on, log=log)
            figures = T.evaluate_dataset(r, ds, held)
            print(T.format_figures(figures, f"held-out figures ({len(held)} blocks of {args.block} frames)"))
        # the shipped models are fitted on every frame once the held-out figures are known
        r = T.fit(ds, settings, scene_features=sf, trained_on=trained_on, log=log)
    except (ModelError, ValueError) as exc:
        raise CLIError(str(exc)) from None
    paths = T.save(r, args.out, figures)
    _write_json(args.json, {"figures": figures, "models": paths})
    print(f"wrote {', '.join(paths)} ({sum(os.path.getsize(p) for p in paths) / 1e6:.2f} MB); "
          f"{ds.n_frames} frames, {len(r.classes)} object classes, {len(r.scenes)} scenes")
    return 0

