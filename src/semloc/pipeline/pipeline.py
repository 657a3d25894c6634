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

from dataclasses import dataclass, replace
from typing import Optional, Sequence

import numpy as np

from semloc.core import Detection, Params, SemanticLocalizer, StepResult, WorldMap
from semloc.core.detection import ProbabilityError, check_distribution
from semloc.core.model import entropy
from semloc.core.pose import metric_pose, position_prior
from semloc.core.scene import context_posterior, view_log_likelihood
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
    # docs/model.md §15, for a map with node positions (else None): the metric pose of P(s^G)
    position: Optional[tuple] = None  # (x, y) m in ``frame``
    covariance: Optional[tuple] = None  # 2x2 ((σxx, σxy), (σxy, σyy)) m²
    yaw: Optional[float] = None  # rad in ``frame``; None when no node with mass has a heading
    yaw_variance: Optional[float] = None  # rad²
    frame: Optional[str] = None  # the map's frame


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
        self._models_dir = models_dir
        self._context_cm: Optional[np.ndarray] = getattr(recognizer, "Cm", None)
        self._context: Optional[np.ndarray] = None  # Λ of scene_context "room" (docs/model.md §11)
        self._door_classes = {n.object for n in world.nodes if n.kind == "door"}
        if config.scene_context == "room":
            self._cooccurrence()  # a missing or corrupt co-occurrence file is an error now, not at the first step
        self.steps = 0
        self.frames = 0
        self.last: Optional[FrameResult] = None
        self.evidence: dict = {}  # level -> weights, fused at the next step (docs/model.md §13)
        self.stats = {"frames_with_scene_truth": 0, "p0_correct": 0, "scene_correct": 0}

    # ------------------------------------------------------------------ API
    def reset(self, initial_node=None, prior=None) -> None:
        """Global localization again (uniform), certain at ``initial_node``, or a ``prior`` over
        the nodes; learned labels are kept, pending evidence is dropped."""
        try:
            self.localizer.reset(initial_node, prior=prior)
        except ProbabilityError as exc:
            raise PipelineInputError(str(exc)) from None
        self.segmenter.reset()
        self.evidence = {}
        self._context = None

    def belief(self) -> tuple:
        """(StepResult, SemanticPose) of the current prior — what a reset leaves — with
        ``step_index`` -1 (no step since)."""
        s = self.localizer.belief()
        return s, self._pose(s, -1, self.last.t if self.last else None)

    def reset_at_position(self, xy, covariance=None) -> np.ndarray:
        """Restart from a metric position (docs/model.md §15: the prior of ``position_prior``
        with ``pose_sigma``), e.g. RViz's "2D Pose Estimate". Returns the prior."""
        positions = self.world.positions()
        if positions is None:
            raise PipelineInputError(f"the map {self.world.path or self.world.name or ''} has no node positions; "
                                     "a metric initial pose needs them (docs/map-format.md)")
        try:
            prior = position_prior(positions, xy, covariance, self.params.pose_sigma)
        except ProbabilityError as exc:
            raise PipelineInputError(str(exc)) from None
        self.reset(prior=prior)
        return prior

    def level_index(self, level) -> int:
        """A level of the map by index or by name (``node``, ``supernode``, the map's ``levels:``)."""
        names = [lv.name for lv in self.world.levels]
        if isinstance(level, str) and level.strip().lstrip("-").isdigit():
            level = int(level)
        if isinstance(level, (int, np.integer)) and not isinstance(level, bool):
            if 0 <= level < len(names):
                return int(level)
        elif level in names:
            return names.index(level)
        aliases = {"room": 1, "supernodes": 1, "nodes": 0}
        if isinstance(level, str) and level in aliases:
            return aliases[level]
        raise PipelineInputError(f"evidence level {level!r} is not one of the map's levels "
                                 f"{', '.join(f'{k} ({n})' for k, n in enumerate(names))}")

    def add_evidence(self, level, weights, ids: Optional[Sequence] = None, default: float = 0.0) -> np.ndarray:
        """External evidence over one level's entities, fused at the next step (docs/model.md §13).

        ``weights``: likelihoods (up to a factor) in map order, or aligned with
        ``ids`` (entity ids of that level; entities not listed get
        ``default``). Several evidences of one level before a step multiply.
        Returns the level's weight vector; PipelineInputError names a bad entry."""
        lvl = self.level_index(level)
        lv = self.world.levels[lvl]
        try:
            if ids is not None and len(ids):
                if len(ids) != len(weights):
                    raise ProbabilityError(f"evidence: {len(weights)} likelihoods for {len(ids)} ids")
                index = {str(i): k for k, i in enumerate(lv.ids)}
                w = np.full(len(lv.ids), float(default))
                seen = set()
                for i, v in zip(ids, weights):
                    if str(i) not in index:
                        raise ProbabilityError(f"evidence: {lv.name} {i!r} is not in the map")
                    if str(i) in seen:
                        raise ProbabilityError(f"evidence: {lv.name} {i!r} is listed twice")
                    seen.add(str(i))
                    w[index[str(i)]] = float(v)
            else:
                w = weights
            w = self.localizer.check_evidence({lvl: w})[lvl]
        except (ProbabilityError, TypeError, ValueError) as exc:
            raise PipelineInputError(str(exc)) from None
        old = self.evidence.get(lvl)
        if old is not None:
            w = old * w
            top = w.max()
            if top > 0:
                w = w / top  # a scale does not change Eq. 5; keep products of many messages from underflowing
        self.evidence[lvl] = w
        return w

    def update(self, params: Optional[Params] = None, config: Optional[PipelineConfig] = None) -> None:
        """New model parameters and/or pipeline settings from the next frame on (ROS dynamic_reconfigure)."""
        if params is not None:
            self.params = params
            self.localizer.set_params(params)
        if config is not None:
            if config.scene_context == "room":
                self._cooccurrence()  # before anything changes: a ModelError leaves the old settings
            self.config = config
            self.segmenter.cfg = config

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
            obs = self._in_context(obs)
            evidence, self.evidence = self.evidence, {}
            step = self.localizer.step(obs.detections, obs.heading, obs.scene, level_evidence=evidence)
            pose = self._pose(step, self.steps, obs.t)
            self.steps += 1
        res = FrameResult(fo.t, fo.seq, detections, fo.p0, fo.scene, bool(obs_list), step, pose, obs, fo.truth,
                          self.steps - 1)
        if count:
            self.frames += 1
        self.last = res
        return res

    def _in_context(self, obs: Observation) -> Observation:
        """``scene_context`` "room" (docs/model.md §11, "Room context"): the step's P(ξ | O) times the object
        likelihoods of the earlier views since the last door view; then this view's join them."""
        if self.config.scene_context != "room":
            self._context = None
            return obs
        Cm = self._cooccurrence()
        if obs.cls is not None and obs.cls in self._door_classes:
            self._context = None
        out = obs
        if obs.scene is not None and self._context is not None:
            out = replace(obs, scene=context_posterior(obs.scene, self._context), scene_view=obs.scene)
        index = self.world.object_index
        lam = view_log_likelihood(Cm, [(index[d.cls], float(d.p)) for d in obs.detections])
        self._context = lam if self._context is None else self._context + lam
        return out

    def _cooccurrence(self) -> np.ndarray:
        """Cm over the map's classes × scenes: the recognizer's, else the models' co-occurrence file."""
        if self._context_cm is None:
            from semloc.perception.recognizer import load_cooccurrence

            self._context_cm = load_cooccurrence(self._models_dir, self.world.objects, self.world.scenes)
        return self._context_cm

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
            step_index=index, t=t, **self._metric(s.node_g))

    def _metric(self, p_nodes) -> dict:
        mp = metric_pose(self.world, p_nodes, self.params)
        if mp is None:
            return {}
        return {"position": mp.position, "covariance": mp.covariance, "yaw": mp.yaw, "yaw_variance": mp.yaw_variance,
                "frame": mp.frame}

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
