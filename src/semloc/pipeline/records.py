"""Run records: the JSON written for one observation step (``semloc replay --out``).

The record is ``semloc localize``'s (:func:`semloc.core.metrics.step_record`,
docs/model.md §12) plus the perception fields of the step's view. It is made
only where JSON is written; adapters read the typed
:class:`semloc.pipeline.FrameResult` instead.
"""
from __future__ import annotations

from typing import Optional

from semloc.core import WorldMap
from semloc.core.metrics import step_record as core_record
from semloc.pipeline.pipeline import FrameResult, PipelineInputError

__all__ = ["detection_json", "event_of", "frame_detections_record", "step_record"]


def detection_json(d) -> dict:
    """One Detection as JSON: class, p, probs (non-zero), bbox, position."""
    out = {"class": d.cls, "p": round(float(d.p), 6)}
    if d.probs:
        out["probs"] = {c: round(float(v), 6) for c, v in d.probs.items() if v > 0}
    for key in ("bbox", "position"):
        v = getattr(d, key, None)
        if v is not None:
            out[key] = [round(float(x), 4) for x in v]
    return out


def step_record(world: WorldMap, res: FrameResult, header: bool = False) -> Optional[dict]:
    """The JSON record of ``res``'s latest step (None before the first step).

    ``header``: also carry the vocabularies (the first record of a run)."""
    s, obs = res.step, res.observation
    if s is None or obs is None:
        return None
    extra = {"step": res.step_index, "frames": [obs.seq_first, obs.seq_last], "n_frames": obs.n_frames,
             "t_start": obs.t_start, "detections": [detection_json(d) for d in obs.detections],
             "heading": obs.heading}
    if obs.p0 is not None:
        extra["p0"] = obs.p0.tolist()
    if obs.scene is not None:
        extra["scene"] = obs.scene.tolist()
    if obs.scene_view is not None:
        extra["scene_view"] = obs.scene_view.tolist()
    truth = None
    if obs.truth:
        truth = {k: obs.truth.get(k) for k in ("node", "supernode", "scene") if obs.truth.get(k) is not None} or None
    try:
        return core_record(world, s, obs.t, truth, kidnap=bool(obs.truth and obs.truth.get("kidnap")),
                           header=header, extra=extra)
    except KeyError as exc:
        raise PipelineInputError(f"ground truth {truth} does not belong to the map {world.path or world.name or ''}: "
                                 f"{exc.args[0]} (was the recording made in another world?)") from None


def event_of(record: dict, scenes=None) -> dict:
    """A ``semloc localize`` event from a replay record (bring the pipeline's
    detections to another run of the filter). ``scenes``: the map's scene names
    (the record's ``scene`` list is in their order)."""
    ev = {"t": record["t"], "detections": [{k: d[k] for k in ("class", "p", "probs") if k in d}
                                           for d in record.get("detections", [])]}
    if record.get("heading") is not None:
        ev["heading"] = record["heading"]
    if record.get("scene") is not None:
        ev["scene"] = dict(zip(scenes, record["scene"])) if scenes else record["scene"]
    if record.get("truth"):
        ev["truth"] = record["truth"]
    if record.get("kidnap"):
        ev["kidnap"] = True
    return ev


def frame_detections_record(frame, detections) -> dict:
    """One frame's detections as a line of the per-frame detections file (``semloc replay --detections-out``,
    read back by the ``events`` detector): t, stamp_ns, seq and the detections."""
    return {"t": round(float(frame.t), 9), "stamp_ns": int(frame.stamp_ns), "seq": int(frame.seq),
            "detections": [detection_json(d) for d in detections]}
