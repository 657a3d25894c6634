"""Training and evaluation of the recognizers from labelled frames.

Input is any iterable of ``(color, depth, intrinsics, truth)`` tuples, where
``truth`` is the ground-truth dict of a recording (``{"scene": ...,
"objects": [{"class": ..., "bbox": [x, y, w, h]}, ...]}``); reading
recordings is the caller's business (``semloc train`` uses the MCAP replay
driver), so this layer imports neither drivers nor the simulator.

* Object SVM: every candidate region (:mod:`semloc.perception.regions`) is
  labelled with the class of the ground-truth box it overlaps best when the
  intersection over union is at least ``iou_positive`` (0.5), as
  ``background`` below ``iou_negative`` (0.4: a candidate that covers only part of an object, or
  two objects, must lose against the one that covers it), and left out in between.
* Scene SVM: the global features of every ``scene_step``-th frame with the
  frame's scene.
* Co-occurrence counts n[c, k]: one per ground-truth object of class c in a
  frame of scene k (every frame); Cm = semloc.core.scene.cooccurrence(n).

Held-out figures: frames are grouped in blocks of ``block`` consecutive
frames and every ``holdout_every``-th block is held out from training and
evaluated on (objects: precision and recall per class and a confusion
matrix; scenes: accuracy of P0 and of P(ξ | O) and confusion matrices).
"""
from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass, field
from typing import Callable, Iterable, Optional

import numpy as np

from semloc.core.scene import count_cooccurrence
from semloc.perception.classifier import LinearProbSVM
from semloc.perception.features import ObjectFeatureSettings, SceneFeatureSettings, frame_features, region_features
from semloc.perception.model_io import FORMAT_VERSION, ModelError, encode_model
from semloc.perception.recognizer import (BACKGROUND, FILES, Recognizer, _check_images, _intrinsics)
from semloc.perception.regions import RegionSettings, propose_regions
from semloc.util import atomic_write_many


@dataclass
class TrainSettings:
    iou_positive: float = 0.5
    iou_negative: float = 0.4  # candidate regions that cover part of an object (or two) are background too
    region_step: int = 2  # regions of every n-th frame train the object SVM
    scene_step: int = 2
    max_background_per_frame: int = 6
    object_C: float = 0.1
    scene_C: float = 0.05
    scene_group_folds: bool = True  # the scene SVM's calibration folds never split a room instance (tour, room)
    min_probability: float = 0.5
    nms_iou: float = 0.3  # non-maximum suppression of overlapping candidate regions (see Recognizer.decide)
    nms_inside: float = 0.7
    nms_inside_any: float = 0.9
    block: int = 90  # frames per hold-out block
    holdout_every: int = 5  # every n-th block is held out (0: no hold-out)
    min_gt_area: float = 0.01  # ground-truth boxes smaller than this fraction of the image are not counted
    min_visible: float = 0.5  # ground-truth objects with less of them in view ("visible") are not counted
    seed: int = 0

    def to_json(self) -> dict:
        return asdict(self)


def split_countable(objects: list, visible: list, width: int, height: int, min_gt_area: float,
                    min_visible: float) -> tuple:
    """(counted, ignored) ground-truth objects [(class, bbox)]: an object is not counted when its box is
    smaller than ``min_gt_area`` of the image or less than ``min_visible`` of it is in view (cut off by the
    image border or hidden by another object, like KITTI's truncation levels); a detection matched to an
    ignored object is neither right nor wrong."""
    counted, ignored = [], []
    for (c, b), v in zip(objects, visible):
        ok = b[2] * b[3] >= min_gt_area * width * height and v >= min_visible
        (counted if ok else ignored).append((c, b))
    return counted, [b for _, b in ignored]


def inside(a, b) -> float:
    """The fraction of box a's area inside box b (KITTI's criterion for detections in don't-care areas)."""
    ax, ay, aw, ah = a
    bx, by, bw, bh = b
    ix = max(0, min(ax + aw, bx + bw) - max(ax, bx))
    iy = max(0, min(ay + ah, by + bh) - max(ay, by))
    return ix * iy / (aw * ah) if aw * ah > 0 else 0.0


def iou(a, b) -> float:
    ax, ay, aw, ah = a
    bx, by, bw, bh = b
    ix = max(0, min(ax + aw, bx + bw) - max(ax, bx))
    iy = max(0, min(ay + ah, by + bh) - max(ay, by))
    inter = ix * iy
    union = aw * ah + bw * bh - inter
    return inter / union if union > 0 else 0.0


@dataclass
class FrameRecord:
    """What evaluation needs of one frame (features kept so hold-out evaluation needs no second pass)."""

    group: int
    boxes: list
    X: np.ndarray
    labels: np.ndarray  # class index into [background] + classes, −1 = ambiguous
    gt: list  # [(class index into classes, bbox)] of countable ground-truth objects
    scene_x: Optional[np.ndarray]
    scene: int  # index into scenes, −1 unknown
    scene_train: bool
    region_train: bool = True
    ignore: list = field(default_factory=list)  # boxes of ground-truth objects too small or too cut off to count
    room: str = ""  # the room instance the frame shows: "<tour>/<room>" (the scene SVM's calibration groups)


@dataclass
class Dataset:
    classes: list
    scenes: list
    frames: list = field(default_factory=list)
    counts: dict = field(default_factory=dict)  # group -> (C, K) counts
    n_frames: int = 0
    unknown_classes: dict = field(default_factory=dict)
    unknown_scenes: dict = field(default_factory=dict)

    def held_out(self, every: int) -> set:
        return held_out_groups(self.frames, every)


def held_out_groups(frames: Iterable, every: int) -> set:
    """The hold-out blocks of ``frames`` (anything with a ``group``): every ``every``-th block (none for 0)."""
    if every <= 0:
        return set()
    return {g for g in {f.group for f in frames} if g % every == every - 1}


def extract(samples: Iterable, classes: list, scenes: list, settings: TrainSettings = TrainSettings(),
            regions: RegionSettings = RegionSettings(), object_features: ObjectFeatureSettings = ObjectFeatureSettings(),
            scene_features: SceneFeatureSettings = SceneFeatureSettings(), progress: Optional[Callable] = None,
            group_offset: int = 0, dataset: Optional[Dataset] = None, source: str = "") -> Dataset:
    """Region and frame features with labels from labelled frames (one pass); ``source`` names the tour
    (room instances are ``source/supernode``)."""
    ds = dataset or Dataset(list(classes), list(scenes))
    cidx = {c: i for i, c in enumerate(ds.classes)}
    kidx = {s: i for i, s in enumerate(ds.scenes)}
    C, K = len(ds.classes), len(ds.scenes)
    it = samples if progress is None else progress(samples)
    for n, (color, depth, intrinsics, truth) in enumerate(it):
        truth = truth or {}
        color, depth = _check_images(color, depth)
        H, W = depth.shape
        fx, fy, cx, cy = _intrinsics(intrinsics, W, H)
        group = group_offset + n // settings.block
        scene = kidx.get(truth.get("scene"), -1)
        if truth.get("scene") is not None and scene < 0:
            ds.unknown_scenes[truth["scene"]] = ds.unknown_scenes.get(truth["scene"], 0) + 1
        gt_all, vis = [], []
        for o in truth.get("objects") or []:
            c = cidx.get(o.get("class"))
            if c is None:
                ds.unknown_classes[o.get("class")] = ds.unknown_classes.get(o.get("class"), 0) + 1
                continue
            gt_all.append((c, tuple(int(v) for v in o["bbox"])))
            vis.append(float(o.get("visible", 1.0)))
        cnt = ds.counts.setdefault(group, np.zeros((C, K)))
        if scene >= 0:
            cnt += count_cooccurrence([(c, scene) for c, _ in gt_all], C, K)
        gt, ignore = split_countable(gt_all, vis, W, H, settings.min_gt_area, settings.min_visible)
        boxes, masks = propose_regions(depth, fx, fy, cx, cy, regions, color)
        X = region_features(color, depth, boxes, masks, fx, fy, cx, cy, object_features)
        labels = np.full(len(boxes), -1, np.int64)
        for r, b in enumerate(boxes):
            best, bc = 0.0, -1
            for c, g in gt_all:
                v = iou(b, g)
                if v > best:
                    best, bc = v, c
            if best >= settings.iou_positive:
                labels[r] = bc + 1
            elif best < settings.iou_negative:
                labels[r] = 0
        sx = frame_features(color, depth, scene_features, [g for _, g in gt_all]) if scene >= 0 else None
        ds.frames.append(FrameRecord(group, boxes, X, labels, gt, sx, scene,
                                     scene_train=(n % settings.scene_step == 0),
                                     region_train=(n % settings.region_step == 0), ignore=ignore,
                                     room=f"{source or group_offset}/{truth.get('supernode', '')}"))
        ds.n_frames += 1
    return ds


def fit(ds: Dataset, settings: TrainSettings = TrainSettings(), regions: RegionSettings = RegionSettings(),
        object_features: ObjectFeatureSettings = ObjectFeatureSettings(),
        scene_features: SceneFeatureSettings = SceneFeatureSettings(), exclude_groups=frozenset(),
        trained_on: Optional[list] = None, log: Callable = lambda s: None) -> Recognizer:
    """The three models from a dataset (frames of ``exclude_groups`` left out)."""
    Xs, ys, rooms = [], [], []
    for f in ds.frames:
        if f.group in exclude_groups:
            continue
        if f.scene_train and f.scene >= 0 and f.scene_x is not None:
            Xs.append(f.scene_x)
            ys.append(f.scene)
            rooms.append(f.room)
    osvm, oh = fit_objects(ds, settings, regions, object_features, exclude_groups, trained_on, log)
    if not Xs:
        raise ModelError("no frames with a known scene in the training frames")
    Xs, ys = np.asarray(Xs), np.asarray(ys)
    n_sc = np.bincount(ys, minlength=len(ds.scenes))
    log(f"scene SVM: {len(ys)} frames ({', '.join(f'{s} {k}' for s, k in zip(ds.scenes, n_sc))})")
    ssvm = fit_scene_svm(Xs, ys, rooms, ds.scenes, settings)
    counts = sum((c for g, c in ds.counts.items() if g not in exclude_groups),
                 np.zeros((len(ds.classes), len(ds.scenes))))
    common = {"trained_on": trained_on or [], "train_settings": settings.to_json()}
    sh = dict(common, classes=list(ds.scenes), features=scene_features.to_json(), samples=n_sc.tolist())
    ch = dict(common, classes=list(ds.classes), scenes=list(ds.scenes))
    return Recognizer(oh, osvm, sh, ssvm, counts, ch)


def fit_objects(ds: Dataset, settings: TrainSettings = TrainSettings(), regions: RegionSettings = RegionSettings(),
                object_features: ObjectFeatureSettings = ObjectFeatureSettings(), exclude_groups=frozenset(),
                trained_on: Optional[list] = None, log: Callable = lambda s: None) -> tuple:
    """The object SVM alone from a dataset (frames of ``exclude_groups`` left out): ``(svm, objects header)``.
    Every labelled region of a frame is kept, and at most ``settings.max_background_per_frame`` of its
    background regions, drawn with ``settings.seed``."""
    rng = np.random.default_rng(settings.seed)
    Xo, yo = [], []
    for f in ds.frames:
        if f.group in exclude_groups:
            continue
        if f.region_train and len(f.boxes):
            keep = np.flatnonzero(f.labels > 0)
            bg = np.flatnonzero(f.labels == 0)
            if len(bg) > settings.max_background_per_frame:
                bg = rng.choice(bg, settings.max_background_per_frame, replace=False)
            sel = np.concatenate([keep, bg]).astype(int)
            if len(sel):
                Xo.append(f.X[sel])
                yo.append(f.labels[sel])
    if not Xo:
        raise ModelError("no labelled object regions in the training frames (do the recordings carry "
                         "/semloc/ground_truth with object boxes, and is there depth?)")
    Xo, yo = np.concatenate(Xo), np.concatenate(yo)
    obj_classes = [BACKGROUND] + list(ds.classes)
    n_per = np.bincount(yo, minlength=len(obj_classes))
    log(f"object SVM: {len(yo)} regions ({', '.join(f'{c} {k}' for c, k in zip(obj_classes, n_per))})")
    osvm = LinearProbSVM.fit(Xo, yo, obj_classes, C=settings.object_C, seed=settings.seed)
    oh = dict(trained_on=trained_on or [], train_settings=settings.to_json(), classes=obj_classes,
              regions=regions.to_json(), features=object_features.to_json(),
              min_probability=settings.min_probability, samples=n_per.tolist(),
              nms={"iou": settings.nms_iou, "inside": settings.nms_inside, "inside_any": settings.nms_inside_any})
    return osvm, oh


def fit_scene_svm(X, y, rooms, scenes, settings: TrainSettings = TrainSettings()) -> LinearProbSVM:
    """The scene SVM (docs/model.md §7, P0); its calibration folds are grouped by room instance when
    ``settings.scene_group_folds``: frames of one room are near-duplicates, and folds that split a room
    calibrate on rooms already seen, which makes P0 over-confident on new rooms."""
    groups = np.asarray(rooms) if settings.scene_group_folds else None
    return LinearProbSVM.fit(np.asarray(X), np.asarray(y), list(scenes), C=settings.scene_C, seed=settings.seed,
                             groups=groups)


def save(recognizer: Recognizer, out_dir: str, figures: Optional[dict] = None) -> list:
    """Write the three model files into ``out_dir``; returns their paths."""
    r = recognizer
    oh, sh, ch = dict(r.objects_header), dict(r.scenes_header), dict(r.cooc_header)
    if figures is not None:
        oh["figures"] = figures
    paths = [os.path.join(out_dir, FILES[k]) for k in ("objects", "scenes", "cooccurrence")]
    os.makedirs(out_dir, exist_ok=True)
    # all three on disk before any replaces the old one: a fault never leaves models that do not belong together
    atomic_write_many({paths[0]: encode_model("objects", oh, r.object_svm.arrays()),
                       paths[1]: encode_model("scenes", sh, r.scene_svm.arrays()),
                       paths[2]: encode_model("cooccurrence", ch, {"counts": r.counts_all})})
    return paths


def save_objects(out_dir: str, object_svm: LinearProbSVM, objects_header: dict, scenes_file: str,
                 cooccurrence_file: str, figures: Optional[dict] = None) -> list:
    """objects.slm into ``out_dir`` beside copies, byte for byte, of ``scenes_file`` and ``cooccurrence_file``
    (an object SVM trained alone keeps the scene side it is given); all three on disk before any replaces its
    old version. Returns the paths written."""
    oh = dict(objects_header)
    if figures is not None:
        oh["figures"] = figures
    files = {os.path.join(out_dir, FILES["objects"]): encode_model("objects", oh, object_svm.arrays())}
    files.update(_copies(out_dir, (("scenes", scenes_file), ("cooccurrence", cooccurrence_file))))
    os.makedirs(out_dir, exist_ok=True)
    atomic_write_many(files)
    return list(files)


def _copies(out_dir: str, sources) -> dict:
    """The bytes of model files kept from another directory, by their path in ``out_dir``: ``sources`` are
    (kind, path) pairs; a path that is None, or that is already the file in ``out_dir``, is left out."""
    files = {}
    for key, src in sources:
        dst = os.path.join(out_dir, FILES[key])
        if src and os.path.abspath(dst) != os.path.abspath(src):
            with open(src, "rb") as fh:
                files[dst] = fh.read()
    return files


# ------------------------------------------------------------------ evaluation

class Evaluation:
    """Accumulates object and scene figures frame by frame."""

    def __init__(self, classes: list, scenes: list, iou_match: float = 0.5):
        self.classes, self.scenes, self.iou_match = list(classes), list(scenes), iou_match
        C, K = len(classes), len(scenes)
        # rows: truth (classes + "none" = false positive), columns: predicted (classes + "none" = missed)
        self.obj_conf = np.zeros((C + 1, C + 1), np.int64)
        self.p0_conf = np.zeros((K, K), np.int64)
        self.post_conf = np.zeros((K, K), np.int64)
        self.frames = 0
        self.frames_with_objects = 0
        self.post_better = self.post_worse = 0

    def add(self, detections: list, gt: list, p0=None, post=None, scene: int = -1, ignore_boxes=()):
        """detections: [(class index, bbox)]; gt: [(class index, bbox)] to count; ignore_boxes:
        ground-truth boxes not counted (too small, or mostly out of view): a detection not matched to a
        counted object that lies at least half inside one of them is neither right nor wrong."""
        C = len(self.classes)
        self.frames += 1
        pairs = sorted(((iou(d[1], g[1]), i, j) for i, d in enumerate(detections) for j, g in enumerate(gt)),
                       reverse=True)
        used_d, used_g = set(), set()
        for v, i, j in pairs:
            if v < self.iou_match:
                break
            if i in used_d or j in used_g:
                continue
            used_d.add(i)
            used_g.add(j)
            self.obj_conf[gt[j][0], detections[i][0]] += 1
        for j, g in enumerate(gt):
            if j not in used_g:
                self.obj_conf[g[0], C] += 1
        for i, d in enumerate(detections):
            if i not in used_d and not any(inside(d[1], b) >= 0.5 for b in ignore_boxes):
                self.obj_conf[C, d[0]] += 1
        if scene >= 0 and p0 is not None:
            a0, a1 = int(np.argmax(p0)), int(np.argmax(post))
            self.p0_conf[scene, a0] += 1
            self.post_conf[scene, a1] += 1
            if detections:
                self.frames_with_objects += 1
            self.post_better += int(a1 == scene and a0 != scene)
            self.post_worse += int(a0 == scene and a1 != scene)

    def figures(self) -> dict:
        C = len(self.classes)
        per = {}
        for c, name in enumerate(self.classes):
            tp = int(self.obj_conf[c, c])
            npred = int(self.obj_conf[:, c].sum())
            ntrue = int(self.obj_conf[c, :].sum())
            per[name] = {"precision": (tp / npred) if npred else None, "recall": (tp / ntrue) if ntrue else None,
                         "tp": tp, "detections": npred, "truth": ntrue}
        acc = lambda m: float(np.trace(m) / m.sum()) if m.sum() else None  # noqa: E731
        return {"frames": self.frames, "objects": per,
                "object_confusion": {"labels": self.classes + ["none"], "matrix": self.obj_conf.tolist()},
                "scene_accuracy_p0": acc(self.p0_conf), "scene_accuracy_post": acc(self.post_conf),
                "scene_frames_improved": self.post_better, "scene_frames_worsened": self.post_worse,
                "p0_confusion": {"labels": self.scenes, "matrix": self.p0_conf.tolist()},
                "post_confusion": {"labels": self.scenes, "matrix": self.post_conf.tolist()}}


def evaluate_dataset(recognizer: Recognizer, ds: Dataset, groups: Optional[set] = None,
                     iou_match: float = 0.5) -> dict:
    """Figures of ``recognizer`` on the cached frames of ``ds`` (the groups given, or all)."""
    r = recognizer.for_world(ds.classes, ds.scenes)
    ev = Evaluation(ds.classes, ds.scenes, iou_match)
    for f in ds.frames:
        if groups is not None and f.group not in groups:
            continue
        dets = r.decide(f.X, f.boxes)
        p0 = post = None
        if f.scene_x is not None:
            p0 = r.scene_prior_from_features(f.scene_x)
            post = r.reclassify(p0, dets)
        ev.add([(r.classes.index(d.cls), d.bbox) for d in dets], f.gt, p0, post, f.scene, ignore_boxes=f.ignore)
    return ev.figures()


def evaluate_frames(recognizer: Recognizer, samples: Iterable, classes: Optional[list] = None,
                    scenes: Optional[list] = None, min_gt_area: float = 0.01, iou_match: float = 0.5,
                    progress: Optional[Callable] = None, min_visible: float = 0.5) -> dict:
    """Figures of ``recognizer`` run end to end on labelled frames."""
    r = recognizer.for_world(classes or recognizer.classes, scenes or recognizer.scenes)
    cidx = {c: i for i, c in enumerate(r.classes)}
    kidx = {s: i for i, s in enumerate(r.scenes)}
    ev = Evaluation(r.classes, r.scenes, iou_match)
    it = samples if progress is None else progress(samples)
    for color, depth, intrinsics, truth in it:
        truth = truth or {}
        rec = r.recognize(color, depth, intrinsics)
        H, W = np.asarray(depth).shape[:2] if depth is not None else np.asarray(color).shape[:2]
        objs = [o for o in truth.get("objects") or [] if o.get("class") in cidx]
        gt, ignore = split_countable([(cidx[o["class"]], tuple(int(v) for v in o["bbox"])) for o in objs],
                                     [float(o.get("visible", 1.0)) for o in objs], W, H, min_gt_area, min_visible)
        ev.add([(cidx[d.cls], d.bbox) for d in rec.detections], gt, rec.p0, rec.scene,
               kidx.get(truth.get("scene"), -1), ignore_boxes=ignore)
    return ev.figures()


def _fmt(v) -> str:
    return "  n/a" if v is None else f"{v:5.3f}"


def _matrix(title: str, labels: list, m, row="truth", col="predicted") -> list:
    w = max(6, max(len(x) for x in labels) + 1)
    lines = [f"{title} (rows: {row}, columns: {col})", " " * w + "".join(f"{x[:w - 1]:>{w}}" for x in labels)]
    for name, r in zip(labels, m):
        lines.append(f"{name[:w - 1]:<{w}}" + "".join(f"{v:>{w}}" for v in r))
    return lines


def format_figures(fig: dict, title: str = "held-out figures") -> str:
    lines = [f"== {title}: {fig['frames']} frames"]
    lines.append(f"{'class':<12}{'precision':>10}{'recall':>8}{'truth':>7}{'detect':>8}")
    for name, v in fig["objects"].items():
        lines.append(f"{name:<12}{_fmt(v['precision']):>10}{_fmt(v['recall']):>8}{v['truth']:>7}{v['detections']:>8}")
    lines += _matrix("object confusion", fig["object_confusion"]["labels"], fig["object_confusion"]["matrix"])
    lines.append(f"scene accuracy: P0 {_fmt(fig['scene_accuracy_p0'])}   P(xi|O) {_fmt(fig['scene_accuracy_post'])}"
                 f"   (frames improved {fig['scene_frames_improved']}, worsened {fig['scene_frames_worsened']})")
    lines += _matrix("scene confusion, P0", fig["p0_confusion"]["labels"], fig["p0_confusion"]["matrix"])
    lines += _matrix("scene confusion, P(xi|O)", fig["post_confusion"]["labels"], fig["post_confusion"]["matrix"])
    prec_rec = []
    for k, m in (("P0", fig["p0_confusion"]["matrix"]), ("P(xi|O)", fig["post_confusion"]["matrix"])):
        m = np.asarray(m)
        for i, s in enumerate(fig["p0_confusion"]["labels"]):
            p = m[i, i] / m[:, i].sum() if m[:, i].sum() else None
            r = m[i, i] / m[i].sum() if m[i].sum() else None
            prec_rec.append(f"  {k:<8}{s:<12} precision {_fmt(p)}  recall {_fmt(r)}")
    lines.append("scene precision and recall per class:")
    lines += prec_rec
    return "\n".join(lines)


# ------------------------------------------------- scene model without boxes (room marks + any detector)

@dataclass
class SceneFrame:
    """One frame labelled by a room mark: its hold-out block, room instance, scene, global features and
    the detector's detections [(class index, p)]."""
    group: int
    room: str
    scene: int
    x: np.ndarray
    dets: list


def extract_scenes(samples: Iterable, detector, classes: list, scenes: list, settings: TrainSettings = TrainSettings(),
                   scene_features: SceneFeatureSettings = SceneFeatureSettings(), frames: Optional[list] = None,
                   group_offset: int = 0, progress: Optional[Callable] = None, skipped: Optional[dict] = None) -> list:
    """Scene frames from ``(color, depth, intrinsics, scene, room)`` samples (scene and room from room
    marks; None = unlabelled, skipped and counted in ``skipped``). Every frame's detections (``detector``,
    any backend, in ``classes``) count towards the co-occurrence; every ``scene_step``-th frame's global
    features train the scene SVM (the others are kept for the held-out figures)."""
    out = [] if frames is None else frames
    cidx = {c: i for i, c in enumerate(classes)}
    kidx = {s: i for i, s in enumerate(scenes)}
    skipped = {} if skipped is None else skipped
    it = samples if progress is None else progress(samples)
    for n, (color, depth, intrinsics, scene, room) in enumerate(it):
        if scene is None or scene not in kidx:
            key = "unmarked" if scene is None else scene
            skipped[key] = skipped.get(key, 0) + 1
            continue
        color, depth = _check_images(color, depth)
        found = [d for d in detector.detect(color, depth, intrinsics) if d.cls in cidx]
        dets = [(cidx[d.cls], float(d.p)) for d in found]
        boxes = [d.bbox for d in found if d.bbox is not None]
        out.append(SceneFrame(group_offset + n // settings.block, str(room), kidx[scene],
                              frame_features(color, depth, scene_features, boxes), dets))
    return out


def extract_scene_truth(samples: Iterable, classes: list, scenes: list, settings: TrainSettings = TrainSettings(),
                        scene_features: SceneFeatureSettings = SceneFeatureSettings(), frames: Optional[list] = None,
                        group_offset: int = 0, source: str = "", progress: Optional[Callable] = None,
                        skipped: Optional[dict] = None) -> list:
    """Scene frames from labelled ``(color, depth, intrinsics, truth)`` samples (as :func:`extract`): the
    truth's scene and room (``source/supernode``), the truth's objects of ``classes`` as detections with
    p = 1 and their boxes masked (``mask_objects``; the same boxes as :func:`extract` masks). No candidate regions are proposed, so this is the fast
    path to a scene SVM alone (``semloc train --scene-svm-only``). Frames without a scene of ``scenes``
    are skipped and counted in ``skipped``."""
    out = [] if frames is None else frames
    cidx = {c: i for i, c in enumerate(classes)}
    kidx = {s: i for i, s in enumerate(scenes)}
    skipped = {} if skipped is None else skipped
    it = samples if progress is None else progress(samples)
    for n, (color, depth, intrinsics, truth) in enumerate(it):
        truth = truth or {}
        scene = truth.get("scene")
        if scene is None or scene not in kidx:
            key = "no scene" if scene is None else str(scene)
            skipped[key] = skipped.get(key, 0) + 1
            continue
        color, depth = _check_images(color, depth)
        objs = [o for o in truth.get("objects") or [] if o.get("bbox") is not None and o.get("class") in cidx]
        out.append(SceneFrame(group_offset + n // settings.block, f"{source}/{truth.get('supernode', '')}",
                              kidx[scene], frame_features(color, depth, scene_features, [o["bbox"] for o in objs]),
                              [(cidx[o["class"]], 1.0) for o in objs]))
    return out


def fit_scenes(frames: list, classes: list, scenes: list, settings: TrainSettings = TrainSettings(),
               scene_features: SceneFeatureSettings = SceneFeatureSettings(), exclude_groups=frozenset(),
               trained_on: Optional[list] = None, log: Callable = lambda s: None) -> tuple:
    """(scene SVM, counts n[c, k], scenes header, co-occurrence header) from scene frames."""
    train = [f for f in frames if f.group not in exclude_groups]
    Xs = [f.x for i, f in enumerate(train) if i % settings.scene_step == 0]
    sel = train[::settings.scene_step]
    if not sel:
        raise ModelError("no frames with a room mark of a known scene to train on")
    ys = np.array([f.scene for f in sel])
    n_sc = np.bincount(ys, minlength=len(scenes))
    log(f"scene SVM: {len(ys)} frames ({', '.join(f'{s} {k}' for s, k in zip(scenes, n_sc))}), "
        f"{len({f.room for f in sel})} room instances")
    ssvm = fit_scene_svm(Xs, ys, [f.room for f in sel], scenes, settings)
    counts = np.zeros((len(classes), len(scenes)))
    for f in train:
        counts += count_cooccurrence([(c, f.scene) for c, _ in f.dets], len(classes), len(scenes))
    common = {"trained_on": trained_on or [], "train_settings": settings.to_json(), "labels": "room marks"}
    sh = dict(common, classes=list(scenes), features=scene_features.to_json(), samples=n_sc.tolist())
    ch = dict(common, classes=list(classes), scenes=list(scenes))
    return ssvm, counts, sh, ch


def evaluate_scenes(scene_svm: LinearProbSVM, counts: np.ndarray, frames: list, scenes: list,
                    groups: Optional[set] = None) -> dict:
    """Held-out figures per room type: frames, P0 and P(ξ | O) accuracy (recall of the type), and overall."""
    from semloc.core.scene import cooccurrence, reclassify

    Cm = cooccurrence(counts)
    K = len(scenes)
    p0_conf, post_conf = np.zeros((K, K), np.int64), np.zeros((K, K), np.int64)
    for f in frames:
        if groups is not None and f.group not in groups:
            continue
        p0 = scene_svm.predict_proba(f.x)[0]
        post = reclassify(p0, Cm, f.dets)
        p0_conf[f.scene, int(np.argmax(p0))] += 1
        post_conf[f.scene, int(np.argmax(post))] += 1
    per = {}
    for k, s in enumerate(scenes):
        n = int(p0_conf[k].sum())
        if n:
            per[s] = {"frames": n, "p0": float(p0_conf[k, k] / n), "post": float(post_conf[k, k] / n)}
    tot = int(p0_conf.sum())
    return {"frames": tot, "per_scene": per,
            "scene_accuracy_p0": float(np.trace(p0_conf) / tot) if tot else None,
            "scene_accuracy_post": float(np.trace(post_conf) / tot) if tot else None,
            "p0_confusion": {"labels": list(scenes), "matrix": p0_conf.tolist()},
            "post_confusion": {"labels": list(scenes), "matrix": post_conf.tolist()}}


def format_scene_figures(fig: dict, title: str = "held-out scene figures") -> str:
    lines = [f"== {title}: {fig['frames']} frames",
             f"{'room type':<12}{'frames':>7}{'P0':>8}{'P(xi|O)':>9}"]
    for s, v in fig["per_scene"].items():
        lines.append(f"{s:<12}{v['frames']:>7}{_fmt(v['p0']):>8}{_fmt(v['post']):>9}")
    lines.append(f"{'all':<12}{fig['frames']:>7}{_fmt(fig['scene_accuracy_p0']):>8}{_fmt(fig['scene_accuracy_post']):>9}")
    lines += _matrix("scene confusion, P0", fig["p0_confusion"]["labels"], fig["p0_confusion"]["matrix"])
    return "\n".join(lines)


def save_scenes(out_dir: str, scene_svm: LinearProbSVM, counts: Optional[np.ndarray], scenes_header: dict,
                cooc_header: Optional[dict], objects_file: Optional[str] = None, figures: Optional[dict] = None,
                cooccurrence_file: Optional[str] = None) -> list:
    """scenes.slm and cooccurrence.slm into ``out_dir`` (and a copy of the detector's objects.slm when the
    detector is the svm one, so the directory is a complete models directory). ``cooccurrence_file``: copy
    that file as it is instead of writing ``counts`` (a scene SVM trained alone keeps its co-occurrence)."""
    sh = dict(scenes_header)
    if figures is not None:
        sh["figures"] = figures
    files = {os.path.join(out_dir, FILES["scenes"]): encode_model("scenes", sh, scene_svm.arrays())}
    if cooccurrence_file is None:
        files[os.path.join(out_dir, FILES["cooccurrence"])] = encode_model("cooccurrence", cooc_header,
                                                                           {"counts": counts})
    files.update(_copies(out_dir, (("cooccurrence", cooccurrence_file), ("objects", objects_file))))
    os.makedirs(out_dir, exist_ok=True)
    atomic_write_many(files)
    return list(files)
