"""The semloc wire format (version 2): what the bridge puts on Zenoh.

Pure Python + numpy, no Zenoh: a monitor in any language can implement this
from docs/bridge.md, which specifies every byte. Summary:

* every message starts with a 16-byte little-endian header
  ``<B version, B type, H flags, I seq, d stamp>``;
* probabilities are quantized to unsigned 16-bit integers in units of
  1/65535, with largest-remainder rounding so that the integers of one
  distribution add up to exactly 65535 (the decoder checks that exactly);
* the compact node posterior sends all N values when N <= k ("dense"), else
  the top k (index, q) pairs and the quantized mass left over ("sparse").

* teleop messages prove the driver's lease: a claim reply gives the driver a
  random 128-bit secret, and every command and release carries an
  HMAC-SHA256 (first 16 bytes) of its own bytes under that secret, never the
  secret itself; the public name of a holder is the name it chose plus a tag
  hashed from the secret (:func:`public_name`).

Decoding never raises on bad input from the network: :class:`Decoder` returns
``None`` and counts the reason (``version``, ``type``, ``short``, ``long``,
``sum``, ``index``, ``value``, ``utf8``, ``json``, ``oversize``). Version 1
payloads are recognised and refused with "wire version 1 is no longer
accepted: upgrade semloc".
"""
from __future__ import annotations

from semloc.bridge.errors import BridgeError

import hashlib
import hmac
import json
import math
import re
import struct
import threading
from collections import Counter
from dataclasses import dataclass
from typing import List, Optional, Sequence

import numpy as np

from semloc.util import json_default

VERSION = 2
V1_REFUSAL = "wire version 1 is no longer accepted: upgrade semloc"
HEADER = struct.Struct("<BBHId")  # version, type, flags, seq, stamp
HEADER_SIZE = HEADER.size  # 16
QMAX = 65535  # one quantum = 1 / 65535
MAX_PAYLOAD = 1 << 20  # anything bigger is dropped unread ("oversize")
FULL_SUM_TOL = 1e-3  # float32 full posteriors must sum to 1 within this
SECRET_SIZE = 16  # the lease secret of a CLAIM_REPLY (128 bits)
MAC_SIZE = 16  # HMAC-SHA256 truncated to 16 bytes on CMD_VEL and CLAIM
NO_PROOF = bytes(MAC_SIZE)  # the proof of a first claim (no secret yet)
DRIVER_NAME_RE = re.compile(r"^[A-Za-z0-9_.@-]{1,32}$")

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
MARK = 11
TYPE_NAMES = {
    POSE: "pose", SUPERNODES: "supernodes", NODES: "nodes", SCENE: "scene", STATUS: "status",
    CMD_VEL: "cmd_vel", NODES_FULL: "nodes_full", MAP: "map", CLAIM: "claim", CLAIM_REPLY: "claim_reply",
    MARK: "mark",
}
#: a room or scene name of a MARK: 0-64 characters, no control characters (empty room: end the current one)
MARK_NAME_MAX = 64

# flags
F_TIE = 1 << 0  # POSE
F_LOST = 1 << 1  # POSE, STATUS
F_HAS_LABEL = 1 << 2  # POSE: scene_label present
F_DENSE = 1 << 0  # NODES: all N values, no indices
F_SEMANTIC = 1 << 1  # NODES: values are P(s^G), not P(s)
F_RELEASE = 1 << 0  # CMD_VEL, CLAIM: the driver lets go
F_GRANTED = 1 << 0  # CLAIM_REPLY


class WireError(BridgeError, ValueError):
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
    linear_x: float
    angular_z: float
    release: bool
    mac: bytes  # HMAC-SHA256(secret, signed)[:16]
    signed: bytes  # the bytes the MAC covers (header and velocities)

    def proves(self, secret: bytes) -> bool:
        """Whether this command was made with the lease ``secret``."""
        return hmac.compare_digest(self.mac, lease_mac(secret, self.signed))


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
    name: str  # the public name the driver chose
    release: bool
    proof: bytes  # NO_PROOF for a first claim, else HMAC-SHA256(secret, signed)[:16]
    signed: bytes

    @property
    def has_proof(self) -> bool:
        return self.proof != NO_PROOF

    def proves(self, secret: bytes) -> bool:
        return self.has_proof and hmac.compare_digest(self.proof, lease_mac(secret, self.signed))


@dataclass
class Mark:
    """A room mark from the driver (docs/mapping.md "Room marks"): ``room`` "" ends the current room,
    ``scene`` None leaves the label to be learned."""

    seq: int
    stamp: float
    room: str
    scene: Optional[str]
    mac: bytes  # HMAC-SHA256(secret, signed)[:16]
    signed: bytes  # header, room and scene

    def proves(self, secret: bytes) -> bool:
        return hmac.compare_digest(self.mac, lease_mac(secret, self.signed))


@dataclass
class ClaimReply:
    seq: int
    stamp: float
    granted: bool
    secret: Optional[bytes]  # the lease secret (granted claims only)
    holder: Optional[str]  # public name of the holder after the request (None = nobody)
    reason: str


# ---------------------------------------------------------------- lease proofs
def lease_mac(secret: bytes, signed: bytes) -> bytes:
    """HMAC-SHA256 of ``signed`` under the lease secret, first 16 bytes."""
    return hmac.new(bytes(secret), bytes(signed), hashlib.sha256).digest()[:MAC_SIZE]


def lease_tag(secret: bytes) -> str:
    """8 hex digits hashed from the secret: tells leases apart without revealing the secret."""
    return hashlib.sha256(b"semloc lease tag\0" + bytes(secret)).hexdigest()[:8]


def token_tag(secret: bytes) -> str:
    """16 hex digits hashed from the secret: the key chunk of the driver's liveliness token
    (``semloc/<robot>/teleop/drivers/<token_tag>``), known only to the driver and the robot."""
    return hashlib.sha256(b"semloc driver token\0" + bytes(secret)).hexdigest()[:16]


def public_name(name: str, secret: bytes) -> str:
    """What status, refusals and monitors show for a holder: ``<name>#<lease_tag>``."""
    return f"{name}#{lease_tag(secret)}"


def check_driver_name(name: str) -> str:
    """A driver name is 1-32 characters of letters, digits and ``_ . @ -``."""
    if not isinstance(name, str) or not DRIVER_NAME_RE.match(name):
        raise ValueError(f"driver name {name!r}: use 1-32 letters, digits, '_', '.', '@' or '-'")
    return name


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


CMD_BODY = struct.Struct("<ff")  # linear_x, angular_z; then the 16-byte MAC


def encode_cmd_vel(seq, stamp, secret: bytes, linear_x: float, angular_z: float, release: bool = False) -> bytes:
    """A command under the lease ``secret`` (40 bytes): header, velocities, MAC of both."""
    signed = _header(CMD_VEL, F_RELEASE if release else 0, seq, stamp) + CMD_BODY.pack(linear_x, angular_z)
    return signed + lease_mac(secret, signed)


def encode_nodes_full(seq, stamp, p, p_g=None) -> bytes:
    p = np.asarray(p, dtype="<f4").ravel()
    p_g = p if p_g is None else np.asarray(p_g, dtype="<f4").ravel()
    if p.size != p_g.size:
        raise ValueError(f"P(s) has {p.size} values but P(s^G) has {p_g.size}")
    return _header(NODES_FULL, 0, seq, stamp) + struct.pack("<I", p.size) + p.tobytes() + p_g.tobytes()


def encode_map(seq, stamp, data: dict) -> bytes:
    return _header(MAP, 0, seq, stamp) + _json_bytes(data)


def encode_claim(seq, stamp, name: str, secret: Optional[bytes] = None, release: bool = False) -> bytes:
    """A claim (``secret`` None: a first claim, no proof) or, with the secret, a renewal or
    (``release``) a release of the lease."""
    signed = _header(CLAIM, F_RELEASE if release else 0, seq, stamp) + _str8(check_driver_name(name))
    return signed + (NO_PROOF if secret is None else lease_mac(secret, signed))


def check_mark_name(name: str, what: str = "room") -> str:
    """A room or scene name of a mark: at most 64 characters, no control characters ("" allowed)."""
    if not isinstance(name, str) or len(name) > MARK_NAME_MAX or any(ord(c) < 32 or ord(c) == 127 for c in name):
        raise ValueError(f"{what} name {str(name)[:40]!r}: use at most {MARK_NAME_MAX} characters, no control "
                         f"characters")
    return name


def encode_mark(seq, stamp, secret: bytes, room: str, scene: Optional[str] = None) -> bytes:
    """A room mark under the lease ``secret``: header, ``str8 room``, ``str8 scene`` ("" = none), MAC of them."""
    room, scene = check_mark_name(room.strip()), check_mark_name((scene or "").strip(), "scene")
    if not room and scene:
        raise ValueError("a mark that ends the current room (empty room) has no scene")
    signed = _header(MARK, 0, seq, stamp) + _str8(room) + _str8(scene)
    return signed + lease_mac(secret, signed)


def encode_claim_reply(seq, stamp, granted: bool, secret: Optional[bytes], holder: Optional[str],
                       reason: str = "") -> bytes:
    if secret is not None and len(secret) != SECRET_SIZE:
        raise ValueError(f"a lease secret is {SECRET_SIZE} bytes, got {len(secret)}")
    return (_header(CLAIM_REPLY, F_GRANTED if granted else 0, seq, stamp) + (secret or bytes(SECRET_SIZE))
            + _str8(holder or "") + _str8(reason))


def encode_v1_claim_refusal(reason: str = V1_REFUSAL) -> bytes:
    """A version 1 CLAIM_REPLY (not granted, holder 0, ``reason``): the one v1 message the
    robot still sends, so that a v1 teleop prints why it is refused."""
    return struct.pack("<BBHId", 1, CLAIM_REPLY, 0, 0, 0.0) + struct.pack("<Q", 0) + _str8(reason)


def is_version_1(buf) -> bool:
    return len(buf) >= HEADER_SIZE and bytes(buf[:1]) == b"\x01"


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
    if v == 1:
        raise WireError("version", V1_REFUSAL)
    if v != VERSION:
        raise WireError("version", f"wire version {v} is unknown: this decoder reads version {VERSION}")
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
        v, w = CMD_BODY.unpack(r.take(CMD_BODY.size))
        signed_end = r.pos
        mac = r.take(MAC_SIZE)
        r.end()
        if not (math.isfinite(v) and math.isfinite(w)):
            raise WireError("value", "non-finite velocity")
        out = CmdVel(h.seq, h.stamp, v, w, bool(h.flags & F_RELEASE), mac, buf[:signed_end])
    elif h.type == NODES_FULL:
        (n,) = r.unpack("<I")
        p = np.frombuffer(r.take(4 * n), dtype="<f4").astype(np.float64)
        pg = np.frombuffer(r.take(4 * n), dtype="<f4").astype(np.float64)
        r.end()
        _check_full(p, "P(s)")
        _check_full(pg, "P(s^G)")
        out = NodesFull(h.seq, h.stamp, p, pg)
    elif h.type == CLAIM:
        name = r.str8()
        signed_end = r.pos
        proof = r.take(MAC_SIZE)
        r.end()
        if not DRIVER_NAME_RE.match(name):
            raise WireError("value", f"driver name {name[:40]!r} is not 1-32 letters, digits, '_', '.', '@' or '-'")
        out = Claim(h.seq, h.stamp, name, bool(h.flags & F_RELEASE), proof, buf[:signed_end])
    elif h.type == MARK:
        room, scene = r.str8(), r.str8()
        signed_end = r.pos
        mac = r.take(MAC_SIZE)
        r.end()
        for what, name in (("room", room), ("scene", scene)):
            try:
                check_mark_name(name, what)
            except ValueError as exc:
                raise WireError("value", str(exc)) from None
            if name != name.strip():
                raise WireError("value", f"{what} name {name[:40]!r} has leading or trailing blanks")
        if not room and scene:
            raise WireError("value", "a mark that ends the current room (empty room) has no scene")
        out = Mark(h.seq, h.stamp, room, scene or None, mac, buf[:signed_end])
    else:  # CLAIM_REPLY
        secret = r.take(SECRET_SIZE)
        holder = r.str8()
        reason = r.str8()
        r.end()
        granted = bool(h.flags & F_GRANTED)
        out = ClaimReply(h.seq, h.stamp, granted, secret if granted else None, holder or None, reason)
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
            self.reject(exc.reason, str(exc))
            return None
        with self._lock:
            self.accepted[TYPE_NAMES[expect] if expect else _type_name(msg)] += 1
        return msg

    def reject(self, reason: str, message: str) -> None:
        """Count a payload refused for a reason outside the format (e.g. its key, its source)."""
        with self._lock:
            self.rejected[reason] += 1
            self.last_error = message

    @property
    def total_rejected(self) -> int:
        return sum(self.rejected.values())


def _type_name(msg) -> str:
    return {Pose: "pose", Supernodes: "supernodes", Nodes: "nodes", Scene: "scene", Status: "status",
            CmdVel: "cmd_vel", NodesFull: "nodes_full", dict: "map", Claim: "claim",
            ClaimReply: "claim_reply", Mark: "mark"}.get(type(msg), "?")
