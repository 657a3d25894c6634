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
        load_map(write(tmp_path, BASE.replace("semloc_map: 1", "semloc_map: 3")))
    with pytest.raises(MapError, match="format version"):
        load_map(write(tmp_path, BASE.replace("semloc_map: 1", "semloc_map: true")))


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


# --- format 2: positions, frame, extents -----------------------------------------------------------------
LAYOUT = """\
semloc_map: 2
frame: building_map
objects: [door, chair, table]
scenes: [lab, garage]
supernodes:
  - {id: A, scene: lab, extent: [0, 0, 10, 8]}
  - {id: B, extent: [10.5, 0, 20, 8]}
nodes:
  - {id: 0, supernode: A, object: chair, heading: 0.0, position: [3.0, 4.0]}
  - {id: 1, supernode: A, object: door, kind: door, heading: 0.0, position: [10.5, 4.0]}
  - {id: 2, supernode: B, object: table, position: [15.25, -0.125]}
edges:
  - {from: 0, to: 1, bearing: 0.0}
  - {from: 1, to: 2}
"""


def test_positions_frame_and_extents_load(tmp_path):
    w = load_map(write(tmp_path, LAYOUT))
    assert w.frame == "building_map" and w.has_positions
    P = w.positions()
    assert P.shape == (3, 2) and P.dtype.kind == "f"
    assert P.tolist() == [[3.0, 4.0], [10.5, 4.0], [15.25, -0.125]]
    assert w.nodes[1].position == (10.5, 4.0)  # doors too
    assert w.extents().tolist() == [[0, 0, 10, 8], [10.5, 0, 20, 8]]
    assert w.supernodes[0].extent == (0.0, 0.0, 10.0, 8.0)


def test_old_files_load_unchanged_and_stay_format_1(tmp_path):
    w = load_map(write(tmp_path, BASE))
    assert w.positions() is None and w.extents() is None and w.frame == "map" and not w.uses_layout()
    out = tmp_path / "again.yaml"
    save_map(w, out)
    text = out.read_text()
    assert text.startswith("semloc_map: 1\n") and "position" not in text and "frame" not in text
    # and a format-2 file that uses no format-2 field loads too
    assert load_map(write(tmp_path, BASE.replace("semloc_map: 1", "semloc_map: 2"))).N == 3


def test_layout_round_trip_is_exact(tmp_path):
    w = load_map(write(tmp_path, LAYOUT))
    out = tmp_path / "saved.yaml"
    save_map(w, out)
    text = out.read_text()
    assert text.startswith("semloc_map: 2\n") and "frame: building_map" in text
    assert "position: [15.25, -0.125]" in text and "extent: [10.5, 0.0, 20.0, 8.0]" in text
    w2 = load_map(out)
    assert [n.position for n in w2.nodes] == [n.position for n in w.nodes]
    assert [s.extent for s in w2.supernodes] == [s.extent for s in w.supernodes]
    assert w2.frame == w.frame
    # odd floats survive exactly (repr round trip)
    from dataclasses import replace
    w3 = replace(w, nodes=[replace(n, position=(0.1 + 0.2, 1 / 3)) if n.id == 0 else n for n in w.nodes])
    save_map(w3, out)
    assert load_map(out).nodes[0].position == (0.1 + 0.2, 1 / 3)


@pytest.mark.parametrize("old,new,needle", [
    ("position: [3.0, 4.0]", "position: [3.0]", "position of node 0 must be [x, y]"),
    ("position: [3.0, 4.0]", "position: [3.0, .nan]", "position of node 0 must be [x, y]"),
    ("position: [3.0, 4.0]", "position: [3.0, four]", "position of node 0 must be [x, y]"),
    ("position: [3.0, 4.0]", "position: 3.0", "position of node 0 must be [x, y]"),
    (", position: [15.25, -0.125]", "", "node 2 (line 11): has no position while node 0 (line 9) has one"),
    ("extent: [10.5, 0, 20, 8]", "extent: [20, 0, 10.5, 8]", "xmin < xmax"),
    ("extent: [10.5, 0, 20, 8]", "extent: [10.5, 0, 20]", "extent of supernode 'B' must be [xmin, ymin, xmax, ymax]"),
    (", extent: [10.5, 0, 20, 8]", "", "supernode 'B' (line 7): has no extent while supernode 'A' (line 6) has one"),
    ("position: [3.0, 4.0]", "position: [30.0, 4.0]", "lies 20.00 m outside the extent of its supernode 'A'"),
])
def test_bad_layouts_name_entry_and_line(tmp_path, old, new, needle):
    assert old in LAYOUT
    with pytest.raises(MapError) as exc:
        load_map(write(tmp_path, LAYOUT.replace(old, new, 1)))
    assert needle in str(exc.value) and "line " in str(exc.value)


def test_layout_rules_of_the_file(tmp_path):
    with pytest.raises(MapError, match="'frame' must be a tf frame name"):
        load_map(write(tmp_path, LAYOUT.replace("frame: building_map", "frame: /map")))
    with pytest.raises(MapError, match="'frame' must be a tf frame name"):
        load_map(write(tmp_path, LAYOUT.replace("frame: building_map", "frame: my map")))
    # format-2 fields in a format-1 file: refused, saying which version they need
    with pytest.raises(MapError, match=r"nodes\[0\] \(line 8\): .position' is a format-2 field.*semloc_map: 2"):
        load_map(write(tmp_path, LAYOUT.replace("semloc_map: 2", "semloc_map: 1").replace("frame: building_map\n", "")
                       .replace(", extent: [0, 0, 10, 8]", "").replace(", extent: [10.5, 0, 20, 8]", "")))
    with pytest.raises(MapError, match="'frame' is a format-2 field"):
        load_map(write(tmp_path, BASE.replace("semloc_map: 1\n", "semloc_map: 1\nframe: map\n")))
    # extents without positions
    no_pos = LAYOUT
    for p in (", position: [3.0, 4.0]", ", position: [10.5, 4.0]", ", position: [15.25, -0.125]"):
        no_pos = no_pos.replace(p, "")
    with pytest.raises(MapError, match="extents need node positions"):
        load_map(write(tmp_path, no_pos))
    # positions without extents are fine (a map built from a tour); the frame defaults to map
    no_ext = LAYOUT.replace(", extent: [0, 0, 10, 8]", "").replace(", extent: [10.5, 0, 20, 8]", "")
    w = load_map(write(tmp_path, no_ext.replace("frame: building_map\n", "")))
    assert w.frame == "map" and w.extents() is None and w.positions().shape == (3, 2)
