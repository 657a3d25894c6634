"""docs/model.md §1: every rule enforced at load, with an error naming entry and line."""
import textwrap

import pytest

from semloc.core import MapError, load_map, save_map

BASE = """\
semloc_map: 1
objects: [door, chair, table]
scenes: [lab, garage]
supernodes:
  - {id: A, scene: lab}
  - {id: B}
nodes:
  - {id: 0, supernode: A, object: chair}
  - {id: 1, supernode: A, object: door, kind: door}
  - {id: 2, supernode: B, object: table}
edges:
  - {from: 0, to: 1, bearing: 0.5}
  - {from: 1, to: 2}
"""


def write(tmp_path, text):
    p = tmp_path / "m.yaml"
    p.write_text(textwrap.dedent(text))
    return str(p)


def test_bundled_worlds_load(uc3m_path, building_path):
    w = load_map(uc3m_path)
    assert (w.N, w.M, w.K) == (20, 3, 3)
    assert w.supernode_ids == ["laboratory", "garage", "classroom"]
    assert sorted(d for *_, d in w.supernode_edges()) == [7, 13]  # the two doors of Fig. 1
    b = load_map(building_path)
    assert b.M >= 30 and len(b.levels) == 4
    from collections import Counter

    scenes = Counter(sid.split("_", 1)[1] for sid in b.supernode_ids)
    assert max(scenes.values()) >= 4  # scene types repeat


def test_minimal_map_loads_with_mixed_ids(tmp_path):
    w = load_map(write(tmp_path, BASE))
    assert w.node_ids == [0, 1, 2] and w.supernode_ids == ["A", "B"]
    assert w.preset_labels() == [0, None]


@pytest.mark.parametrize("old,new,needle", [
    ("{id: 0, supernode: A, object: chair}", "{id: 0, supernode: Z, object: chair}", "unknown supernode 'Z'"),
    ("{id: 0, supernode: A, object: chair}", "{id: 0, supernode: A, object: sofa}", "object class 'sofa'"),
    ("{from: 1, to: 2}", "{from: 1, to: 9}", "dangling edge"),
    ("{id: 2, supernode: B, object: table}", "{id: 1, supernode: B, object: table}", "duplicate node id 1"),
    ("  - {id: B}\n", "  - {id: B}\n  - {id: C}\n", "empty supernode"),
    ("{from: 1, to: 2}", "{from: 0, to: 2}", "door joins nothing"),
    ("{id: A, scene: lab}", "{id: A, scene: kitchen}", "scene 'kitchen'"),
    ("{id: B}", "{id: A}", "duplicate supernode id 'A'"),
    ("{from: 1, to: 2}", "{from: 1, to: 1}", "to itself"),
    ("{from: 0, to: 1, bearing: 0.5}", "{from: 0, to: 1, bearing: left}", "bearing must be a finite number"),
    ("{id: 0, supernode: A, object: chair}", "{id: 0, supernode: A, object: chair, knd: door}", "unknown key(s) knd"),
    ("{id: 0, supernode: A, object: chair}", "{id: 0, supernode: A, object: chair, kind: window}", "kind 'window'"),
])
def test_bad_maps_are_rejected_naming_entry_and_line(tmp_path, old, new, needle):
    assert old in BASE
    text = BASE.replace(old, new, 1)
    with pytest.raises(MapError) as exc:
        load_map(write(tmp_path, text))
    msg = str(exc.value)
    assert needle in msg
    assert "line " in msg


def test_duplicate_edge_and_version(tmp_path):
    with pytest.raises(MapError, match="duplicate edge"):
        load_map(write(tmp_path, BASE + "  - {from: 2, to: 1}\n"))
    with pytest.raises(MapError, match="format version"):
        load_map(write(tmp_path, BASE.replace("semloc_map: 1", "semloc_map: 2")))


def test_bad_params_name_the_parameter(tmp_path):
    with pytest.raises(MapError, match="p_stay"):
        load_map(write(tmp_path, BASE + "params: {p_stay: 1.5}\n"))
    with pytest.raises(MapError, match="unknown parameter.*kapa"):
        load_map(write(tmp_path, BASE + "params: {kapa: 2}\n"))


def test_inconsistent_level_chain_rejected(tmp_path):
    text = BASE.replace("{id: A, scene: lab}", "{id: A, scene: lab, parent: floor0}")
    with pytest.raises(MapError, match="chain of ancestors"):
        load_map(write(tmp_path, text))


def test_not_yaml_and_missing_file(tmp_path):
    with pytest.raises(MapError, match="not valid YAML"):
        load_map(write(tmp_path, "semloc_map: [1\n"))
    with pytest.raises(MapError, match="cannot read"):
        load_map(str(tmp_path / "nope.yaml"))


def test_save_roundtrip_keeps_learned_labels(tmp_path, uc3m_path):
    w = load_map(uc3m_path).with_labels(["laboratory", None, "classroom"])
    out = tmp_path / "learned.yaml"
    save_map(w, out)
    w2 = load_map(out)
    assert w2.preset_labels() == [0, None, 2]
    assert w2.node_ids == w.node_ids
    assert [(e.a, e.b, e.bearing, e.bearing_back) for e in w2.edges] == [(e.a, e.b, e.bearing, e.bearing_back) for e in w.edges]
