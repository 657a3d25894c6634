"""Run the pipeline over a recording: what ``semloc replay`` and the demo do.

    result = replay_recording("rec.mcap", world, out="run.jsonl")
    print(format_figures(result.figures))
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from typing import Callable, Optional

from semloc.core import WorldMap, run_figures, time_figures
from semloc.core.metrics import truth_indices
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


def frame_count(path: str) -> Optional[int]:
    """Number of colour frames in a recording (MCAP or bag) from its index (None if unknown: no index,
    a damaged one, or no statistics; the progress bar then has no total)."""
    from semloc.drivers import DriverError, recording_driver

    try:
        drv = recording_driver(path, rate=0)
        drv.open()
    except DriverError:
        return None
    try:
        return drv.frame_count()
    finally:
        drv.close()


def replay_recording(path: str, world: WorldMap, recognizer=None, models_dir: Optional[str] = None,
                     semantic: bool = True, config: PipelineConfig = PipelineConfig(), rate: float = 0.0,
                     out: Optional[str] = None, events_out: Optional[str] = None, max_frames: Optional[int] = None,
                     on_frame: Optional[Callable[[FrameResult, object], None]] = None,
                     progress: Optional[Callable] = None, detector=None,
                     detections_out: Optional[str] = None, start_offset: float = 0.0) -> ReplayResult:
    """Replay ``path`` (an MCAP recording or a ROS 1 bag) through :class:`Pipeline`; write one record per step to
    ``out``, the detections as a localize event log to ``events_out`` and every
    frame's detections to ``detections_out`` (the ``events`` detector's input).
    ``detector``: the detector backend (see :class:`Pipeline`).
    ``on_frame(result, frame)`` is called for every frame (the demo keeps a
    few frames for its figures); ``progress`` wraps the frame iterator;
    ``start_offset``: seconds of the recording to skip.

    The outputs are written beside their targets and renamed over them only
    when the replay has succeeded (docs/reliability.md). A damaged or cut
    recording plays what it holds; ``figures["recording"]`` says what was lost."""
    from contextlib import ExitStack

    from semloc.drivers import recording_driver
    from semloc.util import atomic_output

    pipe = Pipeline(world, recognizer=recognizer, semantic=semantic, config=config, models_dir=models_dir,
                    detector=detector)
    records: list = []
    truths: list = []  # (seq, node, supernode) per frame, for the figures over time (docs/model.md §10)
    t0 = time.perf_counter()
    problems: list = []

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

    with ExitStack() as stack:
        outs = [stack.enter_context(atomic_output(p, "w", flag=f))
                for p, f in ((out, "--out"), (events_out, "--events-out"), (detections_out, "--detections-out"))]
        with recording_driver(path, rate=rate, start_offset=start_offset) as drv:
            drv.start()
            frames = iter(drv)
            if progress is not None:
                frames = progress(frames, total=drv.frame_count())
            for frame in frames:
                res = pipe.process(frame)
                if frame.truth:
                    i, m = truth_indices(world, frame.truth)
                    truths.append((frame.seq, None if i is None else world.node_ids[i],
                                   None if m is None else world.supernode_ids[m]))
                if outs[2]:
                    outs[2].write(json.dumps(frame_detections_record(frame, res.detections),
                                             separators=(",", ":")) + "\n")
                if on_frame is not None:
                    on_frame(res, frame)
                emit(res)
                if max_frames and pipe.frames >= max_frames:
                    break
            emit(pipe.flush())
            problems = list(drv.problems)
    secs = time.perf_counter() - t0
    fig = run_figures(records)
    if truths:
        fig.update(time_figures(records, truths))
    fig["scene_accuracy_frames"] = pipe.scene_accuracy()
    n = pipe.frames
    fig["frames"] = n
    fig["fps"] = n / secs if secs > 0 else None
    fig["dropped_views"] = pipe.segmenter.dropped_views
    fig["recording"] = {"problems": len(problems), "damaged_chunks": sum(p.kind in ("chunk", "record") for p in problems),
                        "bad_frames": sum(p.kind == "frame" for p in problems),
                        "truncated": any(p.kind == "truncated" for p in problems),
                        "offsets": [p.offset for p in problems if p.kind != "frame"][:100]}
    fig["detector"] = pipe.detector.name if pipe.detector is not None else None
    return ReplayResult(records, fig, n, secs, pipe.localizer.label_names())
