"""Build a :class:`semloc.pipeline.Pipeline` from a node's rosparams.

The model parameters of docs/model.md are private parameters of the node, named as
in :class:`semloc.core.Params` (``~p_stay``, ``~kappa``, ...). A parameter that
is not set keeps the map file's value, or docs/model.md's default when the map
has none: rosparam overrides the map, the map overrides docs/model.md.
"""
from __future__ import annotations

from semloc.ros.common import Param, ParamError

_MODEL_HELP = {
    "p_stay": "docs/model.md §2: probability of staying at a node (0.2)",
    "kappa": "docs/model.md §3: GUC concentration κ (2.0)",
    "eps_guc": "docs/model.md §3: GUC floor ε_g (0.05)",
    "eps_obs": "docs/model.md §4: observation floor ε_o (0.05)",
    "alpha": "docs/model.md §5: kidnap-recovery mixing α, 0 = off (0.0)",
    "tau_assign": "docs/model.md §8: supernode probability needed to buffer scenes τ_a (0.5)",
    "n_assign": "docs/model.md §8: scene vectors needed to assign a label n_a (10)",
    "feedback": "docs/model.md §9: use P(s^G) as the next prior (false)",
    "multi_object": 'docs/model.md §4: "single" (most confident detection) or "product" ("single")',
    "derive_bearing": "docs/model.md §3: derive a missing β_ji from node headings (false)",
    "tie_tol": "docs/model.md §6, §10: states within this of the maximum are a tie (1e-9)",
}
_MODEL_TYPES = {"n_assign": int, "feedback": bool, "derive_bearing": bool, "multi_object": str}

#: recognition_node's: the map (its vocabulary and order) and the models.
RECOGNITION_PARAMS = [
    Param("map", "", str, "the map file (YAML, docs/map-format.md); required"),
    Param("models", "", str, "directory of trained recognizers (default: the models shipped with semloc)"),
]
#: localization_node's: the map, the models it checks the map against, and every docs/model.md parameter.
PIPELINE_PARAMS = [
    Param("map", "", str, "the map file (YAML, docs/map-format.md); required"),
    Param("models", "", str, "if set, check at start that these trained recognizers cover the map's "
                             "vocabulary (what recognition_node will report); localization itself needs no model"),
    Param("semantic", True, bool, "fuse scene recognition in (docs/model.md §9); false = the plain HMM"),
] + [Param(name, None, _MODEL_TYPES.get(name, float), help) for name, help in _MODEL_HELP.items()]


_CONFIG_HELP = {
    "step_policy": 'docs/pipeline.md: "view" (one step per view of an object) or "frame" (one per message) ("view")',
    "min_detection_p": "docs/pipeline.md: detections below this confidence neither open nor extend a view (0.5)",
    "view_gap_s": "docs/pipeline.md: a view ends when its class has not been seen for this long, s (0.3)",
    "min_view_frames": "docs/pipeline.md: a view seen in fewer frames is spurious and dropped (3)",
    "max_view_s": "docs/pipeline.md: a longer view is cut into several steps, s (6.0)",
    "secondary_fraction": "docs/pipeline.md: another class in this fraction of a view's frames is a secondary detection (0.5)",
}
_CONFIG_TYPES = {"step_policy": str, "min_view_frames": int}

#: How frames become filter steps (semloc.pipeline.PipelineConfig); unset = the pipeline's default.
CONFIG_PARAMS = [Param(name, None, _CONFIG_TYPES.get(name, float), help) for name, help in _CONFIG_HELP.items()]


def model_overrides(p: dict) -> dict:
    from semloc.core import Params

    return {k: p[k] for k in Params.names() if p.get(k) is not None}


def make_pipeline(p: dict, need_recognizer: bool = False):
    """The pipeline of the node's ``~map``, ``~models`` and model parameters."""
    from semloc.core import MapError, ParamError as CoreParamError, load_map
    from semloc.pipeline import Pipeline

    if not p["map"]:
        raise ParamError("parameter ~map is required (the map file, e.g. worlds/<name>.yaml)")
    try:
        world = load_map(p["map"])
    except FileNotFoundError:
        raise ParamError(f"parameter ~map={p['map']!r}: no such file") from None
    except MapError as exc:
        raise ParamError(f"parameter ~map={p['map']!r}: {exc}") from None
    try:
        params = world.params.updated(model_overrides(p))
    except CoreParamError as exc:
        raise ParamError(str(exc)) from None
    if need_recognizer:
        from semloc.perception import ModelError

        try:
            return Pipeline(world, params=params, semantic=p.get("semantic", True), models_dir=p["models"] or None)
        except FileNotFoundError as exc:
            raise ParamError(f"parameter ~models={p['models']!r}: {exc}") from None
        except ModelError as exc:
            raise ParamError(f"parameter ~models={p['models']!r}: {exc}") from None
    from semloc.pipeline import PipelineConfig

    if p.get("models"):
        from semloc.perception import ModelError, Recognizer

        try:
            Recognizer.load(p["models"]).check_vocabulary(world.objects, world.scenes)
        except ModelError as exc:
            raise ParamError(f"parameter ~models={p['models']!r}: {exc}") from None

    try:
        config = PipelineConfig().updated({k: p[k] for k in PipelineConfig.names() if p.get(k) is not None})
    except (ValueError, TypeError) as exc:
        raise ParamError(f"pipeline setting: {exc}") from None
    return Pipeline(world, params=params, semantic=p["semantic"], config=config, load_models=False)


def world_with_labels(pipeline):
    """The pipeline's map with the scene labels learned so far."""
    return pipeline.world_with_labels()
