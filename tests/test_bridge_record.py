"""Fleet recordings without a network: FleetRecorder writes what the mcap package's reader reads,
fleet_records rebuilds run records that semloc report accepts, a recording cut short is read to its
last complete chunk, robot globs, and the terminal's side-by-side fleet view."""
import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from mcap.reader import make_reader
from semloc.bridge import wire
from semloc.bridge.demo import default_world, synthetic_steps
from semloc.bridge.monitor import check_robot_pattern
from semloc.bridge.record import SCHEMAS, FleetRecorder, RecordingError, fleet_records

UC3M = default_world()
IDS = [str(x) for x in UC3M.node_ids]
SUP = [str(x) for x in UC3M.supernode_ids]


def record(path, robots=("mobe", "mobe2"), steps=60, chunk=256 * 1024, close=True, top_k=32):
    fh = open(path, "wb")
    rec = FleetRecorder(fh, chunk_size=chunk)
    sent = {}
    for r, name in enumerate(robots):
        rec.add_map(name, {"robot": name, "zid": f"{r:032x}", "node_ids": IDS, "supernode_ids": SUP,
                           "scenes": list(UC3M.scenes)})
        rec.add_alive(name, True)
        sent[name] = []
        for k, res in zip(range(steps), synthetic_steps(UC3M, seed=200 + r)):
            st, t = res.step, res.t
            sent[name].append(res)
            p = res.pose
            for topic, payload in [
                    ("pose", wire.encode_pose(k, t, p.node_id, p.supernode_id, p.scene_label, p.p_node,
                                              p.p_supernode, p.entropy, p.tie, p.lost)),
                    ("supernodes", wire.encode_supernodes(k, t, st.supernode, st.supernode_g)),
                    ("nodes", wire.encode_nodes(k, t, st.node, top_k, semantic=False)),
                    ("nodes_g", wire.encode_nodes(k, t, st.node_g, top_k, semantic=True)),
                    ("scene", wire.encode_scene(k, t, list(UC3M.scenes), res.scene if res.p0 is None else res.p0, res.scene))]:
                ids = SUP if topic == "supernodes" else IDS
                assert rec.add_message(name, topic, wire.decode(payload), ids)
    if close:
        rec.close()
        fh.close()
    return rec, fh, sent


def test_the_mcap_reader_reads_every_robots_channels_as_json_with_a_json_schema(tmp_path):
    path = tmp_path / "fleet.mcap"
    rec, _, sent = record(path)
    assert rec.stats()["dropped"] == 0 and rec.stats()["errors"] == 0
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        topics = {c.topic for c in summary.channels.values()}
        assert topics == {f"semloc/{r}/{t}" for r in ("mobe", "mobe2")
                          for t in ("map", "alive", "pose", "supernodes", "nodes", "nodes_g", "scene")}
        names = {s.name: json.loads(s.data) for s in summary.schemas.values()}
        assert set(names) == {f"semloc.fleet.{t}" for t in ("map", "alive", "pose", "supernodes", "nodes", "scene")}
        assert names["semloc.fleet.pose"] == SCHEMAS["pose"]
        assert reader.get_header().profile == "semloc.fleet"
        got = [json.loads(m.data) for _, _, m in reader.iter_messages(topics=["semloc/mobe2/supernodes"])]
    assert len(got) == 60
    st = sent["mobe2"][10].step
    assert got[10]["ids"] == SUP and np.max(np.abs(np.array(got[10]["p_g"]) - st.supernode_g)) <= 1 / wire.QMAX


def test_fleet_records_rebuild_the_run_and_semloc_report_reads_them(tmp_path):
    path = tmp_path / "fleet.mcap"
    _, _, sent = record(path, top_k=8)  # sparse node messages: the rest spread evenly
    recs = fleet_records(str(path), "mobe")
    assert len(recs) == 60 and recs[0]["node_ids"] == IDS and recs[0]["robot"] == "mobe"
    res = sent["mobe"][30]
    assert recs[30]["map_node_g"] == IDS[int(np.argmax(res.step.node_g))]
    assert abs(sum(recs[30]["node_g"]) - 1) < 1e-3 and len(recs[30]["scene"]) == UC3M.K
    with pytest.raises(RecordingError, match=r"2 robots recorded \(mobe, mobe2\): choose one with --robot"):
        fleet_records(str(path))
    with pytest.raises(RecordingError, match="no robot 'bob'"):
        fleet_records(str(path), "bob")
    out = tmp_path / "rep"
    r = subprocess.run([sys.executable, "-m", "semloc", "report", str(path), "--robot", "mobe2", "--out", str(out),
                        "--json"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["steps"] == 60 and (out / "fig6.png").exists() and (out / "fig8.png").exists()


def test_a_recording_cut_short_is_read_to_its_last_complete_chunk(tmp_path):
    path = tmp_path / "fleet.mcap"
    rec, fh, _ = record(path, robots=("mobe",), steps=200, chunk=16 * 1024, close=False)
    import time

    time.sleep(0.5)
    fh.flush()
    cut = tmp_path / "cut.mcap"
    shutil.copyfile(path, cut)  # what a SIGKILL leaves
    rec.close()
    fh.close()
    n = len(fleet_records(str(cut)))
    assert 100 < n < 200
    (tmp_path / "bad.mcap").write_bytes(b"\x89MCAP0\r\n" + b"x" * 40)
    with pytest.raises(RecordingError, match="not a readable MCAP file"):
        fleet_records(str(tmp_path / "bad.mcap"))


def test_robot_patterns():
    assert check_robot_pattern("mobe") == "mobe" and check_robot_pattern("mobe*") == "mobe*"
    assert check_robot_pattern("mobe[12]") == "mobe[12]"
    for bad in ("", "a/b*", "semloc/*", "x" * 70 + "*", "a b"):
        with pytest.raises(ValueError):
            check_robot_pattern(bad)


def test_the_terminal_shows_the_fleet_table_and_robots_side_by_side():
    from semloc.cli.monitor import render_text

    def robot(name, online, room):
        return {"name": name, "online": online, "link": "ok" if online else "gone", "age": 0.1, "comebacks": 1,
                "pose": {"supernode": room, "node": "3", "p_node": 0.8, "scene_label": room},
                "scene": None, "rates": {"pose": 30.0}, "gaps": {}, "rejected": {}, "ignored": {},
                "supernodes": {"ids": SUP, "p": [0.8, 0.1, 0.1], "p_g": [0.9, 0.05, 0.05]},
                "nodes": {"ids": ["3", "7"], "p": [0.8, 0.2], "p_g": [0.9, 0.1], "classes": ["cabinet", "door"],
                          "rooms": ["laboratory", "laboratory"], "n": 20},
                "history": [[0.0, 0.5, 0.6]], "status": {"rates": {"pipeline": 29.5}}, "map_error": None}

    text = render_text({"robots": [robot("mobe", True, "laboratory"), robot("mobe2", False, "garage")]}, width=120)
    lines = text.splitlines()
    assert lines[1].split()[:3] == ["mobe", "ONLINE", "laboratory"]
    assert lines[2].split()[:3] == ["mobe2", "OFFLINE", "garage"]
    heads = [ln for ln in lines if "== mobe" in ln]
    assert len(heads) == 1 and "== mobe2" in heads[0]  # the two detail views share their lines
    assert any("3 cabinet" in ln for ln in lines) and all(len(ln) <= 120 for ln in lines)
