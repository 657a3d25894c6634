"""Fleet recordings: what ``semloc monitor --record fleet.mcap`` writes and ``semloc report`` reads.

A recording is an MCAP file (docs/bridge.md, "Fleet recordings") with one
channel per robot and topic, named like the Zenoh key it was received on
(``semloc/<robot>/pose``, ...). Every message is a JSON object (message
encoding ``json``) described by a JSON Schema (schema encoding
``jsonschema``, schema names ``semloc.fleet.<topic>``), so any MCAP reader
(the ``mcap`` package, Foxglove, ``mcap cat --json``) shows it without semloc.
``log_time`` is the monitor's wall-clock receive time, ``publish_time`` the
robot's step time (``stamp``) in nanoseconds, ``sequence`` the wire seq.

:class:`FleetRecorder` takes decoded messages from :class:`MonitorClient`
callbacks, queues them and writes them from its own thread (a slow disk never
holds up Zenoh); what the queue cannot hold is dropped and counted.
:func:`fleet_records` turns one robot's channels back into the run records
of ``semloc localize`` / ``replay`` (``semloc report fleet.mcap --robot NAME``).
"""
from __future__ import annotations

import json
import logging
import queue
import threading
import time
from collections import Counter, defaultdict
from typing import IO, Dict, List, Optional

from . import wire
from .errors import BridgeError
from .session import PREFIX, robot_of

log = logging.getLogger("semloc.bridge.record")

#: the recording format's version (metadata ``semloc.fleet`` / ``format_version``)
FORMAT_VERSION = 1
PROFILE = "semloc.fleet"

_NUM = {"type": "number"}
_PROBS = {"type": "array", "items": {"type": "number", "minimum": 0, "maximum": 1}}
_STR_LIST = {"type": "array", "items": {"type": "string"}}
_HEAD = {"seq": {"type": "integer", "description": "per-topic sequence number set by the robot (+1 per sample)"},
         "stamp": {"type": "number", "description": "the robot pipeline's step time t, seconds"}}


def _schema(title, props, required):
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": title, "type": "object",
            "properties": props, "required": required}


#: JSON Schema of each topic's messages (docs/bridge.md lists them too)
SCHEMAS = {
    "pose": _schema("semloc.fleet.pose: the semantic pose", {
        **_HEAD, "node": {"type": "string"}, "supernode": {"type": "string"},
        "scene_label": {"type": ["string", "null"]}, "p_node": _NUM, "p_supernode": _NUM, "entropy": _NUM,
        "tie": {"type": "boolean"}, "lost": {"type": "boolean"}},
        ["seq", "stamp", "node", "supernode", "p_node", "p_supernode", "entropy", "tie", "lost"]),
    "supernodes": _schema("semloc.fleet.supernodes: P(S) and P(S^G) over every supernode (map order)", {
        **_HEAD, "ids": _STR_LIST, "p": _PROBS, "p_g": _PROBS}, ["seq", "stamp", "p", "p_g"]),
    "nodes": _schema("semloc.fleet.nodes: P(s) as sent (dense, or the top k and the rest mass)", {
        **_HEAD, "n": {"type": "integer", "description": "nodes in the map"},
        "dense": {"type": "boolean"}, "semantic": {"type": "boolean"},
        "index": {"type": "array", "items": {"type": "integer"}, "description": "map-order indices of p"},
        "ids": _STR_LIST, "p": _PROBS,
        "rest": {"type": "number", "description": "mass of the n - len(index) nodes not sent, spread evenly"}},
        ["seq", "stamp", "n", "dense", "semantic", "index", "p", "rest"]),
    "scene": _schema("semloc.fleet.scene: classifier P0(xi) and reclassified P(xi|O)", {
        **_HEAD, "names": _STR_LIST, "p0": _PROBS, "p": _PROBS}, ["seq", "stamp", "names", "p0", "p"]),
    "status": _schema("semloc.fleet.status: the robot's status JSON (docs/bridge.md STATUS)", {
        **_HEAD, "lost": {"type": "boolean"}, "data": {"type": "object"}}, ["seq", "stamp", "lost", "data"]),
    "map": _schema("semloc.fleet.map: the robot's map reply (ids, labels, positions, its Zenoh session)", {
        "robot": {"type": "string"}, "zid": {"type": "string"}, "node_ids": _STR_LIST,
        "supernode_ids": _STR_LIST, "scenes": _STR_LIST}, ["robot", "node_ids", "supernode_ids"]),
    "alive": _schema("semloc.fleet.alive: the robot's liveliness token appeared (online) or went (offline)", {
        "online": {"type": "boolean"}, "zid": {"type": ["string", "null"]}}, ["online"]),
}
_NODES_G = "nodes_g"


def message_json(topic: str, msg, ids=None) -> dict:
    """The JSON object recorded for a decoded wire message of ``topic``."""
    if topic == "pose":
        return {"seq": msg.seq, "stamp": msg.stamp, "node": msg.node, "supernode": msg.supernode,
                "scene_label": msg.scene_label, "p_node": msg.p_node, "p_supernode": msg.p_supernode,
                "entropy": msg.entropy, "tie": msg.tie, "lost": msg.lost}
    if topic == "supernodes":
        out = {"seq": msg.seq, "stamp": msg.stamp, "p": msg.p.tolist(), "p_g": msg.p_g.tolist()}
        if ids is not None and len(ids) == len(msg.p):
            out["ids"] = list(ids)
        return out
    if topic in ("nodes", _NODES_G):
        index = [int(i) for i in msg.index]
        out = {"seq": msg.seq, "stamp": msg.stamp, "n": msg.n, "dense": msg.dense, "semantic": msg.semantic,
               "index": index, "p": msg.p.tolist(), "rest": float(msg.rest)}
        if ids is not None and len(ids) == msg.n:
            out["ids"] = [ids[i] for i in index]
        return out
    if topic == "scene":
        return {"seq": msg.seq, "stamp": msg.stamp, "names": list(msg.names), "p0": msg.p0.tolist(),
                "p": msg.p.tolist()}
    if topic == "status":
        return {"seq": msg.seq, "stamp": msg.stamp, "lost": msg.lost, "data": msg.data}
    raise ValueError(f"no recording schema for topic {topic!r}")


def _ns(seconds: float) -> int:
    return max(0, int(round(float(seconds) * 1e9)))


class FleetRecorder:
    """Write the monitor's decoded samples into an MCAP stream (an open binary file).

    ``add(robot, topic, obj, stamp=None, seq=0)`` queues one JSON object;
    :meth:`close` drains the queue and finishes the file (summary, indices):
    call it on every exit path, Ctrl-C included, so the file is readable.
    """

    def __init__(self, fh: IO[bytes], max_queue: int = 20000, chunk_size: int = 256 * 1024):
        from mcap.writer import Writer

        from semloc import __version__

        self._writer = Writer(fh, chunk_size=chunk_size)
        self._writer.start(profile=PROFILE, library=f"semloc {__version__}")
        self._writer.add_metadata(PROFILE, {"format_version": str(FORMAT_VERSION), "semloc": __version__,
                                            "wire_version": str(wire.VERSION),
                                            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")})
        self._schemas: Dict[str, int] = {}
        self._channels: Dict[str, int] = {}
        self._q: "queue.Queue" = queue.Queue(maxsize=max_queue)
        self.written = Counter()  # per topic
        self.dropped = 0  # queue full
        self.errors = 0
        self.last_error: Optional[str] = None
        self._closed = False
        self._thread = threading.Thread(target=self._drain, name="fleet-recorder", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------ intake (any thread)
    def add(self, robot: str, topic: str, obj: dict, stamp: Optional[float] = None, seq: int = 0,
            t_rx: Optional[float] = None) -> bool:
        if self._closed:
            return False
        try:
            self._q.put_nowait((robot, topic, obj, stamp, seq, time.time() if t_rx is None else t_rx))
            return True
        except queue.Full:
            self.dropped += 1
            return False

    def add_message(self, robot: str, topic: str, msg, ids=None, t_rx: Optional[float] = None) -> bool:
        """Queue a decoded wire message (``nodes_g`` is recorded on its own channel)."""
        return self.add(robot, topic, message_json(topic, msg, ids), msg.stamp, msg.seq, t_rx)

    def add_map(self, robot: str, info: dict) -> bool:
        return self.add(robot, "map", dict(info))

    def add_alive(self, robot: str, online: bool, zid: Optional[str] = None) -> bool:
        return self.add(robot, "alive", {"online": bool(online), "zid": zid})

    # ------------------------------------------------------------ writing (own thread)
    def _channel(self, robot: str, topic: str) -> int:
        key = f"{PREFIX}/{robot}/{topic}"
        cid = self._channels.get(key)
        if cid is None:
            base = "nodes" if topic == _NODES_G else topic
            sid = self._schemas.get(base)
            if sid is None:
                sid = self._schemas[base] = self._writer.register_schema(
                    f"semloc.fleet.{base}", "jsonschema", json.dumps(SCHEMAS[base]).encode("utf-8"))
            cid = self._channels[key] = self._writer.register_channel(
                key, "json", sid, {"robot": robot, "topic": topic})
        return cid

    def _write(self, item):
        robot, topic, obj, stamp, seq, t_rx = item
        data = json.dumps(obj, separators=(",", ":"), allow_nan=False).encode("utf-8")
        t = _ns(t_rx)
        self._writer.add_message(self._channel(robot, topic), log_time=t,
                                 publish_time=t if stamp is None else _ns(stamp), data=data,
                                 sequence=int(seq) & 0xFFFFFFFF)
        self.written[topic] += 1

    def _drain(self):
        while True:
            item = self._q.get()
            if item is None:
                return
            try:
                self._write(item)
            except (ValueError, TypeError, OSError) as exc:  # a non-JSON status field, a full disk
                self.errors += 1
                self.last_error = f"{item[0]}/{item[1]}: {exc}"
                log.warning("recording: %s", self.last_error)

    def close(self) -> None:
        """Write what is queued and finish the MCAP (summary and indices). Idempotent."""
        if self._closed:
            return
        self._closed = True
        self._q.put(None)
        self._thread.join()
        self._writer.finish()

    def stats(self) -> dict:
        return {"written": dict(self.written), "messages": sum(self.written.values()), "dropped": self.dropped,
                "errors": self.errors, "last_error": self.last_error, "queued": self._q.qsize()}


# ---------------------------------------------------------------- reading
#: the largest MCAP record a fleet recording is read with (a chunk is 256 KiB; a larger length is damage)
MAX_RECORD = 64 << 20


class RecordingError(BridgeError, ValueError):
    """A fleet recording that cannot be read (the message names the file)."""


def read_fleet(path: str) -> Dict[str, Dict[str, List[tuple]]]:
    """{robot: {topic: [(log_time_ns, obj), ...]}} of a fleet recording, in file order.

    A file that lost its end (a killed monitor's temporary file) is read up to
    the last complete record."""
    from mcap.exceptions import McapError
    from mcap.stream_reader import StreamReader
    from mcap.records import Channel, Message

    out: Dict[str, Dict[str, List[tuple]]] = defaultdict(lambda: defaultdict(list))
    channels: Dict[int, str] = {}
    try:
        fh = open(path, "rb")
    except OSError as exc:
        raise RecordingError(f"{path}: {exc.strerror}") from None
    n = 0
    with fh:
        try:
            for rec in StreamReader(fh, skip_magic=False, record_size_limit=MAX_RECORD).records:
                if isinstance(rec, Channel):
                    channels[rec.id] = rec.topic
                elif isinstance(rec, Message):
                    topic = channels.get(rec.channel_id)
                    robot = robot_of(topic) if topic else None
                    if robot is None:
                        continue
                    try:
                        obj = json.loads(rec.data)
                    except (ValueError, UnicodeDecodeError):
                        raise RecordingError(f"{path}: message {n + 1} on {topic} is not JSON "
                                             "(not a semloc fleet recording?)") from None
                    out[robot][topic.rsplit("/", 1)[-1]].append((rec.log_time, obj))
                    n += 1
        except (McapError, EOFError, ValueError) as exc:
            if isinstance(exc, RecordingError):
                raise
            why = str(exc) or ("it ends early" if isinstance(exc, EOFError) else type(exc).__name__)
            if n == 0:
                raise RecordingError(f"{path}: not a readable MCAP file ({why}) at byte {fh.tell()}") from None
            log.warning("%s: the recording ends early after %d messages at byte %d (%s)", path, n, fh.tell(), why)
    return {r: dict(t) for r, t in out.items()}


def _full_nodes(obj: dict) -> List[float]:
    n, index, p = int(obj["n"]), obj["index"], obj["p"]
    left = n - len(index)
    out = [float(obj.get("rest", 0.0)) / left if left else 0.0] * n
    for i, v in zip(index, p):
        out[int(i)] = float(v)
    return out


def fleet_records(path: str, robot: Optional[str] = None) -> List[dict]:
    """One robot's steps of a fleet recording as run records (docs/model.md §12 fields the
    report needs: vocabularies in the first record, P(S), P(S^G), P(s), P(s^G), MAP ids,
    the scene estimate, lost). A step is a stamp with both supernode and node posteriors."""
    data = read_fleet(path)
    if not data:
        raise RecordingError(f"{path}: no robot's messages in this recording")
    if robot is None:
        if len(data) > 1:
            raise RecordingError(f"{path}: {len(data)} robots recorded ({', '.join(sorted(data))}): "
                                 "choose one with --robot")
        robot = next(iter(data))
    if robot not in data:
        raise RecordingError(f"{path}: no robot {robot!r} in this recording (robots: {', '.join(sorted(data))})")
    topics = data[robot]
    maps = [obj for _, obj in topics.get("map", [])]
    m = maps[-1] if maps else {}
    sups = [obj for _, obj in topics.get("supernodes", [])]
    if not sups:
        raise RecordingError(f"{path}: robot {robot!r} has no supernode posteriors in this recording")
    by_stamp = {t: {obj["stamp"]: obj for _, obj in topics.get(t, [])} for t in ("pose", "nodes", "nodes_g", "scene")}
    sup_ids = m.get("supernode_ids") or sups[0].get("ids") or [str(i) for i in range(len(sups[0]["p"]))]
    node_ids = m.get("node_ids")
    scenes = m.get("scenes") or next((s["names"] for s in by_stamp["scene"].values()), [])
    records = []
    for s in sups:
        st = s["stamp"]
        nodes, nodes_g = by_stamp["nodes"].get(st), by_stamp["nodes_g"].get(st)
        if nodes is None or nodes_g is None:
            continue  # a step whose node posteriors were dropped on the way
        if node_ids is None:
            node_ids = [str(i) for i in range(int(nodes["n"]))]
        if len(s["p"]) != len(sup_ids) or int(nodes["n"]) != len(node_ids):
            raise RecordingError(f"{path}: robot {robot!r} changed its map during the recording "
                                 f"(step t={st}): report one map at a time")
        node, node_g = _full_nodes(nodes), _full_nodes(nodes_g)
        pose = by_stamp["pose"].get(st) or {}
        rec = {"t": st, "node": node, "node_g": node_g, "supernode": s["p"], "supernode_g": s["p_g"],
               "map_node": node_ids[max(range(len(node)), key=node.__getitem__)],
               "map_node_g": node_ids[max(range(len(node_g)), key=node_g.__getitem__)],
               "map_supernode": sup_ids[max(range(len(s["p"])), key=s["p"].__getitem__)],
               "map_supernode_g": sup_ids[max(range(len(s["p_g"])), key=s["p_g"].__getitem__)],
               "lost": bool(pose.get("lost", False))}
        labels = m.get("labels")
        if labels is not None and len(labels) == len(sup_ids):
            rec["labels"] = labels
        sc = by_stamp["scene"].get(st)
        if sc is not None and list(sc["names"]) == list(scenes):
            rec["p0"], rec["scene"] = sc["p0"], sc["p"]
        if pose:
            rec["pose"] = {k: pose[k] for k in ("node", "supernode", "scene_label", "p_node", "p_supernode",
                                                "entropy", "tie") if k in pose}
        if not records:
            rec.update(node_ids=list(node_ids), supernode_ids=list(sup_ids), scenes=list(scenes),
                       objects=list(m.get("objects") or []), robot=robot)
        records.append(rec)
    if not records:
        raise RecordingError(f"{path}: robot {robot!r} has no complete step (supernodes with both node "
                             "posteriors) in this recording")
    return records


# ---------------------------------------------------------------- the output file
def open_recording(path: str, flag: str = "--record"):
    """A context manager giving the binary file to record into: a temporary file beside
    ``path``, renamed over it when the block ends normally; on an exception the old ``path`` is
    untouched and what was written is kept as ``path + ".partial"`` (semloc.util.atomic_output)."""
    from semloc.util import atomic_output

    return atomic_output(path, "wb", flag=flag)


def check_recording_path(path: str, flag: str = "--record") -> None:
    """Refuse, before any work, a recording that cannot be written (missing or read-only directory)."""
    from semloc.util import check_output_file

    check_output_file(path, flag)
