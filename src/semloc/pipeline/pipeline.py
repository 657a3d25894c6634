"""The pipeline: frames in, posteriors out (no ROS).

    world = load_map("worlds/uc3m.yaml")
    pipe = Pipeline(world)                      # shipped default models
    for frame in MCAPReplayDriver("rec.mcap", rate=0):
        res = pipe.process(frame)               # FrameResult
        if res.stepped:
            print(res.pose)

``process`` = ``recognize`` (perception, per frame) + ``localize`` (views →
observation steps → the core). ROS's recognition_node calls ``recognize``,
its localization_node calls ``localize``; ``semloc replay``, the demo and the
tests call ``process``. One code path for all of them.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from semloc.core import Detection, Params, SemanticLocalizer, StepResult, WorldMap, step_record
from semloc.core.model import entropy
from semloc.pipeline.segment import FrameObs, Observation, PipelineConfig, ViewSegmenter


class PipelineInputError(ValueError):
    """Bad content in an input (a detection with an unknown class, NaN, ...)."""


@dataclass
class SemanticPose:
    """Where the robot is, with semantics (docs/model.md §9, §6)."""

    node: object  # MAP node id (with semantics)
    supernode: object  # MAP supernode id (with semantics)
    scene_label: Optional[str]  # the MAP supernode's scene label (None: not yet learned)
    p_node: float
    p_supernode: float
    entropy: float  # of the node posterior with semantics (nats)
    tie: bool  # MAP node or supernode is a tie
    lost: bool
    node_hmm: object = None  # MAP node of the HMM alone
    supernode_hmm: object = None


@dataclass
class FrameResult:
    """The result of one frame (``stepped``: it completed an observation step).

    ``step``/``pose``/``record()`` are those of the latest step (None before
    the first one)."""

    t: float
    seq: int
    detections: list  # this frame's ObjectDetection list
    p0: Optional[np.ndarray]  # this frame's P0(ξ) over world.scenes
    scene: Optional[np.ndarray]  # this frame's P(ξ | O)
    stepped: bool
    step: Optional[StepResult]
    pose: Optional[SemanticPose]
    observation: Optional[Observation]
    truth: Optional[dict] = None
    step_index: int = -1
    _record: Optional[dict] = field(default=None, repr=False)

    def record(self) -> Optional[dict]:
        """The JSON record of the latest step (``semloc localize``'s format plus perception fields)."""
        return self._record


def _finite_prob(v, what: str) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise PipelineInputError(f"{what}: not a number ({v!r})") from None
    if not np.isfinite(f) or f < 0.0 or f > 1.0 + 1e-6:
        raise PipelineInputError(f"{what}: probability {v!r} outside [0, 1]")
    return min(f, 1.0)


class Pipeline:
    """Recognizers + view segmentation + :class:`semloc.core.SemanticLocalizer`."""

    def __init__(self, world: WorldMap, recognizer=None, params: Optional[Params] = None, semantic: bool = True,
                 config: PipelineConfig = PipelineConfig(), initial_node=None, models_dir: Optional[str] = None,
                 load_models: bool = True):
        self.world = world
        self.params = params or world.params
        self.semantic = semantic
        self.config = config
        if recognizer is None and load_models:
            from semloc.perception.recognizer import load_recognizer

            recognizer = load_recognizer(models_dir, world)
        elif recognizer is not None:
            recognizer = recognizer.for_world(world.objects, world.scenes)
        self.recognizer = recognizer
        self.localizer = SemanticLocalizer(world, self.params, semantic=semantic, initial_node=initial_node)
        self.segmenter = ViewSegmenter(config)
        self.steps = 0
        self.rejected = 0
        self.last: Optional[FrameResult] = None
        self.stats = {"frames": 0, "frames_with_scene_truth": 0, "p0_correct": 0, "scene_correct": 0,
                      "dropped_detections": 0}

    # ------------------------------------------------------------------ API
    def reset(self, initial_node=None) -> None:
        """Global localization again (uniform), or certain at ``initial_node``; learned labels are kept."""
        self.localizer.reset(initial_node)
        self.segmenter.reset()

    def world_with_labels(self) -> WorldMap:
        """The map with the scene labels learned so far (for ``save_map``)."""
        return self.localizer.world_with_labels()

    def recognize(self, frame):
        """Perception only: the frame's Recognition (world vocabulary and order)."""
        if self.recognizer is None:
            raise RuntimeError("this pipeline was made without a recognizer (load_models=False)")
        return self.recognizer.recognize(frame.color, frame.depth, frame.intrinsics)

    def process(self, frame) -> FrameResult:
        """Recognize and localize one :class:`semloc.drivers.Frame`."""
        rec = self.recognize(frame)
        return self.localize(rec.detections, rec.scene, frame.odom_heading, frame.t, truth=frame.truth,
                             seq=frame.seq, p0=rec.p0)

    def localize(self, detections: Sequence, scene: Optional[np.ndarray], heading: Optional[float], t: float,
                 truth: Optional[dict] = None, seq: int = -1, p0: Optional[np.ndarray] = None) -> FrameResult:
        """One frame's recognizer output (from ``recognize`` or any other detector)
        into the filter. ``detections``: ObjectDetection-like objects (``cls``,
        ``p``, optional ``probs`` dict); ``scene``/``p0``: vectors over
        ``world.scenes`` or dicts {scene: p}. Raises PipelineInputError on bad
        content (nothing is changed then)."""
        dets = [self._convert(d, k) for k, d in enumerate(detections)]
        dets = [d for d in dets if d is not None]
        scene_v = self._scene_vector(scene, "scene")
        p0_v = self._scene_vector(p0, "p0")
        if heading is not None and not np.isfinite(float(heading)):
            raise PipelineInputError(f"heading {heading!r} is not a finite number")
        self._count_scene(p0_v, scene_v, truth)
        fo = FrameObs(float(t), int(seq), dets, p0_v, scene_v, None if heading is None else float(heading), truth)
        obs_list = self.segmenter.add(fo)
        return self._after(fo, obs_list, detections)

    def flush(self) -> Optional[FrameResult]:
        """End of stream: the open view becomes a step (returns its result, or None)."""
        obs_list = self.segmenter.flush()
        if not obs_list:
            return None
        last = self.last
        fo = FrameObs(last.t if last else 0.0, last.seq if last else -1, [], None, None, None, None)
        return self._after(fo, obs_list, [])

    # ------------------------------------------------------------ internals
    def _after(self, fo: FrameObs, obs_list: list, raw_detections) -> FrameResult:
        prev = self.last
        step, pose, record, obs = (prev.step, prev.pose, prev._record, prev.observation) if prev else (None,) * 4
        for obs in obs_list:
            step = self._step(obs)
            pose = self._pose(step)
            record = self._record_of(step, obs)
        res = FrameResult(fo.t, fo.seq, list(raw_detections), fo.p0, fo.scene, bool(obs_list), step, pose,
                          obs if obs_list else (prev.observation if prev else None), fo.truth,
                          self.steps - 1, record)
        self.stats["frames"] += 1
        self.last = res
        return res

    def _step(self, obs: Observation) -> StepResult:
        dets = [Detection(c, p, probs) for c, p, probs, _ in obs.detections]
        res = self.localizer.step(dets, obs.heading, obs.scene)
        self.steps += 1
        return res

    def _pose(self, s: StepResult) -> SemanticPose:
        w = self.world
        m = s.map_supernode_g
        lab = s.label_index[m]
        return SemanticPose(
            node=w.node_ids[s.map_node_g], supernode=w.supernode_ids[m],
            scene_label=None if lab < 0 else w.scenes[lab], p_node=float(s.node_g[s.map_node_g]),
            p_supernode=float(s.supernode_g[m]), entropy=entropy(s.node_g),
            tie=bool(s.levels[0].tie_g or s.levels[1].tie_g), lost=s.lost,
            node_hmm=w.node_ids[s.map_node], supernode_hmm=w.supernode_ids[s.map_supernode])

    def _record_of(self, s: StepResult, obs: Observation) -> dict:
        w = self.world
        dets = []
        for c, p, probs, src in obs.detections:
            d = {"class": w.objects[c], "p": round(p, 6)}
            if probs is not None:
                d["probs"] = {w.objects[k]: round(float(v), 6) for k, v in enumerate(probs) if v > 0}
            for key in ("bbox", "position"):
                v = getattr(src, key, None)
                if v is not None:
                    d[key] = [round(float(x), 4) for x in v]
            dets.append(d)
        extra = {"step": self.steps - 1, "frames": [obs.seq_first, obs.seq_last], "n_frames": obs.n_frames,
                 "t_start": obs.t_start, "detections": dets, "heading": obs.heading}
        if obs.p0 is not None:
            extra["p0"] = obs.p0.tolist()
        if obs.scene is not None:
            extra["scene"] = obs.scene.tolist()
        truth = None
        if obs.truth:
            truth = {k: obs.truth.get(k) for k in ("node", "supernode", "scene") if obs.truth.get(k) is not None}
            if not truth:
                truth = None
        try:
            return step_record(w, s, obs.t, truth, kidnap=bool(obs.truth and obs.truth.get("kidnap")),
                               header=self.steps == 1, extra=extra)
        except KeyError as exc:
            raise PipelineInputError(f"ground truth {truth} does not belong to the map {w.path or w.name or ''}: "
                                     f"{exc.args[0]} (was the recording made in another world?)") from None

    def _convert(self, d, k: int):
        """An ObjectDetection-like object → (class index, p, probs vector, d), or None
        for a class outside the map's vocabulary (counted)."""
        cls = getattr(d, "cls", None)
        if cls is None and isinstance(d, dict):
            cls = d.get("class")
        if not isinstance(cls, str) or not cls:
            raise PipelineInputError(f"detection {k}: class {cls!r} is not a name")
        idx = self.world.object_index.get(cls)
        if idx is None:
            raise PipelineInputError(f"detection {k}: unknown class {cls!r}; the map's are {', '.join(self.world.objects)}")
        p = _finite_prob(getattr(d, "p", None) if not isinstance(d, dict) else d.get("p"), f"detection {k} ({cls}) p")
        probs_in = getattr(d, "probs", None) if not isinstance(d, dict) else d.get("probs")
        probs = None
        if probs_in:
            probs = np.zeros(self.world.C)
            for name, v in probs_in.items():
                j = self.world.object_index.get(name)
                if j is None:
                    continue  # a class of the detector that the map does not use
                probs[j] = _finite_prob(v, f"detection {k} probs[{name}]")
            s = probs.sum()
            probs = probs / s if s > 0 else None
        return (idx, p, probs, d)

    def _scene_vector(self, v, what: str) -> Optional[np.ndarray]:
        if v is None:
            return None
        if isinstance(v, dict):
            vec = np.zeros(self.world.K)
            for name, p in v.items():
                if name not in self.world.scene_index:
                    raise PipelineInputError(f"{what}: unknown scene {name!r}")
                vec[self.world.scene_index[name]] = _finite_prob(p, f"{what}[{name}]")
        else:
            vec = np.asarray(v, dtype=float)
            if vec.shape != (self.world.K,):
                raise PipelineInputError(f"{what}: expected {self.world.K} probabilities (one per scene), got shape {vec.shape}")
            if not np.all(np.isfinite(vec)) or np.any(vec < 0):
                raise PipelineInputError(f"{what}: probabilities must be finite and >= 0")
        s = vec.sum()
        if s <= 0:
            return None
        return vec / s

    def _count_scene(self, p0, scene, truth):
        if not truth or truth.get("scene") not in self.world.scene_index:
            return
        k = self.world.scene_index[truth["scene"]]
        self.stats["frames_with_scene_truth"] += 1
        if p0 is not None and int(np.argmax(p0)) == k:
            self.stats["p0_correct"] += 1
        if scene is not None and int(np.argmax(scene)) == k:
            self.stats["scene_correct"] += 1

    def scene_accuracy(self) -> dict:
        """Frame-level scene accuracy of P0 and of P(ξ | O) against the ground truth."""
        n = self.stats["frames_with_scene_truth"]
        return {"frames": n, "p0": self.stats["p0_correct"] / n if n else None,
                "reclassified": self.stats["scene_correct"] / n if n else None}
