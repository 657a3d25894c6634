"""The laptop side of the live view: :class:`MonitorClient`.

Finds robots through their ``semloc/<robot>/alive`` liveliness tokens (with
history, so a monitor started late or restarted sees robots at once), asks
each for its map, decodes everything it publishes and keeps short histories
for the plots. ``snapshot()`` gives a JSON-able view used by both the
terminal and the web page of ``semloc monitor``.

It trusts only the robot: the map reply names the robot's Zenoh session (the
reply's ``replier_id``, which Zenoh sets, and the ``zid`` the bridge writes
in the map must agree, and one session only may answer), and a sample on
``semloc/<robot>/...`` is shown only if its Zenoh source info names that
session. Samples before the map is known (``unverified``) and samples or
replies from any other session (``foreign``) are ignored and counted
(``RobotView.ignored``, ``ignored`` in the snapshot). docs/bridge.md says
what this does and does not stop.
"""
from __future__ import annotations

import collections
import fnmatch
import threading
import time
from typing import Dict, Optional

import numpy as np

from . import wire
from .errors import SessionError
from .session import ALL_ALIVE, PREFIX, Keys, check_robot_name, robot_of

GLOB_CHARS = set("*?[")


def check_robot_pattern(pattern: str) -> str:
    """A robot name, or a shell glob over names (``mobe*``, ``mobe?``, ``mobe[12]``)."""
    if not isinstance(pattern, str) or not pattern:
        raise SessionError("robot pattern: empty")
    if not GLOB_CHARS & set(pattern):
        return check_robot_name(pattern)
    if "/" in pattern or len(pattern) > 64:
        raise SessionError(f"robot pattern {pattern!r}: a glob over one name (no '/', at most 64 characters)")
    return pattern

TOPICS = {"pose": wire.POSE, "supernodes": wire.SUPERNODES, "nodes": wire.NODES, "nodes_g": wire.NODES,
          "scene": wire.SCENE, "status": wire.STATUS}


class RobotView:
    def __init__(self, name: str, history: int):
        self.name = name
        self.alive = False
        self.ever_alive = False
        self.map: Optional[dict] = None
        self.map_error: Optional[str] = None
        self.zid: Optional[str] = None  # the robot's Zenoh session, from its map reply
        self.map_asked = 0.0  # monotonic time of the last map query for a newer map_version
        self.waiting = False  # samples arrived before the robot's session was known
        self.ignored = collections.Counter()  # samples not from the robot's session: unverified, foreign
        self.last_foreign: Optional[str] = None
        self.latest: Dict[str, object] = {}
        self.last_rx: Dict[str, float] = {}
        self.rx_times = {t: collections.deque(maxlen=128) for t in TOPICS}
        self.last_seq: Dict[str, int] = {}
        self.gaps = collections.Counter()
        self.received = collections.Counter()
        self.decoder = wire.Decoder()
        # history for the plots: (stamp, max P(s), max P(s^G)) and (stamp, P(S), P(S^G), P(xi|O))
        self.map_node_hist = collections.deque(maxlen=history)
        self.sup_hist = collections.deque(maxlen=history)
        self._pending_pg: Dict[float, float] = {}
        self._pending_p: Dict[float, float] = {}
        self.since = time.monotonic()
        self.events = collections.deque(maxlen=50)  # (wall time, "online" | "offline")
        self.online_since: Optional[float] = None
        self.offline_since: Optional[float] = None
        self.comebacks = 0  # times it came back online after going offline


class MonitorClient:
    """``robot``: one name, or a glob over names (``"mobe*"``) — robots that do not match are
    not shown. ``recorder``: a :class:`semloc.bridge.record.FleetRecorder` that gets every
    sample shown, every map and every online/offline change (``semloc monitor --record``)."""

    def __init__(self, session, robot: Optional[str] = None, history: int = 300, recorder=None):
        self.session = session
        self.only = robot
        if robot is not None:
            check_robot_pattern(robot)
        self.glob = robot is not None and bool(GLOB_CHARS & set(robot))
        self.history = history
        self.recorder = recorder
        self.robots: Dict[str, RobotView] = {}
        self._lock = threading.RLock()
        self._stop = threading.Event()
        exact = robot is not None and not self.glob
        alive_key = Keys(robot).alive if exact else ALL_ALIVE
        data_key = f"{PREFIX}/{robot}/*" if exact else f"{PREFIX}/*/*"
        self._sub = session.declare_subscriber(data_key, self._on_sample)
        self._live = session.liveliness().declare_subscriber(alive_key, self._on_alive, history=True)
        self._worker = threading.Thread(target=self._fetch_maps, name="monitor-maps", daemon=True)
        self._worker.start()

    def close(self):
        self._stop.set()
        self._worker.join(timeout=2.0)
        import zenoh

        for ent in (self._sub, self._live):
            try:
                ent.undeclare()
            except zenoh.ZError:  # the session was closed first
                pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # ------------------------------------------------------------ intake
    def wanted(self, name: str) -> bool:
        """Whether robot ``name`` passes the ``robot`` filter (a name or a glob)."""
        return self.only is None or (fnmatch.fnmatchcase(name, self.only) if self.glob else name == self.only)

    def _robot(self, name: str) -> RobotView:
        with self._lock:
            r = self.robots.get(name)
            if r is None:
                r = self.robots[name] = RobotView(name, self.history)
            return r

    def _on_alive(self, sample):
        name = robot_of(sample.key_expr)
        if name is None or not self.wanted(name):
            return
        import zenoh

        r = self._robot(name)
        now = time.time()
        with self._lock:
            if sample.kind == zenoh.SampleKind.PUT:
                if r.ever_alive and not r.alive:
                    r.comebacks += 1
                r.alive = r.ever_alive = True
                r.map = r.zid = None  # a (re)started bridge or a link back: ask who the robot is again
                r.online_since, r.offline_since = now, None
                r.events.append((now, "online"))
            else:
                r.alive = False
                r.offline_since = now
                r.events.append((now, "offline"))
            online = r.alive
        if self.recorder is not None:
            self.recorder.add_alive(name, online)

    def _on_sample(self, sample):
        key = str(sample.key_expr)
        name = robot_of(key)
        topic = key.rsplit("/", 1)[-1]
        if name is None or topic not in TOPICS or not self.wanted(name):
            return
        r = self._robot(name)
        if not self._trusted(r, sample, topic):
            return
        msg = r.decoder(sample.payload.to_bytes(), expect=TOPICS[topic])
        if msg is None:
            return
        now = time.monotonic()
        with self._lock:
            last = r.last_seq.get(topic)
            if last is not None and msg.seq > last + 1:
                r.gaps[topic] += msg.seq - last - 1
            r.last_seq[topic] = msg.seq
            r.latest[topic] = msg
            r.last_rx[topic] = now
            r.rx_times[topic].append(now)
            r.received[topic] += 1
            if topic in ("nodes", "nodes_g"):
                pmax = float(msg.p[0]) if len(msg.p) else 0.0
                mine, other = (r._pending_p, r._pending_pg) if topic == "nodes" else (r._pending_pg, r._pending_p)
                if msg.stamp in other:
                    o = other.pop(msg.stamp)
                    p, pg = (pmax, o) if topic == "nodes" else (o, pmax)
                    r.map_node_hist.append((msg.stamp, p, pg))
                else:
                    mine[msg.stamp] = pmax
                    for d in (mine, other):
                        while len(d) > 8:
                            d.pop(next(iter(d)))
            elif topic == "supernodes":
                sc = r.latest.get("scene")
                r.sup_hist.append((msg.stamp, msg.p, msg.p_g, None if sc is None else sc.p))
            m = r.map or {}
        if self.recorder is not None:
            ids = m.get("supernode_ids") if topic == "supernodes" else m.get("node_ids")
            self.recorder.add_message(name, topic, msg, ids if topic != "pose" else None)

    def _trusted(self, r: RobotView, sample, topic: str) -> bool:
        """Whether ``sample`` comes from the robot's own session (else ignored and counted)."""
        si = sample.source_info
        src = None if si is None else str(si.source_id.zid)
        with self._lock:
            if r.zid is None:
                r.waiting = True
                r.ignored["unverified"] += 1
                return False
            if src != r.zid:
                self._foreign(r, f"{topic} from session {src or '(no source info)'}, not the robot's {r.zid}")
                return False
        return True

    def _foreign(self, r: RobotView, what: str):
        with self._lock:
            r.ignored["foreign"] += 1
            r.last_foreign = what

    def _fetch_maps(self):
        while not self._stop.wait(0.2):
            now = time.monotonic()
            with self._lock:
                todo = [r for r in self.robots.values() if (r.map is None and (r.alive or r.waiting))
                        or (self._map_outdated(r) and now - r.map_asked >= 1.0)]
            for r in todo:
                r.map_asked = now
                self.fetch_map(r.name)

    @staticmethod
    def _map_outdated(r: "RobotView") -> bool:
        """The robot's status names a newer map than the one shown (a map being built: Bridge.set_map)."""
        st = r.latest.get("status")
        if r.map is None or st is None or not r.alive:
            return False
        want = st.data.get("map_version")
        return isinstance(want, int) and want != r.map.get("map_version", 0)

    def fetch_map(self, name: str, timeout: float = 1.0) -> Optional[dict]:
        """Ask robot ``name`` for its map; the session that answers becomes the one trusted
        for its samples (None and ``map_error`` set when no single session answers correctly)."""
        import zenoh

        r = self._robot(name)
        answers, error = {}, None
        try:
            # every session that answers, unmerged: an impostor must not hide behind the robot, nor it behind one
            for reply in self.session.get(Keys(name).map, timeout=timeout, target=zenoh.QueryTarget.ALL,
                                          consolidation=zenoh.ConsolidationMode.NONE):
                if reply.ok is not None:
                    m = r.decoder(reply.ok.payload.to_bytes(), expect=wire.MAP)
                    rid = reply.replier_id
                    zid = None if rid is None else str(rid.zid)
                    if m is None:
                        error = r.decoder.last_error
                    elif zid is None or m.get("zid") != zid:
                        self._foreign(r, f"map reply from session {zid} that says it is {m.get('zid')}")
                        error = f"a map reply whose session ({zid}) is not the one it names ({m.get('zid')})"
                    else:
                        answers[zid] = m
                elif reply.err is not None:
                    error = reply.err.payload.to_bytes().decode("utf-8", "replace")
        except zenoh.ZError as exc:  # the session closed under us
            error = str(exc)
        with self._lock:
            if len(answers) == 1:
                (r.zid, r.map), = answers.items()
                r.map_error = None
                r.waiting = False
                if self.recorder is not None:
                    self.recorder.add_map(name, r.map)
                return r.map
            if len(answers) > 1:
                self._foreign(r, f"{len(answers)} sessions answer as robot {name!r}")
                error = (f"{len(answers)} sessions answer as robot {name!r} ({', '.join(sorted(answers))}): "
                         "trusting none")
                r.map, r.zid = None, None
            r.map_error = error or f"no answer from robot {name!r} within {timeout} s"
        return None

    def fetch_posterior(self, name: str, timeout: float = 1.0) -> Optional[wire.NodesFull]:
        """The full current node posterior (P(s), P(s^G) as float32) from the robot's own session."""
        import zenoh

        r = self._robot(name)
        if r.zid is None:
            self.fetch_map(name, timeout)
        for reply in self.session.get(Keys(name).posterior, timeout=timeout, target=zenoh.QueryTarget.ALL,
                                      consolidation=zenoh.ConsolidationMode.NONE):
            if reply.ok is not None:
                rid = reply.replier_id
                if rid is None or str(rid.zid) != r.zid:
                    self._foreign(r, f"posterior from session {rid and rid.zid}, not the robot's {r.zid}")
                    continue
                return r.decoder(reply.ok.payload.to_bytes(), expect=wire.NODES_FULL)
        return None

    # ------------------------------------------------------------ views
    def robot_names(self):
        with self._lock:
            return sorted(self.robots)

    def snapshot(self, max_nodes: int = 40, max_hist: int = 120) -> dict:
        now = time.monotonic()
        out = {"time": time.time(), "robots": []}
        with self._lock:
            for name in sorted(self.robots):
                r = self.robots[name]
                out["robots"].append(_robot_snapshot(r, now, max_nodes, max_hist))
        return out


def _rate(times, now, window=2.0) -> float:
    return round(sum(1 for t in times if now - t <= window) / window, 2)


def _robot_snapshot(r: RobotView, now: float, max_nodes: int, max_hist: int) -> dict:
    m = r.map or {}
    node_ids = m.get("node_ids") or []
    sup_ids = m.get("supernode_ids") or []
    pose = r.latest.get("pose")
    sup = r.latest.get("supernodes")
    nodes = r.latest.get("nodes")
    nodes_g = r.latest.get("nodes_g")
    scene = r.latest.get("scene")
    status = r.latest.get("status")
    last = max(r.last_rx.values()) if r.last_rx else None
    age = None if last is None else round(now - last, 3)
    snap = {
        "name": r.name,
        "alive": r.alive,
        "online": r.alive,
        "online_since": r.online_since,
        "offline_since": r.offline_since,
        "comebacks": r.comebacks,
        "events": [[round(t, 3), e] for t, e in list(r.events)[-10:]],
        "map_loaded": r.map is not None,
        "map_error": r.map_error,
        "map_version": m.get("map_version"),
        "zid": r.zid,
        "n_nodes": len(node_ids) or (nodes.n if nodes is not None else 0),
        "age": age,
        "link": _link_state(r, age),
        "rates": {t: _rate(d, now) for t, d in r.rx_times.items()},
        "received": dict(r.received),
        "gaps": dict(r.gaps),
        "rejected": dict(r.decoder.rejected),
        "ignored": dict(r.ignored),
        "last_foreign": r.last_foreign,
        "pose": None,
        "scene": None,
        "supernodes": None,
        "nodes": None,
        "history": [[round(t, 3), p, pg] for t, p, pg in list(r.map_node_hist)[-max_hist:]],
        "sup_history": [],
        "status": None if status is None else dict(status.data, lost=status.lost),
        "labels": m.get("labels"),
        "scenes": m.get("scenes") or (scene.names if scene is not None else []),
        "layout": _layout(m),
        "node_full": None,
    }
    if pose is not None:
        snap["pose"] = {"stamp": pose.stamp, "seq": pose.seq, "node": pose.node, "supernode": pose.supernode,
                        "scene_label": pose.scene_label, "p_node": pose.p_node, "p_supernode": pose.p_supernode,
                        "entropy": pose.entropy, "tie": pose.tie, "lost": pose.lost}
    if scene is not None:
        snap["scene"] = {"names": scene.names, "p0": scene.p0.round(5).tolist(), "p": scene.p.round(5).tolist(),
                         "best": scene.names[int(np.argmax(scene.p))] if scene.names else None}
    if sup is not None:
        ids = sup_ids if len(sup_ids) == len(sup.p) else [str(i) for i in range(len(sup.p))]
        snap["supernodes"] = {"ids": ids, "p": sup.p.round(5).tolist(), "p_g": sup.p_g.round(5).tolist()}
        snap["sup_history"] = [[round(t, 3), p.round(4).tolist(), pg.round(4).tolist(),
                                None if sc is None else sc.round(4).tolist()]
                               for t, p, pg, sc in list(r.sup_hist)[-24:]]
    if nodes is not None:
        n = nodes.n
        ids = node_ids if len(node_ids) == n else [str(i) for i in range(n)]
        full = nodes.full()
        full_g = nodes_g.full() if nodes_g is not None and nodes_g.n == n else None
        if n <= max_nodes:
            idx = list(range(n))
        else:  # the most probable with or without semantics
            pick = set(nodes.index[:max_nodes].tolist())
            if nodes_g is not None:
                pick |= set(nodes_g.index[: max_nodes // 2].tolist())
            idx = sorted(pick, key=lambda i: -full[i])[:max_nodes]
        objects, rooms = m.get("node_objects"), m.get("node_supernode")
        snap["nodes"] = {
            "ids": [ids[i] for i in idx],
            "classes": [objects[i] for i in idx] if objects and len(objects) == n else None,
            "rooms": [rooms[i] for i in idx] if rooms and len(rooms) == n else None,
            "p": [round(float(full[i]), 5) for i in idx],
            "p_g": None if full_g is None else [round(float(full_g[i]), 5) for i in idx],
            "rest": round(float(nodes.rest), 5),
            "map": ids[int(nodes.index[0])],
            "map_g": None if nodes_g is None else ids[int(nodes_g.index[0])],
            "n": n,
        }
        if n <= MAX_MAP_NODES:  # every node, for the map view (the rest of a sparse message spread evenly)
            snap["node_full"] = {"p": np.round(full, 5).tolist(),
                                 "p_g": None if full_g is None else np.round(full_g, 5).tolist()}
    return snap


#: nodes up to which the snapshot carries the whole posterior (the web page's map view)
MAX_MAP_NODES = 5000


def _layout(m: dict) -> Optional[dict]:
    """What the map view needs from the map reply: node ids, classes, rooms, and positions
    (map format 2) or None to let the page lay the nodes out by room."""
    ids = m.get("node_ids")
    if not ids or len(ids) > MAX_MAP_NODES:
        return None
    n = len(ids)

    def per_node(key):
        v = m.get(key)
        return v if isinstance(v, list) and len(v) == n else None

    sup_ids = m.get("supernode_ids") or []
    ext = m.get("extents")
    return {"node_ids": ids, "node_objects": per_node("node_objects"), "node_supernode": per_node("node_supernode"),
            "positions": per_node("positions"), "frame": m.get("frame"), "supernode_ids": sup_ids,
            "extents": ext if isinstance(ext, list) and len(ext) == len(sup_ids) else None,
            "edges": m.get("edges") if isinstance(m.get("edges"), list) else None}


def _link_state(r: RobotView, age) -> str:
    if not r.alive:
        return "gone" if r.ever_alive else "unknown"
    if age is None:
        return "waiting"
    return "ok" if age < 2.0 else "stale"
