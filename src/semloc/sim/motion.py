"""Geometric walks: where the robot truly is, frame by frame, in a world's layout.

:func:`semloc.sim.walk.teleop_walk` chooses *what* the teleoperator looks at
(the graph walk: neighbours, rare backtracking, a kidnap); this module turns
that choice into motion in the :class:`semloc.sim.layout.Layout`, so that the
rendered images, the odometry and the ground truth agree with the map:

* **View of node i**: the robot stands on node i's viewing line at
  ``d + A`` m from it (``d`` ~ U(VIEW_DISTANCE), U(DOOR_VIEW_DISTANCE) for a
  door, ``A`` ~ U(APPROACH), shortened when an object is in the way or the
  spot leaves the room), finishes the turn that brings the object into view
  (it enters from the side the robot turns towards, about ``ENTER_VISIBLE``
  of it in view at first), drives ``A`` m straight towards it, and starts the
  turn towards where it goes next (the object leaves the view on the other
  side). While driving, its heading is off the viewing line by a small
  random angle: the object is seen up to ``VIEW_LATERAL`` of the image width
  off centre.
* **Transit from i to j**: turn and drive along :func:`semloc.sim.layout.route`
  from the end of view i to the start of view j: in-room paths around the
  objects, through the doorway of each door on the way, lifts and stairs as a
  carried jump (no wheel motion) to the same place of the other floor.
* **Kidnap**: the robot is carried (no wheel motion) to the start of the next
  view.

Motion is a list of primitives (turn in place at ``TURN_RATE`` / drive straight
at ``DRIVE_SPEED``, or a carried jump), each with the constant teleop command
that produces it; :func:`geometric_schedule` samples them at the frame rate
into :class:`semloc.sim.walk.FrameTruth` with the true pose, the room and the
command. :class:`Odometry` integrates the true motion into a drifting
``/odom`` (docs/simulate.md, "Geometry").
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from semloc.core.geometry import wrap_angle
from semloc.sim import layout as L
from semloc.sim.walk import FrameTruth, Segment

DRIVE_SPEED = 0.7  # m/s, transits and approaches
TURN_RATE = 1.5  # rad/s, turns of a transit
VIEW_TURN_RATE = 2.0  # rad/s at most, the turns that bring an object into view and out of it
ENTER_VISIBLE = 0.35  # fraction of the object in view when its view starts and ends
VIEW_ENTER, VIEW_LEAVE = 0.22, 0.16  # shares of a view's duration spent turning in / out


def _unit(h: float) -> np.ndarray:
    return np.array([math.cos(h), math.sin(h)])


@dataclass
class ViewPlan:
    node: int
    room: int
    start: np.ndarray  # where the view starts (d + A from the object)
    end: np.ndarray  # where it ends
    yaw: float  # heading while driving from start to end
    offset: float  # |yaw offset| at which ENTER_VISIBLE of the object is in view


@dataclass
class Prim:
    """A piece of motion: from (p0, yaw0) at t0 to (p1, yaw0 + dyaw) at t1 at constant velocity, with the teleop
    command ``cmd`` (linear, angular); ``carried``: a jump at t1 (kidnap, lift) without wheel motion."""

    t0: float
    t1: float
    p0: np.ndarray
    yaw0: float
    p1: np.ndarray
    dyaw: float
    seg: int
    cmd: tuple = (0.0, 0.0)
    carried: bool = False
    room_after: Optional[int] = None  # for a jump: the room it lands in
    door: Optional[int] = None  # node index of the door driven through

    def at(self, t: float):
        u = 0.0 if self.t1 <= self.t0 else min(1.0, max(0.0, (t - self.t0) / (self.t1 - self.t0)))
        if self.carried:
            return self.p0, self.yaw0
        return self.p0 + (self.p1 - self.p0) * u, self.yaw0 + self.dyaw * u


def plan_view(lay: L.Layout, i: int, rng: np.random.Generator) -> ViewPlan:
    """Where the view of node i starts and ends and the heading while approaching (see the module doc)."""
    door = lay.classes[i] == "door"
    d = float(rng.uniform(*(L.DOOR_VIEW_DISTANCE if door else L.VIEW_DISTANCE)))
    a = float(rng.uniform(*L.APPROACH))
    jit = float(rng.uniform(-L.VIEW_LATERAL, L.VIEW_LATERAL))
    h = lay.heading(i)
    yaw = h + math.atan(jit * 2 * math.tan(L.HFOV / 2))  # the object jit·W right of the image centre
    m = int(lay.node_room[i])
    end = lay.view_spot(i, d)
    room = lay.rooms[m]
    start = end
    for k in (1.0, 0.6, 0.3):
        s = end - a * k * _unit(yaw)
        if room.contains(s, L.ROBOT_RADIUS) and lay.clearance(s, end, m, exclude=(i,)) >= L.ROBOT_RADIUS:
            start = s
            break
    dist = float(np.linalg.norm(lay.positions[i] - start))
    alpha = math.atan(L.CLASS_WIDTH.get(lay.classes[i], 1.0) * 0.4 / max(dist, 0.5))
    return ViewPlan(i, m, start, end, yaw, L.HFOV / 2 + alpha * (1 - 2 * ENTER_VISIBLE))


def transit_estimate(lay: L.Layout):
    """``transit_time(i, j)`` for :func:`semloc.sim.walk.teleop_walk`: seconds to drive from the middle of node i's
    view to the middle of node j's (route length / DRIVE_SPEED + turns / TURN_RATE), cached."""
    cache: dict = {}

    def estimate(i: int, j: int) -> float:
        if (i, j) not in cache:
            mid = lambda k: lay.view_spot(k, 2.2 if lay.classes[k] == "door" else 2.0)  # noqa: E731
            legs = L.route(lay, mid(i), int(lay.node_room[i]), mid(j), int(lay.node_room[j]), exclude=(i, j))
            here, yaw, t = mid(i), lay.heading(i), 0.0
            for leg in legs:
                if leg.jump:
                    here = np.asarray(leg.points[0], float)
                    continue
                for q in leg.points:
                    v = np.asarray(q, float) - here
                    n = float(np.linalg.norm(v))
                    if n > 1e-3:
                        h = math.atan2(v[1], v[0])
                        t += abs(wrap_angle(h - yaw)) / TURN_RATE + n / DRIVE_SPEED
                        yaw = h
                    here = np.asarray(q, float)
            t += abs(wrap_angle(lay.heading(j) - yaw)) / TURN_RATE
            cache[(i, j)] = t
        return cache[(i, j)]

    return estimate


class _Builder:
    def __init__(self, lay: L.Layout):
        self.lay = lay
        self.prims: list[Prim] = []
        self.t = 0.0
        self.p = np.zeros(2)
        self.yaw = 0.0

    def turn(self, dyaw: float, rate: float, seg: int, duration: Optional[float] = None):
        if abs(dyaw) < 1e-9 and not duration:
            return
        dur = abs(dyaw) / rate if duration is None else duration
        wz = dyaw / dur if dur > 0 else 0.0
        self.prims.append(Prim(self.t, self.t + dur, self.p.copy(), self.yaw, self.p.copy(), dyaw, seg,
                               (0.0, round(wz, 6))))
        self.t += dur
        self.yaw += dyaw

    def drive(self, q, seg: int, duration: Optional[float] = None, door: Optional[int] = None):
        q = np.asarray(q, float)
        n = float(np.linalg.norm(q - self.p))
        if n < 1e-6 and not duration:
            return
        dur = n / DRIVE_SPEED if duration is None else duration
        self.prims.append(Prim(self.t, self.t + dur, self.p.copy(), self.yaw, q.copy(), 0.0, seg,
                               (round(n / dur, 6) if dur > 0 else 0.0, 0.0), door=door))
        self.t += dur
        self.p = q

    def goto(self, q, seg: int, door: Optional[int] = None):
        q = np.asarray(q, float)
        v = q - self.p
        if float(np.linalg.norm(v)) < 1e-3:
            return
        self.turn(float(wrap_angle(math.atan2(v[1], v[0]) - self.yaw)), TURN_RATE, seg)
        self.drive(q, seg, door=door)

    def jump(self, q, yaw: float, seg: int, room_after: int, duration: float = 0.0):
        self.prims.append(Prim(self.t, self.t + duration, self.p.copy(), self.yaw, np.asarray(q, float).copy(),
                               0.0, seg, (0.0, 0.0), carried=True, room_after=room_after))
        self.t += duration
        self.p = np.asarray(q, float).copy()
        self.yaw = float(yaw)


def _landing_room(lay: L.Layout, p, floor) -> int:
    cand = [r.index for r in lay.rooms if r.contains(p) and r.floor != floor]
    if cand:
        return cand[0]
    m = lay.room_at(p)
    return m if m is not None else lay.nearest_room(p)


def _first_target(here, legs) -> Optional[np.ndarray]:
    for leg in legs:
        if leg.jump:
            return None
        for q in leg.points:
            if float(np.linalg.norm(np.asarray(q, float) - here)) > 0.05:
                return np.asarray(q, float)
    return None


LIFT_S = 2.0  # s standing in a lift or on the stairs before coming out on the other floor


def build_motion(world, lay: L.Layout, segs: list, rng: np.random.Generator) -> tuple[list[Prim], list]:
    """Motion primitives of a graph walk ``segs`` in the layout; returns (prims, view plans by segment)."""
    plans: dict[int, ViewPlan] = {k: plan_view(lay, s.node, rng) for k, s in enumerate(segs) if s.kind == "view"}
    b = _Builder(lay)
    view_idx = sorted(plans)
    for k, s in enumerate(segs):
        if s.kind == "view":
            vp = plans[k]
            # where this view is entered from: the transit left the robot at vp.start, turned part of the way
            if k == 0 or s.kidnap:
                side = 1.0 if rng.random() < 0.5 else -1.0
                if k == 0:
                    b.p, b.yaw = vp.start.copy(), vp.yaw - side * vp.offset
                else:
                    b.jump(vp.start, vp.yaw - side * vp.offset, k, vp.room)
            rest = float(wrap_angle(vp.yaw - b.yaw))
            nxt = next((j for j in view_idx if j > k), None)
            # the turn out of view: towards the first waypoint of the route to the next view
            out = 0.0
            if nxt is not None and not segs[nxt].kidnap:
                legs = L.route(lay, vp.end, vp.room, plans[nxt].start, plans[nxt].room, exclude=(s.node, plans[nxt].node))
                q = _first_target(vp.end, legs)
                if q is not None:
                    want = float(wrap_angle(math.atan2(q[1] - vp.end[1], q[0] - vp.end[0]) - vp.yaw))
                    out = math.copysign(min(abs(want), vp.offset), want)
            elif nxt is not None:
                out = vp.offset * (1.0 if rng.random() < 0.5 else -1.0)
            D = s.duration
            t_in = max(VIEW_ENTER * D, abs(rest) / VIEW_TURN_RATE) if abs(rest) > 1e-6 else 0.0
            t_out = max(VIEW_LEAVE * D, abs(out) / VIEW_TURN_RATE) if abs(out) > 1e-6 else 0.0
            t_drive = max(0.5 * D, D - t_in - t_out)
            b.turn(rest, VIEW_TURN_RATE, k, duration=t_in if t_in > 0 else None)
            b.yaw = vp.yaw  # exact (no accumulated rounding)
            b.drive(vp.end, k, duration=t_drive)
            b.turn(out, VIEW_TURN_RATE, k, duration=t_out if t_out > 0 else None)
            continue
        # transit to the next view
        nxt = next((j for j in view_idx if j > k), None)
        if nxt is None:
            break
        vp_from, vp = plans[max(j for j in view_idx if j < k)], plans[nxt]
        legs = L.route(lay, b.p, vp_from.room, vp.start, vp.room, exclude=(vp_from.node, vp.node))
        floor = lay.rooms[vp_from.room].floor
        for leg in legs:
            if leg.jump:
                room_after = _landing_room(lay, leg.points[0], floor)
                b.jump(leg.points[0], b.yaw, k, room_after, duration=LIFT_S)
                floor = lay.rooms[room_after].floor
                continue
            door = None if leg.door is None else lay.doors[leg.door].node
            pts = list(leg.points)
            for n, q in enumerate(pts):
                b.goto(q, k, door=door if (door is not None and n == len(pts) - 1) else None)
        # the last turn, short of the view's heading by the offset at which the object enters the view
        want = float(wrap_angle(vp.yaw - b.yaw))
        left = math.copysign(max(0.0, abs(want) - vp.offset), want)
        b.turn(left, TURN_RATE, k)
    return b.prims, plans


def geometric_schedule(world, lay: L.Layout, segs: list[Segment], fps: float, rng: np.random.Generator,
                       n_frames: Optional[int] = None) -> list[FrameTruth]:
    """Per-frame ground truth of a graph walk driven in the layout: true pose, room, command, node in view."""
    prims, plans = build_motion(world, lay, segs, rng)
    if not prims:
        raise ValueError("empty walk")
    t_end = prims[-1].t1
    n = n_frames if n_frames is not None else max(1, int(math.floor(t_end * fps)) + 1)
    starts = [p.t0 for p in prims]
    out: list[FrameTruth] = []
    room = plans[min(plans)].room
    floor = lay.rooms[room].floor
    last_t = -1.0
    jumps = [(p.t1, p.room_after) for p in prims if p.carried]
    span: dict = {}
    for q in prims:
        a, b_ = span.get(q.seg, (q.t0, q.t1))
        span[q.seg] = (min(a, q.t0), max(b_, q.t1))
    for f in range(n):
        t = f / fps
        k = max(0, bisect.bisect_right(starts, t) - 1)
        while k + 1 < len(prims) and prims[k].t1 <= t and prims[k + 1].t0 <= t:
            k += 1
        pr = prims[k]
        p, yaw = pr.at(t)
        carried = False
        for tj, ra in jumps:
            if last_t < tj <= t:
                carried, room = True, ra
                floor = lay.rooms[ra].floor
        last_t = t
        if not carried:
            m = lay.room_at(p, floor=floor)
            if m is not None:
                room = m
        s = segs[pr.seg]
        kidnap = bool(s.kidnap and carried)
        if s.kind == "view":
            i = s.node
            node, at = i, i
            full = pr.cmd[0] > 0
            vis = 1.0 if full else ENTER_VISIBLE
        else:
            node, vis = None, 0.0
            j = s.next_node
            s0, s1 = span[pr.seg]
            u = (t - s0) / max(s1 - s0, 1e-9)
            at = j if (room == int(lay.node_room[j]) and (room != int(lay.node_room[s.node]) or u >= 0.5)) else s.node
        target = at
        dist = float(np.linalg.norm(lay.positions[target] - p))
        cmd = pr.cmd if t < pr.t1 or k == len(prims) - 1 else (0.0, 0.0)
        out.append(FrameTruth(t, node, at, float(wrap_angle(yaw)), vis, dist, kidnap, pr.seg,
                              pose=(float(p[0]), float(p[1]), float(wrap_angle(yaw))), room=int(room),
                              carried=carried, cmd=cmd if not carried else (0.0, 0.0), door=pr.door))
    return out


class Odometry:
    """Wheel odometry of a geometric walk (docs/simulate.md, "Odometry").

    The odom frame is where the robot started: ``/odom`` starts at (0, 0, 0)
    and integrates each frame's true motion (the change of the true pose in the
    robot's own frame; nothing while carried) with a translation scale error
    ``1 + ε`` (ε ~ N(0, ``scale_sigma``), fixed per recording) along a heading
    that drifts: a random-walk bias (``sigma`` rad/√s) added to the integrated
    turns. The reported yaw also has white noise (``noise`` rad, not
    integrated). ``origin`` is the true map pose of the odom frame's origin for
    drift-free odometry: map pose = origin ∘ (drift-free odom pose); it is the
    start pose and changes only when the robot is carried.
    """

    def __init__(self, rng: np.random.Generator, sigma: float = 0.01, noise: float = 0.01, scale_sigma: float = 0.02):
        self.rng, self.sigma, self.noise = rng, sigma, noise
        self.scale = 1.0 + float(np.clip(rng.normal(0.0, scale_sigma), -3 * scale_sigma, 3 * scale_sigma))
        self.bias = 0.0
        self.x = self.y = self.th = 0.0  # integrated turns without the bias
        self.ideal = np.zeros(3)  # drift-free odom pose
        self.origin: Optional[np.ndarray] = None
        self.last: Optional[tuple] = None  # (t, true pose)

    def step(self, t: float, pose, carried: bool = False) -> tuple:
        """The odometry (x, y, yaw, forward speed, yaw rate) at time t with the robot at true ``pose``."""
        pose = np.asarray(pose, float)
        vx = wz = 0.0
        if self.last is None:
            self.origin = pose.copy()
        else:
            t0, p0 = self.last
            dt = max(t - t0, 0.0)
            self.bias += self.sigma * math.sqrt(dt) * float(self.rng.standard_normal())
            if carried:
                # the wheels did not move: the drift-free odom stays, the odom origin moves with the robot
                self.origin = _compose(pose, _inverse(self.ideal))
            else:
                c, s = math.cos(p0[2]), math.sin(p0[2])
                dx, dy = pose[0] - p0[0], pose[1] - p0[1]
                fwd, lat = c * dx + s * dy, -s * dx + c * dy  # motion in the robot's frame
                dth = float(wrap_angle(pose[2] - p0[2]))
                h_mid = self.th + self.bias + dth / 2
                self.x += self.scale * (fwd * math.cos(h_mid) - lat * math.sin(h_mid))
                self.y += self.scale * (fwd * math.sin(h_mid) + lat * math.cos(h_mid))
                self.th += dth
                hi = self.ideal[2] + dth / 2
                self.ideal = self.ideal + [fwd * math.cos(hi) - lat * math.sin(hi), fwd * math.sin(hi) + lat * math.cos(hi),
                                           dth]
                if dt > 0:
                    vx, wz = self.scale * fwd / dt, dth / dt
        self.last = (t, pose)
        yaw = float(wrap_angle(self.th + self.bias + self.noise * float(self.rng.standard_normal())))
        return self.x, self.y, yaw, vx, wz


def _compose(a, b) -> np.ndarray:
    """Pose a ∘ b: b expressed in a's frame, taken to a's parent."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], float(wrap_angle(a[2] + b[2]))])


def _inverse(a) -> np.ndarray:
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([-(c * a[0] + s * a[1]), -(-s * a[0] + c * a[1]), -a[2]])
