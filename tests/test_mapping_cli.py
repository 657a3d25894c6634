"""semloc map build|show|compare on real (short) simulated recordings: MCAP and ROS 1 bag, two recordings,
room marks, the errors of a tour that cannot make a map, and build -> save -> load -> localize."""
import json
import os
import subprocess

import numpy as np
import pytest

import mcap_fixtures as mf
from semloc.core import load_map

UC3M = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "worlds", "uc3m.yaml")


def run(cmd, *args, check=True):
    p = subprocess.run([*cmd, *map(str, args)], capture_output=True, text=True, timeout=600)
    if check:
        assert p.returncode == 0, p.stderr
    return p


def copy_without(src, dst, drop):
    """The recording ``src`` with the messages of the topics ``drop`` left out (bytes copied as they are)."""
    from mcap.reader import make_reader
    from mcap.writer import Writer

    with open(src, "rb") as fi, open(dst, "wb") as fo:
        w = Writer(fo)
        w.start(profile="ros1", library="test")
        schemas, channels = {}, {}
        for schema, channel, msg in make_reader(fi).iter_messages():
            if channel.topic in drop:
                continue
            if schema.id not in schemas:
                schemas[schema.id] = w.register_schema(schema.name, schema.encoding, schema.data)
            if channel.id not in channels:
                channels[channel.id] = w.register_channel(channel.topic, channel.message_encoding,
                                                          schemas[schema.id], channel.metadata)
            w.add_message(channels[channel.id], msg.log_time, msg.data, msg.publish_time, msg.sequence)
        w.finish()
    return dst


@pytest.fixture(scope="module")
def tour(tmp_path_factory, semloc_cmd_m):
    d = tmp_path_factory.mktemp("tour")
    path = d / "tour.mcap"
    run(semloc_cmd_m, "simulate", "--world", UC3M, "--duration", 90, "--fps", 5, "--seed", 201, "--out", path)
    return path


@pytest.fixture(scope="module")
def semloc_cmd_m():
    import sys

    exe = os.path.join(os.path.dirname(sys.executable), "semloc")
    return [exe] if os.path.exists(exe) else [sys.executable, "-m", "semloc"]


@pytest.fixture(scope="module")
def built(tour, semloc_cmd_m, tmp_path_factory):
    out = tmp_path_factory.mktemp("built") / "built.yaml"
    p = run(semloc_cmd_m, "map", "build", tour, "--out", out, "--template", UC3M, "--json")
    return out, json.loads(p.stdout)


def test_build_summary_and_map(built):
    out, summary = built
    w = load_map(out)
    assert w.has_positions and w.frame == "odom" and w.N == summary["nodes"] > 3
    assert sum(summary["per_class"].values()) == w.N
    assert summary["frames"] == 450 and summary["frames_no_pose"] == 0
    assert set(w.objects) == set(load_map(UC3M).objects)
    assert all(s.scene is None for s in w.supernodes)  # no marks: labels are learned on the first visit
    wl = summary["walls"]  # wall headings (on by default): most frames and stops have the walls' direction
    assert wl["on"] and wl["frames"] > 0.5 * 450 and wl["stops_with_walls"] >= wl["stops_used"] > 0.5 * wl["stops"]
    wo = wl["odometry"]  # ... and corrected the odometry frame by frame (almost every frame with walls used)
    assert wo["on"] and wl["frames"] - 1 >= wo["frames_used"] > 0.9 * wl["frames"] and wo["relocks"] == 0
    assert 0 <= wl["frames_vanishing"] < wl["frames"]  # where depth saw no wall, the image's vanishing points


def test_show_and_compare(built, semloc_cmd_m, tmp_path):
    out, _ = built
    png = tmp_path / "m.png"
    p = run(semloc_cmd_m, "map", "show", out, "--out", png, "--truth", UC3M)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and "drawn" in p.stdout
    r = json.loads(run(semloc_cmd_m, "map", "compare", out, UC3M, "--json").stdout)
    assert r["built_nodes"] == load_map(out).N and r["true_nodes"] == 20
    # the map compared with itself is perfect (the same code as the evaluation)
    s = json.loads(run(semloc_cmd_m, "map", "compare", out, out, "--json").stdout)
    assert s["node_precision"] == s["node_recall"] == s["edge_recall"] == 1.0 and s["edge_spurious"] == 0.0
    assert s["all_rooms_right"]


def test_bag_tour_gives_the_same_map(tour, built, semloc_cmd_m, tmp_path):
    pytest.importorskip("rosbag")
    bag = tmp_path / "tour.bag"
    run(semloc_cmd_m, "convert", tour, bag)
    out = tmp_path / "from_bag.yaml"
    run(semloc_cmd_m, "map", "build", bag, "--out", out, "--template", UC3M)
    a, b = load_map(out), load_map(built[0])
    assert [(n.object, n.position) for n in a.nodes] == [(n.object, n.position) for n in b.nodes]
    assert [(e.a, e.b) for e in a.edges] == [(e.a, e.b) for e in b.edges]


def test_two_recordings_are_registered_and_merged(tour, built, semloc_cmd_m, tmp_path):
    out = tmp_path / "two.yaml"
    p = run(semloc_cmd_m, "map", "build", tour, tour, "--out", out, "--template", UC3M, "--json")
    s = json.loads(p.stdout)
    one = load_map(built[0])
    reg = s["tours"][1]["registration"]
    assert reg["inliers"] == one.N and reg["rms"] < 1e-6  # the same tour twice: the identity, all agree
    assert load_map(out).N == one.N  # ... and every instance merged with its twin


def test_marks_name_rooms_and_scenes(tour, semloc_cmd_m, tmp_path):
    marks = tmp_path / "marks.yaml"
    marks.write_text("version: 1\nmarks:\n  - {start: 0.0, room: lab, scene: laboratory}\n")
    out = tmp_path / "marked.yaml"
    run(semloc_cmd_m, "map", "build", tour, "--out", out, "--template", UC3M, "--marks", marks)
    w = load_map(out)
    assert "lab" in w.supernode_ids
    assert w.supernodes[w.find_supernode("lab")].scene == "laboratory"


def test_marks_naming_an_unknown_scene_are_refused(tour, semloc_cmd_m, tmp_path):
    marks = tmp_path / "marks.yaml"
    marks.write_text("version: 1\nmarks:\n  - {start: 0.0, room: attic, scene: attic}\n")
    out = tmp_path / "x.yaml"
    p = run(semloc_cmd_m, "map", "build", tour, "--out", out, "--template", UC3M, "--marks", marks, check=False)
    assert p.returncode == 2 and "attic" in p.stderr and "laboratory" in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and not out.exists()


def test_tour_without_odometry_is_a_clear_error(tour, semloc_cmd_m, tmp_path):
    bad = copy_without(tour, tmp_path / "noodom.mcap", {"/odom"})
    p = run(semloc_cmd_m, "map", "build", bad, "--out", tmp_path / "x.yaml", "--template", UC3M, check=False)
    assert p.returncode == 2 and "odometry" in p.stderr and "noodom.mcap" in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1


def test_tour_without_camera_info_is_a_clear_error(tour, semloc_cmd_m, tmp_path):
    bad = copy_without(tour, tmp_path / "noinfo.mcap", {mf.INFO})
    p = run(semloc_cmd_m, "map", "build", bad, "--out", tmp_path / "x.yaml", "--template", UC3M, check=False)
    assert p.returncode == 2 and "camera_info" in p.stderr, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1


@pytest.fixture(scope="module")
def detections(tour, semloc_cmd_m, tmp_path_factory):
    """The tour's per-frame detections (semloc replay --detections-out): the input of --detector events."""
    path = tmp_path_factory.mktemp("dets") / "dets.jsonl"
    run(semloc_cmd_m, "replay", tour, "--map", UC3M, "--detections-out", path)
    return path


def test_recorded_detections_give_the_svm_map(tour, built, detections, semloc_cmd_m, tmp_path):
    out = tmp_path / "events.yaml"
    run(semloc_cmd_m, "map", "build", tour, "--out", out, "--template", UC3M, "--detector", "events",
        "--detections-in", detections)
    a, b = load_map(out), load_map(built[0])
    assert [n.object for n in a.nodes] == [n.object for n in b.nodes]
    assert np.allclose(a.positions(), b.positions(), atol=0.005)  # the file keeps positions to 0.1 mm


def test_tour_without_detections_is_a_clear_error(tour, detections, semloc_cmd_m, tmp_path):
    empty = tmp_path / "none.jsonl"
    with open(detections) as fi, open(empty, "w") as fo:
        for line in fi:
            rec = json.loads(line)
            rec["detections"] = []
            fo.write(json.dumps(rec) + "\n")
    p = run(semloc_cmd_m, "map", "build", tour, "--out", tmp_path / "x.yaml", "--template", UC3M,
            "--detector", "events", "--detections-in", empty, check=False)
    assert p.returncode == 2 and "no detection" in p.stderr and "tour.mcap" in p.stderr, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1


def test_build_save_load_localize_round_trip(built, tour):
    from semloc.mapping.compare import compare_maps
    from semloc.mapping.evaluate import localize

    world = load_map(built[0])
    truth = load_map(UC3M)
    r = compare_maps(world, truth)
    res = localize(str(tour), world, r["match"], r["room_match"])
    assert res["steps"] > 5
    assert res["supernode_accuracy"] is not None and res["node_accuracy"] is not None


def test_one_pass_on_two_maps_is_two_passes(built, tour):
    """localize_on recognizes each frame once for several maps of one vocabulary (the demo and the mapping
    evaluation localize a recording on the true and the built map): the same steps as one pass per map."""
    from semloc.mapping.compare import compare_maps
    from semloc.mapping.evaluate import localize, localize_on

    world, truth = load_map(built[0]), load_map(UC3M)
    r = compare_maps(world, truth)
    both = localize_on(str(tour), [(truth, None, None), (world, r["match"], r["room_match"])])
    assert both[0] == localize(str(tour), truth)
    assert both[1] == localize(str(tour), world, r["match"], r["room_match"])
    assert both[0]["detail"] != both[1]["detail"]  # two maps' ids: the passes are not one copied


def test_localizing_from_a_replays_recognitions_is_the_same_as_reading_the_recording(built, tour):
    """semloc demo hands localize_on the frames its replay already recognized, so the recording is not decoded
    and recognized again: the same results, step for step, on both maps; a map with another vocabulary is
    refused then."""
    from semloc.mapping.compare import compare_maps
    from semloc.mapping.evaluate import localize_on
    from semloc.pipeline.replay import replay_recording

    world, truth = load_map(built[0]), load_map(UC3M)
    r = compare_maps(world, truth)
    maps = [(truth, None, None), (world, r["match"], r["room_match"])]
    got = []
    replay_recording(str(tour), truth, on_frame=lambda res, f: got.append(
        (f.t, f.seq, f.truth, f.odom_heading, res.detections, res.scene, res.p0)))
    assert localize_on(str(tour), maps, recognized=got) == localize_on(str(tour), maps)
    import dataclasses

    other = dataclasses.replace(truth, scenes=list(truth.scenes) + ["kitchen"])
    with pytest.raises(ValueError, match="vocabulary"):
        localize_on(str(tour), [(truth, None, None), (other, None, None)], recognized=got)


def test_drift_floor_of_a_tour_from_its_ground_truth(tour, semloc_cmd_m):
    """python -m semloc.mapping.evaluate --drift-floor: perfect perception and association from the ground
    truth, the recorded odometry, the pose graph: on a short tour the nodes land within the drift of their
    true places after one alignment, no worse than with odometry alone."""
    from semloc.core import load_map
    from semloc.mapping.evaluate import drift_floor

    r = drift_floor(str(tour), load_map(UC3M))
    assert r["nodes"] >= 5 and r["stops"] >= r["nodes"]
    assert r["pose_graph"]["median_m"] < 0.3
    assert r["pose_graph"]["median_m"] <= r["odometry"]["median_m"] + 1e-9
    assert r["pose_graph"]["within_0.5_rooms"] >= r["pose_graph"]["within_0.5"]
    p = run(semloc_cmd_m, "map", "evaluate", "--worlds", "uc3m", "--drift-floor", tour, check=False)
    assert p.returncode == 0 and json.loads(p.stdout.splitlines()[0])["tour"] == "tour.mcap", p.stderr


def test_map_evaluate_builds_and_localizes_with_the_models_it_is_given(tmp_path, monkeypatch):
    """semloc map evaluate --models DIR: the maps are built and the recordings localized with DIR's recognizers
    (every load names DIR), and results.json says which models made its figures ("shipped" without the flag)."""
    import shutil

    from semloc.data import models_dir as shipped_models_dir
    from semloc.mapping.evaluate import main as map_evaluate
    from semloc.perception import recognizer as recognizer_mod

    mine = tmp_path / "my-models"
    shutil.copytree(shipped_models_dir(), mine)
    loaded = []
    real = recognizer_mod.Recognizer.load.__func__

    def spy(cls, models_dir=None, *a, **kw):
        loaded.append(models_dir)
        return real(cls, models_dir, *a, **kw)

    monkeypatch.setattr(recognizer_mod.Recognizer, "load", classmethod(spy))
    args = ["--worlds", "uc3m", "--seeds", "100", "--duration", "60", "--fps", "5"]
    assert map_evaluate(args + ["--models", str(mine), "--out-dir", str(tmp_path / "a")]) == 0
    res = json.load(open(tmp_path / "a" / "results.json"))
    assert os.path.samefile(res["models"], mine)
    assert len(loaded) >= 3 and all(d is not None and os.path.samefile(d, mine) for d in loaded), loaded
    assert res["rows"][0]["loc_built"]["steps"] > 0
    loaded.clear()
    assert map_evaluate(args + ["--no-localization", "--out-dir", str(tmp_path / "b")]) == 0
    assert json.load(open(tmp_path / "b" / "results.json"))["models"] == "shipped"
    assert loaded and all(d is None for d in loaded), loaded


def test_map_evaluate_map_models_build_only(tmp_path, monkeypatch, capsys):
    """--map-models DIR: the maps are built with DIR's recognizers and the recordings localized with --models'
    (here the shipped ones); results.json names both. A missing directory is one line and exit 2, before any
    simulation."""
    import shutil

    from semloc.data import models_dir as shipped_models_dir
    from semloc.mapping import tour as tour_mod
    from semloc.mapping.evaluate import main as map_evaluate
    from semloc.perception import recognizer as recognizer_mod

    mine = tmp_path / "map-models"
    shutil.copytree(shipped_models_dir(), mine)
    built_with, loaded = [], []
    real_build = tour_mod.build_map
    real = recognizer_mod.Recognizer.load.__func__

    def spy_build(*a, models_dir=None, **kw):
        built_with.append(models_dir)
        return real_build(*a, models_dir=models_dir, **kw)

    def spy(cls, models_dir=None, *a, **kw):
        loaded.append(models_dir)
        return real(cls, models_dir, *a, **kw)

    monkeypatch.setattr(tour_mod, "build_map", spy_build)
    monkeypatch.setattr(recognizer_mod.Recognizer, "load", classmethod(spy))
    args = ["--worlds", "uc3m", "--seeds", "100", "--duration", "60", "--fps", "5"]
    assert map_evaluate(args + ["--map-models", str(mine), "--out-dir", str(tmp_path / "a")]) == 0
    res = json.load(open(tmp_path / "a" / "results.json"))
    assert res["models"] == "shipped" and os.path.samefile(res["map_models"], mine)
    assert len(built_with) == 1 and os.path.samefile(built_with[0], mine)
    assert None in loaded  # the localization's recognizers are the shipped ones
    assert res["rows"][0]["loc_built"]["steps"] > 0
    capsys.readouterr()
    assert map_evaluate(args + ["--map-models", str(tmp_path / "nope"), "--out-dir", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "nope" in err and "does not exist" in err
    assert not (tmp_path / "b").exists() or not any((tmp_path / "b").glob("*.mcap"))


@pytest.mark.parametrize("argv0", ["module", "cli"])
def test_map_evaluate_out_dir_that_is_a_file_is_one_line(tmp_path, capsys, argv0):
    """--out-dir naming a file was a FileExistsError traceback: one line naming it, exit 2, the file untouched,
    before anything is simulated (python -m semloc.mapping.evaluate and semloc map evaluate alike)."""
    blocker = tmp_path / "file"
    blocker.write_text("x")
    args = ["--worlds", "uc3m", "--seeds", "100", "--out-dir", str(blocker)]
    if argv0 == "module":
        from semloc.mapping.evaluate import main as map_evaluate

        assert map_evaluate(args) == 2
    else:
        from semloc.cli import main as semloc_main

        assert semloc_main(["map", "evaluate"] + args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"--out-dir {blocker}: exists and is not a directory" in err[0], err
    assert blocker.read_text() == "x" and not list(tmp_path.glob("*.mcap"))


@pytest.mark.parametrize("flag,value,says", [("--objects", "worlds/uc3m.yaml", "not a file: 'worlds/uc3m.yaml'"),
                                             ("--scenes", "scenes.yml", "not a file: 'scenes.yml'"),
                                             ("--objects", ",", "an empty list of names")])
def test_map_build_vocabulary_flags_take_names_not_files(tmp_path, capsys, flag, value, says):
    """--objects worlds/uc3m.yaml was taken as one class named 'worlds/uc3m.yaml' and refused later as a model
    mismatch; a file (or an empty list) is now refused at once, naming the flag and pointing at --template."""
    from semloc.cli import main as semloc_main

    with pytest.raises(SystemExit) as e:
        semloc_main(["map", "build", str(tmp_path / "tour.mcap"), "--out", str(tmp_path / "m.yaml"), flag, value])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"argument {flag}: " in err[0] and says in err[0], err
    assert "--template" in err[0] or "empty" in says
    assert not (tmp_path / "m.yaml").exists()
