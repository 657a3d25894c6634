"""The pipeline: frames in, typed results out (no ROS).

    world = load_map("worlds/uc3m.yaml")
    pipe = Pipeline(world)                      # shipped default models
    for frame in MCAPReplayDriver("rec.mcap", rate=0):
        res = pipe.process(frame)               # FrameResult
        if res.stepped:
            print(res.pose.node_id, res.pose.supernode_id, res.step.supernode_g)

``process`` = ``recognize`` (perception, per frame) + ``localize`` (views →
observation steps → the core). ROS's recognition_node calls ``recognize``,
its localization_node calls ``localize``; ``semloc replay``, the demo and the
tests call ``process``. One code path for all of them. Results are typed
(:class:`FrameResult`, :class:`SemanticPose`, :class:`semloc.core.StepResult`);
JSON is made only where JSON is written (:func:`semloc.pipeline.records.step_record`).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from semloc.core import Detection, Params, SemanticLocalizer, StepResult, WorldMap
from semloc.core.detection import ProbabilityError, check_distribution
from semloc.core.model import entropy
from semloc.errors import SemlocError
from semloc.pipeline.segment import FrameObs, Observation, PipelineConfig, ViewSegmenter

__all__ = ["FrameResult", "Pipeline", "PipelineError", "PipelineInputError", "SemanticPose"]


class PipelineError(SemlocError):
    """The pipeline layer's error type (see :mod:`semloc.errors`)."""


class PipelineInputError(PipelineError, ValueError):
    """Bad content in an input (a detection with an unknown class, NaN, ...); nothing was changed."""


@dataclass(frozen=True)
class SemanticPose:
    """Where the robot is, with semantics (docs/model.md §6, §9): the MAP node and
    supernode of P(s^G) / P(S^G), and those of the HMM alone."""

    node_id: object  # MAP node id (with semantics)
    supernode_id: object  # MAP supernode id (with semantics)
    scene_label: Optional[str]  # the MAP supernode's scene label (None: not yet learned)
    p_node: float  # P(s^G) of the MAP node
    p_supernode: float  # P(S^G) of the MAP supernode
    entropy: float  # of the node posterior with semantics (nats)
    tie: bool  # the MAP node or supernode is a tie
    lost: bool  # the step was refused (docs/model.md §5)
    node_id_hmm: object = None  # MAP node of the HMM alone
    supernode_id_hmm: object = None
    step_index: int = -1  # the observation step this pose is of (0-based)
    t: Optional[float] = None  # the step's time (s)


@dataclass
class FrameResult:
    """The result of one frame. ``stepped``: this frame completed an observation
    step. ``step`` (the core's StepResult), ``pose`` and ``observation`` are
    those of the latest step (None before the first one), so an adapter can
    publish the current estimate after any frame."""

    t: float
    seq: int
    detections: list  # this frame's detections (semloc.core.Detection), as the backend gave them
    p0: Optional[np.ndarray]  # this frame's P0(ξ) over world.scenes
    scene: Optional[np.ndarray]  # this frame's P(ξ | O)
    stepped: bool
    step: Optional[StepResult]
    pose: Optional[SemanticPose]
    observation: Optional[Observation]
    truth: Optional[dict] = None
    step_index: int = -1


class Pipeline:
    """Recognizers + view segmentation + :class:`semloc.core.SemanticLocalizer`."""

    def __init__(self, world: WorldMap, recognizer=None, params: Optional[Params] = None, semantic: bool = True,
                 config: PipelineConfig = PipelineConfig(), initial_node=None, models_dir: Optional[str] = None,
                 load_models: bool = True, detector=None):
        """``detector``: the detector backend the recognizer is made from (a
        :class:`semloc.perception.detectors.Detector`, e.g. from ``make_detector``,
        or None / "svm" for the object SVM of ``models_dir``); the scene model of
        ``models_dir`` runs with any of them. ``recognizer``: a ready one instead."""
        self.world = world
        self.params = params or world.params
        self.semantic = semantic
        self.config = config
        if recognizer is None and load_models:
            from semloc.perception.recognizer import load_recognizer

            recognizer = load_recognizer(models_dir, world, detector=detector)
        elif recognizer is not None:
            from semloc.perception.recognizer import world_name

            recognizer = recognizer.for_world(world.objects, world.scenes, world_name(world))
        self.recognizer = recognizer
        self.localizer = SemanticLocalizer(world, self.params, semantic=semantic, initial_node=initial_node)
        self.segmenter = ViewSegmenter(config, world.objects)
        self.steps = 0
        self.frames = 0
        self.last: Optional[FrameResult] = None
        self.stats = {"frames_with_scene_truth": 0, "p0_correct": 0, "scene_correct": 0}

    # ------------------------------------------------------------------ API
    def reset(self, initial_node=None) -> None:
        """Global localization again (uniform), or certain at ``initial_node``; learned labels are kept."""
        self.localizer.reset(initial_node)
        self.segmenter.reset()

    def world_with_labels(self) -> WorldMap:
        """The map with the scene labels learned so far (for ``save_map``)."""
        return self.localizer.world_with_labels()

    @property
    def detector(self):
        """The recognizer's detector backend (None without a recognizer)."""
        return None if self.recognizer is None else self.recognizer.detector

    def recognize(self, frame, detections=None):
        """Perception only: the frame's Recognition (world vocabulary and order).

        ``detections``: made elsewhere (detector ``topic``: the caller brings them);
        the ``events`` detector looks up the frame's own in its file."""
        if self.recognizer is None:
            raise PipelineError("this pipeline was made without a recognizer (load_models=False)")
        det = self.recognizer.detector
        if detections is None and det.external:
            if not hasattr(det, "detections_for"):
                raise PipelineError(f"detector {det.name!r} takes detections from elsewhere: pass them to "
                                    f"recognize(frame, detections) (ROS: recognition_node ~detector:=topic)")
            detections = det.detections_for(getattr(frame, "stamp_ns", None), getattr(frame, "seq", None),
                                             getattr(frame, "t", None))
        return self.recognizer.recognize(frame.color, frame.depth, frame.intrinsics, detections=detections)

    def process(self, frame, detections=None) -> FrameResult:
        """Recognize and localize one :class:`semloc.drivers.Frame`."""
        rec = self.recognize(frame, detections)
        return self.localize(rec.detections, rec.scene, frame.odom_heading, frame.t, truth=frame.truth,
                             seq=frame.seq, p0=rec.p0)

    def localize(self, detections: Sequence[Detection], scene, heading: Optional[float], t: float,
                 truth: Optional[dict] = None, seq: int = -1, p0=None) -> FrameResult:
        """One frame's detections (from ``recognize`` or any other backend) into the filter.

        detections: :class:`semloc.core.Detection` in the map's vocabulary;
        scene / p0: vectors over ``world.scenes`` or dicts {scene: p} (renormalized).
        Raises PipelineInputError naming the bad field (nothing is changed then).
        """
        try:
            dets = [d.checked(self.world.objects, f"detection {k}") for k, d in enumerate(detections)]
            scene_v = self._scene_vector(scene, "scene")
            p0_v = self._scene_vector(p0, "p0")
        except (ProbabilityError, AttributeError, TypeError) as exc:
            raise PipelineInputError(str(exc)) from None
        if heading is not None and not np.isfinite(float(heading)):
            raise PipelineInputError(f"heading {heading!r} is not a finite number")
        if truth:
            self._check_truth(truth)
        self._count_scene(p0_v, scene_v, truth)
        fo = FrameObs(float(t), int(seq), dets, p0_v, scene_v, None if heading is None else float(heading), truth)
        return self._after(fo, self.segmenter.add(fo), list(detections))

    def flush(self) -> Optional[FrameResult]:
        """End of stream: the open view becomes a step (returns its result, or None)."""
        obs_list = self.segmenter.flush()
        if not obs_list:
            return None
        last = self.last
        fo = FrameObs(last.t if last else 0.0, last.seq if last else -1, [], None, None, None, None)
        return self._after(fo, obs_list, [], count=False)

    # ------------------------------------------------------------ internals
    def _after(self, fo: FrameObs, obs_list: list, detections: list, count: bool = True) -> FrameResult:
        prev = self.last
        step, pose, obs = (prev.step, prev.pose, prev.observation) if prev else (None, None, None)
        for obs in obs_list:
            step = self.localizer.step(obs.detections, obs.heading, obs.scene)
            pose = self._pose(step, self.steps, obs.t)
            self.steps += 1
        res = FrameResult(fo.t, fo.seq, detections, fo.p0, fo.scene, bool(obs_list), step, pose, obs, fo.truth,
                          self.steps - 1)
        if count:
            self.frames += 1
        self.last = res
        return res

    def _pose(self, s: StepResult, index: int, t: float) -> SemanticPose:
        w = self.world
        m = s.map_supernode_g
        lab = s.label_index[m]
        return SemanticPose(
            node_id=w.node_ids[s.map_node_g], supernode_id=w.supernode_ids[m],
            scene_label=None if lab < 0 else w.scenes[lab], p_node=float(s.node_g[s.map_node_g]),
            p_supernode=float(s.supernode_g[m]), entropy=entropy(s.node_g),
            tie=bool(s.levels[0].tie_g or s.levels[1].tie_g), lost=s.lost,
            node_id_hmm=w.node_ids[s.map_node], supernode_id_hmm=w.supernode_ids[s.map_supernode],
            step_index=index, t=t)

    def _scene_vector(self, v, what: str) -> Optional[np.ndarray]:
        if v is None:
            return None
        if not isinstance(v, dict):
            v = np.asarray(v, dtype=float)
            if v.shape != (self.world.K,):
                raise PipelineInputError(f"{what}: expected {self.world.K} probabilities (one per scene), "
                                         f"got shape {v.shape}")
            if float(v.sum()) <= 0 and np.all(np.isfinite(v)) and np.all(v >= 0):
                return None  # an all-zero vector: no scene evidence this frame
        return check_distribution(v, self.world.scenes, what, partial=True, require_sum=False)

    def _check_truth(self, truth: dict) -> None:
        for key, find in (("node", self.world.find_node), ("supernode", self.world.find_supernode)):
            if truth.get(key) is not None:
                try:
                    find(truth[key])
                except (KeyError, TypeError):
                    raise PipelineInputError(
                        f"ground truth {key} {truth[key]!r} does not belong to the map "
                        f"{self.world.path or self.world.name or ''} (was the recording made in another world?)"
                    ) from None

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
