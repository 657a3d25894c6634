"""`semloc localize` end to end through the installed command."""
import json
import subprocess

import pytest


def events_for_walk():
    """A short walk in uc3m: the lab's chair (0), table (1), monitor (2), then through door 7 to the garage."""
    walk = [(0, "chair"), (1, "table"), (2, "monitor"), (3, "cabinet"), (4, "chair"), (5, "table"), (6, "monitor"),
            (7, "door"), (8, "shelf"), (9, "bicycle"), (10, "cabinet")]
    scenes = {"laboratory": {"laboratory": 0.7, "garage": 0.1, "classroom": 0.2},
              "garage": {"laboratory": 0.1, "garage": 0.8, "classroom": 0.1}}
    out = []
    for k, (node, cls) in enumerate(walk):
        room = "laboratory" if node <= 7 else "garage"
        out.append({"t": 0.5 * k, "detections": [{"class": cls, "p": 0.9}], "scene": scenes[room],
                    "truth": {"node": node}})
    return out


def write_events(tmp_path, events, extra_lines=()):
    p = tmp_path / "ev.jsonl"
    lines = [json.dumps(e) for e in events] + list(extra_lines)
    p.write_text("\n".join(lines) + "\n")
    return p


def run(cmd, *args):
    return subprocess.run(cmd + ["localize", *args], capture_output=True, text=True, timeout=120)


def test_localize_writes_records_and_prints_figures(tmp_path, uc3m_path, semloc_cmd):
    ev = write_events(tmp_path, events_for_walk())
    out = tmp_path / "out.jsonl"
    r = run(semloc_cmd, "--map", uc3m_path, "--events", str(ev), "--out", str(out), "--param", "n_assign=3")
    assert r.returncode == 0, r.stderr
    recs = [json.loads(line) for line in out.read_text().splitlines()]
    assert len(recs) == 11
    for key in ("t", "node", "supernode", "node_g", "supernode_g", "map_node", "map_supernode", "map_node_g",
                "map_supernode_g", "labels", "lost", "truth"):
        assert key in recs[-1], key
    assert len(recs[0]["node"]) == 20 and len(recs[0]["supernode"]) == 3
    assert recs[0]["node_ids"][0] == 0 and recs[0]["supernode_ids"] == ["laboratory", "garage", "classroom"]
    assert recs[-1]["map_supernode_g"] == "garage"
    assert recs[-1]["labels"][0] == "laboratory"  # learned on the first visit (n_assign = 3)
    assert abs(sum(recs[-1]["node_g"]) - 1) < 1e-9
    assert "node MAP accuracy" in r.stdout and "7.72" in r.stdout


def test_no_semantic_equals_hmm(tmp_path, uc3m_path, semloc_cmd):
    ev = write_events(tmp_path, events_for_walk())
    out = tmp_path / "out.jsonl"
    r = run(semloc_cmd, "--map", uc3m_path, "--events", str(ev), "--out", str(out), "--no-semantic")
    assert r.returncode == 0, r.stderr
    for line in out.read_text().splitlines():
        rec = json.loads(line)
        assert rec["node_g"] == rec["node"] and rec["labels"] == [None, None, None]


@pytest.mark.parametrize("bad,field", [
    ("{not json", "<json>"),
    ('{"detections": [{"class": "piano", "p": 0.9}]}', "detections[0].class"),
    ('{"detections": [{"class": "chair", "p": -0.1}]}', "detections[0].p"),
    ('{"detections": [{"class": "chair", "p": NaN}]}', "detections[0].p"),
    ('{"detections": [{"class": "chair", "p": 0.9, "probs": {"chair": 0.5}}]}', "detections[0].probs"),
    ('{"scene": {"kitchen": 1.0}}', "scene.kitchen"),
    ('{"scene": {"laboratory": 0.5, "garage": 0.2}}', "scene"),
    ('{"heading": "north"}', "heading"),
])
def test_bad_line_stops_naming_line_and_field(tmp_path, uc3m_path, semloc_cmd, bad, field):
    good = events_for_walk()[:3]
    ev = write_events(tmp_path, good, [bad])
    out = tmp_path / "out.jsonl"
    r = run(semloc_cmd, "--map", uc3m_path, "--events", str(ev), "--out", str(out))
    assert r.returncode == 2
    assert f"ev.jsonl:4: field '{field}'" in r.stderr
    assert not out.exists()  # a failed run never replaces (or creates) the output
    partial = tmp_path / "out.jsonl.partial"
    assert str(partial) in r.stderr and len(r.stderr.strip().splitlines()) == 1
    lines = partial.read_text().splitlines()
    assert len(lines) == 3 and all(json.loads(x) for x in lines)  # what was written stays valid


def test_skip_bad_counts_and_continues(tmp_path, uc3m_path, semloc_cmd):
    ev = write_events(tmp_path, events_for_walk()[:3], ['{"heading": "north"}', json.dumps(events_for_walk()[3])])
    out = tmp_path / "out.jsonl"
    r = run(semloc_cmd, "--map", uc3m_path, "--events", str(ev), "--out", str(out), "--skip-bad", "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["bad_lines"] == 1
    assert len(out.read_text().splitlines()) == 4


def test_bad_map_is_a_clear_error(tmp_path, semloc_cmd):
    m = tmp_path / "m.yaml"
    m.write_text("semloc_map: 1\nobjects: [door]\nscenes: [a]\nsupernodes: [{id: A}]\nnodes: [{id: 0, supernode: B}]\n")
    ev = write_events(tmp_path, [])
    r = run(semloc_cmd, "--map", str(m), "--events", str(ev))
    assert r.returncode == 2 and "unknown supernode 'B'" in r.stderr and "line 5" in r.stderr


def test_save_map_with_learned_labels(tmp_path, uc3m_path, semloc_cmd):
    from semloc.core import load_map

    ev = write_events(tmp_path, events_for_walk())
    learned = tmp_path / "learned.yaml"
    r = run(semloc_cmd, "--map", uc3m_path, "--events", str(ev), "--param", "n_assign=3", "--save-map", str(learned))
    assert r.returncode == 0, r.stderr
    assert load_map(learned).supernodes[0].scene == "laboratory"
