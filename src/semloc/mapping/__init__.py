"""Maps from a teleoperated tour (docs/mapping.md, docs/model.md §16): above the pipeline, below the adapters.

* :class:`MapBuilder` — views (or frames with detections and odometry) in, a :class:`semloc.core.WorldMap` out,
  incrementally (the ROS mapping node) or per recording (``semloc map build``);
* :func:`semloc.mapping.tour.build_map` — recordings in, a map out;
* :func:`semloc.mapping.compare.compare_maps` — a built map against the true one.
"""
from semloc.mapping.builder import MapBuilder, MappingConfig, MappingError, View, locate

__all__ = ["MapBuilder", "MappingConfig", "MappingError", "View", "locate"]
