"""Class maps: a detector's labels (e.g. COCO's 80) to the map's object classes.

A class map is a YAML file (docs/perception.md, "Bring your own detector")::

    semloc_class_map: 1             # format version (optional; only 1 exists)
    names: [person, bicycle, ...]   # the model's labels in output order (optional when the ONNX file has them)
    unknown_classes: error          # a target the map lacks: error (default) or ignore (drop the entry)
    map:                            # detector label -> map class; many-to-one; unlisted labels are ignored
      chair: chair
      dining table: table
      tv: monitor

Several labels mapping to one class add their scores. The shipped maps live
in ``semloc/data/detectors/`` (``class_map_path("coco")``).
"""
from __future__ import annotations

import os
from typing import Optional, Sequence

import numpy as np

from semloc.core.params import closest_name
from semloc.perception.model_io import PerceptionError

__all__ = ["ClassMap", "ClassMapError", "class_map_path", "load_class_map"]

FORMAT = 1


class ClassMapError(PerceptionError):
    """A class map that cannot be used: the message names the file, the entry and what is wrong."""


def class_map_path(name: str) -> str:
    """A class map file: ``name`` itself when it is a file, else a shipped one by name ("coco")."""
    if os.path.isfile(name):
        return name
    from semloc.data import DATA_DIR

    d = os.path.join(DATA_DIR, "detectors")
    path = os.path.join(d, f"{name}.yaml")
    if not os.path.isfile(path):
        shipped = sorted(f[:-5] for f in os.listdir(d) if f.endswith(".yaml")) if os.path.isdir(d) else []
        raise ClassMapError(f"class map {name}: no such file, and no shipped class map of that name "
                            f"(shipped: {', '.join(shipped) or 'none'})")
    return path


def _yaml_load(path: str):
    """YAML with duplicate keys refused (two entries for one label would silently keep the last)."""
    import yaml

    class Loader(yaml.SafeLoader):
        pass

    def mapping(loader, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = loader.construct_object(key_node, deep=deep)
            if key in seen:
                raise ClassMapError(f"class map {path}, line {key_node.start_mark.line + 1}: "
                                    f"{key!r} appears twice")
            seen.add(key)
        return yaml.SafeLoader.construct_mapping(loader, node, deep)

    Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, mapping)
    try:
        with open(path, encoding="utf-8") as fh:
            return yaml.load(fh, Loader=Loader)
    except OSError as exc:
        raise ClassMapError(f"class map {path}: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f", line {mark.line + 1}" if mark is not None else ""
        raise ClassMapError(f"class map {path}{where}: not YAML ({getattr(exc, 'problem', exc)})") from None


class ClassMap:
    """label → map class (many-to-one), the model's label names, and what to do with unknown targets."""

    def __init__(self, mapping: dict, names: Optional[Sequence[str]] = None, unknown_classes: str = "error",
                 path: str = "<class map>"):
        self.path = path
        self.mapping = {str(k): str(v) for k, v in mapping.items()}
        self.names = list(names) if names is not None else None
        self.unknown_classes = unknown_classes
        self.ignored: list = []  # (label, class) entries dropped by for_world (unknown_classes: ignore)

    # ------------------------------------------------------------------ loading
    @classmethod
    def load(cls, name: str) -> "ClassMap":
        path = class_map_path(name)
        doc = _yaml_load(path)
        if not isinstance(doc, dict):
            raise ClassMapError(f"class map {path}: expected a mapping with 'map:' (label: class), "
                                f"got {type(doc).__name__}")
        known = ("semloc_class_map", "names", "unknown_classes", "map")
        for k in doc:
            if k not in known:
                hint = closest_name(str(k), known)
                raise ClassMapError(f"class map {path}: unknown key {k!r}" + (f" (did you mean {hint!r}?)" if hint else "")
                                    + f"; known: {', '.join(known)}")
        version = doc.get("semloc_class_map", FORMAT)
        if version != FORMAT:
            raise ClassMapError(f"class map {path}: format version {version!r} is not supported (this semloc reads "
                                f"semloc_class_map: {FORMAT})")
        mapping = doc.get("map")
        if not isinstance(mapping, dict) or not mapping:
            raise ClassMapError(f"class map {path}: 'map' must be a non-empty mapping of detector label: map class")
        for label, target in mapping.items():
            if not isinstance(target, str) or not target:
                raise ClassMapError(f"class map {path}, map entry {label!r}: the map class must be a name, "
                                    f"got {target!r}")
        names = doc.get("names")
        if names is not None:
            if isinstance(names, dict):  # Ultralytics' {0: person, 1: bicycle, ...}
                names = _names_from_dict(names, f"class map {path}, names")
            if not isinstance(names, list) or not names or not all(isinstance(n, (str, int)) for n in names):
                raise ClassMapError(f"class map {path}: 'names' must be the list of the model's labels in output order")
            names = [str(n) for n in names]
            dup = sorted({n for n in names if names.count(n) > 1})
            if dup:
                raise ClassMapError(f"class map {path}: 'names' lists {dup[0]!r} twice")
        unknown = doc.get("unknown_classes", "error")
        if unknown not in ("error", "ignore"):
            raise ClassMapError(f"class map {path}: unknown_classes must be 'error' or 'ignore', got {unknown!r}")
        return cls(mapping, names, unknown, path)

    # ---------------------------------------------------------------- checking
    def with_names(self, model_names: Optional[Sequence[str]], model: str = "the model") -> "ClassMap":
        """This map with the model's label list settled: the model's own names (ONNX metadata) and the map's
        ``names`` must agree when both exist; one of them must exist; every mapped label must be one."""
        names = self.names
        if model_names is not None:
            model_names = [str(n) for n in model_names]
            if names is not None and names != model_names:
                diff = next((i for i, (a, b) in enumerate(zip(names, model_names)) if a != b), min(len(names), len(model_names)))
                raise ClassMapError(f"class map {self.path}: its names differ from those in {model} at index {diff} "
                                    f"({_at(names, diff)} vs {_at(model_names, diff)}; {len(names)} vs "
                                    f"{len(model_names)} labels)")
            names = model_names
        if names is None:
            raise ClassMapError(f"class map {self.path}: no label names: {model} has no 'names' metadata, so the "
                                f"class map must list them ('names: [...]', the model's labels in output order)")
        for label in self.mapping:
            if label not in names:
                hint = closest_name(label, names)
                raise ClassMapError(f"class map {self.path}, map entry {label!r}: not one of the {len(names)} labels "
                                    f"of {model}" + (f" (did you mean {hint!r}?)" if hint else ""))
        new = ClassMap(self.mapping, names, self.unknown_classes, self.path)
        return new

    def for_world(self, objects: Sequence[str], world: str = "the map") -> "ClassMap":
        """Entries restricted to the map's classes: a target the map lacks is an error naming the file, the
        label, the class and the map's classes (``unknown_classes: ignore``: the entry is dropped)."""
        objects = list(objects)
        keep, ignored = {}, []
        for label, target in self.mapping.items():
            if target in objects:
                keep[label] = target
            elif self.unknown_classes == "ignore":
                ignored.append((label, target))
            else:
                raise ClassMapError(f"class map {self.path}: label {label!r} maps to {target!r}, which is not a class "
                                    f"of {world} ({', '.join(objects)}); fix the entry, remove it, or set "
                                    f"'unknown_classes: ignore'")
        if not keep:
            raise ClassMapError(f"class map {self.path}: no entry maps to a class of {world} ({', '.join(objects)})")
        new = ClassMap(keep, self.names, self.unknown_classes, self.path)
        new.ignored = ignored
        return new

    # ---------------------------------------------------------------- applying
    def matrix(self, classes: Sequence[str]) -> np.ndarray:
        """M[l, c] = 1 when label l (of ``names``) maps to class c: scores @ M sums many-to-one scores."""
        idx = {c: k for k, c in enumerate(classes)}
        M = np.zeros((len(self.names), len(classes)), np.float32)
        for label, target in self.mapping.items():
            if target in idx:
                M[self.names.index(label), idx[target]] = 1.0
        return M

    def target(self, label: str) -> Optional[str]:
        """The map class of one label (None: unlisted, ignored)."""
        return self.mapping.get(label)

    def describe(self) -> dict:
        return {"path": self.path, "entries": dict(self.mapping), "labels": len(self.names) if self.names else None,
                "ignored": [f"{a} -> {b}" for a, b in self.ignored]}


def _at(seq, i):
    return repr(seq[i]) if i < len(seq) else "(none)"


def _names_from_dict(d: dict, what: str) -> list:
    try:
        keys = sorted(int(k) for k in d)
    except (TypeError, ValueError):
        raise ClassMapError(f"{what}: keys must be label indices 0, 1, ...") from None
    if keys != list(range(len(keys))):
        raise ClassMapError(f"{what}: label indices must be 0..{len(keys) - 1} without gaps")
    by = {int(k): v for k, v in d.items()}
    return [str(by[i]) for i in keys]


def load_class_map(name: Optional[str]) -> Optional[ClassMap]:
    return ClassMap.load(name) if name else None
