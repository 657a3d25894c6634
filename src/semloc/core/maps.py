"""The hierarchical map (docs/model.md §1): load, validate, save.

A map file is YAML (format documented in docs/map-format.md)::

    semloc_map: 1                # 2 when positions or extents are used
    objects: [door, chair, table]
    scenes: [laboratory, garage, classroom]
    supernodes:
      - {id: lab, scene: laboratory, parent: floor0}
    nodes:
      - {id: 0, supernode: lab, object: chair, kind: object, heading: 1.57}
    edges:
      - {from: 0, to: 1, bearing: 0.5, bearing_back: -2.6}
    params: {p_stay: 0.2}

Every rule of docs/model.md §1 is checked at load; a violation raises
:class:`MapError` naming the entry and its line in the file.

Format 2 adds an optional layout: ``position: [x, y]`` on nodes (metres, in
the top-level ``frame``, default ``map``; all nodes or none) and ``extent:
[xmin, ymin, xmax, ymax]`` on supernodes (room rectangles; all or none; only
with positions). Files without them are written as format 1, so older
readers still load them; both versions are read.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, replace
from typing import Any, Hashable, Optional, Sequence

import numpy as np
import yaml

from semloc.core.errors import CoreError
from semloc.core.params import ParamError, Params
from semloc.util import atomic_write

FORMAT_VERSION = 2  # the newest format written (only when a map uses its fields)
READ_VERSIONS = (1, 2)
V2_FIELDS = "frame, nodes[].position, supernodes[].extent"
KINDS = ("object", "door")
DEFAULT_FRAME = "map"
EXTENT_MARGIN = 1.0  # m: a node may lie this far outside its supernode's extent (doors sit in walls)


class MapError(CoreError):
    """A map that breaks docs/model.md §1; the message names the entry (and line)."""


@dataclass(frozen=True)
class Node:
    id: Hashable
    supernode: Hashable
    object: str
    kind: str = "object"
    heading: Optional[float] = None
    line: Optional[int] = None
    position: Optional[tuple[float, float]] = None  # (x, y) metres in the map's frame


@dataclass(frozen=True)
class Supernode:
    id: Hashable
    scene: Optional[str] = None  # preset label; None = learned on first visit (§8)
    parent: Optional[Hashable] = None
    line: Optional[int] = None
    extent: Optional[tuple[float, float, float, float]] = None  # room rectangle (xmin, ymin, xmax, ymax), metres


@dataclass(frozen=True)
class Group:
    """An entity of level >= 2 (floor, building, ...)."""

    id: Hashable
    parent: Optional[Hashable] = None
    line: Optional[int] = None


@dataclass(frozen=True)
class Edge:
    a: Hashable
    b: Hashable
    bearing: Optional[float] = None  # expected heading change a -> b (β_ab)
    bearing_back: Optional[float] = None  # expected heading change b -> a (β_ba)
    line: Optional[int] = None


@dataclass
class Level:
    """One level of the hierarchy. ``of_node[i]`` is the index, at this level,
    of node i's ancestor; ``parent[k]`` the index of entity k's parent at the
    next level up (None at the top)."""

    name: str
    ids: list
    of_node: np.ndarray
    parent: Optional[np.ndarray] = None


@dataclass
class WorldMap:
    objects: list[str]
    scenes: list[str]
    supernodes: list[Supernode]
    nodes: list[Node]
    edges: list[Edge]
    groups: list[Group] = field(default_factory=list)
    params: Params = field(default_factory=Params)
    level_names: list[str] = field(default_factory=list)
    path: Optional[str] = None
    name: Optional[str] = None
    frame: str = DEFAULT_FRAME  # the frame of node positions and supernode extents

    def __post_init__(self):
        self.node_ids = [n.id for n in self.nodes]
        self.supernode_ids = [s.id for s in self.supernodes]
        self.node_index = {n.id: i for i, n in enumerate(self.nodes)}
        self.supernode_index = {s.id: m for m, s in enumerate(self.supernodes)}
        self.object_index = {c: k for k, c in enumerate(self.objects)}
        self.scene_index = {c: k for k, c in enumerate(self.scenes)}
        self.node_supernode = np.array([self.supernode_index[n.supernode] for n in self.nodes], dtype=np.int64)
        self.node_class = np.array([self.object_index[n.object] for n in self.nodes], dtype=np.int64)
        self.levels = self._build_levels()

    # --- sizes -----------------------------------------------------------
    @property
    def N(self) -> int:
        return len(self.nodes)

    @property
    def M(self) -> int:
        return len(self.supernodes)

    @property
    def K(self) -> int:
        return len(self.scenes)

    @property
    def C(self) -> int:
        return len(self.objects)

    # --- lookups ---------------------------------------------------------
    def find_node(self, node_id) -> int:
        """Index of a node id (int/str tolerant: ``3`` finds ``"3"`` and back)."""
        return _lookup(self.node_index, node_id, "node")

    def find_supernode(self, sid) -> int:
        return _lookup(self.supernode_index, sid, "supernode")

    @property
    def has_positions(self) -> bool:
        return bool(self.nodes) and self.nodes[0].position is not None

    def positions(self) -> Optional[np.ndarray]:
        """Node positions as an (N, 2) float array in :attr:`frame` (row i = node i), or None for a map
        without a layout."""
        if not self.has_positions:
            return None
        return np.array([n.position for n in self.nodes], dtype=np.float64)

    def extents(self) -> Optional[np.ndarray]:
        """Supernode extents as an (M, 4) array (xmin, ymin, xmax, ymax), or None when the map has none."""
        if not self.supernodes or self.supernodes[0].extent is None:
            return None
        return np.array([s.extent for s in self.supernodes], dtype=np.float64)

    def uses_layout(self) -> bool:
        """Whether the map uses format-2 fields (positions, extents or a frame other than ``map``)."""
        return self.has_positions or self.extents() is not None or self.frame != DEFAULT_FRAME

    def preset_labels(self) -> list[Optional[int]]:
        """Scene index of each supernode's preset label, None where unlabelled."""
        return [None if s.scene is None else self.scene_index[s.scene] for s in self.supernodes]

    def supernode_edges(self) -> list[tuple]:
        """Level-1 edges (supernode a, supernode b, door node id), docs/model.md §1."""
        out = set()
        for e in self.edges:
            na, nb = self.nodes[self.node_index[e.a]], self.nodes[self.node_index[e.b]]
            if na.supernode == nb.supernode:
                continue
            for door in (na, nb):
                if door.kind == "door":
                    a, b = sorted((na.supernode, nb.supernode), key=str)
                    out.add((a, b, door.id))
        return sorted(out, key=lambda x: tuple(map(str, x)))

    def with_labels(self, labels: Sequence[Optional[str]]) -> "WorldMap":
        """A copy whose supernodes carry ``labels`` (scene names or None)."""
        sups = [replace(s, scene=lab if lab is not None else s.scene) for s, lab in zip(self.supernodes, labels)]
        return replace(self, supernodes=sups)

    def _build_levels(self) -> list[Level]:
        names = list(self.level_names)
        levels = [Level("node", list(self.node_ids), np.arange(self.N, dtype=np.int64))]
        levels.append(Level("supernode", list(self.supernode_ids), self.node_supernode.copy()))
        # Levels >= 2 follow parent links from the supernodes up.
        group_by_id = {g.id: g for g in self.groups}
        current = list(self.supernodes)
        while current and current[0].parent is not None:
            ids: list = []
            for ent in current:
                if ent.parent not in ids:
                    ids.append(ent.parent)
            index = {gid: k for k, gid in enumerate(ids)}
            parent_of_prev = np.array([index[ent.parent] for ent in current], dtype=np.int64)
            levels[-1].parent = parent_of_prev
            levels.append(Level(f"level{len(levels)}", ids, parent_of_prev[levels[-1].of_node]))
            current = [group_by_id.get(gid, Group(gid)) for gid in ids]
        for lv, name in zip(levels, names):
            lv.name = name
        return levels


def _lookup(index: dict, key, what: str) -> int:
    if key in index and not isinstance(key, bool):
        return index[key]
    alt = {str(k): v for k, v in index.items()}
    if str(key) in alt:
        return alt[str(key)]
    raise KeyError(f"unknown {what} id {key!r}")


# --------------------------------------------------------------------------
# Loading
# --------------------------------------------------------------------------
class _LineDict(dict):
    line: Optional[int] = None


class _Loader(yaml.SafeLoader):
    """SafeLoader whose mappings remember the line they start on (1-based)."""


def _construct_mapping(loader, node, deep=False):
    loader.flatten_mapping(node)
    d = _LineDict()
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in d:
            raise MapError(f"line {key_node.start_mark.line + 1}: duplicate key {key!r}")
        d[key] = loader.construct_object(value_node, deep=deep)
    d.line = node.start_mark.line + 1
    return d


_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def _where(entry, what: str) -> str:
    line = getattr(entry, "line", None)
    return f"{what} (line {line})" if line else what


def _is_id(v) -> bool:
    return (isinstance(v, int) and not isinstance(v, bool)) or (isinstance(v, str) and v != "")


def _number(v, where: str, name: str) -> Optional[float]:
    if v is None:
        return None
    if not _finite(v):
        raise MapError(f"{where}: {name} must be a finite number (radians), got {v!r}")
    return float(v)


def _finite(v) -> bool:
    return not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(float(v))


def _coords(v, n: int, where: str, what: str, form: str) -> tuple:
    """A list of ``n`` finite numbers (metres) as a tuple of floats, or MapError naming the entry."""
    if not isinstance(v, (list, tuple)) or len(v) != n or not all(_finite(x) for x in v):
        raise MapError(f"{where}: {what} must be {form} ({n} finite numbers, metres), got {v!r}")
    return tuple(float(x) for x in v)


def _frame_id(v, source: str) -> str:
    if not isinstance(v, str) or not v or v != v.strip() or any(c.isspace() for c in v) or v.startswith("/"):
        raise MapError(f"{source}: 'frame' must be a tf frame name (non-empty, no spaces, no leading '/'), got {v!r}")
    return v


def _all_or_none(entries: list, have: list, what: str, key: str, source: str):
    """Every entry has ``key`` or none has: the error names the first entry without it."""
    if any(have) and not all(have):
        first = next(e for e, h in zip(entries, have) if h)
        lone = next(e for e, h in zip(entries, have) if not h)
        raise MapError(f"{_where(lone, f'{source}: {what} {lone.id!r}')}: has no {key} while {what} {first.id!r}"
                       f"{f' (line {first.line})' if first.line else ''} has one; give every {what} a {key} or none")


def _check_keys(entry: dict, allowed: set, where: str):
    extra = sorted(set(entry) - allowed, key=str)
    if extra:
        raise MapError(f"{where}: unknown key(s) {', '.join(map(str, extra))}; allowed: {', '.join(sorted(allowed))}")


def _vocabulary(doc: dict, key: str, source: str) -> list[str]:
    vocab = doc.get(key)
    if not isinstance(vocab, list) or not vocab:
        raise MapError(f"{source}: '{key}' must be a non-empty list of names")
    for v in vocab:
        if not isinstance(v, str) or not v:
            raise MapError(f"{source}: '{key}' entry {v!r} is not a name")
    dup = sorted({v for v in vocab if vocab.count(v) > 1})
    if dup:
        raise MapError(f"{source}: '{key}' lists {', '.join(dup)} more than once")
    return list(vocab)


def parse_map(doc: Any, source: str = "<map>") -> WorldMap:
    """Build and validate a :class:`WorldMap` from a parsed YAML document."""
    if not isinstance(doc, dict):
        raise MapError(f"{source}: a map file is a YAML mapping with semloc_map, objects, scenes, supernodes, nodes, edges")
    _check_keys(doc, {"semloc_map", "name", "objects", "scenes", "supernodes", "groups", "nodes", "edges", "params",
                      "levels", "frame"}, source)
    version = doc.get("semloc_map")
    if isinstance(version, bool) or version not in READ_VERSIONS:
        raise MapError(f"{source}: 'semloc_map: 1' or 'semloc_map: 2' (the format version) is required, got {version!r}"
                       f"{' (a newer semloc wrote it?)' if isinstance(version, int) and not isinstance(version, bool) and version > FORMAT_VERSION else ''}")

    def v2(where: str, field: str):
        if version < 2:
            raise MapError(f"{where}: '{field}' is a format-2 field; the file says 'semloc_map: {version}' "
                           f"(write 'semloc_map: 2' to use {V2_FIELDS})")

    frame = DEFAULT_FRAME
    if "frame" in doc:
        v2(source, "frame")
        frame = _frame_id(doc["frame"], source)
    objects = _vocabulary(doc, "objects", source)
    scenes = _vocabulary(doc, "scenes", source)

    def entries(key: str, required: bool = True) -> list:
        lst = doc.get(key, [] if not required else None)
        if lst is None:
            lst = []
        if not isinstance(lst, list) or (required and not lst):
            raise MapError(f"{source}: '{key}' must be a non-empty list")
        for k, e in enumerate(lst):
            if not isinstance(e, dict):
                raise MapError(f"{source}: {key}[{k}] must be a mapping, got {e!r}")
        return lst

    # Supernodes (level 1).
    supernodes: list[Supernode] = []
    seen: dict = {}
    for k, e in enumerate(entries("supernodes")):
        where = _where(e, f"{source}: supernodes[{k}]")
        _check_keys(e, {"id", "scene", "parent", "name", "extent"}, where)
        sid = e.get("id")
        if not _is_id(sid):
            raise MapError(f"{where}: 'id' must be an integer or a non-empty string, got {sid!r}")
        if sid in seen:
            raise MapError(f"{where}: duplicate supernode id {sid!r} (first at line {seen[sid]})")
        seen[sid] = getattr(e, "line", None)
        scene = e.get("scene")
        if scene is not None and scene not in scenes:
            raise MapError(f"{where}: scene {scene!r} of supernode {sid!r} is not in the scene vocabulary {scenes}")
        parent = e.get("parent")
        if parent is not None and not _is_id(parent):
            raise MapError(f"{where}: parent {parent!r} of supernode {sid!r} is not an id")
        extent = None
        if "extent" in e:
            v2(where, "extent")
            extent = _coords(e["extent"], 4, where, f"extent of supernode {sid!r}", "[xmin, ymin, xmax, ymax]")
            if not (extent[0] < extent[2] and extent[1] < extent[3]):
                raise MapError(f"{where}: extent of supernode {sid!r} must have xmin < xmax and ymin < ymax, "
                               f"got {list(e['extent'])!r}")
        supernodes.append(Supernode(sid, scene, parent, getattr(e, "line", None), extent))

    # Groups (levels >= 2): explicit entries, plus every parent named.
    groups: list[Group] = []
    gseen: dict = {}
    for k, e in enumerate(entries("groups", required=False)):
        where = _where(e, f"{source}: groups[{k}]")
        _check_keys(e, {"id", "parent", "name"}, where)
        gid = e.get("id")
        if not _is_id(gid):
            raise MapError(f"{where}: 'id' must be an integer or a non-empty string, got {gid!r}")
        if gid in gseen or gid in seen:
            raise MapError(f"{where}: duplicate id {gid!r}")
        gseen[gid] = True
        groups.append(Group(gid, e.get("parent"), getattr(e, "line", None)))
    _check_chains(supernodes, groups, source)

    # Nodes (level 0).
    nodes: list[Node] = []
    nseen: dict = {}
    for k, e in enumerate(entries("nodes")):
        where = _where(e, f"{source}: nodes[{k}]")
        _check_keys(e, {"id", "supernode", "object", "kind", "heading", "name", "position"}, where)
        nid = e.get("id")
        if not _is_id(nid):
            raise MapError(f"{where}: 'id' must be an integer or a non-empty string, got {nid!r}")
        if nid in nseen:
            raise MapError(f"{where}: duplicate node id {nid!r} (first at line {nseen[nid]})")
        nseen[nid] = getattr(e, "line", None)
        sup = e.get("supernode")
        if sup not in seen:
            raise MapError(f"{where}: node {nid!r} names unknown supernode {sup!r}")
        kind = e.get("kind", "door" if e.get("object") == "door" else "object")
        if kind not in KINDS:
            raise MapError(f"{where}: node {nid!r} has kind {kind!r}; kinds are {', '.join(KINDS)}")
        obj = e.get("object", "door" if kind == "door" else None)
        if obj not in objects:
            raise MapError(f"{where}: object class {obj!r} of node {nid!r} is not in the object vocabulary {objects}")
        heading = _number(e.get("heading"), where, "heading")
        position = None
        if "position" in e:
            v2(where, "position")
            position = _coords(e["position"], 2, where, f"position of node {nid!r}", "[x, y]")
        nodes.append(Node(nid, sup, obj, kind, heading, getattr(e, "line", None), position))

    used = {n.supernode for n in nodes}
    for s in supernodes:
        if s.id not in used:
            raise MapError(f"{_where(s, f'{source}: supernode {s.id!r}')}: empty supernode (no node belongs to it)")

    # Layout: positions on all nodes or none; extents on all supernodes or none, and only with positions.
    _all_or_none(nodes, [n.position is not None for n in nodes], "node", "position", source)
    _all_or_none(supernodes, [s.extent is not None for s in supernodes], "supernode", "extent", source)
    if supernodes[0].extent is not None:
        if nodes[0].position is None:
            s0 = supernodes[0]
            raise MapError(f"{_where(s0, f'{source}: supernode {s0.id!r}')}: extents need node positions "
                           "(give every node a position: [x, y])")
        ext = {s.id: s.extent for s in supernodes}
        for n in nodes:
            x0, y0, x1, y1 = ext[n.supernode]
            x, y = n.position
            out = math.hypot(max(x0 - x, 0.0, x - x1), max(y0 - y, 0.0, y - y1))
            if out > EXTENT_MARGIN:
                raise MapError(f"{_where(n, f'{source}: node {n.id!r}')}: position [{x:g}, {y:g}] lies {out:.2f} m "
                               f"outside the extent of its supernode {n.supernode!r} [{x0:g}, {y0:g}, {x1:g}, {y1:g}] "
                               f"(at most {EXTENT_MARGIN:g} m: a door sits in a wall)")

    # Edges.
    edges: list[Edge] = []
    eseen: dict = {}
    for k, e in enumerate(entries("edges", required=False)):
        where = _where(e, f"{source}: edges[{k}]")
        _check_keys(e, {"from", "to", "bearing", "bearing_back"}, where)
        a, b = e.get("from"), e.get("to")
        for end, v in (("from", a), ("to", b)):
            if v not in nseen:
                raise MapError(f"{where}: dangling edge: '{end}' names unknown node {v!r}")
        if a == b:
            raise MapError(f"{where}: edge from node {a!r} to itself (staying is p_stay, not an edge)")
        key = frozenset((a, b))
        if key in eseen:
            raise MapError(f"{where}: duplicate edge {a!r}–{b!r} (first at line {eseen[key]})")
        eseen[key] = getattr(e, "line", None)
        edges.append(Edge(a, b, _number(e.get("bearing"), where, "bearing"), _number(e.get("bearing_back"), where, "bearing_back"), getattr(e, "line", None)))

    # A door must join something: a neighbour in another supernode.
    sup_of = {n.id: n.supernode for n in nodes}
    joins = {n.id: False for n in nodes if n.kind == "door"}
    for e in edges:
        if sup_of[e.a] != sup_of[e.b]:
            for d in (e.a, e.b):
                if d in joins:
                    joins[d] = True
    for n in nodes:
        if n.kind == "door" and not joins[n.id]:
            raise MapError(f"{_where(n, f'{source}: node {n.id!r}')}: door joins nothing (no edge to a node of another supernode)")

    params_doc = doc.get("params") or {}
    if not isinstance(params_doc, dict):
        raise MapError(f"{source}: 'params' must be a mapping")
    try:
        params = Params().updated(dict(params_doc))
    except ParamError as exc:
        raise MapError(f"{_where(params_doc, f'{source}: params')}: {exc}") from None

    level_names = doc.get("levels") or []
    if not isinstance(level_names, list) or not all(isinstance(x, str) for x in level_names):
        raise MapError(f"{source}: 'levels' must be a list of level names (node, room, floor, ...)")

    return WorldMap(objects, scenes, supernodes, nodes, edges, groups, params, list(level_names),
                    path=None, name=doc.get("name"), frame=frame)


def _check_chains(supernodes: list[Supernode], groups: list[Group], source: str):
    """Every node belongs to exactly one chain of ancestors of one length."""
    with_parent = [s for s in supernodes if s.parent is not None]
    if with_parent and len(with_parent) != len(supernodes):
        lone = next(s for s in supernodes if s.parent is None)
        raise MapError(f"{_where(lone, f'{source}: supernode {lone.id!r}')}: has no parent while other supernodes do; "
                       "every node must belong to one chain of ancestors of the same depth")
    gmap = {g.id: g for g in groups}
    sup_ids = {s.id for s in supernodes}
    for s in with_parent:
        if s.parent in sup_ids:
            raise MapError(f"{_where(s, f'{source}: supernode {s.id!r}')}: parent {s.parent!r} is a supernode, not a higher level")
    depth_of: dict = {}

    def depth(gid, trail=()):
        if gid in trail:
            raise MapError(f"{source}: groups form a cycle through {gid!r}")
        if gid in depth_of:
            return depth_of[gid]
        g = gmap.get(gid)
        d = 0 if g is None or g.parent is None else 1 + depth(g.parent, trail + (gid,))
        depth_of[gid] = d
        return d

    depths = {depth(s.parent) for s in with_parent}
    if len(depths) > 1:
        raise MapError(f"{source}: the chains of ancestors above the supernodes have different depths {sorted(depths)}")
    referenced = {s.parent for s in with_parent}
    frontier = set(referenced)
    while frontier:
        frontier = {gmap[g].parent for g in frontier if g in gmap and gmap[g].parent is not None}
        referenced |= frontier
    for g in groups:
        if g.id not in referenced:
            raise MapError(f"{_where(g, f'{source}: group {g.id!r}')}: no supernode or group below it (an empty group)")


def load_map(path: str | os.PathLike) -> WorldMap:
    """Load and validate a map file (docs/model.md §1). Raises MapError naming the entry."""
    path = os.fspath(path)
    try:
        with open(path, "r", encoding="utf-8") as fh:
            text = fh.read()
    except OSError as exc:
        raise MapError(f"{path}: cannot read map file: {exc.strerror}") from None
    try:
        doc = yaml.load(text, Loader=_Loader)
    except MapError as exc:
        raise MapError(f"{path}: {exc}") from None
    except yaml.YAMLError as exc:
        raise MapError(f"{path}: not valid YAML: {exc}") from None
    world = parse_map(doc, source=path)
    world.path = path
    return world


def map_to_doc(world: WorldMap) -> dict:
    """The canonical YAML document of a map (what :func:`save_map` writes)."""
    layout = world.uses_layout()
    doc: dict = {"semloc_map": FORMAT_VERSION if layout else 1}  # format 1 when no format-2 field is used
    if world.name:
        doc["name"] = world.name
    if world.level_names:
        doc["levels"] = list(world.level_names)
    if layout:
        doc["frame"] = world.frame
    doc["objects"] = list(world.objects)
    doc["scenes"] = list(world.scenes)
    doc["supernodes"] = [{k: v for k, v in (("id", s.id), ("scene", s.scene), ("parent", s.parent),
                                            ("extent", None if s.extent is None else list(s.extent))) if v is not None}
                         for s in world.supernodes]
    if world.groups:
        doc["groups"] = [{k: v for k, v in (("id", g.id), ("parent", g.parent)) if v is not None} for g in world.groups]
    doc["nodes"] = [{k: v for k, v in (("id", n.id), ("supernode", n.supernode), ("object", n.object), ("kind", n.kind),
                                        ("heading", n.heading),
                                        ("position", None if n.position is None else list(n.position)))
                     if v is not None} for n in world.nodes]
    doc["edges"] = [{k: v for k, v in (("from", e.a), ("to", e.b), ("bearing", e.bearing), ("bearing_back", e.bearing_back))
                     if v is not None} for e in world.edges]
    defaults = Params().as_dict()
    changed = {k: v for k, v in world.params.as_dict().items() if defaults[k] != v}
    if changed:
        doc["params"] = changed
    return doc


class _FlowDumper(yaml.SafeDumper):
    pass


def _flat(v) -> bool:
    return not isinstance(v, (dict, list)) or (isinstance(v, list) and all(not isinstance(x, (dict, list)) for x in v))


def _represent_dict(dumper, data):
    # Entries (flat mappings, lists of numbers allowed) on one line each, as in the hand-written maps.
    flow = all(_flat(v) for v in data.values())
    return dumper.represent_mapping("tag:yaml.org,2002:map", data.items(), flow_style=flow)


def _represent_list(dumper, data):
    # Lists of scalars (vocabularies, positions, extents) on one line.
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=_flat(data))


_FlowDumper.add_representer(dict, _represent_dict)
_FlowDumper.add_representer(list, _represent_list)
_FlowDumper.add_representer(_LineDict, _represent_dict)


def dump_map(world: WorldMap) -> str:
    return yaml.dump(map_to_doc(world), Dumper=_FlowDumper, sort_keys=False, default_flow_style=False, width=120)


def save_map(world: WorldMap, path: str | os.PathLike) -> None:
    """Write the map (with any learned scene labels) atomically: a fault never
    leaves a half-written file behind."""
    path = os.fspath(path)
    text = dump_map(world)
    parse_map(yaml.load(text, Loader=_Loader), source=path)  # never write a map we could not load
    atomic_write(path, text)
