"""Build a :class:`semloc.pipeline.Pipeline` from a node's rosparams.

The model parameters of docs/model.md are private parameters of the node, named as
in :class:`semloc.core.Params` (``~p_stay``, ``~kappa``, ...). A parameter that
is not set keeps the map file's value, or docs/model.md's default when the map
has none: rosparam overrides the map, the map overrides docs/model.md.
"""
from __future__ import annotations

from dataclasses import replace

from semloc.core.params import Params
from semloc.perception.detectors.base import DetectorConfig
from semloc.pipeline.segment import PipelineConfig
from semloc.ros.common import Param, ParamError, table_params

#: recognition_node's: the map (its vocabulary and order), the models and the detector backend
#: (``~detector``, ``~model``, ``~class_map``, ... from semloc.perception.detectors.DetectorConfig).
RECOGNITION_PARAMS = [
    Param("map", "", str, "the map file (YAML, docs/map-format.md); required", path=True),
    Param("models", "", str, "directory of trained recognizers (default: the models shipped with semloc); with "
                             "another ~detector than svm only its scene model is used", path=True),
] + [replace(q, path=q.name == "model")  # a file: relative to the caller's directory (class_map may be a name)
       for q in table_params(DetectorConfig, inherit=False) if q.name != "events"]  # events: a file, semloc replay
#: localization_node's: the map, the models it checks the map against, and every model parameter (``~NAME``).
PIPELINE_PARAMS = [
    Param("map", "", str, "the map file (YAML, docs/map-format.md); required", path=True),
    Param("models", "", str, "if set, check at start that these trained recognizers cover the map's "
                             "vocabulary (what recognition_node will report); localization needs none of them "
                             "but their co-occurrence with ~pipeline/scene_context room (default: the shipped "
                             "models')",
          path=True),
    Param("semantic", True, bool, "fuse scene recognition in (docs/model.md §9); false = the plain HMM"),
] + table_params(Params)

#: How frames become filter steps (``~pipeline/NAME``, semloc.pipeline.PipelineConfig).
CONFIG_PARAMS = table_params(PipelineConfig, prefix="pipeline/", inherit=False)


def model_overrides(p: dict) -> dict:
    return {k: p[k] for k in Params.names() if p.get(k) is not None}


def config_of(p: dict) -> PipelineConfig:
    return PipelineConfig().updated({k: p["pipeline/" + k] for k in PipelineConfig.names()
                                     if p.get("pipeline/" + k) is not None})


def make_pipeline(p: dict, need_recognizer: bool = False):
    """The pipeline of the node's ``~map``, ``~models`` and model parameters."""
    from semloc.core import MapError, load_map
    from semloc.pipeline import Pipeline

    if not p["map"]:
        raise ParamError("parameter ~map is required (the map file, e.g. worlds/<name>.yaml)")
    try:
        world = load_map(p["map"])
    except FileNotFoundError:
        raise ParamError(f"parameter ~map={p['map']!r}: no such file") from None
    except MapError as exc:
        raise ParamError(f"parameter ~map={p['map']!r}: {exc}") from None
    params = world.params.updated(model_overrides(p))
    if need_recognizer:
        from semloc.perception import ModelError
        from semloc.perception.detectors import ClassMapError

        detector = detector_of(p)
        try:
            return Pipeline(world, params=params, semantic=p.get("semantic", True), models_dir=p["models"] or None,
                            detector=detector)
        except FileNotFoundError as exc:
            raise ParamError(f"parameter ~models={p['models']!r}: {exc}") from None
        except ClassMapError as exc:
            raise ParamError(f"parameter ~class_map={p.get('class_map', '')!r}: {exc}") from None
        except ModelError as exc:
            raise ParamError(f"parameter ~models={p['models']!r}: {exc}") from None
    if p.get("models"):
        from semloc.perception import ModelError, Recognizer

        try:
            Recognizer.load(p["models"]).check_vocabulary(world.objects, world.scenes)
        except ModelError as exc:
            raise ParamError(f"parameter ~models={p['models']!r}: {exc}") from None

    from semloc.perception import PerceptionError

    try:
        return Pipeline(world, params=params, semantic=p["semantic"], config=config_of(p), load_models=False,
                        models_dir=p.get("models") or None)
    except (FileNotFoundError, PerceptionError) as exc:  # ~pipeline/scene_context room reads the co-occurrence
        raise ParamError(f"parameter ~models={p.get('models', '')!r}: {exc}") from None


def detector_of(p: dict):
    """The detector backend of the node's ``~detector``, ``~model``, ``~class_map``, ... (None: the svm of ~models)."""
    from semloc.perception import PerceptionError
    from semloc.perception.detectors import detector_from_config

    cfg = DetectorConfig().updated({k: p[k] for k in DetectorConfig.names() if p.get(k) is not None})
    if cfg.detector == "events":
        raise ParamError("parameter ~detector='events': that backend reads a file of detections (semloc replay "
                         "--detector events); on ROS use ~detector:=topic")
    if cfg.detector == "svm" and not cfg.changed():
        return None
    try:
        return detector_from_config(cfg, p.get("models") or None)
    except PerceptionError as exc:
        raise ParamError(f"parameter ~detector={cfg.detector!r}: {exc}") from None
