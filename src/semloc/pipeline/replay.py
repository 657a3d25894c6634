"""Run the pipeline over a recording: what ``semloc replay`` and the demo do.

    result = replay_recording("rec.mcap", world, out="run.jsonl")
    print(format_figures(result.figures))
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from typing import Callable, Optional

from semloc.core import WorldMap, run_figures
from semloc.pipeline.pipeline import FrameResult, Pipeline
from semloc.pipeline.records import event_of, frame_detections_record, step_record
from semloc.pipeline.segment import PipelineConfig


@dataclass
class ReplayResult:
    records: list  # one per observation step (node lists included)
    figures: dict  # docs/model.md §10 + scene accuracy + pipeline counters
    frames: int
    seconds: float
    labels: list = field(default_factory=list)


def frame_count(path: str, topic_prefix: str = "/camera/rgb/image_raw") -> Optional[int]:
    """Number of colour frames in an MCAP recording, from its summary (None if unknown)."""
    try:
        from mcap.reader import make_reader

        with open(path, "rb") as fh:
            summary = make_reader(fh).get_summary()
        if summary is None or summary.statistics is None:
            return None
        counts = summary.statistics.channel_message_counts
        for cid, ch in summary.channels.items():
            if ch.topic.startswith(topic_prefix):
                return int(counts.get(cid, 0))
    except Exception:  # a damaged summary: the progress bar just has no total
        return None
    return None


def replay_recording(path: str, world: WorldMap, recognizer=None, models_dir: Optional[str] = None,
                     semantic: bool = True, config: PipelineConfig = PipelineConfig(), rate: float = 0.0,
                     out: Optional[str] = None, events_out: Optional[str] = None, max_frames: Optional[int] = None,
                     on_frame: Optional[Callable[[FrameResult, object], None]] = None,
                     progress: Optional[Callable] = None, detector=None,
                     detections_out: Optional[str] = None) -> ReplayResult:
    """Replay ``path`` through :class:`Pipeline`; write one record per step to
    ``out``, the detections as a localize event log to ``events_out`` and every
    frame's detections to ``detections_out`` (the ``events`` detector's input).
    ``detector``: the detector backend (see :class:`Pipeline`).
    ``on_frame(result, frame)`` is called for every frame (the demo keeps a
    few frames for its figures); ``progress`` wraps the frame iterator."""
    from semloc.drivers.mcap_replay import MCAPReplayDriver

    pipe = Pipeline(world, recognizer=recognizer, semantic=semantic, config=config, models_dir=models_dir,
                    detector=detector)
    records: list = []
    outs = [open(p, "w", encoding="utf-8") if p else None for p in (out, events_out, detections_out)]
    t0 = time.perf_counter()

    def emit(res: Optional[FrameResult]):
        if res is None or not res.stepped:
            return
        rec = step_record(world, res, header=not records)
        records.append(rec)
        if outs[0]:
            outs[0].write(json.dumps(rec, allow_nan=False, separators=(",", ":")) + "\n")
            outs[0].flush()
        if outs[1]:
            outs[1].write(json.dumps(event_of(rec, world.scenes), separators=(",", ":")) + "\n")
            outs[1].flush()

    try:
        with MCAPReplayDriver(path, rate=rate) as drv:
            drv.open()
            drv.start()
            frames = iter(drv)
            if progress is not None:
                frames = progress(frames, total=frame_count(path))
            for frame in frames:
                res = pipe.process(frame)
                if outs[2]:
                    outs[2].write(json.dumps(frame_detections_record(frame, res.detections),
                                             separators=(",", ":")) + "\n")
                if on_frame is not None:
                    on_frame(res, frame)
                emit(res)
                if max_frames and pipe.frames >= max_frames:
                    break
            emit(pipe.flush())
    finally:
        for fh in outs:
            if fh:
                fh.close()
    secs = time.perf_counter() - t0
    fig = run_figures(records)
    fig["scene_accuracy_frames"] = pipe.scene_accuracy()
    n = pipe.frames
    fig["frames"] = n
    fig["fps"] = n / secs if secs > 0 else None
    fig["dropped_views"] = pipe.segmenter.dropped_views
    fig["detector"] = pipe.detector.name if pipe.detector is not None else None
    return ReplayResult(records, fig, n, secs, pipe.localizer.label_names())
