"""A teleoperator's walk over the observations adjacency graph.

The robot approaches and faces one object (a *view*, several frames), turns
and drives to an adjacent one (a *transit*, with no object in view), and so
on; through doors it passes into the next room. Optionally it is kidnapped:
carried to a random node of another room.

The walk is a list of :class:`Segment`; :func:`frame_schedule` expands it to
per-frame ground truth at a frame rate.
"""
from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from semloc.core.maps import WorldMap


@dataclass
class Segment:
    kind: str  # "view" (facing node) or "transit" (between node and next)
    node: int  # index of the node viewed, or the node being left (transit)
    duration: float  # seconds
    heading: float  # true robot heading at the end of the segment (rad)
    next_node: Optional[int] = None  # for transit
    kidnap: bool = False  # the view right after a kidnap


def neighbours(world: WorldMap) -> list[list[int]]:
    nb: list[list[int]] = [[] for _ in range(world.N)]
    for e in world.edges:
        a, b = world.node_index[e.a], world.node_index[e.b]
        nb[a].append(b)
        nb[b].append(a)
    return nb


def node_heading(world: WorldMap, i: int, rng: np.random.Generator) -> float:
    h = world.nodes[i].heading
    return float(h if h is not None else rng.uniform(-math.pi, math.pi))


WALKS = ("random", "cover")


class CoverPlan:
    """The covering tour of :func:`teleop_walk` (``walk="cover"``): a greedy
    route that drives every edge of the adjacency graph at least once (and so
    views every node of the start's component). At each node it goes to the
    nearest not-yet-driven edge — shortest path over the graph, edge cost
    ``cost(i, j)`` (the transit time, or 1 per edge) — and drives it; ties go to
    the edge listed first in the map. Deterministic: it draws no random numbers.
    When every reachable edge is driven, :meth:`next` returns None (the walk
    then goes on at random)."""

    def __init__(self, nb: list[list[int]], cost: Callable[[int, int], float]):
        self.nb, self.cost = nb, cost
        self.todo: dict[frozenset, int] = {}  # undriven edge -> its rank (first listing)
        for a, bs in enumerate(nb):
            for b in bs:
                if a != b:
                    self.todo.setdefault(frozenset((a, b)), len(self.todo))
        self.route: list[int] = []  # the nodes still to go to, next first

    def driven(self, a: int, b: int) -> None:
        self.todo.pop(frozenset((a, b)), None)

    def reset(self) -> None:
        """Forget the planned route (after a kidnap the robot is somewhere else)."""
        self.route = []

    def next(self, i: int) -> Optional[int]:
        if not self.route:
            self.route = self._plan(i)
        return self.route.pop(0) if self.route else None

    def _plan(self, i: int) -> list[int]:
        if not self.todo:
            return []
        dist, prev = {i: 0.0}, {i: None}
        heap = [(0.0, i)]
        while heap:  # Dijkstra over the graph
            d, a = heapq.heappop(heap)
            if d > dist[a]:
                continue
            for b in self.nb[a]:
                nd = d + self.cost(a, b)
                if b not in dist or nd < dist[b] - 1e-12:
                    dist[b], prev[b] = nd, a
                    heapq.heappush(heap, (nd, b))
        best = None
        for e, rank in self.todo.items():
            x, y = tuple(e)
            for a, b in ((x, y), (y, x)):
                if a in dist:
                    key = (dist[a] + self.cost(a, b), rank, a)
                    if best is None or key < best[0]:
                        best = (key, a, b)
        if best is None:  # the rest is unreachable from here
            return []
        _, a, b = best
        path = [b, a]
        while prev[path[-1]] is not None:
            path.append(prev[path[-1]])
        return path[::-1][1:]  # without i itself


def teleop_walk(world: WorldMap, duration: float, rng: np.random.Generator, start: Optional[int] = None,
                view_s=(1.2, 2.4), transit_s=(0.5, 1.3), kidnap_at: Optional[float] = None,
                backtrack: float = 0.15, transit_time: Optional[Callable[[int, int], float]] = None,
                walk: str = "random") -> list[Segment]:
    """A walk of about ``duration`` seconds. Each view lasts U(view_s) s, each
    transit U(transit_s) s (or ``transit_time(i, j)`` s when given: the time a
    drive from node i to node j takes, :func:`semloc.sim.motion.transit_estimate`);
    the next node is a neighbour, rarely the one just left (``backtrack``); a
    kidnap (at ``kidnap_at`` s) moves the robot to a random node of another
    supernode: at the end of the first view after ``kidnap_at``, or, with
    ``transit_time``, at the end of the view nearest to it (instead of a transit
    it would fall in the first half of).

    ``walk``: ``"random"`` (each next node a random neighbour) or ``"cover"``
    (a covering tour, :class:`CoverPlan`: every edge driven, every node
    viewed, then random as above)."""
    if walk not in WALKS:
        raise ValueError(f"walk {walk!r}: expected one of {', '.join(WALKS)}")
    nb = neighbours(world)
    plan = CoverPlan(nb, transit_time or (lambda a, b: 1.0)) if walk == "cover" else None
    i = int(rng.integers(world.N)) if start is None else start
    prev = None
    t = 0.0
    segs: list[Segment] = []
    heading = node_heading(world, i, rng)
    kidnapped = False
    while t < duration:
        d = float(rng.uniform(*view_s))
        heading = node_heading(world, i, rng)
        segs.append(Segment("view", i, d, heading, kidnap=bool(kidnapped)))
        kidnapped = False
        t += d
        if t >= duration:
            break
        pending = kidnap_at is not None and not any(s.kidnap for s in segs)
        if pending and transit_time is None and t >= kidnap_at:
            here = world.node_supernode[i]
            others = np.flatnonzero(world.node_supernode != here)
            if len(others):
                i, prev, kidnapped = int(rng.choice(others)), None, True
                if plan is not None:
                    plan.reset()
                continue
        options = nb[i]
        if not options:
            continue  # an isolated node: keep looking at it
        j = plan.next(i) if plan is not None else None
        if j is None:
            if prev is not None and len(options) > 1 and rng.random() > backtrack:
                options = [o for o in options if o != prev] or options
            j = int(rng.choice(options))
        d = float(rng.uniform(*transit_s)) if transit_time is None else float(transit_time(i, j))
        if pending and transit_time is not None and t + d / 2 >= kidnap_at:
            # long (timed) transits: the kidnap replaces the transit it would fall in the first half of
            others = np.flatnonzero(world.node_supernode != world.node_supernode[i])
            if len(others):
                i, prev, kidnapped = int(rng.choice(others)), None, True
                if plan is not None:
                    plan.reset()
                continue
        if plan is not None:
            plan.driven(i, j)
        segs.append(Segment("transit", i, d, node_heading(world, j, rng), next_node=j))
        t += d
        prev, i = i, j
    return segs


@dataclass
class FrameTruth:
    t: float
    node: Optional[int]  # node in view (None during transit)
    at_node: int  # the node the robot is at (last viewed or being approached)
    heading: float  # true heading (rad)
    visibility: float  # 0..1: how much of the object is in view (approach/leave)
    distance: float  # metres to the object
    kidnap: bool
    segment: int
    # geometric walks (semloc.sim.motion.geometric_schedule) only; None / defaults for graph-only frames
    pose: Optional[tuple] = None  # true (x, y, yaw) of base_link in the map frame
    room: Optional[int] = None  # index of the room (supernode) the robot is in
    carried: bool = False  # moved without wheel motion since the previous frame (kidnap, lift)
    cmd: tuple = (0.0, 0.0)  # teleop command (linear m/s, angular rad/s) in force at this frame
    door: Optional[int] = None  # node index of the door whose doorway the robot is driving through


def frame_schedule(segs: list[Segment], fps: float, rng: np.random.Generator) -> list[FrameTruth]:
    """Per-frame ground truth of a walk at ``fps``: during a view the robot
    approaches (distance 3.5 → ~1.2 m) while facing the object; during a transit
    it turns from one heading to the next with nothing in view."""
    out: list[FrameTruth] = []
    t = 0.0
    dt = 1.0 / fps
    prev_heading = segs[0].heading if segs else 0.0
    for k, s in enumerate(segs):
        n = max(1, int(round(s.duration * fps)))
        d0, d1 = float(rng.uniform(2.8, 3.8)), float(rng.uniform(0.9, 1.6))
        dh = math.atan2(math.sin(s.heading - prev_heading), math.cos(s.heading - prev_heading))
        for f in range(n):
            u = (f + 0.5) / n
            if s.kind == "view":
                vis = min(1.0, 0.35 + 3.0 * u, 4.0 * (1.0 - u) + 0.35)
                out.append(FrameTruth(t, s.node, s.node, s.heading + 0.03 * math.sin(7 * u), min(1.0, vis),
                                      d0 + (d1 - d0) * u, s.kidnap and f == 0, k))
            else:
                h = prev_heading + dh * u
                out.append(FrameTruth(t, None, s.node if u < 0.5 else s.next_node, h, 0.0, 3.0, False, k))
            t += dt
        prev_heading = s.heading
    return out


class OdometryDrift:
    """Odometry heading = true heading + a slowly drifting bias (random walk,
    ``sigma`` rad/√s) + white noise (``noise`` rad)."""

    def __init__(self, rng: np.random.Generator, sigma: float = 0.01, noise: float = 0.01):
        self.rng, self.sigma, self.noise = rng, sigma, noise
        self.bias = 0.0
        self.last_t: Optional[float] = None

    def __call__(self, t: float, true_heading: float) -> float:
        if self.last_t is not None:
            self.bias += self.sigma * math.sqrt(max(t - self.last_t, 0.0)) * float(self.rng.standard_normal())
        self.last_t = t
        h = true_heading + self.bias + self.noise * float(self.rng.standard_normal())
        return math.atan2(math.sin(h), math.cos(h))
