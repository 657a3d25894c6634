"""The model file format: no pickle, verified on load.

A model file is::

    MAGIC (12 bytes)  b"\\x89SEMLOCM\\r\\n\\x1a\\n"
    header length     uint32, little-endian
    header            UTF-8 JSON: {"format_version", "kind", "payload_size",
                      "payload_sha256", ... vocabularies, feature settings,
                      training figures ...}
    payload           an ``.npz`` archive of plain numeric arrays, read with
                      ``numpy.load(allow_pickle=False)``

so a model is data, never code: loading a file cannot execute anything. A
file that does not start with the magic, has a header that is not JSON, a
payload of the wrong size or checksum, an unknown format version or kind, or
arrays missing, is rejected with :class:`ModelError` naming the file and
the problem.
"""
from __future__ import annotations

import hashlib
import io
import json
import os
import struct
import tempfile

import numpy as np

from semloc.errors import SemlocError

MAGIC = b"\x89SEMLOCM\r\n\x1a\n"
FORMAT_VERSION = 1
KINDS = ("objects", "scenes", "cooccurrence")
_MAX_HEADER = 16 << 20


class PerceptionError(SemlocError, ValueError):
    """The perception layer's error type (see :mod:`semloc.errors`): model files, vocabularies, detector backends."""


class ModelError(PerceptionError):
    """Not a model file, a wrong format version, a corrupt file, or a vocabulary mismatch."""


def write_model(path: str, kind: str, header: dict, arrays: dict) -> None:
    """Write atomically (temporary file + rename): a fault never leaves half a model."""
    if kind not in KINDS:
        raise ValueError(f"unknown model kind {kind!r}")
    buf = io.BytesIO()
    np.savez_compressed(buf, **{k: np.asarray(v) for k, v in arrays.items()})
    payload = buf.getvalue()
    meta = dict(header)
    meta.update(format_version=FORMAT_VERSION, kind=kind, payload_size=len(payload),
                payload_sha256=hashlib.sha256(payload).hexdigest(), arrays=sorted(arrays))
    head = json.dumps(meta, allow_nan=False, sort_keys=True).encode("utf-8")
    d = os.path.dirname(os.path.abspath(path))
    os.makedirs(d, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", dir=d)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(MAGIC + struct.pack("<I", len(head)) + head + payload)
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; a model is an ordinary readable file
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def read_bytes(path: str, what: str = "model file") -> bytes:
    """The bytes of a model file; ModelError "<what> <path> does not exist / is a directory / <reason>"."""
    try:
        with open(path, "rb") as f:
            return f.read()
    except FileNotFoundError:
        raise ModelError(f"{what} {path} does not exist") from None
    except IsADirectoryError:
        raise ModelError(f"{what} {path} is a directory") from None
    except OSError as exc:
        raise ModelError(f"{what} {path}: {exc.strerror}") from None


def read_model(path: str, kind: str) -> tuple[dict, dict]:
    """(header, arrays) of a model file of ``kind``; ModelError on anything wrong."""
    data = read_bytes(path)
    if not data.startswith(MAGIC):
        raise ModelError(f"{path} is not a semloc model file (no model header; expected a file written by "
                         f"`semloc train`)")
    off = len(MAGIC)
    if len(data) < off + 4:
        raise ModelError(f"model file {path} is truncated ({len(data)} bytes)")
    (hlen,) = struct.unpack("<I", data[off:off + 4])
    off += 4
    if hlen > _MAX_HEADER or len(data) < off + hlen:
        raise ModelError(f"model file {path} is corrupt: header of {hlen} bytes does not fit the file")
    try:
        header = json.loads(data[off:off + hlen].decode("utf-8"))
        if not isinstance(header, dict):
            raise ValueError("not an object")
    except (ValueError, UnicodeDecodeError) as exc:
        raise ModelError(f"model file {path} is corrupt: its header is not JSON ({exc})") from None
    off += hlen
    version = header.get("format_version")
    if version != FORMAT_VERSION:
        raise ModelError(f"model file {path} has format version {version!r}; this semloc reads version "
                         f"{FORMAT_VERSION} (retrain it with `semloc train`)")
    if header.get("kind") != kind:
        raise ModelError(f"model file {path} holds a {header.get('kind')!r} model, expected {kind!r}")
    payload = data[off:]
    if len(payload) != header.get("payload_size"):
        raise ModelError(f"model file {path} is corrupt or truncated: payload of {len(payload)} bytes, "
                         f"header says {header.get('payload_size')}")
    if hashlib.sha256(payload).hexdigest() != header.get("payload_sha256"):
        raise ModelError(f"model file {path} is corrupt: payload checksum does not match")
    try:
        with np.load(io.BytesIO(payload), allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception as exc:  # zipfile/numpy errors of every kind
        raise ModelError(f"model file {path} is corrupt: payload unreadable ({exc})") from None
    missing = [a for a in header.get("arrays", []) if a not in arrays]
    if missing:
        raise ModelError(f"model file {path} is corrupt: arrays {missing} are missing")
    return header, arrays
