"""The semloc wire format (version 1): what the bridge puts on Zenoh.

Pure Python + numpy, no Zenoh: a monitor in any language can implement this
from docs/bridge.md, which specifies every byte. Summary:

* every message starts with a 16-byte little-endian header
  ``<B version, B type, H flags, I seq, d stamp>``;
* probabilities are quantized to unsigned 16-bit integers in units of
  1/65535, with largest-remainder rounding so that the integers of one
  distribution add up to exactly 65535 (the decoder checks that exactly);
* the compact node posterior sends all N values when N <= k ("dense"), else
  the top k (index, q) pairs and the quantized mass left over ("sparse").

Decoding never raises on bad input from the network: :class:`Decoder` returns
``None`` and counts the reason (``version``, ``type``, ``short``, ``long``,
``sum``, ``index``, ``value``, ``utf8``, ``json``, ``oversize``).
"""
from __future__ import annotations

import json
import math
import struct
import threading
from collections import Counter
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence

import numpy as np

from semloc.util import json_default

VERSION = 1
HEADER = struct.Struct("<BBHId")  # version, type, flags, seq, stamp
HEADER_SIZE = HEADER.size  # 16
QMAX = 65535  # one quantum = 1 / 65535
MAX_PAYLOAD = 1 << 20  # anything bigger is dropped unread ("oversize")
FULL_SUM_TOL = 1e-3  # float32 full posteriors must sum to 1 within this

# message types
POSE = 1
SUPERNODES = 2
NODES = 3
SCENE = 4
STATUS = 5
CMD_VEL = 6
NODES_FULL = 7
MAP = 8
CLAIM = 9
CLAIM_REPLY = 10
TYPE_NAMES = {
    POSE: "pose", SUPERNODES: "supernodes", NODES: "nodes", SCENE: "scene", STATUS: "status",
    CMD_VEL: "cmd_vel", NODES_FULL: "nodes_full", MAP: "map", CLAIM: "claim", CLAIM_REPLY: "claim_reply",
}

# flags
F_TIE = 1 << 0  # POSE
F_LOST = 1 << 1  # POSE, STATUS
F_HAS_LABEL = 1 << 2  # POSE: scene_label present
F_DENSE = 1 << 0  # NODES: all N values, no indices
F_SEMANTIC = 1 << 1  # NODES: values are P(s^G), not P(s)
F_RELEASE = 1 << 0  # CMD_VEL, CLAIM: the driver lets go
F_GRANTED = 1 << 0  # CLAIM_REPLY


class WireError(ValueError):
    """A payload that does not follow the wire format; ``reason`` is the counter name."""

    def __init__(self, reason: str, message: str):
        super().__init__(f"{reason}: {message}")
        self.reason = reason


# ---------------------------------------------------------------- quantization
def quantize(p) -> np.ndarray:
    """Probabilities (any non-negative vector) -> uint16 summing to exactly 65535.

    The vector is normalized first; largest-remainder rounding keeps each value
    within one quantum of ``p_i * 65535``. A zero or non-finite vector raises.
    """
    p = np.asarray(p, dtype=np.float64).ravel()
    if p.size == 0:
        raise ValueError("cannot quantize an empty distribution")
    if not np.all(np.isfinite(p)) or np.any(p < 0):
        raise ValueError("probabilities must be finite and non-negative")
    s = p.sum()
    if s <= 0:
        raise ValueError("probabilities add up to 0")
    p = p / p.max()  # scale first: tiny (denormal) inputs would overflow QMAX / s
    x = p * (QMAX / p.sum())
    q = np.minimum(np.floor(x), QMAX).astype(np.int64)
    short = QMAX - int(q.sum())
    if short > 0:
        # largest remainders first; stable so ties go to the lower index
        order = np.argsort(-(x - q), kind="stable")[:short]
        q[order] += 1
    return q.astype(np.uint16)


def quantize_with_rest(p_top, rest: float) -> tuple:
    """Quantize top-k values and the left-over mass jointly (sum exactly 65535)."""
    q = quantize(np.append(np.asarray(p_top, dtype=np.float64), max(float(rest), 0.0)))
    return q[:-1], int(q[-1])


def dequantize(q) -> np.ndarray:
    return np.asarray(q, dtype=np.float64) / QMAX


# ---------------------------------------------------------------- messages
@dataclass
class Header:
    version: int
    type: int
    flags: int
    seq: int
    stamp: float


@dataclass
class Pose:
    seq: int
    stamp: float
    node: str
    supernode: str
    scene_label: Optional[str]
    p_node: float
    p_supernode: float
    entropy: float
    tie: bool
    lost: bool


@dataclass
class Supernodes:
    seq: int
    stamp: float
    p: np.ndarray  # P(S), map-file order
    p_g: np.ndarray  # P(S^G)


@dataclass
class Nodes:
    seq: int
    stamp: float
    n: int  # total number of nodes in the map
    index: np.ndarray  # indices (map-file order) of the values sent, by decreasing value
    p: np.ndarray  # their probabilities
    rest: float  # mass of the nodes not sent (0 for dense)
    semantic: bool  # P(s^G) rather than P(s)
    dense: bool

    def full(self) -> np.ndarray:
        """Length-n vector: sent values in place, the rest spread evenly."""
        out = np.zeros(self.n)
        left = self.n - len(self.index)
        if left:
            out[:] = self.rest / left
        out[self.index] = self.p
        return out


@dataclass
class Scene:
    seq: int
    stamp: float
    names: List[str]
    p0: np.ndarray  # classifier P0(xi)
    p: np.ndarray  # reclassified P(xi | O)


@dataclass
class Status:
    seq: int
    stamp: float
    lost: bool
    data: dict


@dataclass
class CmdVel:
    seq: int
    stamp: float
    driver: int
    linear_x: float
    angular_z: float
    release: bool


@dataclass
class NodesFull:
    seq: int
    stamp: float
    p: np.ndarray
    p_g: np.ndarray


@dataclass
class Claim:
    seq: int
    stamp: float
    driver: int
    release: bool


@dataclass
class ClaimReply:
    seq: int
    stamp: float
    holder: int  # current holder after the request (0 = nobody)
    granted: bool
    reason: str


# ---------------------------------------------------------------- encoding
def _header(mtype: int, flags: int, seq: int, stamp: float) -> bytes:
    return HEADER.pack(VERSION, mtype, flags & 0xFFFF, seq & 0xFFFFFFFF, float(stamp))


def _str8(s: str) -> bytes:
    b = (s or "").encode("utf-8")
    if len(b) > 255:
        raise ValueError(f"string longer than 255 bytes in UTF-8: {s[:40]!r}...")
    return bytes([len(b)]) + b


def encode_pose(seq, stamp, node, supernode, scene_label, p_node, p_supernode, entropy, tie=False, lost=False) -> bytes:
    flags = (F_TIE if tie else 0) | (F_LOST if lost else 0) | (F_HAS_LABEL if scene_label is not None else 0)
    return (_header(POSE, flags, seq, stamp) + struct.pack("<fff", p_node, p_supernode, entropy)
            + _str8(str(node)) + _str8(str(supernode)) + _str8("" if scene_label is None else str(scene_label)))


def encode_supernodes(seq, stamp, p, p_g=None) -> bytes:
    q = quantize(p)
    qg = quantize(p if p_g is None else p_g)
    if len(q) != len(qg):
        raise ValueError(f"P(S) has {len(q)} values but P(S^G) has {len(qg)}")
    if len(q) > 0xFFFF:
        raise ValueError("more than 65535 supernodes")
    return _header(SUPERNODES, 0, seq, stamp) + struct.pack("<H", len(q)) + q.astype("<u2").tobytes() + qg.astype("<u2").tobytes()


def index_width(n: int) -> int:
    """Bytes per node index in a sparse NODES message: 2 if n <= 65536, else 4."""
    return 2 if n <= 65536 else 4


def encode_nodes(seq, stamp, p, k: int = 32, semantic: bool = False) -> bytes:
    """Compact node posterior: dense when N <= k, else the top k and the rest."""
    p = np.asarray(p, dtype=np.float64).ravel()
    n = p.size
    if n == 0:
        raise ValueError("empty node posterior")
    if k < 1 or k > 0xFFFF:
        raise ValueError(f"top-k must be in 1..65535, got {k}")
    flags = F_SEMANTIC if semantic else 0
    if n <= k:
        q = quantize(p)
        return _header(NODES, flags | F_DENSE, seq, stamp) + struct.pack("<IH", n, n) + q.astype("<u2").tobytes()
    if not np.all(np.isfinite(p)) or np.any(p < 0) or p.sum() <= 0:
        raise ValueError("probabilities must be finite, non-negative and not all 0")
    p = p / p.sum()
    top = np.argpartition(-p, k - 1)[:k]
    top = top[np.lexsort((top, -p[top]))]  # by decreasing value, then index
    rest = max(0.0, 1.0 - float(p[top].sum()))
    q, qrest = quantize_with_rest(p[top], rest)
    idx_dtype = "<u2" if index_width(n) == 2 else "<u4"
    return (_header(NODES, flags, seq, stamp) + struct.pack("<IH", n, k) + top.astype(idx_dtype).tobytes()
            + q.astype("<u2").tobytes() + struct.pack("<H", qrest))


def encode_scene(seq, stamp, names: Sequence[str], p0, p) -> bytes:
    names = [str(x) for x in names]
    q0, q = quantize(p0), quantize(p)
    if not (len(names) == len(q0) == len(q)):
        raise ValueError(f"{len(names)} scene names but P0 has {len(q0)} values and P has {len(q)}")
    if len(names) > 255:
        raise ValueError("more than 255 scene types")
    return (_header(SCENE, 0, seq, stamp) + bytes([len(names)]) + b"".join(_str8(s) for s in names)
            + q0.astype("<u2").tobytes() + q.astype("<u2").tobytes())


def _json_bytes(obj) -> bytes:
    return json.dumps(obj, separators=(",", ":"), allow_nan=False, default=json_default).encode("utf-8")




def encode_status(seq, stamp, data: dict, lost: bool = False) -> bytes:
    return _header(STATUS, F_LOST if lost else 0, seq, stamp) + _json_bytes(data)


CMD_BODY = struct.Struct("<Qff")


def encode_cmd_vel(seq, stamp, driver: int, linear_x: float, angular_z: float, release: bool = False) -> bytes:
    return _header(CMD_VEL, F_RELEASE if release else 0, seq, stamp) + CMD_BODY.pack(driver, linear_x, angular_z)


def encode_nodes_full(seq, stamp, p, p_g=None) -> bytes:
    p = np.asarray(p, dtype="<f4").ravel()
    p_g = p if p_g is None else np.asarray(p_g, dtype="<f4").ravel()
    if p.size != p_g.size:
        raise ValueError(f"P(s) has {p.size} values but P(s^G) has {p_g.size}")
    return _header(NODES_FULL, 0, seq, stamp) + struct.pack("<I", p.size) + p.tobytes() + p_g.tobytes()


def encode_map(seq, stamp, data: dict) -> bytes:
    return _header(MAP, 0, seq, stamp) + _json_bytes(data)


def encode_claim(seq, stamp, driver: int, release: bool = False) -> bytes:
    return _header(CLAIM, F_RELEASE if release else 0, seq, stamp) + struct.pack("<Q", driver)


def encode_claim_reply(seq, stamp, holder: int, granted: bool, reason: str = "") -> bytes:
    return _header(CLAIM_REPLY, F_GRANTED if granted else 0, seq, stamp) + struct.pack("<Q", holder) + _str8(reason)


# ---------------------------------------------------------------- decoding
class _Reader:
    def __init__(self, buf: bytes, pos: int):
        self.buf, self.pos = buf, pos

    def take(self, n: int) -> bytes:
        if self.pos + n > len(self.buf):
            raise WireError("short", f"payload ends at byte {len(self.buf)}, needed {self.pos + n}")
        b = self.buf[self.pos:self.pos + n]
        self.pos += n
        return b

    def unpack(self, fmt: str):
        s = struct.calcsize(fmt)
        return struct.unpack(fmt, self.take(s))

    def u16s(self, n: int) -> np.ndarray:
        return np.frombuffer(self.take(2 * n), dtype="<u2").astype(np.int64)

    def str8(self) -> str:
        (n,) = self.unpack("<B")
        try:
            return self.take(n).decode("utf-8")
        except UnicodeDecodeError:
            raise WireError("utf8", "string is not UTF-8") from None

    def end(self):
        if self.pos != len(self.buf):
            raise WireError("long", f"{len(self.buf) - self.pos} bytes after the end of the message")


def _check_sum(q: np.ndarray, what: str):
    if int(q.sum()) != QMAX:
        raise WireError("sum", f"{what} quanta add up to {int(q.sum())}, not {QMAX}")


def _check_full(p: np.ndarray, what: str):
    if not np.all(np.isfinite(p)) or np.any(p < 0):
        raise WireError("value", f"{what} has negative or non-finite values")
    if abs(float(p.sum(dtype=np.float64)) - 1.0) > FULL_SUM_TOL:
        raise WireError("sum", f"{what} adds up to {float(p.sum()):.6f}, not 1")


def decode_header(buf: bytes) -> Header:
    if len(buf) < HEADER_SIZE:
        raise WireError("short", f"{len(buf)} bytes, a header needs {HEADER_SIZE}")
    v, t, flags, seq, stamp = HEADER.unpack_from(buf, 0)
    if v != VERSION:
        raise WireError("version", f"wire version {v}, this decoder reads {VERSION}")
    if t not in TYPE_NAMES:
        raise WireError("type", f"unknown message type {t}")
    return Header(v, t, flags, seq, stamp)


def decode(buf, expect: Optional[int] = None):
    """Decode one message (raises :class:`WireError`); ``expect`` pins the type."""
    buf = bytes(buf)
    if len(buf) > MAX_PAYLOAD:
        raise WireError("oversize", f"{len(buf)} bytes, the limit is {MAX_PAYLOAD}")
    h = decode_header(buf)
    if expect is not None and h.type != expect:
        raise WireError("type", f"expected a {TYPE_NAMES[expect]} message, got {TYPE_NAMES[h.type]}")
    r = _Reader(buf, HEADER_SIZE)
    if h.type == POSE:
        p_node, p_sup, ent = r.unpack("<fff")
        node, sup, label = r.str8(), r.str8(), r.str8()
        r.end()
        for name, v in (("p_node", p_node), ("p_supernode", p_sup)):
            if not (0.0 <= v <= 1.0 + 1e-6):
                raise WireError("value", f"{name} = {v} is not a probability")
        out = Pose(h.seq, h.stamp, node, sup, label if h.flags & F_HAS_LABEL else None, p_node, p_sup, ent,
                   bool(h.flags & F_TIE), bool(h.flags & F_LOST))
    elif h.type == SUPERNODES:
        (m,) = r.unpack("<H")
        q, qg = r.u16s(m), r.u16s(m)
        r.end()
        _check_sum(q, "P(S)")
        _check_sum(qg, "P(S^G)")
        out = Supernodes(h.seq, h.stamp, dequantize(q), dequantize(qg))
    elif h.type == NODES:
        n, k = r.unpack("<IH")
        dense = bool(h.flags & F_DENSE)
        if dense:
            if k != n:
                raise WireError("value", f"dense node posterior with k={k} != n={n}")
            q = r.u16s(n)
            r.end()
            _check_sum(q, "P(s)")
            idx = np.arange(n)
            order = np.lexsort((idx, -q))
            out = Nodes(h.seq, h.stamp, n, idx[order], dequantize(q)[order], 0.0, bool(h.flags & F_SEMANTIC), True)
        else:
            if k == 0 or k >= n:
                raise WireError("value", f"sparse node posterior with k={k}, n={n}")
            w = index_width(n)
            idx = np.frombuffer(r.take(w * k), dtype="<u2" if w == 2 else "<u4").astype(np.int64)
            q = r.u16s(k)
            (qrest,) = r.unpack("<H")
            r.end()
            if np.any(idx >= n) or len(np.unique(idx)) != k:
                raise WireError("index", f"node indices out of range 0..{n - 1} or repeated")
            _check_sum(np.append(q, qrest), "P(s) top-k + rest")
            out = Nodes(h.seq, h.stamp, n, idx, dequantize(q), qrest / QMAX, bool(h.flags & F_SEMANTIC), False)
    elif h.type == SCENE:
        (k,) = r.unpack("<B")
        names = [r.str8() for _ in range(k)]
        q0, q = r.u16s(k), r.u16s(k)
        r.end()
        _check_sum(q0, "P0(xi)")
        _check_sum(q, "P(xi|O)")
        out = Scene(h.seq, h.stamp, names, dequantize(q0), dequantize(q))
    elif h.type in (STATUS, MAP):
        try:
            data = json.loads(buf[HEADER_SIZE:].decode("utf-8"))
        except UnicodeDecodeError:
            raise WireError("utf8", "body is not UTF-8") from None
        except ValueError as exc:
            raise WireError("json", f"body is not JSON ({exc})") from None
        if not isinstance(data, dict):
            raise WireError("json", "body is not a JSON object")
        out = Status(h.seq, h.stamp, bool(h.flags & F_LOST), data) if h.type == STATUS else data
    elif h.type == CMD_VEL:
        driver, v, w = CMD_BODY.unpack(r.take(CMD_BODY.size))
        r.end()
        if not (math.isfinite(v) and math.isfinite(w)):
            raise WireError("value", "non-finite velocity")
        out = CmdVel(h.seq, h.stamp, driver, v, w, bool(h.flags & F_RELEASE))
    elif h.type == NODES_FULL:
        (n,) = r.unpack("<I")
        p = np.frombuffer(r.take(4 * n), dtype="<f4").astype(np.float64)
        pg = np.frombuffer(r.take(4 * n), dtype="<f4").astype(np.float64)
        r.end()
        _check_full(p, "P(s)")
        _check_full(pg, "P(s^G)")
        out = NodesFull(h.seq, h.stamp, p, pg)
    elif h.type == CLAIM:
        (driver,) = r.unpack("<Q")
        r.end()
        out = Claim(h.seq, h.stamp, driver, bool(h.flags & F_RELEASE))
    else:  # CLAIM_REPLY
        (holder,) = r.unpack("<Q")
        reason = r.str8()
        r.end()
        out = ClaimReply(h.seq, h.stamp, holder, bool(h.flags & F_GRANTED), reason)
    return out


class Decoder:
    """Decodes payloads, returning ``None`` for bad ones and counting why.

    Thread-safe; ``rejected`` is a Counter by reason, ``accepted`` by type name.
    """

    def __init__(self):
        self.rejected: Counter = Counter()
        self.accepted: Counter = Counter()
        self.last_error: Optional[str] = None
        self._lock = threading.Lock()

    def __call__(self, buf, expect: Optional[int] = None):
        try:
            msg = decode(buf, expect)
        except WireError as exc:
            with self._lock:
                self.rejected[exc.reason] += 1
                self.last_error = str(exc)
            return None
        with self._lock:
            self.accepted[TYPE_NAMES[expect] if expect else _type_name(msg)] += 1
        return msg

    @property
    def total_rejected(self) -> int:
        return sum(self.rejected.values())


def _type_name(msg) -> str:
    return {Pose: "pose", Supernodes: "supernodes", Nodes: "nodes", Scene: "scene", Status: "status",
            CmdVel: "cmd_vel", NodesFull: "nodes_full", dict: "map", Claim: "claim",
            ClaimReply: "claim_reply"}.get(type(msg), "?")
