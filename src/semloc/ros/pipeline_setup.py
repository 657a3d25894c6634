"""Build a :class:`semloc.pipeline.Pipeline` from a node's rosparams.

The model parameters of docs/model.md are private parameters of the node, named as
in :class:`semloc.core.Params` (``~p_stay``, ``~kappa``, ...). A parameter that
is not set keeps the map file's value, or docs/model.md's default when the map
has none: rosparam overrides the map, the map overrides docs/model.md.
"""
from __future__ import annotations

from semloc.core.params import Params
from semloc.pipeline.segment import PipelineConfig
from semloc.ros.common import Param, ParamError, table_params

#: recognition_node's: the map (its vocabulary and order) and the models.
RECOGNITION_PARAMS = [
    Param("map", "", str, "the map file (YAML, docs/map-format.md); required", path=True),
    Param("models", "", str, "directory of trained recognizers (default: the models shipped with semloc)", path=True),
]
#: localization_node's: the map, the models it checks the map against, and every model parameter (``~NAME``).
PIPELINE_PARAMS = [
    Param("map", "", str, "the map file (YAML, docs/map-format.md); required", path=True),
    Param("models", "", str, "if set, check at start that these trained recognizers cover the map's "
                             "vocabulary (what recognition_node will report); localization itself needs no model",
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

        try:
            return Pipeline(world, params=params, semantic=p.get("semantic", True), models_dir=p["models"] or None)
        except FileNotFoundError as exc:
            raise ParamError(f"parameter ~models={p['models']!r}: {exc}") from None
        except ModelError as exc:
            raise ParamError(f"parameter ~models={p['models']!r}: {exc}") from None
    if p.get("models"):
        from semloc.perception import ModelError, Recognizer

        try:
            Recognizer.load(p["models"]).check_vocabulary(world.objects, world.scenes)
        except ModelError as exc:
            raise ParamError(f"parameter ~models={p['models']!r}: {exc}") from None

    return Pipeline(world, params=params, semantic=p["semantic"], config=config_of(p), load_models=False)
