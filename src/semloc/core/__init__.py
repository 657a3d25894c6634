"""semloc.core — the math of docs/model.md on numpy/scipy. No ROS, no I/O beyond map files.

===============================  ===========================================
docs/model.md                         here
===============================  ===========================================
§1 the map                       :mod:`semloc.core.maps` (load_map, save_map)
§2 transitions a_ji              :func:`semloc.core.model.build_transitions`
§3 GUC                           :func:`semloc.core.model.guc`, ``guc_weights``
§4 observation likelihood        :func:`semloc.core.model.observation_likelihood`
§5 node filter (Eq. 1)           :meth:`SemanticLocalizer.step`
§6 abstraction (Eq. 2)           :func:`semloc.core.model.abstract`
§7 scene reclassification (3, 4) :func:`semloc.core.scene.reclassify`
§8 scene assignment              :meth:`SemanticLocalizer._assign`
§9 fusion (Eq. 5), propagation   :func:`semloc.core.model.fuse`, ``propagate``
§10 run figures                  :mod:`semloc.core.metrics`
§13 external evidence            ``SemanticLocalizer.step(level_evidence=...)``, ``check_evidence``
§15 metric pose, pose → prior    :func:`semloc.core.pose.metric_pose`, ``position_prior``
§17 camera geometry             :mod:`semloc.core.geometry` (backproject, camera_to_world, ...)
===============================  ===========================================
"""
from semloc.core.detection import SUM_TOL, Detection, ProbabilityError, check_distribution, check_probability
from semloc.core.errors import CoreError
from semloc.core.events import Event, EventError, parse_event
from semloc.core.filter import LevelEstimate, SemanticLocalizer, StepResult
from semloc.core.maps import MapError, WorldMap, load_map, parse_map, save_map
from semloc.core.metrics import format_figures, run_figures, step_record, time_figures
from semloc.core.params import ParamError, Params, ParamSpec, ParamTable
from semloc.core.pose import MetricPose, metric_pose, position_prior, room_outlines

__all__ = ["CoreError", "Detection", "Event", "EventError", "LevelEstimate", "MapError", "MetricPose", "ParamError",
           "ParamSpec", "ParamTable", "Params", "ProbabilityError", "SUM_TOL", "SemanticLocalizer", "StepResult", "WorldMap",
           "check_distribution", "check_probability", "format_figures", "load_map", "metric_pose", "parse_event",
           "parse_map", "position_prior", "room_outlines", "run_figures", "save_map", "step_record",
           "time_figures"]
