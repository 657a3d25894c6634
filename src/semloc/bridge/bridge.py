"""The robot side of the Zenoh link: :class:`Bridge`.

It publishes what the pipeline computed (it computes nothing itself), serves
the map and the full node posterior on request, holds the ``alive``
liveliness token, and turns teleop commands into ``on_cmd_vel(linear_x,
angular_z)`` calls through :class:`~semloc.bridge.lease.TeleopLease` (the
lease, clamping, deadman and zero-hold; this module only wires it to Zenoh
and a watchdog thread). Commands, room marks and claims are taken only on exactly
``semloc/<robot>/cmd_vel``, ``semloc/<robot>/mark`` and ``semloc/<robot>/teleop/claim``: a sample or
query whose key expression merely intersects them (``semloc/**``, ...) is
rejected and counted (``rejected["key"]``). Every sample carries Zenoh
source info naming this session, which monitors check (docs/bridge.md).
See docs/bridge.md for the keys, the QoS and the byte-level wire format.
"""
from __future__ import annotations

import collections
import logging
import threading
import time
from typing import Callable, Dict, Optional, Sequence

import numpy as np

from . import wire
from .lease import TeleopLease
from .motion import Profile, load_profile
from .session import Keys, auth_configured, make_config, open_session

log = logging.getLogger("semloc.bridge")

#: default per-topic rate limits (messages per second)
DEFAULT_RATES = {"pose": 60.0, "supernodes": 30.0, "nodes": 30.0, "nodes_g": 30.0, "scene": 30.0, "status": 5.0}


def qos(topic: str) -> dict:
    """Zenoh publisher options per topic: pose and teleop above the rest, and
    DROP congestion control everywhere so a stale sample is dropped, never queued."""
    import zenoh

    P, CC = zenoh.Priority, zenoh.CongestionControl
    table = {
        "cmd_vel": dict(priority=P.REAL_TIME, congestion_control=CC.DROP, express=True),
        # a room mark is rare and must not be lost to a queue: it waits rather than being dropped
        "mark": dict(priority=P.INTERACTIVE_HIGH, congestion_control=CC.BLOCK, express=True),
        "pose": dict(priority=P.INTERACTIVE_HIGH, congestion_control=CC.DROP, express=True),
        "supernodes": dict(priority=P.DATA, congestion_control=CC.DROP),
        "nodes": dict(priority=P.DATA, congestion_control=CC.DROP),
        "nodes_g": dict(priority=P.DATA, congestion_control=CC.DROP),
        "scene": dict(priority=P.DATA, congestion_control=CC.DROP),
        "status": dict(priority=P.DATA_LOW, congestion_control=CC.DROP),
    }
    return table[topic]


class _Bucket:
    """Token bucket: at most ``rate`` messages/s on average, bursts of ``burst``."""

    def __init__(self, rate: float, burst: float = 2.0):
        self.rate, self.burst = float(rate), float(burst)
        self.tokens, self.t = self.burst, None

    def take(self, now: float) -> bool:
        if self.rate <= 0:
            return True  # 0 or negative: unlimited
        if self.t is not None:
            self.tokens = min(self.burst, self.tokens + (now - self.t) * self.rate)
        self.t = now
        if self.tokens >= 1.0:
            self.tokens -= 1.0
            return True
        return False


def map_info(world) -> dict:
    """What the ``map`` queryable serves, from a ``semloc.core`` world (duck-typed)."""
    if world is None:
        return {}
    if isinstance(world, dict):
        return dict(world)
    info = {
        "node_ids": [str(x) for x in world.node_ids],
        "supernode_ids": [str(x) for x in world.supernode_ids],
        "scenes": [str(x) for x in getattr(world, "scenes", [])],
    }
    for attr in ("objects", "classes"):
        if getattr(world, attr, None) is not None:
            try:
                info["objects"] = [str(x) for x in getattr(world, attr)]
                break
            except TypeError:
                pass
    sup = getattr(world, "node_supernode", None)
    if sup is None:
        sup = getattr(world, "sup", None)
    if sup is not None:
        sup = [info["supernode_ids"][int(s)] if not isinstance(s, str) else s for s in sup]
        info["node_supernode"] = sup
    labels = getattr(world, "preset_labels", None)
    labels = labels() if callable(labels) else labels
    if labels is not None:  # scene indices (WorldMap.preset_labels) or names
        scenes = info["scenes"]
        info["labels"] = [None if x is None else scenes[x] if isinstance(x, (int, np.integer)) and 0 <= x < len(scenes)
                          else str(x) for x in labels]
    # what the monitor draws: each node's class and, for a map with a layout (format 2), positions and extents
    nodes = getattr(world, "nodes", None)
    if nodes is not None and all(hasattr(n, "object") for n in nodes):
        info["node_objects"] = [str(n.object) for n in nodes]
    positions = getattr(world, "positions", None)
    positions = positions() if callable(positions) else positions
    if positions is not None:
        info["positions"] = [[round(float(x), 4) for x in row[:2]] for row in np.asarray(positions)]
        info["frame"] = str(getattr(world, "frame", "map"))
    extents = getattr(world, "extents", None)
    extents = extents() if callable(extents) else extents
    if extents is not None:
        info["extents"] = [[round(float(x), 4) for x in row] for row in np.asarray(extents)]
    edges = getattr(world, "edges", None)
    if edges and all(hasattr(e, "a") and hasattr(e, "b") for e in edges):
        info["edges"] = [[str(e.a), str(e.b)] for e in edges]
    for attr in ("path", "map_path", "source"):
        if getattr(world, attr, None):
            info["map_file"] = str(getattr(world, attr))
            break
    return info


class Bridge:
    """Publish a robot's localization on Zenoh and accept teleop commands.

    Parameters
    ----------
    robot: the robot name, one key chunk (``semloc/<robot>/...``).
    session: an open ``zenoh.Session`` to use (not closed by :meth:`close`);
        else one is opened from ``config`` (a ``zenoh.Config``, a JSON5 path,
        or ``None`` for a peer with multicast scouting off).
    world: the map (``semloc.core.load_map`` result, or a dict) served on
        ``semloc/<robot>/map``; if omitted, ids seen in publish calls are used.
    profile: a :class:`Profile` or a YAML path (default firmware_config/robot/mobe.yaml).
    on_cmd_vel: ``f(linear_x, angular_z)``, called for every clamped command
        and for every deadman/release stop; must be quick.
    on_mark: ``f(room, scene)`` for every room mark the lease holder sends (MARK on exactly
        ``semloc/<robot>/mark``, proving the lease; ``room`` "" ends the current room, ``scene``
        None = to be learned); must be quick. The ROS node publishes it as ``semloc/RoomMark``.
    rates: per-topic rate limits in messages/s, merged over :data:`DEFAULT_RATES`.
    top_k: nodes sent in the compact node posterior.
    deadman_timeout: seconds without a command before zero velocity
        (default: the profile's, 0.5 s).
    lease_timeout: seconds without a command after which a driver loses the
        lease and another teleop may claim it (default 2 x deadman).
    hold_hz: after a stop, zero velocity is re-sent at this rate until the
        next command ("keeps it there"); 0 sends it once.
    status_hz: status is also published on its own at this rate.
    require_auth: accept commands only if user/password authentication is
        configured on the session (default: True when it is).
    """

    def __init__(self, robot: str, session=None, config=None, world=None, profile=None,
                 on_cmd_vel: Optional[Callable[[float, float], None]] = None, rates: Optional[Dict[str, float]] = None,
                 top_k: int = 32, deadman_timeout: Optional[float] = None, lease_timeout: Optional[float] = None,
                 hold_hz: float = 5.0, status_hz: float = 1.0, require_auth: Optional[bool] = None,
                 clock: Callable[[], float] = time.monotonic,
                 on_mark: Optional[Callable[[str, Optional[str]], None]] = None):
        import zenoh

        self._zenoh = zenoh
        self.keys = Keys(robot)
        self.robot = robot
        self.clock = clock
        self.profile = profile if isinstance(profile, Profile) else load_profile(profile)
        self.status_hz = float(status_hz)
        self.top_k = int(top_k)
        self.on_cmd_vel = on_cmd_vel
        self.on_mark = on_mark
        self._map = map_info(world)
        self.map_version = 0  # +1 at every set_map: in the status and the map reply, monitors fetch a new map
        unknown = set(rates or {}) - set(DEFAULT_RATES)
        if unknown:
            raise ValueError(f"rate limits for unknown topic(s): {', '.join(sorted(unknown))}")
        self.rates = {**DEFAULT_RATES, **(rates or {})}
        self._buckets = {t: _Bucket(r) for t, r in self.rates.items()}

        if session is None:
            if config is None or isinstance(config, (str, bytes)) or hasattr(config, "__fspath__"):
                config = make_config(config)
            self._auth = auth_configured(config)
            self.session = open_session(config, f"bridge for robot {robot!r}")
            self._own_session = True
        else:
            self.session = session
            self._own_session = False
            self._auth = bool(require_auth)
        self.require_auth = self._auth if require_auth is None else bool(require_auth)
        self.authenticated = self._auth
        self.zid = str(self.session.zid())  # what monitors trust: docs/bridge.md "Monitors trust only the robot"

        # counters (read through .counters)
        self._lock = threading.RLock()  # publish-side state
        self.sent = collections.Counter()
        self.bytes_sent = collections.Counter()
        self.rate_limited = collections.Counter()
        self.errors = collections.Counter()
        self.decoder = wire.Decoder()  # inbound payloads; rejected[reason] also counts keys ("key") and auth
        self._seq = collections.Counter()
        self._times = {t: collections.deque(maxlen=256) for t in self.rates}
        self.last_error: Optional[str] = None
        self._lost = False
        self._user_status: dict = {}
        self._last_stamp = 0.0
        self._full = None  # (stamp, p, p_g) of the newest node posterior
        self._t0 = clock()
        self._ticks = collections.deque(maxlen=2000)  # (time, time since the previous tick) of the watchdog
        self.lease = TeleopLease(self.profile, self._emit, clock, deadman_timeout, lease_timeout, hold_hz)

        s = self.session
        self._pubs = {t: s.declare_publisher(getattr(self.keys, t), **qos(t)) for t in self.rates}
        self._token = s.liveliness().declare_token(self.keys.alive)
        self._entities = [
            s.declare_queryable(self.keys.map, self._on_map_query),
            s.declare_queryable(self.keys.posterior, self._on_posterior_query),
            s.declare_queryable(self.keys.claim, self._on_claim_query),
            s.declare_subscriber(self.keys.cmd_vel, self._on_cmd_sample),
            s.declare_subscriber(self.keys.mark, self._on_mark_sample),
            s.liveliness().declare_subscriber(self.keys.drivers, self._on_driver_liveliness, history=True),
        ]
        self._stop = threading.Event()
        self._watchdog = threading.Thread(target=self._watch, name=f"bridge-{robot}-watchdog", daemon=True)
        self._watchdog.start()

    # teleop state, read-only views (the state machine is self.lease)
    deadman_timeout = property(lambda self: self.lease.deadman_timeout)
    lease_timeout = property(lambda self: self.lease.lease_timeout)
    last_output = property(lambda self: self.lease.last_output)
    stop_events = property(lambda self: self.lease.stop_events)
    cmd = property(lambda self: self.lease.counts)
    holder = property(lambda self: self.lease.holder_name, doc="public name of the lease holder, or None")

    # ------------------------------------------------------------ lifecycle
    def close(self):
        """Stop the robot if a command is in force, undeclare everything, close an own session."""
        if self._stop.is_set():
            return
        self._stop.set()
        self._watchdog.join(timeout=1.0)
        self.lease.halt("close")
        for ent in [*self._entities, *self._pubs.values(), self._token]:
            try:
                ent.undeclare()
            except self._zenoh.ZError as exc:  # already undeclared, or the session is gone
                log.debug("undeclare on close: %s", exc)
        if self._own_session:
            self.session.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # ------------------------------------------------------------ publishing
    def _put(self, topic: str, build: Callable[[int], bytes], stamp: float) -> bool:
        now = self.clock()
        with self._lock:
            self._last_stamp = stamp
            if not self._buckets[topic].take(now):
                self.rate_limited[topic] += 1
                return False
            seq = self._seq[topic] + 1
            payload = build(seq)  # may raise ValueError on bad input: nothing sent, seq unchanged
            self._seq[topic] = seq
        pub = self._pubs[topic]
        try:
            pub.put(payload, source_info=self._zenoh.SourceInfo(pub.id, seq))
        except self._zenoh.ZError as exc:  # a closed session or a full queue never stops the robot side
            with self._lock:
                self.errors[topic] += 1
                self.last_error = f"{topic}: {exc}"
            return False
        with self._lock:
            self.sent[topic] += 1
            self.bytes_sent[topic] += len(payload)
            self._times[topic].append(now)
        return True

    def publish_pose(self, node, supernode, scene_label=None, p_node=0.0, p_supernode=0.0, entropy=0.0,
                     tie=False, lost=False, stamp: Optional[float] = None) -> bool:
        """The semantic pose (MAP node and supernode with semantics). Returns whether it was sent."""
        stamp = self._last_stamp if stamp is None else float(stamp)
        self._lost = bool(lost)
        return self._put("pose", lambda seq: wire.encode_pose(seq, stamp, node, supernode, scene_label, float(p_node),
                                                             float(p_supernode), float(entropy), bool(tie), bool(lost)),
                         stamp)

    def publish_supernodes(self, ids: Sequence, p, p_g=None, stamp: Optional[float] = None) -> bool:
        """All supernodes: P(S) and P(S^G) (map-file order)."""
        stamp = self._last_stamp if stamp is None else float(stamp)
        self._learn_ids("supernode_ids", ids, len(np.ravel(p)))
        return self._put("supernodes", lambda seq: wire.encode_supernodes(seq, stamp, p, p_g), stamp)

    def publish_nodes(self, ids: Sequence, p, stamp: Optional[float] = None, p_g=None) -> bool:
        """Compact node posterior P(s) (top k and the rest), and P(s^G) on ``nodes_g`` if given.

        The full vectors are kept for the ``posterior`` queryable whether or
        not the rate limit lets this sample out. Returns whether P(s) was sent.
        """
        stamp = self._last_stamp if stamp is None else float(stamp)
        p = np.asarray(p, dtype=np.float64).ravel()
        pg = None if p_g is None else np.asarray(p_g, dtype=np.float64).ravel()
        self._learn_ids("node_ids", ids, p.size)
        with self._lock:
            self._full = (stamp, p.copy(), (p if pg is None else pg).copy())
        ok = self._put("nodes", lambda seq: wire.encode_nodes(seq, stamp, p, self.top_k, semantic=False), stamp)
        if pg is not None:
            self._put("nodes_g", lambda seq: wire.encode_nodes(seq, stamp, pg, self.top_k, semantic=True), stamp)
        return ok

    def publish_scene(self, names: Sequence[str], p0, p, stamp: Optional[float] = None) -> bool:
        """Scene estimate: classifier P0(xi) and reclassified P(xi|O) over ``names``."""
        stamp = self._last_stamp if stamp is None else float(stamp)
        if "scenes" not in self._map:
            self._map["scenes"] = [str(x) for x in names]
        return self._put("scene", lambda seq: wire.encode_scene(seq, stamp, names, p0, p), stamp)

    def publish_status(self, rates: Optional[dict] = None, lost: Optional[bool] = None,
                       last_error: Optional[str] = None, **extra) -> bool:
        """Robot status: pipeline ``rates`` (Hz by name), ``lost``, ``last_error``, any extra
        JSON-able fields; the bridge adds its own publish rates, counters and teleop state.
        A field that is not JSON-able raises ValueError and is not kept."""
        for key, value in extra.items():
            try:
                wire.encode_status(0, 0.0, {key: value})
            except (TypeError, ValueError) as exc:
                raise ValueError(f"status field {key!r}: not JSON ({exc})") from None
        with self._lock:
            if rates is not None:
                self._user_status["rates"] = {str(k): float(v) for k, v in dict(rates).items()}
            if lost is not None:
                self._lost = bool(lost)
            if last_error is not None:
                self._user_status["last_error"] = str(last_error)
            self._user_status.update(extra)
        return self._send_status()

    def _send_status(self) -> bool:
        data = self.status()
        return self._put("status", lambda seq: wire.encode_status(seq, self._last_stamp, data, self._lost),
                         self._last_stamp)

    def publish_result(self, result) -> dict:
        """Publish the latest step of a :class:`semloc.pipeline.FrameResult` (nothing before
        the first step). Returns {topic: sent}; see :meth:`publish_step`."""
        step, pose = result.step, result.pose
        if step is None or pose is None:  # the pipeline has not completed a step yet: nothing to publish
            return {}
        t = pose.t if pose.t is not None else result.t
        return self.publish_step(t, pose, step.node, step.node_g, step.supernode, step.supernode_g,
                                 p0=result.p0, scene=result.scene)

    def publish_step(self, t: float, pose, node, node_g, supernode, supernode_g, p0=None, scene=None) -> dict:
        """Publish one localization step: ``pose`` (a :class:`semloc.pipeline.SemanticPose`),
        P(s), P(s^G), P(S), P(S^G) in map-file order, and optionally the scene
        estimate P0(ξ) / P(ξ|O). Bad fields are recorded as ``last_error`` and the
        other topics still go out. Returns {topic: sent}."""
        stamp = float(t)
        out = {}
        jobs = [("pose", lambda: self.publish_pose(pose.node_id, pose.supernode_id, pose.scene_label, pose.p_node,
                                                   pose.p_supernode, pose.entropy, pose.tie, pose.lost, stamp))]
        sup_ids = self._map.get("supernode_ids") or list(range(len(supernode)))
        node_ids = self._map.get("node_ids") or list(range(len(node)))
        jobs.append(("supernodes", lambda: self.publish_supernodes(sup_ids, supernode, supernode_g, stamp)))
        jobs.append(("nodes", lambda: self.publish_nodes(node_ids, node, stamp, p_g=node_g)))
        if scene is not None:
            names = self._map.get("scenes") or [str(i) for i in range(len(scene))]
            jobs.append(("scene", lambda: self.publish_scene(names, scene if p0 is None else p0, scene, stamp)))
        for topic, job in jobs:
            try:
                out[topic] = job()
            except (ValueError, TypeError, KeyError, AttributeError) as exc:
                with self._lock:
                    self.errors[topic] += 1
                    self.last_error = f"{topic}: {exc}"
                out[topic] = False
        self._lost = bool(pose.lost)
        return out

    def set_map(self, world) -> int:
        """Serve another map from now on (the map being built, in mapping mode: docs/mapping.md "Mapping
        live"): ``map_version`` goes up by one, in the status (sent at once) and in the map reply, so that
        monitors fetch the new map and redraw it. Returns the new version."""
        info = map_info(world)
        with self._lock:
            self._map = info
            self.map_version += 1
            version = self.map_version
        try:
            self._send_status()
        except (ValueError, TypeError) as exc:
            self._note_error("status", exc)
        return version

    def _learn_ids(self, key: str, ids, n: int):
        known = self._map.get(key)
        if known is None:
            if ids is not None:
                self._map[key] = [str(x) for x in ids]
        elif len(known) != n:
            raise ValueError(f"{n} values but the map has {len(known)} {key.replace('_ids', '')}s")

    # ------------------------------------------------------------ status
    def measured_rates(self, window: float = 2.0) -> dict:
        now = self.clock()
        with self._lock:
            return {t: round(sum(1 for x in d if now - x <= window) / window, 2) for t, d in self._times.items() if d}

    def status(self) -> dict:
        with self._lock:
            st = {
                "robot": self.robot,
                "uptime": round(self.clock() - self._t0, 3),
                "lost": self._lost,
                "last_error": self._user_status.get("last_error") or self.last_error,
                "rates": self._user_status.get("rates", {}),
                "publish_rates": self.measured_rates(),
                "sent": dict(self.sent),
                "rate_limited": dict(self.rate_limited),
                "errors": dict(self.errors),
                "rejected": dict(self.decoder.rejected),
                "auth": self.authenticated,
                "watchdog_gap_ms": round(self.watchdog_gap() * 1e3, 1),
                "map_version": self.map_version,
            }
            st.update({k: v for k, v in self._user_status.items() if k not in ("rates", "last_error")})
        st["teleop"] = self.lease.status()
        return st

    @property
    def counters(self) -> dict:
        """Everything counted so far, for tests and the status message."""
        with self._lock:
            return {"sent": dict(self.sent), "bytes": dict(self.bytes_sent), "rate_limited": dict(self.rate_limited),
                    "errors": dict(self.errors), "rejected": dict(self.decoder.rejected), "cmd": dict(self.cmd)}

    # ------------------------------------------------------------ queries
    def _on_map_query(self, query):
        try:
            with self._lock:
                current, version = self._map, self.map_version
            data = dict(current, robot=self.robot, zid=self.zid, wire_version=wire.VERSION, top_k=self.top_k,
                        profile=self.profile.as_dict(), deadman_timeout=self.deadman_timeout, map_version=version)
            query.reply(self.keys.map, wire.encode_map(0, self._last_stamp, data))
        except (self._zenoh.ZError, ValueError) as exc:  # a querier gone, or a map that is not JSON
            self._note_error("map query", exc)

    def _on_posterior_query(self, query):
        try:
            with self._lock:
                full = self._full
            if full is None:
                query.reply_err(b"no node posterior published yet")
                return
            stamp, p, pg = full
            query.reply(self.keys.posterior, wire.encode_nodes_full(self._seq["nodes"], stamp, p, pg))
        except (self._zenoh.ZError, ValueError) as exc:
            self._note_error("posterior query", exc)

    def _on_claim_query(self, query):
        try:
            self._answer_claim(query)
        except self._zenoh.ZError as exc:  # the querier went before the reply
            self._note_error("claim query", exc)

    def _answer_claim(self, query):
        key = str(query.key_expr)
        if key != self.keys.claim:
            self.decoder.reject("key", f"claim on {key!r}")
            query.reply_err(f"claims are accepted on {self.keys.claim} only, not on {key}".encode())
            return
        payload = query.payload
        payload = payload.to_bytes() if payload is not None else b""
        msg = self.decoder(payload, expect=wire.CLAIM)
        if msg is None:
            if wire.is_version_1(payload):  # an old teleop: answer in its own format why it is refused
                log.warning("robot %s: a wire version 1 teleop tried to claim: %s", self.robot, wire.V1_REFUSAL)
                query.reply(self.keys.claim, wire.encode_v1_claim_refusal())
            else:
                query.reply_err(f"malformed claim: {self.decoder.last_error}".encode())
            return
        if not self._cmd_allowed():
            self.decoder.reject("auth", "claim without authentication")
            query.reply(self.keys.claim, wire.encode_claim_reply(0, 0.0, False, None, None, "authentication required"))
            return
        out = self.lease.claim(msg)
        query.reply(self.keys.claim, wire.encode_claim_reply(0, 0.0, out.granted, out.secret, out.holder, out.reason))

    def _note_error(self, what, exc):
        with self._lock:
            self.errors[what] += 1
            self.last_error = f"{what}: {exc}"
        log.warning("%s failed: %s", what, exc)

    # ------------------------------------------------------------ teleop
    def _cmd_allowed(self) -> bool:
        """Commands need an authenticated session when authentication is required.

        With user/password authentication in the Zenoh config, only peers that
        authenticated can reach this session at all; ``require_auth`` on a
        session without it refuses every command (fail closed)."""
        return self.authenticated or not self.require_auth

    def _emit(self, v: float, w: float):
        cb = self.on_cmd_vel
        if cb is not None:
            try:
                cb(v, w)
            except Exception as exc:  # the robot's own callback: whatever it raises is logged and counted
                self._note_error("on_cmd_vel", exc)

    def _inbound(self, sample, what: str, exact_key: str, mtype: int):
        """The decoded teleop message of ``sample`` when it came on exactly ``exact_key``, decodes as
        ``mtype`` and the session may command; else None, counted (``key``, the format's reason, ``auth``)."""
        key = str(sample.key_expr)
        if key != exact_key:
            self.decoder.reject("key", f"{what} on {key!r}")
            return None
        msg = self.decoder(sample.payload.to_bytes(), expect=mtype)
        if msg is None:
            return None
        if not self._cmd_allowed():
            self.decoder.reject("auth", f"{what} without authentication")
            return None
        return msg

    def _on_cmd_sample(self, sample):
        msg = self._inbound(sample, "cmd_vel", self.keys.cmd_vel, wire.CMD_VEL)
        if msg is not None:
            self.lease.command(msg)

    def _on_mark_sample(self, sample):
        msg = self._inbound(sample, "mark", self.keys.mark, wire.MARK)
        if msg is None or self.lease.mark(msg) != "accepted":
            return
        log.info("robot %s: room mark %r (scene %r) from %s", self.robot, msg.room, msg.scene, self.holder)
        cb = self.on_mark
        if cb is not None:
            try:
                cb(msg.room, msg.scene)
            except Exception as exc:  # the robot's own callback: logged and counted, never raised into Zenoh
                self._note_error("on_mark", exc)

    def _on_driver_liveliness(self, sample):
        if sample.kind == self._zenoh.SampleKind.DELETE:
            self.lease.driver_gone(str(sample.key_expr).rsplit("/", 1)[-1])

    def watchdog_gap(self, since: Optional[float] = None) -> float:
        """The longest time between two watchdog ticks (s) since clock time ``since`` (default:
        the last 10 s). The deadman acts at the first tick after its timeout, so it can be late by
        this much: 10 ms when the CPU is free, more when the machine starves the thread."""
        with self._lock:
            ticks = list(self._ticks)
        since = (ticks[-1][0] - 10.0 if ticks else 0.0) if since is None else since
        return max((gap for t, gap in ticks if t >= since), default=0.0)

    def _watch(self):
        period = 0.01
        next_status = last = self.clock()
        while not self._stop.wait(period):
            self.lease.tick()
            now = self.clock()
            with self._lock:
                self._ticks.append((now, now - last))
            last = now
            if self.status_hz > 0 and now >= next_status:
                next_status = now + 1.0 / self.status_hz
                try:
                    self._send_status()
                except (ValueError, TypeError) as exc:  # extra status fields that are not JSON
                    self._note_error("status", exc)  # (never let it end this thread: the deadman lives here)
