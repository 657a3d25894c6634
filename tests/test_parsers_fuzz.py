"""Every parser is total (docs/reliability.md): random bytes, random structures and structured mutations of
valid inputs (truncations, bit flips, type swaps, deep nesting, alias bombs, huge numbers) give either a
result or a layer error (a subclass of semloc.errors.SemlocError), never another exception, within a time
(hypothesis deadline) and memory (peak RSS growth) bound.

The number of examples per property is FUZZ_EXAMPLES (env SEMLOC_FUZZ_EXAMPLES, default 100); the
examples are derandomized so every run tries the same cases (set SEMLOC_FUZZ_RANDOM=1 to explore).
docs/reliability.md lists the counts."""
from __future__ import annotations

import io
import json
import os
import resource
import struct
import types
import zipfile

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import mcap_fixtures as mf
from semloc.errors import SemlocError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
UC3M = os.path.join(ROOT, "worlds", "uc3m.yaml")
FUZZ_EXAMPLES = int(os.environ.get("SEMLOC_FUZZ_EXAMPLES", "100"))
#: per-example time bound (s) and the peak-RSS growth a whole property may cause (MiB)
DEADLINE_S = 10.0
RSS_GROWTH_MIB = 300

FUZZ = settings(max_examples=FUZZ_EXAMPLES, deadline=DEADLINE_S * 1000, database=None,
                derandomize=os.environ.get("SEMLOC_FUZZ_RANDOM") != "1",
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture,
                                       HealthCheck.data_too_large, HealthCheck.filter_too_much])


@pytest.fixture(autouse=True)
def bounded_memory():
    """The peak RSS of the process may not grow by more than RSS_GROWTH_MIB during a property."""
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    yield
    grown = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) / 1024
    assert grown < RSS_GROWTH_MIB, f"peak memory grew by {grown:.0f} MiB"


def layer_error_or(fn, *a, **kw):
    """fn(*a, **kw), or None when it raised a layer error; any other exception fails the test."""
    try:
        return fn(*a, **kw)
    except SemlocError as exc:
        msg = str(exc)
        assert msg and "\n" not in msg.strip() and len(msg) < 2000, f"not a one-line message: {msg[:300]!r}"
        return None


# ------------------------------------------------------------------ generic strategies
huge_ints = st.one_of(st.integers(2 ** 63, 2 ** 70), st.just(10 ** 400), st.just(-(10 ** 400)))
scalars = st.one_of(st.none(), st.booleans(), st.integers(-5, 30), huge_ints,
                    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12),
                    st.sampled_from(["door", "chair", "lab", "A", "B", "0", "true", "false", ".inf", ""]))
structures = st.recursive(scalars, lambda kids: st.one_of(st.lists(kids, max_size=4),
                                                          st.dictionaries(st.text(max_size=6), kids, max_size=4)),
                          max_leaves=12)


def deep(depth: int, leaf="x") -> object:
    v = leaf
    for _ in range(depth):
        v = [v]
    return v


def paths_of(doc, prefix=()):
    """Every (path, value) inside a parsed document."""
    yield prefix, doc
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from paths_of(v, prefix + (k,))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from paths_of(v, prefix + (i,))


def replaced(doc, path, value):
    """A deep copy of doc with the value at path replaced."""
    doc = json.loads(json.dumps(doc, default=str)) if not isinstance(doc, (dict, list)) else _copy(doc)
    if not path:
        return value
    cur = doc
    for p in path[:-1]:
        cur = cur[p]
    cur[path[-1]] = value
    return doc


def _copy(v):
    if isinstance(v, dict):
        return {k: _copy(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_copy(x) for x in v]
    return v


def flip_bits(data: bytes, positions, mask=0xFF) -> bytes:
    """data with the bits of ``mask`` flipped at each (distinct) position (modulo its length)."""
    b = bytearray(data)
    for p in {p % len(b) for p in positions} if b else ():
        b[p] ^= mask
    return bytes(b)


# ------------------------------------------------------------------ maps
SMALL_MAP = """\
semloc_map: 1
name: fuzz
levels: [node, room, floor]
objects: [door, chair, table]
scenes: [lab, garage]
supernodes:
  - {id: A, scene: lab, parent: f0}
  - {id: B, parent: f0}
groups:
  - {id: f0}
nodes:
  - {id: 0, supernode: A, object: chair, heading: 1.5}
  - {id: 1, supernode: A, object: door, kind: door}
  - {id: g2, supernode: B, object: table}
edges:
  - {from: 0, to: 1, bearing: 0.5, bearing_back: -0.5}
  - {from: 1, to: g2}
params: {p_stay: 0.2, kappa: 2.0, feedback: false, n_assign: 10, multi_object: single}
"""
BOMB = ("b0: &b0 [x, x, x, x, x, x, x, x, x, x]\n"
        + "".join(f"b{i}: &b{i} [{', '.join([f'*b{i - 1}'] * 10)}]\n" for i in range(1, 9)))


def _load_map_text(tmp_path, text):
    from semloc.core import load_map

    p = tmp_path / "m.yaml"
    p.write_bytes(text if isinstance(text, bytes) else text.encode("utf-8", "surrogatepass"))
    return layer_error_or(load_map, str(p))


def test_the_fuzz_map_is_valid(tmp_path):
    w = _load_map_text(tmp_path, SMALL_MAP)
    assert w is not None and w.N == 3 and len(w.levels) == 3


@FUZZ
@given(data=st.binary(max_size=3000))
def test_map_random_bytes(tmp_path, data):
    _load_map_text(tmp_path, data)


@FUZZ
@given(doc=structures)
def test_map_random_structures(tmp_path, doc):
    _load_map_text(tmp_path, yaml.safe_dump(doc))


@FUZZ
@given(data=st.data())
def test_map_mutations(tmp_path, data):
    """A valid map with one thing broken: a field's value swapped for another type, a truncation, flipped
    bytes, an entry nested deep, an alias bomb, a huge number, a cycle through groups and supernodes."""
    doc = yaml.safe_load(SMALL_MAP)
    kind = data.draw(st.sampled_from(["swap", "truncate", "flip", "deep", "bomb", "huge", "cycle", "dup"]))
    if kind in ("swap", "huge"):
        path, _ = data.draw(st.sampled_from(list(paths_of(doc))[1:]))
        value = {"swap": structures, "huge": huge_ints}[kind]
        text = yaml.safe_dump(replaced(doc, path, data.draw(value)))
    elif kind == "deep":  # flow text: yaml.safe_dump of a deep list would itself recurse too deep
        field = data.draw(st.sampled_from(["heading: 1.5", "p_stay: 0.2", "scene: lab", "to: g2", "name: fuzz"]))
        n = data.draw(st.integers(30, 2000))
        text = SMALL_MAP.replace(field, field.split(":")[0] + ": " + "[" * n + "1" + "]" * n)
    elif kind == "truncate":
        text = SMALL_MAP[:data.draw(st.integers(0, len(SMALL_MAP)))]
    elif kind == "flip":
        raw = flip_bits(SMALL_MAP.encode(), data.draw(st.lists(st.integers(0, 10 ** 6), min_size=1, max_size=4)),
                        data.draw(st.sampled_from([0x01, 0x20, 0x80, 0xFF])))
        _load_map_text(tmp_path, raw)
        return
    elif kind == "bomb":
        where = data.draw(st.sampled_from(["params: {p_stay: *b8}", "name: *b8", "objects: *b8",
                                           "levels: *b8"]))
        key = where.split(":")[0]
        lines = [ln for ln in SMALL_MAP.splitlines() if not ln.startswith(key + ":")]
        text = BOMB + "\n".join(lines) + "\n" + where + "\n"
        assert _load_map_text(tmp_path, text) is None  # the expansion (10^9 nodes) is refused before it is built
        return
    elif kind == "cycle":
        text = SMALL_MAP.replace("  - {id: f0}", "  - {id: f0, parent: " + data.draw(st.sampled_from(["A", "B", "f0"])) + "}")
        assert _load_map_text(tmp_path, text) is None
        return
    else:  # a duplicate key somewhere
        text = SMALL_MAP.replace("{id: 0, supernode: A,", "{id: 0, id: 0, supernode: A,")
        assert _load_map_text(tmp_path, text) is None
        return
    _load_map_text(tmp_path, text)


@pytest.mark.parametrize("text,needle", [
    (BOMB + SMALL_MAP.replace("name: fuzz", "name: *b8"), "alias bomb"),
    ("a: &a [*a]\n", "refers to the collection"),
    ("[" * 100_000 + "]" * 100_000, "nested deeper"),
    ("semloc_map: " + "9" * 5000 + "\n", "5000 digits"),
    (SMALL_MAP.replace("heading: 1.5", "heading: " + "9" * 400), "out of range"),
    (SMALL_MAP.replace("kappa: 2.0", "kappa: .inf"), "kappa=inf: must be a finite number"),
    (SMALL_MAP.replace("feedback: false", 'feedback: "false"'), "feedback='false': must be true or false"),
    (SMALL_MAP.replace("supernode: A, object: chair", "supernode: [A], object: chair"), "'supernode' must be"),
    (SMALL_MAP.replace("object: table}", "object: {t: 1}}"), "'object' must be a name"),
    (SMALL_MAP.replace("{from: 1, to: g2}", "{from: 1, to: [g2]}"), "'to' must be"),
    (SMALL_MAP.replace("  - {id: f0}", "  - {id: f0, parent: A}"), "is a supernode"),
    (SMALL_MAP.replace("  - {id: f0}", "  - {id: f0, parent: [x]}"), "'parent' must be"),
    ("? [a, b]\n: c\n", "mapping key"),
    ("semloc_map: 1\nname: \xe9".encode("latin-1"), "not UTF-8 text: byte 0xe9 at byte offset 20 (line 2)"),
    (b"semloc_map: 1\x00\n", "byte offset 13"),
    (SMALL_MAP.replace("name: fuzz", "name: !!python/object:os.system x"), "not valid YAML"),
])
def test_map_fixed_cases(tmp_path, text, needle):
    from semloc.core import MapError, load_map

    p = tmp_path / "m.yaml"
    p.write_bytes(text if isinstance(text, bytes) else text.encode())
    with pytest.raises(MapError) as ei:
        load_map(str(p))
    assert needle in str(ei.value) and str(p) in str(ei.value) and "\n" not in str(ei.value)


def test_map_size_is_bounded(tmp_path):
    from semloc.core import MapError, load_map
    from semloc.core.maps import MAX_MAP_BYTES

    p = tmp_path / "big.yaml"
    with open(p, "wb") as fh:
        fh.write(b"#" * (MAX_MAP_BYTES + 10))
    with pytest.raises(MapError, match="larger than"):
        load_map(str(p))


# ------------------------------------------------------------------ event logs
@pytest.fixture(scope="module")
def world():
    from semloc.core import load_map

    return load_map(UC3M)


@pytest.fixture(scope="module")
def good_events():
    with open(os.path.join(ROOT, "worlds", "uc3m.events.jsonl"), "rb") as fh:
        return [ln for ln in fh.read().splitlines()[:20]]


def _event_and_step(raw: bytes, world):
    """parse_event_line, then a filter step on what it returns: neither may raise anything but a layer error."""
    from semloc.core import SemanticLocalizer
    from semloc.core.events import parse_event_line

    ev = layer_error_or(parse_event_line, raw, world)
    if ev is not None:
        loc = SemanticLocalizer(world)
        res = loc.step(ev.detections, ev.heading, ev.scene)
        assert np.isfinite(res.levels[0].p_g).all()
    return ev


@FUZZ
@given(raw=st.binary(max_size=2000))
def test_event_random_bytes(world, raw):
    _event_and_step(raw, world)


@FUZZ
@given(obj=structures)
def test_event_random_structures(world, obj):
    _event_and_step(json.dumps(obj).encode(), world)


@FUZZ
@given(data=st.data())
def test_event_mutations(world, good_events, data):
    raw = data.draw(st.sampled_from(good_events))
    kind = data.draw(st.sampled_from(["swap", "truncate", "flip", "deep", "huge", "long"]))
    if kind in ("swap", "huge", "deep"):
        obj = json.loads(raw)
        path, _ = data.draw(st.sampled_from(list(paths_of(obj))[1:]))
        value = data.draw({"swap": structures, "huge": huge_ints, "deep": st.integers(100, 400).map(deep)}[kind])
        raw = json.dumps(replaced(obj, path, value)).encode()
    elif kind == "truncate":
        raw = raw[:data.draw(st.integers(0, len(raw)))]
    elif kind == "flip":
        raw = flip_bits(raw, data.draw(st.lists(st.integers(0, 10 ** 6), min_size=1, max_size=4)),
                        data.draw(st.sampled_from([0x01, 0x20, 0x80, 0xFF])))
    else:
        raw = raw[:-1] + b',"pad":"' + b"x" * data.draw(st.integers(0, 3 << 20)) + b'"}'
    _event_and_step(raw, world)


@pytest.mark.parametrize("raw,needle", [
    (b"[" * 100_000 + b"]" * 100_000, "nested too deeply"),
    (b'{"t": ' + b"9" * 5000 + b"}", "thousands of digits"),
    (b'{"t": ' + b"9" * 400 + b"}", "field 't'"),
    (b'{"heading": 1e999}', "field 'heading'"),
    (b'{"detections": [{"class": "chair", "p": ' + b"9" * 400 + b"}]}", "detections[0].p"),
    (b'{"detections": [{"class": ["chair"], "p": 0.5}]}', "detections[0].class"),
    (b'{"truth": {"node": [3]}}', "truth.node"),
    (b'{"kidnap": "false"}', "field 'kidnap'"),
    (b'{"scene": {"laboratory": NaN}}', "scene.laboratory"),
    (b'\xff{"t": 1}', "not UTF-8: byte 0xff at column 1"),
    (b'{"t": 1', "invalid JSON"),
])
def test_event_fixed_cases(world, raw, needle):
    from semloc.core.events import EventError, parse_event_line

    with pytest.raises(EventError) as ei:
        parse_event_line(raw, world)
    assert needle in str(ei.value)


# ------------------------------------------------------------------ parameters
@FUZZ
@given(name=st.sampled_from(["p_stay", "kappa", "n_assign", "feedback", "multi_object", "tie_tol", "nope", ""]),
       value=structures, text=st.text(max_size=80))
def test_params_coerce_parse_and_update(name, value, text):
    from semloc.core.params import Params
    from semloc.pipeline import PipelineConfig

    for table in (Params, PipelineConfig):
        n = name if name not in ("p_stay", "kappa", "n_assign", "feedback", "multi_object", "tie_tol") \
            or table is Params else table.names()[hash(name) % len(table.names())]
        layer_error_or(table.coerce, n, value)
        layer_error_or(table.parse_text, n, text)
        layer_error_or(table().updated, {n: value})
        layer_error_or(table().updated, value)


@FUZZ
@given(value=structures, pick=st.integers(0, 10 ** 6))
def test_rosparam_values(value, pick):
    """The ROS nodes' parameters (~NAME, ~pipeline/NAME and the nodes' own) take a rosparam value through
    the same strict checks."""
    from semloc.core.params import Params
    from semloc.pipeline import PipelineConfig
    from semloc.ros import common
    from semloc.ros.localization_node import PARAMS as LOC

    rows = common.table_params(Params) + common.table_params(PipelineConfig, "pipeline/") + list(LOC)
    layer_error_or(common.coerce, rows[pick % len(rows)], value)


@pytest.mark.parametrize("name,value,needle", [
    ("feedback", "false", "must be true or false"), ("feedback", 0, "must be true or false"),
    ("kappa", float("inf"), "finite"), ("kappa", float("nan"), "finite"), ("kappa", 10 ** 400, "out of range"),
    ("n_assign", 2.5, "integer"), ("n_assign", 10 ** 400, "out of range"), ("p_stay", 1.5, "<= 1"),
    ("multi_object", "both", "one of"), ("kapa", 1.0, "did you mean 'kappa'"),
])
def test_params_fixed_cases(name, value, needle):
    from semloc.core.params import ParamError, Params

    with pytest.raises(ParamError, match=needle.replace("(", r"\(").replace("?", r"\?")):
        Params().updated({name: value})


def test_command_line_numbers_in_exponent_form():
    """YAML 1.1 reads 1e-3 (no dot) as a string; on the command line it is a number for a float parameter, and
    text that is no number, or a number out of range, is still refused."""
    from semloc.core.params import ParamError, Params
    from semloc.mapping import MappingConfig

    assert Params.parse_text("kappa", "2e0") == 2.0 and Params.parse_text("kappa", " 1.5E1 ") == 15.0
    assert MappingConfig.parse_text("door_pass_s", "1e1") == 10.0
    with pytest.raises(ParamError, match="<= 3600"):
        MappingConfig.parse_text("door_pass_s", "1e9")
    with pytest.raises(ParamError, match="finite"):
        Params.parse_text("kappa", "1e999")
    with pytest.raises(ParamError, match="finite number"):
        Params.parse_text("kappa", "three")
    with pytest.raises(ParamError, match="integer"):
        Params.parse_text("n_assign", "1e1")  # an integer parameter takes integers only


@FUZZ
@given(doc=structures, raw=st.binary(max_size=300))
def test_robot_profile(tmp_path, doc, raw):
    from semloc.bridge.motion import load_profile

    p = tmp_path / "profile.yaml"
    for content in (yaml.safe_dump(doc).encode(), raw):
        p.write_bytes(content)
        try:
            load_profile(p)
        except ValueError as exc:  # the profile's documented error (teleop turns it into one line)
            assert str(p) in str(exc) and "\n" not in str(exc)


# ------------------------------------------------------------------ model files
class _Blobs(dict):
    def __repr__(self):  # hypothesis prints the arguments of a failing example
        return f"<model files {sorted(self)}>"


@pytest.fixture(scope="module")
def model_files():
    from semloc.perception import default_models_dir

    d = default_models_dir()
    return _Blobs({k: open(os.path.join(d, f"{k}.slm"), "rb").read() for k in ("objects", "scenes", "cooccurrence")})


@FUZZ
@given(data=st.binary(max_size=4000))
def test_model_random_bytes(data):
    from semloc.perception.model_io import MAGIC, decode_model

    for blob in (data, MAGIC + data):
        layer_error_or(decode_model, blob, "scenes", "fuzz.slm")


@FUZZ
@given(data=st.data())
def test_model_mutations_are_refused(model_files, data):
    """Any flipped byte or truncation of a version-2 file is refused: the checksum covers the header too."""
    from semloc.perception.model_io import decode_model, encode_model

    kind = data.draw(st.sampled_from(["scenes", "cooccurrence"]))
    head, arrays = decode_model(model_files[kind], kind)
    blob = encode_model(kind, head, arrays)
    if data.draw(st.booleans()):
        bad = flip_bits(blob, data.draw(st.lists(st.integers(0, len(blob) - 1), min_size=1, max_size=3)),
                        data.draw(st.sampled_from([0x01, 0x10, 0x80])))
    else:
        bad = blob[:data.draw(st.integers(0, len(blob) - 1))]
    assert layer_error_or(decode_model, bad, kind, "fuzz.slm") is None


@FUZZ
@given(data=st.data())
def test_model_structured_mutations_load_or_are_refused(tmp_path, model_files, data):
    """Files with a valid checksum whose content is wrong: a header field of another type, an array with NaN,
    inf, negative counts or another shape. Recognizer.load refuses them with a ModelError (or loads them)."""
    from semloc.perception import Recognizer
    from semloc.perception.model_io import decode_model, encode_model

    kind = data.draw(st.sampled_from(["objects", "scenes", "cooccurrence"]))
    head, arrays = decode_model(model_files[kind], kind)
    path = ()
    if data.draw(st.booleans()):
        path, _ = data.draw(st.sampled_from([p for p in paths_of(head) if p[0] and p[0][0] not in
                                             ("figures", "trained_on", "train_settings", "samples")]))
        head = replaced(head, path, data.draw(structures))
    else:
        name = data.draw(st.sampled_from(sorted(arrays)))
        a = arrays[name].astype(np.float64)
        how = data.draw(st.sampled_from(["nan", "inf", "neg", "shape", "empty", "int"]))
        if how in ("nan", "inf", "neg") and a.size:
            a.flat[data.draw(st.integers(0, a.size - 1))] = {"nan": np.nan, "inf": np.inf, "neg": -1.0}[how]
        elif how == "shape":
            a = a.reshape(-1)[: max(0, a.size - 1)]
        elif how == "empty":
            a = np.zeros((0,))
        else:
            a = a.astype(np.int64)
        arrays = dict(arrays, **{name: a})
    d = tmp_path / "m"
    d.mkdir(exist_ok=True)
    for k, blob in model_files.items():
        (d / f"{k}.slm").write_bytes(blob)
    (d / f"{kind}.slm").write_bytes(_blob(kind, head, arrays, keep_size=path[:1] == ("payload_size",)))
    layer_error_or(Recognizer.load, str(d))


def _blob(kind, head, arrays, keep_size=False) -> bytes:
    """A version-2 file with exactly this header (NaN, inf and wrong types included) and a valid checksum."""
    import hashlib

    from semloc.perception.model_io import MAGIC, encode_model

    good = encode_model(kind, {}, arrays)
    payload = good[16 + struct.unpack_from("<I", good, 12)[0]:-32]
    meta = dict(head) if isinstance(head, dict) else head
    if isinstance(meta, dict) and not keep_size:
        meta["payload_size"] = len(payload)
    hb = json.dumps(meta, allow_nan=True, default=str).encode()
    body = MAGIC + struct.pack("<I", len(hb)) + hb + payload
    return body + hashlib.sha256(body).digest()


def _zip_bomb_payload(claim: int) -> bytes:
    """An .npz whose zip directory says its one member inflates to ``claim`` bytes (< 4 GiB: the 32-bit field;
    the member holds 1 MiB of zeros, deflated to ~1 kB: a real bomb would hold ``claim`` zeros in ~4 MB)."""
    from numpy.lib import format as npy

    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        with zf.open("counts.npy", "w") as fh:
            npy.write_array_header_1_0(fh, {"descr": "<f8", "fortran_order": False, "shape": (claim // 8,)})
            fh.write(bytes(1 << 20))
    data = bytearray(buf.getvalue())
    cd = data.rfind(b"PK\x01\x02")  # the central directory entry: its uncompressed size at +24
    struct.pack_into("<I", data, cd + 24, claim)
    return bytes(data)


def test_model_zip_bomb_is_refused_before_inflating(model_files):
    from semloc.perception.model_io import MAX_ARRAY_BYTES, ModelError, decode_model, encode_model

    head, arrays = decode_model(model_files["cooccurrence"], "cooccurrence")
    good = encode_model("cooccurrence", head, arrays)
    payload = _zip_bomb_payload(0xFFFF0000)
    body = good[:good.index(b"PK\x03\x04")]
    hlen = struct.unpack_from("<I", body, 12)[0]
    meta = json.loads(body[16:16 + hlen])
    meta["payload_size"] = len(payload)
    hb = json.dumps(meta).encode()
    import hashlib

    blob = body[:12] + struct.pack("<I", len(hb)) + hb + payload
    blob += hashlib.sha256(blob).digest()
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    with pytest.raises(ModelError, match=r"would inflate to 4294901760 bytes .*refused before inflating"):
        decode_model(blob, "cooccurrence", "bomb.slm")
    assert (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss0) / 1024 < 50
    assert MAX_ARRAY_BYTES < 0xFFFF0000


def test_model_v1_still_read_and_header_change_refused_in_v2(model_files, caplog):
    from semloc.perception.model_io import MAGIC, ModelError, decode_model, encode_model

    head, arrays = decode_model(model_files["scenes"], "scenes")
    v2 = encode_model("scenes", head, arrays)
    assert decode_model(v2, "scenes")[0]["format_version"] == 2
    # change one header byte (a class name) of a v2 file: the checksum catches it
    i = v2.index(b'"garage"')
    bad = v2[:i + 1] + b"G" + v2[i + 2:]
    with pytest.raises(ModelError, match="SHA-256 checksum"):
        decode_model(bad, "scenes", "bad.slm")
    # a v1 file (checksum of the payload only, in the header) is still read, with a warning
    import hashlib

    payload = v2[16 + struct.unpack_from("<I", v2, 12)[0]:-32]
    meta = dict(head, format_version=1, kind="scenes", payload_size=len(payload),
                payload_sha256=hashlib.sha256(payload).hexdigest(), arrays=sorted(arrays))
    hb = json.dumps(meta).encode()
    v1 = MAGIC + struct.pack("<I", len(hb)) + hb + payload
    with caplog.at_level("WARNING", logger="semloc.perception"):
        h1, a1 = decode_model(v1, "scenes", "old.slm")
    assert h1["classes"] == head["classes"] and "format version 1" in caplog.text


# ------------------------------------------------------------------ MCAP recordings
class _Blob(bytes):
    def __repr__(self):
        return f"<{len(self)} bytes>"


@pytest.fixture(scope="module")
def small_recording(tmp_path_factory):
    p = tmp_path_factory.mktemp("rec") / "small.mcap"
    mf.write_recording(p, n=8, width=32, height=24, chunk_size=4000)
    return _Blob(open(p, "rb").read())


def _replay(path):
    """Open and read every frame; a DriverError is allowed, and every frame delivered must be intact."""
    from semloc.drivers import MCAPReplayDriver

    def run():
        with MCAPReplayDriver(path, rate=0) as drv:
            return list(drv)

    frames = layer_error_or(run) or []
    for f in frames:
        i = (int(f.depth[-1, -1]) - 500) // 10
        assert 0 <= i < 8 and int(f.color[12, 16, 0]) == mf.red(i) and f.stamp_ns == mf.stamp_of(i)
    return frames


@FUZZ
@given(data=st.binary(max_size=3000))
def test_mcap_random_bytes(tmp_path, data):
    p = tmp_path / "r.mcap"
    for blob in (data, mf.MAGIC + data, mf.MAGIC + data + mf.MAGIC):
        p.write_bytes(blob)
        _replay(p)


@FUZZ
@given(data=st.data())
def test_mcap_mutations_yield_only_intact_frames(tmp_path, small_recording, data):
    blob = small_recording
    recs = mf.records(blob)
    kind = data.draw(st.sampled_from(["flip", "truncate", "framing", "drop"]))
    if kind == "flip":
        bad = flip_bits(blob, data.draw(st.lists(st.integers(0, len(blob) - 1), min_size=1, max_size=8)),
                        data.draw(st.sampled_from([0x01, 0x04, 0x80, 0xFF])))
    elif kind == "truncate":
        bad = blob[:data.draw(st.integers(0, len(blob)))]
    elif kind == "framing":  # overwrite a record's opcode or length bytes
        off, _, _ = data.draw(st.sampled_from(recs))
        at = off + data.draw(st.integers(0, 8))
        bad = blob[:at] + bytes([data.draw(st.integers(0, 255))]) + blob[at + 1:]
    else:  # a record cut out of the middle
        off, _, body = data.draw(st.sampled_from(recs))
        bad = blob[:off] + blob[off + 9 + len(body):]
    p = tmp_path / "bad.mcap"
    p.write_bytes(bad)
    _replay(p)


# ------------------------------------------------------------------ ROS image and detection messages
def _image(**kw):
    base = dict(width=4, height=3, step=12, encoding="rgb8", is_bigendian=0, data=bytes(36), format="")
    base.update(kw)
    return types.SimpleNamespace(**base)


sizes = st.one_of(st.integers(-3, 70), st.integers(2 ** 31, 2 ** 32 - 1), st.just(2 ** 16))


@FUZZ
@given(w=sizes, h=sizes, step=sizes, enc=st.sampled_from(["rgb8", "bgr8", "mono8", "rgba8", "16UC1", "32FC1",
                                                          "mono16", "yuv422", ""]),
       big=st.integers(0, 1), n=st.integers(0, 5000), seed=st.integers(0, 3))
def test_raw_image_decoders(w, h, step, enc, big, n, seed):
    from semloc.drivers import ros_images as ri
    from semloc.ros import convert

    msg = _image(width=w, height=h, step=step, encoding=enc, is_bigendian=big, data=bytes([seed]) * n)
    for fn in (ri.decode_color_image, ri.decode_depth_image, convert.color_from_msg, convert.depth_from_msg):
        out = layer_error_or(fn, msg)
        if out is not None:
            assert out.shape[:2] == (h, w)


@FUZZ
@given(data=st.binary(max_size=600), fmt=st.sampled_from(["rgb8; jpeg compressed bgr8", "16UC1; compressedDepth png",
                                                          "png", "32FC1; compressedDepth", ""]),
       kind=st.sampled_from(["random", "png", "jpeg", "depthpng"]), claim=st.integers(1, 2 ** 31 - 1))
def test_compressed_image_decoders(data, fmt, kind, claim):
    import cv2

    from semloc.drivers import ros_images as ri

    if kind == "png":  # a valid PNG header that claims another size
        ok, buf = cv2.imencode(".png", np.zeros((4, 5, 3), np.uint8))
        b = bytearray(buf.tobytes())
        struct.pack_into(">II", b, 16, claim, claim)
        data = bytes(b) + data
    elif kind == "jpeg":
        ok, buf = cv2.imencode(".jpg", np.zeros((4, 5, 3), np.uint8))
        data = buf.tobytes()[:len(data) % 400 + 2] + data
    elif kind == "depthpng":
        ok, buf = cv2.imencode(".png", np.zeros((4, 5), np.uint16))
        data = struct.pack("<iff", 0, 0.0, 0.0) + buf.tobytes()[:len(data) % 120] + data
    msg = types.SimpleNamespace(format=fmt, data=data)
    for fn in (ri.decode_compressed_color, ri.decode_compressed_depth):
        layer_error_or(fn, msg)


def test_decompression_bomb_png_is_refused_before_decoding():
    import cv2

    from semloc.drivers import ros_images as ri

    ok, buf = cv2.imencode(".png", np.zeros((4, 5), np.uint16))
    b = bytearray(buf.tobytes())
    struct.pack_into(">II", b, 16, 60000, 60000)
    with pytest.raises(ri.ImageDecodeError, match="60000x60000 pixels is larger than the limit"):
        ri.decode_compressed_depth(types.SimpleNamespace(format="16UC1; png", data=bytes(b)))


@FUZZ
@given(dets=st.lists(st.tuples(st.sampled_from(["chair", "door", "piano", "", "x" * 300]),
                               st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-2, 2)),
                               st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=4),
                               st.booleans(), st.floats(allow_nan=True, allow_infinity=True)), max_size=5),
       names=st.lists(st.sampled_from(["chair", "door", "table", "piano"]), max_size=5),
       unknown=st.sampled_from(["drop", "ignore"]))
def test_detection_array_decoder(dets, names, unknown):
    from semloc.msg import Detection, DetectionArray
    from semloc.ros import convert

    msg = DetectionArray(class_names=names)
    for cls, p, probs, has_pos, x in dets:
        d = Detection(class_name=cls, probability=p, class_probs=probs, has_position=has_pos)
        d.position.x = x
        msg.detections.append(d)
    out = layer_error_or(convert.detections_from_msg, msg, ["door", "chair", "table"], unknown)
    for d in out or []:
        assert 0.0 <= d.p <= 1.0 and d.cls in ("door", "chair", "table")


# ------------------------------------------------------------------ run records (semloc report)
@pytest.fixture(scope="module")
def run_lines(world, good_events):
    from semloc.core import SemanticLocalizer, step_record
    from semloc.core.events import parse_event_line

    loc = SemanticLocalizer(world)
    out = []
    for k, raw in enumerate(good_events[:5]):
        ev = parse_event_line(raw, world)
        res = loc.step(ev.detections, ev.heading, ev.scene)
        out.append(json.dumps(step_record(world, res, ev.t, ev.truth, header=k == 0)).encode())
    return out


@FUZZ
@given(data=st.data())
def test_report_records(tmp_path, run_lines, data):
    from semloc.report import load_records, summarize

    lines = list(run_lines)
    kind = data.draw(st.sampled_from(["swap", "bytes", "truncate", "flip"]))
    k = data.draw(st.integers(0, len(lines) - 1))
    if kind == "swap":
        obj = json.loads(lines[k])
        path, _ = data.draw(st.sampled_from(list(paths_of(obj))[1:]))
        lines[k] = json.dumps(replaced(obj, path, data.draw(structures))).encode()
    elif kind == "bytes":
        lines[k] = data.draw(st.binary(max_size=300))
    elif kind == "truncate":
        lines[k] = lines[k][:data.draw(st.integers(0, len(lines[k])))]
    else:
        lines[k] = flip_bits(lines[k], data.draw(st.lists(st.integers(0, 10 ** 6), min_size=1, max_size=3)))
    p = tmp_path / "run.jsonl"
    p.write_bytes(b"\n".join(lines) + b"\n")
    records = layer_error_or(load_records, str(p))
    if records is not None:
        summarize(records)


# ------------------------------------------------------------------ detector inputs (class maps, detections, ONNX)
@FUZZ
@given(doc=structures, raw=st.binary(max_size=400), mapping=st.dictionaries(scalars, structures, max_size=4))
def test_class_map(tmp_path, doc, raw, mapping):
    from semloc.perception.detectors.classmap import ClassMap

    p = tmp_path / "classes.yaml"
    for content in (yaml.safe_dump(doc).encode(), raw, yaml.safe_dump({"map": mapping}).encode(),
                    yaml.safe_dump({"names": doc, "map": {"chair": "chair"}}).encode(), BOMB.encode() + b"map: *b8\n"):
        p.write_bytes(content)
        cm = layer_error_or(ClassMap.load, str(p))
        if cm is not None:
            layer_error_or(cm.with_names, ["chair", "person"])
            layer_error_or(cm.for_world, ["chair", "door"])


@FUZZ
@given(lines=st.lists(st.one_of(st.binary(max_size=200), structures.map(lambda o: json.dumps(o).encode()),
                                st.builds(lambda d, t: json.dumps({"t": t, "detections": d}).encode(),
                                          st.lists(structures, max_size=3), scalars)), max_size=5))
def test_frame_detections_file(tmp_path, lines):
    from semloc.perception.detectors.external import read_frame_detections

    p = tmp_path / "dets.jsonl"
    p.write_bytes(b"\n".join(lines) + b"\n")
    layer_error_or(read_frame_detections, str(p))


@FUZZ
@given(data=st.binary(max_size=2000))
def test_onnx_header(tmp_path, data):
    from semloc.perception.detectors.onnx import inspect_onnx

    p = tmp_path / "m.onnx"
    for blob in (data, b"\x08\x07\x3a" + data):  # ir_version 7, then a graph field
        p.write_bytes(blob)
        layer_error_or(inspect_onnx, str(p))


# ------------------------------------------------------------------ room marks YAML (semloc.drivers.marks)
@FUZZ
@given(st.binary(max_size=400))
def test_marks_random_bytes(tmp_path_factory, data):
    from semloc.drivers.marks import load_marks_yaml

    p = tmp_path_factory.mktemp("m") / "marks.yaml"
    p.write_bytes(data)
    layer_error_or(load_marks_yaml, p)


@FUZZ
@given(structures)
def test_marks_random_structures(tmp_path_factory, doc):
    from semloc.drivers.marks import load_marks_yaml

    p = tmp_path_factory.mktemp("m") / "marks.yaml"
    for d in ({"version": 1, "marks": doc}, doc, {"version": 1, "marks": [doc]}):
        p.write_text(yaml.safe_dump(d))
        layer_error_or(load_marks_yaml, p)


@FUZZ
@given(st.lists(st.fixed_dictionaries({"start": st.one_of(st.floats(-1, 50), huge_ints),
                                       "room": st.sampled_from(["a", "b", "", 3])},
                                      optional={"end": st.one_of(st.none(), st.floats(-1, 60)),
                                                "scene": st.sampled_from(["garage", "x", None, 3])}),
                max_size=5))
def test_marks_that_load_are_sorted_disjoint_intervals(tmp_path_factory, entries):
    from semloc.drivers.marks import load_marks_yaml, mark_at

    p = tmp_path_factory.mktemp("m") / "marks.yaml"
    p.write_text(yaml.safe_dump({"version": 1, "marks": entries}))
    marks = layer_error_or(load_marks_yaml, p)
    if marks is None:
        return
    assert len(marks) == len(entries)
    for a, b in zip(marks, marks[1:]):
        assert a.t_end is not None and a.t_start < a.t_end <= b.t_start
    for m in marks:
        assert mark_at(marks, m.t_start) is m and m.room


# ------------------------------------------------------------------ the table of docs/reliability.md
#: input class -> (its property tests here, its fixed cases: here and in the files named in the doc)
INPUT_CLASSES = {
    "Map YAML": (["test_map_random_bytes", "test_map_random_structures", "test_map_mutations"],
                 ["test_map_fixed_cases"] * 16 + ["test_map_size_is_bounded", "test_the_fuzz_map_is_valid"]),
    "Event JSONL": (["test_event_random_bytes", "test_event_random_structures", "test_event_mutations"],
                    ["test_event_fixed_cases"] * 11),
    "Parameters": (["test_params_coerce_parse_and_update", "test_rosparam_values", "test_robot_profile"],
                   ["test_params_fixed_cases"] * 10),
    "Model files": (["test_model_random_bytes", "test_model_mutations_are_refused",
                     "test_model_structured_mutations_load_or_are_refused"],
                    ["test_model_zip_bomb_is_refused_before_inflating",
                     "test_model_v1_still_read_and_header_change_refused_in_v2"]),
    "MCAP recordings": (["test_mcap_random_bytes", "test_mcap_mutations_yield_only_intact_frames"], []),
    "ROS messages": (["test_raw_image_decoders", "test_compressed_image_decoders", "test_detection_array_decoder"],
                     ["test_decompression_bomb_png_is_refused_before_decoding"]),
    "Detector inputs": (["test_class_map", "test_frame_detections_file", "test_onnx_header"], []),
    "Run records": (["test_report_records"], []),
    "Room marks YAML": (["test_marks_random_bytes", "test_marks_random_structures",
                         "test_marks_that_load_are_sorted_disjoint_intervals"], []),
}


def test_every_property_is_in_the_reliability_table():
    import re
    import sys

    mod = sys.modules[__name__]
    props = {n for n in dir(mod) if n.startswith("test_") and hasattr(getattr(mod, n), "hypothesis")}
    listed = {t for p, _ in INPUT_CLASSES.values() for t in p}
    assert props == listed, f"properties not in INPUT_CLASSES: {sorted(props - listed)}; gone: {sorted(listed - props)}"
    doc = open(os.path.join(ROOT, "docs", "reliability.md"), encoding="utf-8").read()
    for name, (p, fixed) in INPUT_CLASSES.items():
        row = next((ln for ln in doc.splitlines() if ln.startswith(f"| {name} |")), None)
        assert row is not None, f"docs/reliability.md has no row for {name}"
        m = re.search(r"(\d+) propert(?:y|ies) × 100 examples", row)
        assert m and int(m.group(1)) == len(p), f"{name}: the doc says {m and m.group(1)} properties, there are {len(p)}"
        if fixed:
            m = re.search(r"\+ (\d+) fixed", row)
            assert m and int(m.group(1)) >= len(fixed), f"{name}: fixed cases in the doc {m and m.group(1)}"
    total = sum(len(p) for p, _ in INPUT_CLASSES.values())
    assert f"{total} properties × 100" in " ".join(doc.split()), f"the README paragraph should say {total} properties"
