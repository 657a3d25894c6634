"""semloc.perception — object and scene recognizers (layer 2: OpenCV, scikit-learn).

* :class:`Recognizer` — ``Recognizer.load(models_dir=None)`` (None: the
  shipped default models), ``check_vocabulary(objects, scenes)``,
  ``for_world(objects, scenes)``, ``recognize(color, depth, intrinsics) ->
  Recognition``.
* :class:`Recognition` — the output; its detections are :class:`semloc.core.Detection`.
* :class:`ModelError` — not a model file, wrong format version, corrupt
  file, or a vocabulary that does not match the map (a :class:`PerceptionError`,
  the layer's error type).
* :mod:`semloc.perception.detectors` — the detector backends (``svm``, ``onnx``,
  ``topic``, ``events``) behind one interface, ``make_detector(name, **options)``,
  class maps; a Recognizer is a detector + the scene model
  (``Recognizer.load(models_dir, detector=...)``).
* :mod:`semloc.perception.training` — training and evaluation from labelled
  frames (``semloc train``).

Scene reclassification uses :func:`semloc.core.scene.reclassify` and
:func:`semloc.core.scene.cooccurrence` (docs/model.md §7); see docs/perception.md.
"""
from semloc.perception.model_io import FORMAT_VERSION, ModelError, PerceptionError
from semloc.perception.recognizer import (BACKGROUND, Recognition, Recognizer, default_models_dir,
                                          load_recognizer)

__all__ = ["BACKGROUND", "FORMAT_VERSION", "ModelError", "PerceptionError", "Recognition", "Recognizer",
           "default_models_dir", "load_recognizer"]
