"""The geometry of a world: rooms, walls, doors and where the robot stands.

A world map with a layout (format 2: node ``position`` and supernode
``extent``, docs/map-format.md) is turned into a :class:`Layout`:

* **Rooms** are the supernodes' extents: floor rectangles inside their walls.
  Two rooms whose extents face each other across a gap of at most
  ``MAX_WALL`` (1 m) share a wall as thick as the gap.
* **Doors** are the door nodes. A door lies in a wall of its own room (its
  position is the centre of the leaf, at most 1 m outside the room's extent);
  the leaf sits at the far side of the wall, so seen from its own room the
  door is set back by the wall's thickness. The wall has an opening of the
  door's width (``DOOR_WIDTH``) and height (``DOOR_HEIGHT``) through both
  faces. A door whose edges lead to a room that is not behind its wall (a
  lift or stairs, e.g. between floors) is a *portal*: the robot that drives
  into it comes out at the same place relative to the other room.
* **Views**: the robot looks at node i from a spot in front of it, heading
  h_i (the node's heading), at ``d`` metres from its position.

:func:`auto_layout` lays out a map that has no positions (rooms in a row,
objects placed where the robot can see them against a far wall, keeping
the map's headings); ``scripts/make_worlds.py`` uses :func:`place_objects`
for the bundled worlds. Nothing here draws: :mod:`semloc.sim.render` renders
a :class:`Layout`, :mod:`semloc.sim.walk` drives through it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Optional, Sequence

import numpy as np

MAX_WALL = 1.0  # m: extents at most this far apart share a wall
WALL = 0.5  # m: wall thickness between rooms in generated layouts
DOOR_WIDTH = 1.1  # m: doorway (and door leaf with its frame)
DOOR_HEIGHT = 2.15  # m
ROBOT_RADIUS = 0.3  # m: clearance kept from objects and walls by planned paths
VIEW_DISTANCE = (1.0, 1.8)  # m: the robot stops this far in front of an object ...
DOOR_VIEW_DISTANCE = (1.4, 2.0)  # ... and of a door leaf (the wall face is WALL nearer)
APPROACH = (0.8, 1.6)  # m: how far it drives towards the object while looking at it
VIEW_LATERAL = 0.12  # the object is seen up to this fraction of the image width off centre
MIN_WALL_DEPTH = 4.6  # m: depth of the wall behind a viewed object in generated layouts (perception needs > 4.2)
HFOV = 2 * math.atan(320 / 2 / (570.3 / 2))  # Xtion horizontal field of view (58°)

#: The widest footprint of each class the renderer draws (m), used to keep objects apart and paths clear.
CLASS_WIDTH = {"door": DOOR_WIDTH, "chair": 0.7, "table": 1.7, "monitor": 0.75, "cabinet": 1.15, "shelf": 1.2,
               "bicycle": 1.9, "whiteboard": 1.95, "sofa": 2.2, "sink": 1.25, "bed": 2.2, "refrigerator": 0.95,
               "toilet": 0.6, "potted_plant": 0.75, "laptop": 0.6, "oven": 0.8}
#: How far each class reaches behind its front (m): back legs, depth of a sofa or a bed seen from the side.
CLASS_DEPTH = {"door": 0.1, "chair": 0.5, "table": 0.8, "monitor": 0.5, "cabinet": 0.5, "shelf": 0.45,
               "bicycle": 0.5, "whiteboard": 0.6, "sofa": 0.9, "sink": 0.6, "bed": 1.0, "refrigerator": 0.7,
               "toilet": 0.7, "potted_plant": 0.6, "laptop": 0.6, "oven": 0.65}


class LayoutError(ValueError):
    """A map whose layout the simulator cannot use; the message names the entry."""


def wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def unit(h: float) -> np.ndarray:
    return np.array([math.cos(h), math.sin(h)])


@dataclass(frozen=True)
class Room:
    index: int
    id: object
    extent: tuple  # (xmin, ymin, xmax, ymax)
    floor: object = None  # the supernode's parent (level 2), None when there are no levels above

    @property
    def centre(self) -> np.ndarray:
        x0, y0, x1, y1 = self.extent
        return np.array([(x0 + x1) / 2, (y0 + y1) / 2])

    @property
    def perimeter(self) -> float:
        x0, y0, x1, y1 = self.extent
        return 2 * ((x1 - x0) + (y1 - y0))

    def contains(self, p, margin: float = 0.0) -> bool:
        x0, y0, x1, y1 = self.extent
        return x0 + margin <= p[0] <= x1 - margin and y0 + margin <= p[1] <= y1 - margin

    def distance(self, p) -> float:
        """How far p lies outside the rectangle (0 inside)."""
        x0, y0, x1, y1 = self.extent
        return math.hypot(max(x0 - p[0], 0.0, p[0] - x1), max(y0 - p[1], 0.0, p[1] - y1))

    def wall_distance(self, p, h: float) -> float:
        """Distance from p (inside) along heading h to the room's wall."""
        x0, y0, x1, y1 = self.extent
        c, s = math.cos(h), math.sin(h)
        t = []
        if c > 1e-12:
            t.append((x1 - p[0]) / c)
        elif c < -1e-12:
            t.append((x0 - p[0]) / c)
        if s > 1e-12:
            t.append((y1 - p[1]) / s)
        elif s < -1e-12:
            t.append((y0 - p[1]) / s)
        return min(t) if t else math.inf

    def perimeter_coordinate(self, p) -> float:
        """Position along the walls (m), counter-clockwise from (xmin, ymin): south, east, north, west."""
        x0, y0, x1, y1 = self.extent
        W, H = x1 - x0, y1 - y0
        x, y = float(np.clip(p[0], x0, x1)), float(np.clip(p[1], y0, y1))
        d = [abs(y - y0), abs(x - x1), abs(y - y1), abs(x - x0)]
        k = int(np.argmin(d))
        return [x - x0, W + (y - y0), W + H + (x1 - x), 2 * W + H + (y1 - y)][k]


@dataclass(frozen=True)
class Door:
    node: int  # node index
    room: int  # the room it belongs to (its supernode)
    center: tuple  # leaf centre (the node's position)
    normal: tuple  # unit vector from the wall into its own room
    face: float  # coordinate of its own room's wall face along the normal axis
    recess: float  # m from that face back to the leaf
    other: Optional[int]  # the room behind the wall (None: an outside wall)
    width: float = DOOR_WIDTH
    height: float = DOOR_HEIGHT
    portals: tuple = ()  # rooms reached through it that are not behind its wall (lifts, stairs)

    @property
    def axis(self) -> int:
        """0: the wall runs along x (normal ±y); 1: along y (normal ±x)."""
        return 0 if abs(self.normal[1]) > 0.5 else 1

    @property
    def along(self) -> float:
        """The door's coordinate along its wall."""
        return self.center[0] if self.axis == 0 else self.center[1]

    def point(self, depth: float, lateral: float = 0.0) -> np.ndarray:
        """A point ``depth`` m in front of its own room's face (negative: into the wall and beyond)."""
        n = np.asarray(self.normal, float)
        t = np.array([-n[1], n[0]])
        base = np.array(self.center, float) + n * self.recess  # on the face
        return base + n * depth + t * lateral


@dataclass(frozen=True)
class Segment:
    """A wall face, a reveal of an opening or the back of an alcove, for ray casting."""

    a: tuple
    b: tuple
    room: int  # whose walls' look it has
    s0: float  # perimeter coordinate of ``a`` in that room (texture), growing towards ``b``
    kind: str = "wall"  # "wall", "reveal", "back"


@dataclass(frozen=True)
class Opening:
    """A doorway in a wall face (for lintels above it)."""

    a: tuple
    b: tuple
    room: int  # the room whose face it is
    s0: float
    door: int  # index into Layout.doors
    height: float


@dataclass
class Layout:
    rooms: list
    doors: list
    positions: np.ndarray  # (N, 2)
    headings: np.ndarray  # (N,) NaN where the map gives none
    node_room: np.ndarray  # (N,) room index of each node
    classes: list  # class of each node
    frame: str = "map"
    segments: list = field(default_factory=list)
    openings: list = field(default_factory=list)
    door_of_node: dict = field(default_factory=dict)

    # ---------------------------------------------------------------- construction
    @classmethod
    def from_world(cls, world) -> "Layout":
        """The layout of a map with positions and extents; a map without positions gets
        :func:`auto_layout`. Raises :class:`LayoutError` naming what is missing."""
        if not world.has_positions:
            world = auto_layout(world)
        ext = world.extents()
        if ext is None:
            raise LayoutError(f"{world.path or world.name or 'the map'}: nodes have positions but supernodes have no "
                              "extent; the simulator needs every room's rectangle (supernodes[].extent, "
                              "docs/map-format.md)")
        rooms = [Room(m, s.id, tuple(float(v) for v in ext[m]), s.parent) for m, s in enumerate(world.supernodes)]
        P = world.positions()
        H = np.array([np.nan if n.heading is None else n.heading for n in world.nodes], float)
        lay = cls(rooms, [], P, H, world.node_supernode.copy(), [n.object for n in world.nodes], world.frame)
        lay._doors(world)
        lay._walls()
        return lay

    def _doors(self, world):
        nb: dict = {}
        for e in world.edges:
            a, b = world.node_index[e.a], world.node_index[e.b]
            nb.setdefault(a, set()).add(b)
            nb.setdefault(b, set()).add(a)
        for i, n in enumerate(world.nodes):
            if n.kind != "door":
                continue
            m = int(self.node_room[i])
            room = self.rooms[m]
            p = self.positions[i]
            x0, y0, x1, y1 = room.extent
            # the wall the leaf lies beyond (outside the extent), else the nearest one
            cand = [(y0 - p[1], (0.0, 1.0), y0), (p[1] - y1, (0.0, -1.0), y1),
                    (x0 - p[0], (1.0, 0.0), x0), (p[0] - x1, (-1.0, 0.0), x1)]
            beyond, normal, face = max(cand, key=lambda c: c[0])
            recess = max(0.0, float(beyond))  # how far the leaf is behind the face (into the wall)
            axis = 0 if abs(normal[1]) > 0.5 else 1
            along = p[0] if axis == 0 else p[1]
            lo, hi = (x0, x1) if axis == 0 else (y0, y1)
            if not (lo - 1e-6 <= along - DOOR_WIDTH / 2 and along + DOOR_WIDTH / 2 <= hi + 1e-6):
                raise LayoutError(f"door node {n.id!r}: its doorway ({DOOR_WIDTH:g} m wide) does not fit in the wall "
                                  f"of room {room.id!r} at {along:.2f}")
            other = None
            for k, r in enumerate(self.rooms):
                if k == m or r.floor != room.floor:
                    continue
                rx0, ry0, rx1, ry1 = r.extent
                if axis == 0:
                    theirs = ry1 if normal[1] > 0 else ry0
                    gap = (face - theirs) * normal[1]
                    span = (rx0, rx1)
                else:
                    theirs = rx1 if normal[0] > 0 else rx0
                    gap = (face - theirs) * normal[0]
                    span = (ry0, ry1)
                if -1e-6 <= gap <= MAX_WALL + 1e-6 and span[0] - 1e-6 <= along - DOOR_WIDTH / 2 \
                        and along + DOOR_WIDTH / 2 <= span[1] + 1e-6:
                    other = k
                    break
            reached = {int(self.node_room[j]) for j in nb.get(i, ()) if int(self.node_room[j]) != m}
            portals = tuple(sorted(r for r in reached if r != other))
            d = Door(i, m, (float(p[0]), float(p[1])), (float(normal[0]), float(normal[1])), float(face), recess,
                     other, portals=portals)
            self.door_of_node[i] = len(self.doors)
            self.doors.append(d)

    def _walls(self):
        """Wall faces minus door openings, the openings' reveals, and alcove backs, per room."""
        segs, opens = [], []
        for room in self.rooms:
            x0, y0, x1, y1 = room.extent
            W, H = x1 - x0, y1 - y0
            # faces counter-clockwise: south, east, north, west (a -> b along the perimeter)
            faces = [((x0, y0), (x1, y0), 0.0, 0, y0), ((x1, y0), (x1, y1), W, 1, x1),
                     ((x1, y1), (x0, y1), W + H, 0, y1), ((x0, y1), (x0, y0), 2 * W + H, 1, x0)]
            for a, b, s0, axis, coord in faces:
                a_al, b_al = (a[0], b[0]) if axis == 0 else (a[1], b[1])
                sign = 1.0 if b_al > a_al else -1.0
                cuts = []
                for k, d in enumerate(self.doors):
                    if d.axis != axis or self.rooms[d.room].floor != room.floor:
                        continue
                    n = d.normal[1] if axis == 0 else d.normal[0]
                    leaf = d.face - n * d.recess
                    lo, hi = min(d.face, leaf), max(d.face, leaf)
                    if not (lo - 1e-6 <= coord <= hi + 1e-6):
                        continue
                    a0, a1 = d.along - d.width / 2, d.along + d.width / 2
                    if max(a0, min(a_al, b_al)) < min(a1, max(a_al, b_al)):
                        cuts.append((a0, a1, k))
                cuts.sort(key=lambda c: c[0] * sign)
                pos = a_al
                pt = lambda al: (al, coord) if axis == 0 else (coord, al)  # noqa: E731
                for c0, c1, k in (cuts if sign > 0 else [(c1, c0, k) for c0, c1, k in cuts]):
                    if (c0 - pos) * sign > 1e-6:
                        segs.append(Segment(pt(pos), pt(c0), room.index, s0 + abs(pos - a_al)))
                    opens.append(Opening(pt(c0), pt(c1), room.index, s0 + abs(c0 - a_al), k, self.doors[k].height))
                    pos = c1
                if (b_al - pos) * sign > 1e-6:
                    segs.append(Segment(pt(pos), pt(b_al), room.index, s0 + abs(pos - a_al)))
        # reveals (across the wall at both sides of each opening) and the back of alcoves (no room behind)
        for k, d in enumerate(self.doors):
            n = np.asarray(d.normal)
            t = np.array([-n[1], n[0]])
            face_pt = d.point(0.0)
            depth = d.recess
            if d.other is not None:
                o = self.rooms[d.other]
                ox0, oy0, ox1, oy1 = o.extent
                theirs = (oy1 if n[1] > 0 else oy0) if d.axis == 0 else (ox1 if n[0] > 0 else ox0)
                depth = max(depth, abs(d.face - theirs))
            room = self.rooms[d.room]
            s_mid = room.perimeter_coordinate(face_pt)
            for side in (-1.0, 1.0):
                a = face_pt + side * t * d.width / 2
                b = a - n * depth
                segs.append(Segment(tuple(a), tuple(b), d.room, s_mid + side * d.width / 2, "reveal"))
            if d.other is None:
                a = face_pt - n * depth - t * d.width / 2
                b = face_pt - n * depth + t * d.width / 2
                segs.append(Segment(tuple(a), tuple(b), d.room, s_mid - d.width / 2, "back"))
        self.segments, self.openings = segs, opens

    # ---------------------------------------------------------------- queries
    @property
    def N(self) -> int:
        return len(self.positions)

    def room_at(self, p, floor=None, margin: float = 0.0) -> Optional[int]:
        """The room containing point p (on ``floor`` when given), None inside a wall."""
        for r in self.rooms:
            if (floor is None or r.floor == floor) and r.contains(p, margin):
                return r.index
        return None

    def nearest_room(self, p, floor=None) -> int:
        cand = [r for r in self.rooms if floor is None or r.floor == floor] or self.rooms
        return min(cand, key=lambda r: r.distance(p)).index

    def front(self, i: int) -> np.ndarray:
        """Unit vector of the direction node i is looked at (its heading, or from its room's centre)."""
        h = self.headings[i]
        if np.isnan(h):
            c = self.rooms[int(self.node_room[i])].centre
            v = self.positions[i] - c
            return v / max(np.linalg.norm(v), 1e-9)
        return unit(float(h))

    def heading(self, i: int) -> float:
        f = self.front(i)
        return math.atan2(f[1], f[0])

    def view_spot(self, i: int, distance: float, lateral: float = 0.0) -> np.ndarray:
        """Where the robot stands to look at node i from ``distance`` m (lateral: m to its left)."""
        u = self.front(i)
        return self.positions[i] - u * distance + np.array([-u[1], u[0]]) * lateral

    def floor_of(self, room: int):
        return self.rooms[room].floor

    def obstacles(self, room: int, exclude: Sequence[int] = ()) -> list:
        """Footprints of the objects of a room as (centre, tangent, half width, depth) for path checks."""
        out = []
        for i in np.flatnonzero(self.node_room == room):
            if i in exclude or self.classes[i] == "door":
                continue
            u = self.front(int(i))
            out.append((self.positions[i], np.array([-u[1], u[0]]), CLASS_WIDTH.get(self.classes[i], 1.0) / 2,
                        u * CLASS_DEPTH.get(self.classes[i], 0.5)))
        return out

    def _footprints(self, room: int):
        """(node indices, P0 (K, 2), P1 (K, 2)): each object of the room as three segments across its width
        (its front, middle and back), cached."""
        cache = self.__dict__.setdefault("_fp_cache", {})
        if room not in cache:
            idx, p0, p1 = [], [], []
            for c, t, hw, back in self.obstacles(room):
                i = next(j for j in np.flatnonzero(self.node_room == room) if np.allclose(self.positions[j], c))
                for dd in (0.0, 0.5, 1.0):
                    idx.append(int(i))
                    p0.append(c - t * hw + back * dd)
                    p1.append(c + t * hw + back * dd)
            cache[room] = (np.array(idx, int), np.array(p0, float).reshape(-1, 2), np.array(p1, float).reshape(-1, 2))
        return cache[room]

    def clearance(self, a, b, room: int, exclude: Sequence[int] = ()) -> float:
        """Smallest distance from segment a-b to the objects of ``room`` (their footprints)."""
        idx, q0, q1 = self._footprints(room)
        if len(idx) and len(exclude):
            keep = ~np.isin(idx, np.asarray(list(exclude), int))
            q0, q1 = q0[keep], q1[keep]
        if not len(q0):
            return math.inf
        return float(_seg_seg_distances(np.asarray(a, float), np.asarray(b, float), q0, q1).min())

    def path(self, a, b, room: int, exclude: Sequence[int] = ()) -> list:
        """Waypoints from a to b inside ``room`` avoiding its objects: [b] when the straight line keeps
        ROBOT_RADIUS from them, else the shortest path over a 0.5 m grid of free points (shortcut where
        the line of sight is clear) ending in b. [b] when no path exists."""
        a, b = np.asarray(a, float), np.asarray(b, float)
        if self.clearance(a, b, room, exclude) >= ROBOT_RADIUS:
            return [b]
        key = (room, tuple(np.round(a, 2)), tuple(np.round(b, 2)), tuple(sorted(int(e) for e in exclude)))
        cache = self.__dict__.setdefault("_path_cache", {})
        if key in cache:
            return [np.array(p) for p in cache[key]]
        r = self.rooms[room]
        x0, y0, x1, y1 = r.extent
        xs = np.arange(x0 + 0.5, x1 - 0.49, 0.5)
        ys = np.arange(y0 + 0.5, y1 - 0.49, 0.5)
        grid = np.array([(x, y) for y in ys for x in xs])
        idx, q0, q1 = self._footprints(room)
        if len(idx) and len(exclude):
            keep = ~np.isin(idx, np.asarray(list(exclude), int))
            q0, q1 = q0[keep], q1[keep]
        if len(q0):
            free = np.array([_pt_segs(np.broadcast_to(g, q0.shape), q0, q1).min() >= ROBOT_RADIUS + 0.05 for g in grid])
            grid = grid[free]
        pts = [a, b] + list(grid)
        n = len(pts)
        P = np.array(pts)
        # neighbours: grid points within 0.75 m, plus a and b to every grid point within 1.2 m
        D = np.linalg.norm(P[:, None, :] - P[None, :, :], axis=2)
        import heapq

        dist = np.full(n, np.inf)
        prev = np.full(n, -1)
        dist[0] = 0.0
        heap = [(0.0, 0)]
        done = np.zeros(n, bool)
        while heap:
            dcur, u = heapq.heappop(heap)
            if done[u]:
                continue
            done[u] = True
            if u == 1:
                break
            lim = 1.2 if u < 2 else 0.75
            for v in np.flatnonzero((D[u] <= lim) & ~done):
                if v == u:
                    continue
                if (u < 2 or v < 2 or D[u, v] > 0.5 + 1e-6) and self.clearance(P[u], P[v], room, exclude) < ROBOT_RADIUS:
                    continue
                nd = dcur + D[u, v]
                if nd < dist[v]:
                    dist[v] = nd
                    prev[v] = u
                    heapq.heappush(heap, (nd, int(v)))
        if not np.isfinite(dist[1]):
            cache[key] = [tuple(b)]
            return [b]
        chain = [1]
        while chain[-1] != 0:
            chain.append(int(prev[chain[-1]]))
        chain = [P[k] for k in reversed(chain)]
        # shortcut: from each point, jump to the farthest point still in sight
        out, k = [], 0
        while k < len(chain) - 1:
            j = len(chain) - 1
            while j > k + 1 and self.clearance(chain[k], chain[j], room, exclude) < ROBOT_RADIUS:
                j -= 1
            out.append(chain[j])
            k = j
        cache[key] = [tuple(p) for p in out]
        return out

    def door_between(self, room_a: int, room_b: int) -> Optional[Door]:
        """A door that joins two rooms through its wall (either belonging to either)."""
        for d in self.doors:
            if {d.room, d.other} == {room_a, room_b}:
                return d
        return None

    def wall_depths(self, p, h: float, n_rays: int = 9) -> np.ndarray:
        """Depth (along the optical axis) of the room's walls across the field of view from p, heading h."""
        m = self.room_at(p)
        if m is None:
            return np.zeros(n_rays)
        r = self.rooms[m]
        out = []
        for a in np.linspace(-HFOV / 2, HFOV / 2, n_rays):
            out.append(r.wall_distance(p, h + a) * math.cos(a))
        return np.array(out)


def _pt_segs(p, a, b):
    """Distances from points p (K, 2) to segments a-b (K, 2)."""
    ab = b - a
    L = np.einsum("ij,ij->i", ab, ab)
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.maximum(L, 1e-12), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)


def _seg_seg_distances(p0, p1, q0, q1) -> np.ndarray:
    """Distances from segment p0-p1 to each segment q0[k]-q1[k] (0 where they cross)."""
    K = len(q0)
    P0, P1 = np.broadcast_to(p0, (K, 2)), np.broadcast_to(p1, (K, 2))
    d = np.minimum.reduce([_pt_segs(P0, q0, q1), _pt_segs(P1, q0, q1), _pt_segs(q0, P0, P1), _pt_segs(q1, P0, P1)])
    d1, d2 = p1 - p0, q1 - q0
    den = d1[0] * d2[:, 1] - d1[1] * d2[:, 0]
    w = q0 - p0
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (w[:, 0] * d2[:, 1] - w[:, 1] * d2[:, 0]) / den
        t = (w[:, 0] * d1[1] - w[:, 1] * d1[0]) / den
    cross = (np.abs(den) > 1e-12) & (s >= 0) & (s <= 1) & (t >= 0) & (t <= 1)
    d[cross] = 0.0
    return d


# ------------------------------------------------------------------------------------------ placing things
def ring_radius(room: Room, h: float, lo: float = 2.3, hi: float = 2.9, wall_depth: float = MIN_WALL_DEPTH,
                view_min: float = VIEW_DISTANCE[0]) -> float:
    """The largest radius (from the room's centre, along heading h) at which an object keeps the wall behind
    it ``wall_depth`` m deep over the whole field of view when seen from ``view_min`` m (capped to [lo, hi])."""
    c = room.centre
    best = lo
    for r in np.arange(hi, lo - 1e-9, -0.05):
        spot = c + unit(h) * (r - view_min)
        ok = True
        for lat in (-0.25, 0.0, 0.25):
            s = spot + np.array([-math.sin(h), math.cos(h)]) * lat
            if not room.contains(s, 0.5):
                ok = False
                break
            if min(room.wall_distance(s, h + a) * math.cos(a) for a in np.linspace(-HFOV / 2, HFOV / 2, 9)) < wall_depth:
                ok = False
                break
        if ok:
            return float(r)
        best = float(r)
    return best


def place_objects(room: Room, items: list, doors: Sequence = (), lo: float = 2.3, hi: float = 2.9) -> dict:
    """Positions of a room's objects: each on the ray from the room's centre along its heading (the robot
    looks at it from nearer the centre, so the far wall is behind it), at the largest radius in [lo, hi]
    that keeps the wall behind it deep enough. ``items``: [(key, class, heading)]; ``doors``: leaf
    positions of the room's doors (only checked for clearance by the caller). Returns {key: (x, y)}."""
    out = {}
    c = room.centre
    for key, cls, h in items:
        r = ring_radius(room, h, lo, hi)
        out[key] = tuple(float(round(v, 3)) for v in c + unit(h) * r)
    return out


def angular_conflicts(items: list, door_angles: Sequence[float], radius: float = 2.5, margin: float = 0.35) -> list:
    """Pairs of objects (or object and doorway lane) of one room too close in angle around its centre for
    their footprints (CLASS_WIDTH) plus ``margin`` m at ``radius``: [(key, key or 'door')]."""
    bad = []
    for k, (a, ca, ha) in enumerate(items):
        wa = CLASS_WIDTH.get(ca, 1.0) / 2
        for b, cb, hb in items[k + 1:]:
            wb = CLASS_WIDTH.get(cb, 1.0) / 2
            if abs(wrap(ha - hb)) * radius < wa + wb + margin:
                bad.append((a, b))
        for hd in door_angles:
            if abs(wrap(ha - hd)) * radius < wa + ROBOT_RADIUS + margin:
                bad.append((a, "door"))
    return bad


def spread_headings(items: list, door_angles: Sequence[float], radius: float = 2.5, margin: float = 0.35,
                    iterations: int = 200) -> dict:
    """Headings moved apart as little as needed to remove :func:`angular_conflicts` (doorway lanes fixed)."""
    h = {k: float(v) for k, _, v in items}
    cls = {k: c for k, c, _ in items}
    for _ in range(iterations):
        moved = False
        for k, (a, _, _) in enumerate(items):
            for b, _, _ in items[k + 1:]:
                need = (CLASS_WIDTH.get(cls[a], 1.0) / 2 + CLASS_WIDTH.get(cls[b], 1.0) / 2 + margin) / radius
                d = wrap(h[b] - h[a])
                if abs(d) < need:
                    push = (need - abs(d)) / 2 + 1e-3
                    s = 1.0 if d >= 0 else -1.0
                    h[a] = wrap(h[a] - s * push)
                    h[b] = wrap(h[b] + s * push)
                    moved = True
            for hd in door_angles:
                need = (CLASS_WIDTH.get(cls[a], 1.0) / 2 + ROBOT_RADIUS + margin) / radius
                d = wrap(h[a] - hd)
                if abs(d) < need:
                    h[a] = wrap(hd + (need + 1e-3) * (1.0 if d >= 0 else -1.0))
                    moved = True
        if not moved:
            break
    return {k: round(v, 3) for k, v in h.items()}


def auto_layout(world, size: float = 13.0, wall: float = WALL):
    """A layout for a map without positions: its rooms side by side in a row (in the order a walk through
    the doors meets them), size × size m, ``wall`` m apart; a door between two neighbouring rooms in their
    shared wall, any other door in its room's north or south wall (a portal); objects on rays from each
    room's centre along their headings (a missing heading is spread evenly). The map's headings are kept.
    Returns a copy of the map with positions and extents."""
    M = world.M
    # order rooms along the row: a walk over the supernode graph
    adj = {m: set() for m in range(M)}
    for a, b, _ in world.supernode_edges():
        ia, ib = world.find_supernode(a), world.find_supernode(b)
        adj[ia].add(ib)
        adj[ib].add(ia)
    order, seen = [], set()
    for s in range(M):
        stack = [s]
        while stack:
            m = stack.pop()
            if m in seen:
                continue
            seen.add(m)
            order.append(m)
            stack.extend(sorted(adj[m] - seen, reverse=True))
    slot = {m: k for k, m in enumerate(order)}
    ext = {m: (slot[m] * (size + wall), 0.0, slot[m] * (size + wall) + size, size) for m in range(M)}
    rooms = [Room(m, world.supernodes[m].id, ext[m]) for m in range(M)]
    nodes = list(world.nodes)
    pos: dict = {}
    head: dict = {}
    nb: dict = {}
    for e in world.edges:
        a, b = world.node_index[e.a], world.node_index[e.b]
        nb.setdefault(a, set()).add(b)
        nb.setdefault(b, set()).add(a)
    used_along: dict = {}
    for i, n in enumerate(nodes):
        if n.kind != "door":
            continue
        m = int(world.node_supernode[i])
        x0, y0, x1, y1 = ext[m]
        targets = {int(world.node_supernode[j]) for j in nb.get(i, ())} - {m}
        side = next((t for t in sorted(targets) if abs(slot[t] - slot[m]) == 1), None)
        k = used_along.get((m, side), 0)
        used_along[(m, side)] = k + 1
        off = (-1) ** k * (1.6 * ((k + 1) // 2))
        if side is not None:  # east or west wall, leaf on the neighbour's face
            east = slot[side] > slot[m]
            y = (y0 + y1) / 2 + 1.5 + off
            pos[i] = ((x1 + wall) if east else (x0 - wall), y)
            head[i] = 0.0 if east else math.pi
        else:  # a portal in the north wall (an alcove)
            x = (x0 + x1) / 2 + 1.5 + off
            pos[i] = (x, y1 + wall)
            head[i] = math.pi / 2
    for m in range(M):
        idx = [i for i in np.flatnonzero(world.node_supernode == m) if nodes[i].kind != "door"]
        missing = [i for i in idx if nodes[i].heading is None]
        lanes = [math.atan2(pos[i][1] - rooms[m].centre[1], pos[i][0] - rooms[m].centre[0])
                 for i in np.flatnonzero(world.node_supernode == m) if nodes[i].kind == "door"]
        for k, i in enumerate(missing):
            head[i] = wrap(2 * math.pi * (k + 0.5) / max(1, len(missing)) + 0.3)
        items = [(int(i), nodes[i].object, nodes[i].heading if nodes[i].heading is not None else head[i]) for i in idx]
        for k, (x, y) in place_objects(rooms[m], items).items():
            pos[k] = (x, y)
    new_nodes = [replace(n, position=tuple(float(v) for v in pos[i]),
                         heading=n.heading if n.heading is not None else round(head[i], 3))
                 for i, n in enumerate(nodes)]
    sups = [replace(s, extent=tuple(float(v) for v in ext[m])) for m, s in enumerate(world.supernodes)]
    return replace(world, nodes=new_nodes, supernodes=sups)


# ------------------------------------------------------------------------------------------ routes
@dataclass
class Leg:
    """A piece of a route: drive through ``points`` (in order), or (``jump``) be carried from the last point
    of the previous leg to ``points[0]`` with no wheel motion (a lift, stairs, a kidnap)."""

    points: list
    jump: bool = False
    door: Optional[int] = None  # index of the door this leg passes through (its leaf is open meanwhile)


def _relative(p, src: Room, dst: Room) -> np.ndarray:
    sx0, sy0, sx1, sy1 = src.extent
    dx0, dy0, dx1, dy1 = dst.extent
    u = (p[0] - sx0) / (sx1 - sx0)
    v = (p[1] - sy0) / (sy1 - sy0)
    return np.array([dx0 + u * (dx1 - dx0), dy0 + v * (dy1 - dy0)])


def _door_sides(lay: "Layout", d: Door, from_room: int) -> tuple:
    """(point 1 m in front of the doorway in from_room, point 1 m in front of it in the other room)."""
    thick = d.recess
    if d.other is not None:
        o = lay.rooms[d.other]
        ox0, oy0, ox1, oy1 = o.extent
        n = d.normal
        theirs = (oy1 if n[1] > 0 else oy0) if d.axis == 0 else (ox1 if n[0] > 0 else ox0)
        thick = abs(d.face - theirs)
    own, far = d.point(1.0), d.point(-(thick + 1.0))
    return (own, far) if from_room == d.room else (far, own)


def route(lay: "Layout", a, room_a: int, b, room_b: int, exclude: Sequence[int] = ()) -> list:
    """Legs from point a (in room_a) to point b (in room_b): through the doors joining the rooms on the way
    (a breadth-first search over rooms and doors), lifts and stairs as jumps; a jump straight to b when no
    door leads there."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if room_a == room_b:
        return [Leg(lay.path(a, b, room_a, exclude))]
    # rooms joined by doors (through their wall) and portals
    links: dict = {}
    for k, d in enumerate(lay.doors):
        if d.other is not None:
            links.setdefault(d.room, []).append((d.other, k, False))
            links.setdefault(d.other, []).append((d.room, k, False))
        for r in d.portals:
            links.setdefault(d.room, []).append((r, k, True))
            links.setdefault(r, []).append((d.room, k, True))
    prev = {room_a: None}
    queue = [room_a]
    while queue and room_b not in prev:
        r = queue.pop(0)
        for r2, k, portal in links.get(r, []):
            if r2 not in prev:
                prev[r2] = (r, k, portal)
                queue.append(r2)
    if room_b not in prev:
        return [Leg([b], jump=True)]
    hops = []
    r = room_b
    while prev[r] is not None:
        r0, k, portal = prev[r]
        hops.append((r0, r, k, portal))
        r = r0
    hops.reverse()
    legs, here = [], a
    for r0, r1, k, portal in hops:
        d = lay.doors[k]
        if portal:
            # drive into the lift (the door's alcove) and come out at the same place of the other room
            front, inside = d.point(1.0), d.point(0.3)
            if r0 == d.room:
                legs.append(Leg(lay.path(here, front, r0, exclude) + [inside], door=k))
                legs.append(Leg([_relative(inside, lay.rooms[r0], lay.rooms[r1])], jump=True))
                here = _relative(front, lay.rooms[r0], lay.rooms[r1])
                legs.append(Leg([here]))
            else:
                rf, ri = _relative(front, lay.rooms[d.room], lay.rooms[r0]), _relative(inside, lay.rooms[d.room], lay.rooms[r0])
                legs.append(Leg(lay.path(here, rf, r0, exclude) + [ri]))
                legs.append(Leg([inside], jump=True))
                legs.append(Leg([front], door=k))
                here = front
            continue
        near, far = _door_sides(lay, d, r0)
        pts = lay.path(here, near, r0, exclude)
        legs.append(Leg(pts + [far], door=k))
        here = far
    legs.append(Leg(lay.path(here, b, room_b, exclude)))
    return legs
