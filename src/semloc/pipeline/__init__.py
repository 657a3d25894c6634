"""semloc.pipeline — frames in, typed results out, with no ROS (layer 4).

Joins the drivers' frames, the recognizers of :mod:`semloc.perception` and
the filter of :mod:`semloc.core`. See :class:`Pipeline` and docs/pipeline.md.
"""
from semloc.pipeline.pipeline import FrameResult, Pipeline, PipelineError, PipelineInputError, SemanticPose
from semloc.pipeline.records import event_of, step_record
from semloc.pipeline.segment import Observation, PipelineConfig, ViewSegmenter

__all__ = ["FrameResult", "Observation", "Pipeline", "PipelineConfig", "PipelineError", "PipelineInputError",
           "SemanticPose", "ViewSegmenter", "event_of", "step_record"]
