"""The model file format: no pickle, verified on load.

A model file (format version 2) is::

    MAGIC (12 bytes)  b"\\x89SEMLOCM\\r\\n\\x1a\\n"
    header length     uint32, little-endian
    header            UTF-8 JSON: {"format_version": 2, "kind", "payload_size",
                      "arrays", ... vocabularies, feature settings,
                      training figures ...}
    payload           an ``.npz`` archive of plain numeric arrays
    checksum          32 bytes: SHA-256 of every byte before it (magic, header
                      length, header and payload)

so a model is data, never code: loading a file cannot execute anything, and a
change to any byte, the header's included, is detected. Version 1 (no
trailing checksum; ``payload_sha256`` in the header covered the payload only)
is still read, with a warning that its header is not protected; ``semloc
train`` writes version 2.

Reading is bounded (docs/reliability.md): a file of at most
:data:`MAX_FILE_BYTES`; the archive's members, their uncompressed sizes (from
the zip directory, before anything is inflated) at most
:data:`MAX_ARRAY_BYTES` in all, each a ``.npy`` of a numeric dtype whose
shape agrees with its size; every floating-point value finite. Anything else
— not a model, an unknown version or kind, a wrong size or checksum,
arrays missing, NaN/inf — is a :class:`ModelError` naming the file and the
problem.
"""
from __future__ import annotations

import hashlib
import io
import json
import logging
import os
import struct
import zipfile

import numpy as np

from semloc.errors import SemlocError
from semloc.util import atomic_write, short_repr

MAGIC = b"\x89SEMLOCM\r\n\x1a\n"
FORMAT_VERSION = 2
READ_VERSIONS = (1, 2)
KINDS = ("objects", "scenes", "cooccurrence")
_MAX_HEADER = 16 << 20
#: Largest model file read, and largest total of its arrays once inflated.
MAX_FILE_BYTES = 256 << 20
MAX_ARRAY_BYTES = 1 << 30
MAX_ARRAYS = 64
_DIGEST = 32
_NUMERIC_KINDS = "biuf"

log = logging.getLogger("semloc.perception")
_warned_v1: set = set()


class PerceptionError(SemlocError, ValueError):
    """The perception layer's error type (see :mod:`semloc.errors`): model files, vocabularies, detector backends."""


class ModelError(PerceptionError):
    """Not a model file, a wrong format version, a corrupt file, or a vocabulary mismatch."""


def encode_model(kind: str, header: dict, arrays: dict) -> bytes:
    """The bytes of a version-2 model file."""
    if kind not in KINDS:
        raise ValueError(f"unknown model kind {kind!r}")
    buf = io.BytesIO()
    np.savez_compressed(buf, **{k: np.asarray(v) for k, v in arrays.items()})
    payload = buf.getvalue()
    meta = {k: v for k, v in header.items() if k not in ("payload_sha256",)}
    meta.update(format_version=FORMAT_VERSION, kind=kind, payload_size=len(payload), arrays=sorted(arrays))
    head = json.dumps(meta, allow_nan=False, sort_keys=True).encode("utf-8")
    body = MAGIC + struct.pack("<I", len(head)) + head + payload
    return body + hashlib.sha256(body).digest()


def write_model(path: str, kind: str, header: dict, arrays: dict) -> None:
    """Write atomically (temporary file + rename): a fault never leaves half a model."""
    atomic_write(path, encode_model(kind, header, arrays), make_dirs=True)


def read_bytes(path: str, what: str = "model file", limit: int = MAX_FILE_BYTES) -> bytes:
    """The bytes of a model file (at most ``limit``: a larger file is refused before it is read whole);
    ModelError "<what> <path> does not exist / is a directory / is larger than ... / <reason>"."""
    try:
        with open(path, "rb") as f:
            data = f.read(limit + 1)
    except FileNotFoundError:
        raise ModelError(f"{what} {path} does not exist") from None
    except IsADirectoryError:
        raise ModelError(f"{what} {path} is a directory") from None
    except OSError as exc:
        raise ModelError(f"{what} {path}: {exc.strerror}") from None
    if len(data) > limit:
        raise ModelError(f"{what} {path} is larger than {limit >> 20} MiB")
    return data


def read_model(path: str, kind: str) -> tuple[dict, dict]:
    """(header, arrays) of a model file of ``kind``; ModelError on anything wrong."""
    return decode_model(read_bytes(path), kind, path)


def decode_model(data: bytes, kind: str, path: str = "<model>") -> tuple[dict, dict]:
    """:func:`read_model` of the bytes of a file."""
    if not data.startswith(MAGIC):
        raise ModelError(f"{path} is not a semloc model file (no model header; expected a file written by "
                         f"`semloc train`)")
    off = len(MAGIC)
    if len(data) < off + 4:
        raise ModelError(f"model file {path} is truncated ({len(data)} bytes)")
    (hlen,) = struct.unpack("<I", data[off:off + 4])
    off += 4
    if hlen > _MAX_HEADER or len(data) < off + hlen:
        raise ModelError(f"model file {path} is corrupt or truncated: header of {hlen} bytes (at byte offset "
                         f"{off}) does not fit the file of {len(data)} bytes")
    try:
        header = json.loads(data[off:off + hlen].decode("utf-8"))
        if not isinstance(header, dict):
            raise ValueError("not an object")
    except (ValueError, UnicodeDecodeError, RecursionError) as exc:
        raise ModelError(f"model file {path} is corrupt: its header (byte offset {off}) is not JSON "
                         f"({' '.join(str(exc).split())[:80]})") from None
    off += hlen
    version = header.get("format_version")
    if isinstance(version, bool) or version not in READ_VERSIONS:
        raise ModelError(f"model file {path} has format version {short_repr(version)}; this semloc reads versions "
                         f"{', '.join(map(str, READ_VERSIONS))} (retrain it with `semloc train`)")
    if version == 2:
        if len(data) < off + _DIGEST:
            raise ModelError(f"model file {path} is truncated: no room for its checksum after byte offset {off}")
        if hashlib.sha256(data[:-_DIGEST]).digest() != data[-_DIGEST:]:
            raise ModelError(f"model file {path} is corrupt or truncated: its SHA-256 checksum (the last "
                             f"{_DIGEST} bytes) does not match its {len(data) - _DIGEST} bytes")
        payload = data[off:-_DIGEST]
    else:
        payload = data[off:]
    if header.get("kind") != kind:
        raise ModelError(f"model file {path} holds a {short_repr(header.get('kind'))} model, expected {kind!r}")
    if len(payload) != header.get("payload_size"):
        raise ModelError(f"model file {path} is corrupt or truncated: payload of {len(payload)} bytes, "
                         f"header says {short_repr(header.get('payload_size'))}")
    if version == 1:
        if hashlib.sha256(payload).hexdigest() != header.get("payload_sha256"):
            raise ModelError(f"model file {path} is corrupt: payload checksum does not match")
        if path not in _warned_v1:
            _warned_v1.add(path)
            log.warning("model file %s has format version 1: its header is not covered by a checksum; "
                        "`semloc train` writes version 2", path)
    arrays = _read_arrays(payload, path, off)
    names = header.get("arrays", [])
    if not isinstance(names, list) or not all(isinstance(a, str) for a in names):
        raise ModelError(f"model file {path} is corrupt: header 'arrays' is not a list of names")
    missing = [a for a in names if a not in arrays]
    if missing:
        raise ModelError(f"model file {path} is corrupt: arrays {missing} are missing")
    return header, arrays


def check_names(header: dict, key: str, path: str) -> list:
    """``header[key]`` as a non-empty list of distinct names (vocabularies); ModelError naming the file otherwise."""
    v = header.get(key)
    if not isinstance(v, list) or not v or not all(isinstance(c, str) and c for c in v) or len(set(v)) != len(v):
        raise ModelError(f"model file {path} is corrupt: header '{key}' is not a list of distinct names")
    return v


def _read_arrays(payload: bytes, path: str, offset: int) -> dict:
    """The arrays of an .npz payload, sizes checked from the zip directory and
    each .npy header before anything is inflated or allocated."""
    from numpy.lib import format as npy

    where = f"model file {path} is corrupt: payload (byte offset {offset})"
    try:
        zf = zipfile.ZipFile(io.BytesIO(payload))
        infos = zf.infolist()
    except (zipfile.BadZipFile, zipfile.LargeZipFile, ValueError, OSError, EOFError) as exc:
        raise ModelError(f"{where} is not an .npz archive ({exc})") from None
    if len(infos) > MAX_ARRAYS:
        raise ModelError(f"{where} holds {len(infos)} members (at most {MAX_ARRAYS})")
    total = sum(i.file_size for i in infos)
    if total > MAX_ARRAY_BYTES:
        raise ModelError(f"{where} would inflate to {total} bytes (more than the limit of "
                         f"{MAX_ARRAY_BYTES >> 20} MiB); refused before inflating it")
    arrays = {}
    with zf:
        for info in infos:
            name = info.filename
            if not name.endswith(".npy") or info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
                raise ModelError(f"{where}: member {short_repr(name)} is not a stored or deflated .npy array")
            try:
                with zf.open(info) as fh:
                    raw = fh.read(info.file_size + 1)  # zipfile stops at the directory's size and checks the CRC
                if len(raw) != info.file_size:
                    raise ValueError(f"{len(raw)} bytes inflated, the directory says {info.file_size}")
                buf = io.BytesIO(raw)
                version = npy.read_magic(buf)
                if version == (1, 0):
                    shape, fortran, dtype = npy.read_array_header_1_0(buf)
                elif version in ((2, 0), (3, 0)):
                    shape, fortran, dtype = npy.read_array_header_2_0(buf)
                else:
                    raise ValueError(f"npy version {version}")
                if dtype.kind not in _NUMERIC_KINDS or dtype.hasobject or dtype.fields is not None:
                    raise ValueError(f"dtype {dtype} is not a plain numeric type")
                count = int(np.prod(shape, dtype=object)) if shape else 1
                if count * dtype.itemsize != len(raw) - buf.tell():
                    raise ValueError(f"shape {shape} of {dtype} needs {count * dtype.itemsize} bytes, "
                                     f"{len(raw) - buf.tell()} are there")
                a = np.frombuffer(raw, dtype=dtype, count=count, offset=buf.tell())
                a = a.reshape(shape, order="F" if fortran else "C").copy()
            except ModelError:
                raise
            except Exception as exc:  # zlib, CRC, npy header: every way a member can be broken
                raise ModelError(f"{where}: array {short_repr(name[:-4])} unreadable "
                                 f"({type(exc).__name__}: {' '.join(str(exc).split())[:120]})") from None
            if a.dtype.kind == "f" and not np.isfinite(a).all():
                bad = int((~np.isfinite(a)).sum())
                raise ModelError(f"model file {path}: array {name[:-4]!r} holds {bad} NaN or infinite value(s)")
            arrays[name[:-4]] = a
    return arrays


__all__ = ["FORMAT_VERSION", "KINDS", "MAGIC", "MAX_ARRAY_BYTES", "MAX_FILE_BYTES", "ModelError", "PerceptionError",
           "check_names", "decode_model", "encode_model", "read_bytes", "read_model", "write_model"]
