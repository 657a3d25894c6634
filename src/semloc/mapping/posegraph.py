"""Batch drift correction of a tour: a pose graph with landmarks, solved by least squares (docs/model.md §16
"Drift: pose graph", docs/mapping.md "How drift is handled").

Variables: the robot pose (x, y, θ) at each stop and the position of each object instance. Residuals:
the odometry's relative motion between consecutive stops of a tour (weighted by the drift model: heading
error a random walk in time, translation error a fraction of the distance driven), and each stop's
observation of its object in the robot frame (from depth) against the instance's position. The first stop
of each tour is held at its odometry pose (gauge). Solved with ``scipy.optimize.least_squares`` (sparse
Jacobian pattern; plain squares: a robust loss treats the large residuals of a loop closure as
outliers and leaves the drift in; wrong associations are undone by re-associating after the solve).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

__all__ = ["ScaleEstimator", "Stop", "WallOdometry", "close_loops", "corrected_others", "covisible_points",
           "distinct", "rescaled", "solve", "reassociate", "wall_drift"]


@dataclass(frozen=True)
class Stop:
    """One stop: its class, its odometry pose (x, y, yaw), its object's position in the odometry frame,
    its time (s), the odometry distance driven before it (m), its tour and the walls' direction in the
    odometry frame modulo π/2 (rad, None: not measured); ``others``: points in the odometry frame where another
    object of its class was seen beside its own (§16 "Co-visible objects"); ``beside``: (cls, x, y) in the
    odometry frame, its frames' other located detections (§16 "Seen beside")."""

    cls: str
    pose: tuple
    obs: tuple
    t: float
    travelled: float
    tour: int = 0
    wall: Optional[float] = None
    others: tuple = ()
    beside: tuple = ()

    def local(self) -> np.ndarray:
        """The observation in the robot frame at the stop (what depth measured)."""
        return _to_robot(np.array([self.obs], dtype=float), self.pose)[0]


def _to_robot(points: np.ndarray, pose) -> np.ndarray:
    """Points (m×2) of the odometry frame in the robot frame of ``pose`` (x, y, yaw)."""
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    d = points - (x, y)
    return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)


def _placed(P: np.ndarray, Z: np.ndarray) -> np.ndarray:
    """Robot-frame points ``Z`` (n×2) placed with the poses ``P`` (n×3, one per point)."""
    c, s = np.cos(P[:, 2]), np.sin(P[:, 2])
    return np.stack([P[:, 0] + c * Z[:, 0] - s * Z[:, 1], P[:, 1] + s * Z[:, 0] + c * Z[:, 1]], axis=1)


class ScaleEstimator:
    """The odometry's translation scale, estimated from depth (docs/model.md §16 "Odometry scale").

    When the odometry reports k metres for every metre driven, an object tracked while the robot drives
    toward (or past) it does not stay put in the odometry frame: its located position q moves with the
    robot's odometry position p, q = c + β·(p − p̄) with β = (k − 1)/k, c the object's place. Per *run* (one
    class, one located detection per frame, frames at most ``max_gap`` s apart, consecutive positions q at
    most ``max_jump`` m apart: a jump is another object of the class or a bad depth), the run's slope
    β_r = Σ(p − p̄)·(q − q̄) / Σ|p − p̄|²; β is the median of the runs' slopes and k = 1/(1 − β) (a median, not
    the sums pooled over runs: a few runs on a wrong object or a bad depth skew pooled sums by up to 1 %). A run
    counts with at least ``min_frames`` frames and ``min_motion`` m between its extreme positions.

    >>> e = ScaleEstimator()
    >>> for i in range(10):  # odometry 5 % long: the object seems to move 0.05/1.05 m per odometry metre
    ...     p = (0.105 * i, 0.0); e.add(0.1 * i, {"chair": (p, (3.0 + p[0] * 0.05 / 1.05, 0.0))})
    >>> round(e.scale()[0], 4)
    1.05
    """

    def __init__(self, max_gap: float = 0.5, min_frames: int = 3, min_motion: float = 0.3, max_jump: float = 0.15):
        self.max_gap, self.min_frames, self.min_motion, self.max_jump = max_gap, min_frames, min_motion, max_jump
        self.runs: dict = {}  # class -> (last t, [(p, q)])
        self.slopes: list = []  # β_r of each closed run that counts
        self.sxx = 0.0
        self.n_runs = 0

    def add(self, t: float, points: dict) -> None:
        """One frame at time ``t`` (s): ``{class: (p, q)}``, the robot's odometry position p and the one
        located detection q of that class (both (x, y), odometry frame)."""
        for c in [c for c, (last, _) in self.runs.items() if c not in points or t - last > self.max_gap]:
            self._fold(self.runs.pop(c)[1])
        for c, (p, q) in points.items():
            run = self.runs.setdefault(c, (t, []))[1]
            if run and math.hypot(q[0] - run[-1][1][0], q[1] - run[-1][1][1]) > self.max_jump:
                self._fold(run)  # another object of the class (or a bad depth): a new run
                run = []
            run.append((tuple(p), tuple(q)))
            self.runs[c] = (t, run)

    def end(self) -> None:
        """The stream ends (or the odometry frame changes): open runs are counted."""
        for _, run in self.runs.values():
            self._fold(run)
        self.runs = {}

    def _sums(self, run) -> Optional[tuple]:
        if len(run) < self.min_frames:
            return None
        P = np.array([a for a, _ in run], dtype=float)
        Q = np.array([b for _, b in run], dtype=float)
        if float(np.hypot(*(P.max(axis=0) - P.min(axis=0)))) < self.min_motion:
            return None
        Pc, Qc = P - P.mean(axis=0), Q - Q.mean(axis=0)
        return float((Pc * Qc).sum()), float((Pc * Pc).sum())

    def _fold(self, run) -> None:
        s = self._sums(run)
        if s is not None:
            self.slopes.append(s[0] / s[1])
            self.sxx += s[1]
            self.n_runs += 1

    def scale(self) -> tuple:
        """(k, Σ|p − p̄|² in m² over the runs, runs) so far, open runs included; k = 1.0 without motion."""
        slopes, sxx, n = list(self.slopes), self.sxx, self.n_runs
        for _, run in self.runs.values():
            s = self._sums(run)
            if s is not None:
                slopes, sxx, n = slopes + [s[0] / s[1]], sxx + s[1], n + 1
        beta = float(np.median(slopes)) if slopes else 0.0
        return (1.0 / (1.0 - beta) if beta < 1.0 else math.inf), sxx, n


def rescaled(stops: Sequence["Stop"], scale: dict) -> list:
    """``stops`` with each tour's odometry divided by its scale k (``{tour: k}``, missing: 1): positions about
    the tour's first stop, distances driven; each observation moves with its stop (depth is not rescaled)."""
    out, origin = [], {}
    for s in stops:
        k = scale.get(s.tour, 1.0)
        o = origin.setdefault(s.tour, np.array(s.pose[:2], dtype=float))
        p = np.array(s.pose[:2], dtype=float)
        q = o + (p - o) / k
        d = q - p
        out.append(Stop(s.cls, (float(q[0]), float(q[1]), s.pose[2]), (s.obs[0] + d[0], s.obs[1] + d[1]), s.t,
                        s.travelled / k, s.tour, s.wall, tuple((o_[0] + d[0], o_[1] + d[1]) for o_ in s.others),
                        tuple((c, x + d[0], y + d[1]) for c, x, y in s.beside)))
    return out


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def wall_drift(stops: Sequence[Stop], heading_rw: Optional[float] = None, gate: Optional[float] = None) -> list:
    """Per stop, the odometry's heading error that its walls measure, relative to the tour's first stop with
    walls (rad, unwrapped; None: no wall heading, or one outside the gate).

    A stop's ``wall`` is the walls' direction in the odometry frame modulo π/2: the true direction (the same
    everywhere in a building of right angles) plus the odometry's heading error there. Taken in time order,
    each stop's error is the branch (k·π/2) nearest the last one used; it is used when within ``gate`` +
    3·heading_rw·√Δt of it (Δt since that one), else left out (a wall that is not one of the building's two
    directions, or a bad estimate). Defaults: MappingConfig's ``odom_heading_rw`` and ``wall_gate``."""
    from semloc.perception.walls import wrap_quarter

    heading_rw = _default("odom_heading_rw") if heading_rw is None else heading_rw
    gate = _default("wall_gate") if gate is None else gate
    out: list = [None] * len(stops)
    last: dict = {}  # tour -> (time, wall, unwrapped error) of the last stop used
    for i in sorted(range(len(stops)), key=lambda i: (stops[i].tour, stops[i].t)):
        s = stops[i]
        if s.wall is None or not math.isfinite(s.wall):
            continue
        prev = last.get(s.tour)
        if prev is None:
            out[i] = 0.0
            last[s.tour] = (s.t, float(s.wall), 0.0)
            continue
        t0, w0, e0 = prev
        step = float(wrap_quarter(s.wall - w0))
        if abs(step) <= gate + 3.0 * heading_rw * math.sqrt(max(0.0, s.t - t0)):
            out[i] = e0 + step
            last[s.tour] = (s.t, float(s.wall), e0 + step)
    return out


class WallOdometry:
    """The odometry of one tour with its heading drift taken out frame by frame by the walls (docs/model.md §16
    "Wall odometry"), while the tour is read (causal: the live mapping node needs it too).

    The state is the odometry's heading error b (rad, relative to the tour's first frame with walls), a random
    walk (``heading_rw`` rad/√s). A frame's walls, their direction in the odometry frame modulo π/2
    (``wall``), measure b: ``wrap_quarter(wall − axis − b)`` is the innovation, ``axis`` the first frame's
    value. It is used (Kalman update, measurement σ ``sigma``) when within ``gate`` + 3 of its standard
    deviations; after ``relock`` frames in a row outside the gate that agree among themselves (within
    2·``gate``), b is reset to their median (a first value that was no wall, or a long stretch without walls).
    Frames whose walls came from the image's vanishing points (``relock=False``) are used within the gate
    but, outside it, only rejected: relocks come from depth walls. Each odometry step (the change of (x, y)
    since the last frame) is turned by −b (the mean of b before and after the frame) and added up; the
    heading is yaw − b. Distances are unchanged. Before the first frame with walls b is 0 (the odometry as it
    is).

    Defaults: MappingConfig's ``odom_heading_rw``, ``wall_frame_sigma``, ``wall_frame_gate`` and
    ``wall_relock``. :meth:`step` gives the corrected pose of each frame, in order."""

    def __init__(self, heading_rw: Optional[float] = None, sigma: Optional[float] = None,
                 gate: Optional[float] = None, relock: Optional[int] = None):
        self.heading_rw = _default("odom_heading_rw") if heading_rw is None else float(heading_rw)
        self.sigma = _default("wall_frame_sigma") if sigma is None else float(sigma)
        self.gate = _default("wall_frame_gate") if gate is None else float(gate)
        self.relock = _default("wall_relock") if relock is None else int(relock)
        self.axis: Optional[float] = None
        self.b = 0.0  # heading error estimate (rad)
        self.var = 0.0  # its variance (rad²)
        self._t: Optional[float] = None
        self._odom_xy: Optional[np.ndarray] = None
        self._xy: Optional[np.ndarray] = None
        self._outside: list = []
        self.used = self.rejected = self.relocks = 0
        # per frame, for the smoother: time, odometry step, forward estimate and variance, predicted variance
        # (inf: no smoothing across this frame: the first value or a relock), the corrected pose
        self._hist: dict = {k: [] for k in ("t", "dx", "dy", "b", "var", "pred", "pose", "wall")}
        self._rebase: list = []  # (first, end, jump): frames first..end-1 are off by the jump
        self._ref_from = 0  # the first frame on the current reference (an earlier re-base moved frames onto it)
        self._t_used = 0.0
        self._ref_used = 0  # frames used since the reference (the first value or the last relock) was set
        self._smooth: Optional[tuple] = None

    @property
    def error(self) -> float:
        """The current estimate of the odometry's heading error (rad)."""
        return self.b

    def step(self, t: float, pose: Sequence[float], wall: Optional[float] = None, relock: bool = True) -> tuple:
        """The corrected (x, y, yaw) of the frame at time ``t`` (s) with odometry ``pose`` (x, y, yaw) and the
        walls' direction in the odometry frame ``wall`` (rad, mod π/2; None: not measured). ``relock``
        False: a weaker measurement (the image's vanishing points, not depth) that is used within the gate
        but, outside it, only rejected: it neither counts towards a relock nor breaks a run of them."""
        from semloc.perception.walls import wrap_quarter

        x, y, yaw = (float(v) for v in pose)
        if self._t is not None:
            self.var += self.heading_rw ** 2 * max(0.0, float(t) - self._t)
        self._t = float(t)
        before = self.b
        pred = self.var
        if wall is not None and math.isfinite(wall):
            r = self.sigma ** 2
            if self.axis is None:
                self.axis, self.b, self.var = float(wrap_quarter(wall)), 0.0, r
                before, pred = 0.0, math.inf
                self._t_used = float(t)
            else:
                innov = float(wrap_quarter(wall - self.axis - self.b))
                spread = self.var + r
                inside = abs(innov) <= self.gate + 3.0 * math.sqrt(spread)
                if not inside and not relock:
                    self.rejected += 1  # a weaker measurement outside the gate: neither a relock nor a break
                elif inside:
                    k = self.var / spread
                    self.b += k * innov
                    self.var *= 1.0 - k
                    self._outside = []
                    self.used += 1
                    self._ref_used += 1
                    self._t_used = float(t)
                else:
                    self.rejected += 1
                    self._outside.append(self.b + innov)
                    if self.relock > 0 and len(self._outside) >= self.relock:
                        last = np.array(self._outside[-self.relock:])
                        if float(np.ptp(last)) <= 2.0 * self.gate:
                            jump = float(np.median(last)) - self.b
                            # a jump the heading's random walk cannot have made since the last value used:
                            # the reference (the first frame's walls, or those of the last relock of this
                            # kind) was no wall when fewer than `relock` frames were used on it, so every frame
                            # on it (since it was set; an earlier re-base moved its frames onto it, and a relock
                            # that drift explains keeps it) is re-based by the jump when the tour is smoothed;
                            # a jump away from a reference that many frames used leaves those frames on it
                            here = len(self._hist["t"])
                            if abs(jump) > self.gate + 3.0 * self.heading_rw * math.sqrt(
                                    max(0.0, float(t) - self._t_used)):
                                if self._ref_used < self.relock:
                                    self._rebase.append((self._ref_from, here, jump))
                                else:  # a supported reference left: the frames on it stay where they are
                                    self._ref_from = here
                            self._ref_used = 0
                            self.b, self.var = self.b + jump, r
                            self._outside = []
                            self.relocks += 1
                            pred = math.inf
                            self._t_used = float(t)
        odom = np.array([x, y])
        d = np.zeros(2) if self._xy is None else odom - self._odom_xy
        if self._xy is None:
            self._xy = odom.copy()
        else:
            a = -0.5 * (before + self.b)
            c, s = math.cos(a), math.sin(a)
            self._xy = self._xy + np.array([c * d[0] - s * d[1], s * d[0] + c * d[1]])
        self._odom_xy = odom
        out = (float(self._xy[0]), float(self._xy[1]), float(_wrap(yaw - self.b)))
        h = self._hist
        for key, v in (("t", float(t)), ("dx", float(d[0])), ("dy", float(d[1])), ("b", self.b),
                       ("var", self.var), ("pred", pred), ("pose", out),
                       ("wall", float(wall) if wall is not None and math.isfinite(wall) else math.nan)):
            h[key].append(v)
        self._smooth = None
        return out

    def smoothed(self) -> tuple:
        """The whole tour again with the heading error smoothed (Rauch–Tung–Striebel: every frame's estimate
        also uses the walls seen after it, so a stretch without walls is bridged from both ends): (t (n,),
        the corrected poses :meth:`step` gave (n×3), the smoothed poses (n×3)), re-integrated from the same
        odometry steps and the same start."""
        if self._smooth is not None:
            return self._smooth
        h = self._hist
        n = len(h["t"])
        bf, var, pred = np.array(h["b"]), np.array(h["var"]), np.array(h["pred"])
        for k0, k, jump in self._rebase:  # a wrong reference: every frame on it takes the relock's correction
            bf[k0:k] += jump                # (the frames an earlier re-base moved onto it too: they share it)
        bs = bf.copy()
        for k in range(n - 2, -1, -1):
            gain = var[k] / pred[k + 1] if np.isfinite(pred[k + 1]) and pred[k + 1] > 0 else 0.0
            bs[k] = bf[k] + gain * (bs[k + 1] - bf[k])
        causal = np.array(h["pose"], dtype=float).reshape(n, 3)
        smooth = causal.copy()
        if n:
            a = -0.5 * (bs[:-1] + bs[1:])
            dx, dy = np.array(h["dx"][1:]), np.array(h["dy"][1:])
            steps = np.stack([np.cos(a) * dx - np.sin(a) * dy, np.sin(a) * dx + np.cos(a) * dy], axis=1)
            smooth[1:, :2] = causal[0, :2] + np.cumsum(steps, axis=0)
            smooth[:, 2] = _wrap(causal[:, 2] + np.array(h["b"]) - bs)  # the yaw less b_s instead of b_f
        walls = np.array(h["wall"], dtype=float)
        self._smooth = (np.array(h["t"]), causal, smooth, walls - bs)
        return self._smooth

    def smoothed_wall(self, t0: float, t1: float) -> Optional[float]:
        """The walls' direction (mod π/2) in the smoothed frame over the frames from ``t0`` to ``t1`` (s): the
        quarter-circular median of each frame's walls less its smoothed heading error; None without walls."""
        from semloc.perception.walls import wrap_quarter

        ts, _, _, walls = self.smoothed()
        w = walls[(ts >= t0 - 1e-9) & (ts <= t1 + 1e-9)]
        w = w[np.isfinite(w)]
        if not len(w):
            return None
        ang = 4.0 * w  # quarter-circular: mod π/2 as a full circle
        ref = math.atan2(float(np.sin(ang).sum()), float(np.cos(ang).sum())) / 4.0
        return float(wrap_quarter(ref + float(np.median(wrap_quarter(w - ref)))))

    def resmoothed(self, t: float, pose: Sequence[float], xy: Optional[Sequence[float]] = None) -> tuple:
        """A pose given in :meth:`step`'s corrected frame at time ``t`` (and a point ``xy`` in that frame, e.g.
        an object located then), moved as the smoothed trajectory moves the frame nearest ``t``: (pose, xy)."""
        ts, causal, smooth, _ = self.smoothed()
        if not len(ts):
            return tuple(pose), None if xy is None else tuple(xy)
        k = int(np.clip(np.searchsorted(ts, t), 0, len(ts) - 1))
        if k > 0 and abs(ts[k - 1] - t) < abs(ts[k] - t):
            k -= 1
        rot = float(_wrap(smooth[k, 2] - causal[k, 2]))
        c, s = math.cos(rot), math.sin(rot)

        def move(p):
            d = np.asarray(p[:2], dtype=float) - causal[k, :2]
            return smooth[k, 0] + c * d[0] - s * d[1], smooth[k, 1] + s * d[0] + c * d[1]

        px, py = move(pose)
        new_pose = (float(px), float(py), float(_wrap(float(pose[2]) + rot)))
        return new_pose, None if xy is None else tuple(float(v) for v in move(xy))


def _default(name: str):
    """The default of a MappingConfig setting (one table: semloc.mapping.builder)."""
    from semloc.mapping.builder import MappingConfig

    return getattr(MappingConfig(), name)


def solve(stops: Sequence[Stop], assoc: Sequence[int], heading_rw: Optional[float] = None,
          heading_noise: float = 0.02, scale_err: Optional[float] = None, step_noise: float = 0.02,
          obs_sigma: Optional[float] = None, wall_sigma: Optional[float] = None,
          wall_gate: Optional[float] = None) -> tuple:
    """The corrected poses (n×3) and instance positions ({instance: (x, y)}) of ``stops`` with ``assoc[i]``
    the instance of stop i. Odometry edge i→i+1 (same tour): σ_θ² = heading_noise² + heading_rw²·Δt,
    σ_xy = step_noise + scale_err·(distance driven); observation: σ = obs_sigma (m). Stops with walls
    (:func:`wall_drift`, gate ``wall_gate``): the corrected heading θ_i = odometry θ_i − error_i + c_tour,
    σ = wall_sigma, with one free offset c per tour (the error of the tour's first stop with walls).
    A setting left None is MappingConfig's (odom_heading_rw, odom_scale_err, obs_sigma, wall_sigma, wall_gate)."""
    from scipy.optimize import least_squares
    from scipy.sparse import lil_matrix

    heading_rw = _default("odom_heading_rw") if heading_rw is None else heading_rw
    scale_err = _default("odom_scale_err") if scale_err is None else scale_err
    obs_sigma = _default("obs_sigma") if obs_sigma is None else obs_sigma
    wall_sigma = _default("wall_sigma") if wall_sigma is None else wall_sigma
    wall_gate = _default("wall_gate") if wall_gate is None else wall_gate
    n = len(stops)
    P0 = np.array([s.pose for s in stops], dtype=float)
    Z = np.array([s.local() for s in stops])
    inst = sorted(set(assoc))
    col = {k: 3 * n + 2 * j for j, k in enumerate(inst)}
    L0 = np.array([np.mean([stops[i].obs for i in range(n) if assoc[i] == k], axis=0) for k in inst])
    edges = []
    for i in range(n - 1):
        a, b = stops[i], stops[i + 1]
        if a.tour != b.tour:
            continue
        c, s = math.cos(P0[i, 2]), math.sin(P0[i, 2])
        d = P0[i + 1, :2] - P0[i, :2]
        rel = (c * d[0] + s * d[1], -s * d[0] + c * d[1], float(_wrap(P0[i + 1, 2] - P0[i, 2])))
        dt = max(0.0, b.t - a.t)
        dist = max(0.0, b.travelled - a.travelled)
        edges.append((i, rel, 1.0 / (step_noise + scale_err * dist),
                      1.0 / math.sqrt(heading_noise ** 2 + heading_rw ** 2 * dt)))
    anchors = [i for i in range(n) if i == 0 or stops[i].tour != stops[i - 1].tour]
    w_obs = 1.0 / obs_sigma
    drift = wall_drift(stops, heading_rw, wall_gate)
    walled = [i for i in range(n) if drift[i] is not None]
    tours = sorted({stops[i].tour for i in walled})
    ccol = {t: 3 * n + 2 * len(inst) + j for j, t in enumerate(tours)}  # per tour: the offset c
    w_wall = 1.0 / wall_sigma
    n_res = 3 * len(edges) + 2 * n + 3 * len(anchors) + len(walled)

    def residuals(x):
        P = x[:3 * n].reshape(n, 3)
        r = np.empty(n_res)
        m = 0
        for i, rel, wxy, wth in edges:
            c, s = math.cos(P[i, 2]), math.sin(P[i, 2])
            d = P[i + 1, :2] - P[i, :2]
            r[m] = (c * d[0] + s * d[1] - rel[0]) * wxy
            r[m + 1] = (-s * d[0] + c * d[1] - rel[1]) * wxy
            r[m + 2] = _wrap(P[i + 1, 2] - P[i, 2] - rel[2]) * wth
            m += 3
        c, s = np.cos(P[:, 2]), np.sin(P[:, 2])
        wx = P[:, 0] + c * Z[:, 0] - s * Z[:, 1]
        wy = P[:, 1] + s * Z[:, 0] + c * Z[:, 1]
        for i in range(n):
            j = col[assoc[i]]
            r[m] = (wx[i] - x[j]) * w_obs
            r[m + 1] = (wy[i] - x[j + 1]) * w_obs
            m += 2
        for i in anchors:  # gauge: each tour's first stop stays where its odometry put it
            r[m:m + 2] = (P[i, :2] - P0[i, :2]) * 100.0
            r[m + 2] = _wrap(P[i, 2] - P0[i, 2]) * 100.0
            m += 3
        for i in walled:
            r[m] = _wrap(P[i, 2] - (P0[i, 2] - drift[i] + x[ccol[stops[i].tour]])) * w_wall
            m += 1
        return r

    J = lil_matrix((n_res, 3 * n + 2 * len(inst) + len(tours)), dtype=int)
    m = 0
    for i, *_ in edges:
        J[m:m + 3, 3 * i:3 * i + 6] = 1
        m += 3
    for i in range(n):
        J[m:m + 2, 3 * i:3 * i + 3] = 1
        j = col[assoc[i]]
        J[m:m + 2, j:j + 2] = 1
        m += 2
    for i in anchors:
        J[m:m + 3, 3 * i:3 * i + 3] = 1
        m += 3
    for i in walled:
        J[m, 3 * i + 2] = 1
        J[m, ccol[stops[i].tour]] = 1
        m += 1
    x0 = np.concatenate([P0.ravel(), L0.ravel(), np.zeros(len(tours))])
    res = least_squares(residuals, x0, jac_sparsity=J, method="trf", max_nfev=200)
    P = res.x[:3 * n].reshape(n, 3)
    P[:, 2] = _wrap(P[:, 2])
    L = {k: (float(res.x[col[k]]), float(res.x[col[k] + 1])) for k in inst}
    return P, L


def corrected(stops: Sequence[Stop], P: np.ndarray) -> np.ndarray:
    """Each stop's observation placed with its corrected pose (n×2)."""
    return _placed(P, np.array([s.local() for s in stops]))


def corrected_others(stops: Sequence[Stop], P: np.ndarray, points: Optional[Sequence] = None) -> list:
    """Each stop's co-visible points (``Stop.others``; or ``points[i]``, any (x, y) points of stop i in the
    odometry frame, e.g. its beside points) placed with its corrected pose, as :func:`corrected` places its
    observation: a list of (m×2) arrays."""
    out = []
    for i, (s, p) in enumerate(zip(stops, P)):
        pts = s.others if points is None else points[i]
        if not len(pts):
            out.append(np.zeros((0, 2)))
            continue
        loc = _to_robot(np.asarray(pts, dtype=float).reshape(-1, 2), s.pose)
        out.append(_placed(np.repeat(np.asarray(p, dtype=float)[None, :], len(loc), axis=0), loc))
    return out


def covisible_points(points: Sequence, radius: float, min_count: int) -> tuple:
    """§16 "Co-visible objects": the places where a stop's frames saw another object of its class. ``points``
    (one per frame and detection, odometry frame) are grouped greedily in order, each joining the first group
    whose mean is within ``radius``; the means of groups of at least ``min_count`` points, as a tuple of (x, y)
    (fewer: a false detection)."""
    groups: list = []  # [sum x, sum y, n]
    for x, y in points:
        for g in groups:
            if math.hypot(g[0] / g[2] - x, g[1] / g[2] - y) <= radius:
                g[0] += x
                g[1] += y
                g[2] += 1
                break
        else:
            groups.append([float(x), float(y), 1])
    return tuple((g[0] / g[2], g[1] / g[2]) for g in groups if g[2] >= min_count)


def distinct(p, q, others_p=(), others_q=()) -> bool:
    """§16 "Co-visible objects": whether the objects at ``p`` and ``q`` (one class) are two, by what was seen
    beside them: a point where another object of the class was seen beside ``p`` (``others_p``) lies nearer
    to ``q`` than ``p`` does, or one seen beside ``q`` lies nearer to ``p`` than ``q`` does."""
    p, q = np.asarray(p, dtype=float), np.asarray(q, dtype=float)
    d = float(np.hypot(*(p - q)))
    for o in others_p:
        if float(np.hypot(*(np.asarray(o, dtype=float) - q))) < d:
            return True
    for o in others_q:
        if float(np.hypot(*(np.asarray(o, dtype=float) - p))) < d:
            return True
    return False


def reassociate(stops: Sequence[Stop], Q: np.ndarray, gate: float, weights: Optional[Sequence[float]] = None,
                others: Optional[Sequence] = None) -> list[int]:
    """Stops (in order) into instances again from their corrected positions ``Q``: nearest instance of the
    class within ``gate`` of its (weighted) mean, else a new one. After correction the drift no longer needs
    a growing gate, and revisits the drift hid become one instance. ``others``: per stop, its co-visible
    points placed like ``Q`` (:func:`corrected_others`); a stop does not join an instance from which it is
    :func:`distinct` (None: no such test)."""
    w = np.ones(len(stops)) if weights is None else np.asarray(weights, dtype=float)
    sums: list = []  # [cls, weighted sum, weight, co-visible points of its stops]
    out = []
    for i, s in enumerate(stops):
        mine = () if others is None else others[i]
        best, best_d = None, math.inf
        for k, (cls, acc, tot, near) in enumerate(sums):
            if cls != s.cls:
                continue
            m = acc / tot
            d = float(np.hypot(*(m - Q[i])))
            if d <= gate and d < best_d and not (others is not None and distinct(m, Q[i], near, mine)):
                best, best_d = k, d
        if best is None:
            sums.append([s.cls, Q[i] * w[i], w[i], list(mine)])
            best = len(sums) - 1
        else:
            sums[best][1] = sums[best][1] + Q[i] * w[i]
            sums[best][2] += w[i]
            sums[best][3].extend(mine)
        out.append(best)
    return out


def close_loops(stops: Sequence[Stop], Q: np.ndarray, assoc: Sequence[int], gate: float, search: float,
                max_yaw: float, min_inliers: int = 3, min_share: float = 0.5, window: int = 10) -> list[int]:
    """Loop closures the gate missed, found by place: wherever a stop starts a new instance, the instances
    first seen in the ``window`` stops from there on (one tour; the robot thought it was somewhere new), when
    at least ``min_inliers``, are registered rigidly (class-consistent, semloc.mapping.register) onto
    the instances seen before it; when at least ``min_inliers`` and ``min_share`` of its instances then lie
    within ``gate`` of an older instance of their class, under a turn of at most ``max_yaw`` (rad) that
    moves the episode's centre by at most ``search`` (m), they are those older instances (a revisit the
    drift had carried beyond the gate). Returns the new association (instance ids per stop; merged
    instances take the older id)."""
    from semloc.mapping.register import register_points

    out = list(assoc)
    n = len(stops)
    if n == 0:
        return out
    first: dict = {}
    for i, k in enumerate(out):
        first.setdefault(k, i)

    def means() -> dict:
        acc: dict = {}
        for m, k in enumerate(out):
            acc.setdefault(k, []).append(Q[m])
        return {k: np.mean(v, axis=0) for k, v in acc.items()}

    pos = means()  # instance positions (the mean of their stops); again after every merge
    i = 0
    while i < n:
        if first.get(out[i]) != i:  # a stop of an instance seen before: no episode starts here
            i += 1
            continue
        j = i
        while j < n and j < i + window and stops[j].tour == stops[i].tour:
            j += 1
        ep = sorted({out[m] for m in range(i, j) if first.get(out[m], -1) >= i})
        if len(ep) >= min_inliers:
            older = sorted({out[m] for m in range(i) if stops[m].tour == stops[i].tour})
            centre = np.mean([pos[k] for k in ep], axis=0)
            near = [k for k in older if float(np.hypot(*(pos[k] - centre))) <= search + 10.0]
            if len(near) >= min_inliers:
                src = [(stops[first[k]].cls, tuple(pos[k])) for k in ep]
                dst = [(stops[first[k]].cls, tuple(pos[k])) for k in near]
                reg = register_points(src, dst, gate)
                R, t = reg["R"], reg["t"]
                yaw = math.atan2(R[1, 0], R[0, 0])
                shift = float(np.hypot(*(R @ centre + t - centre)))
                if abs(yaw) <= max_yaw and shift <= search:
                    pairs = []  # (distance, episode instance, older instance), one to one
                    for k in ep:
                        p = R @ pos[k] + t
                        for o in near:
                            if stops[first[o]].cls == stops[first[k]].cls:
                                d = float(np.hypot(*(p - pos[o])))
                                if d <= gate:
                                    pairs.append((d, k, o))
                    pairs.sort()
                    used_k, used_o, merge = set(), set(), {}
                    for d, k, o in pairs:
                        if k not in used_k and o not in used_o:
                            used_k.add(k)
                            used_o.add(o)
                            merge[k] = o
                    if len(merge) >= min_inliers and len(merge) >= min_share * len(ep):
                        for m in range(n):
                            if out[m] in merge:
                                out[m] = merge[out[m]]
                        for k in merge:
                            first.pop(k, None)
                        pos = means()
                        i = j
                        continue
        i += 1
    return out
