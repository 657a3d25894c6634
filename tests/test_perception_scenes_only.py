"""semloc train --scenes-only: the scene model and co-occurrence from room marks and a detector, no boxes."""
import json
import os

import pytest
import yaml

from semloc.cli import main
from semloc.core import load_map
from semloc.drivers import recording_driver
from semloc.drivers.marks import recording_start
from semloc.perception import Recognizer
from semloc.perception.model_io import read_model
from semloc.sim.record import simulate

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
UC3M = os.path.join(ROOT, "worlds", "uc3m.yaml")


def marks_from_truth(path, out, rename=None):
    """A marks YAML of the tour's rooms (intervals where the ground truth's supernode holds), seconds from
    the recording's first message; ``rename`` maps a true scene to the one written (a wrong mark)."""
    t0 = recording_start(path)
    marks, last = [], None
    with recording_driver(path, rate=0) as drv:
        for fr in drv:
            room = fr.truth["supernode"]
            if room != last:
                scene = fr.truth["scene"]
                marks.append({"start": fr.stamp_ns * 1e-9 - t0, "room": room,
                              "scene": (rename or {}).get(scene, scene)})
                last = room
    marks[0]["start"] = 0.0
    with open(out, "w") as fh:
        yaml.safe_dump({"version": 1, "marks": marks}, fh)
    return marks


@pytest.fixture(scope="module")
def tours(tmp_path_factory):
    d = tmp_path_factory.mktemp("scenes_only")
    world = load_map(UC3M)
    paths = []
    for start, name in ((0, "lab"), (8, "garage")):
        p = str(d / f"uc3m-151-{name}.mcap")
        simulate(world, p, duration=8, fps=5, seed=151, start=start, marks="none")
        paths.append(p)
    return d, paths


def test_scenes_only_learns_from_marks_reports_held_out_figures_and_the_pipeline_runs(tours, capsys):
    d, paths = tours
    m1 = marks_from_truth(paths[0], d / "m1.yaml")
    # the second tour's marks call its garage a classroom: the labels must come from the marks
    m2 = marks_from_truth(paths[1], d / "m2.yaml", rename={"garage": "classroom"})
    assert any(m["scene"] == "classroom" for m in m2) and not any(m["scene"] == "garage" for m in m1)
    out = d / "models"
    rc = main(["train", "--scenes-only", *paths, "--marks", str(d / "m1.yaml"), "--marks", str(d / "m2.yaml"),
               "--map", UC3M, "--out", str(out), "--block", "5", "--holdout-every", "3",
               "--json", str(d / "fig.json")])
    text = capsys.readouterr().out
    assert rc == 0, text
    assert "held-out figures per room type" in text and "P(xi|O)" in text
    fig = json.loads((d / "fig.json").read_text())["figures"]
    assert fig["frames"] > 0 and set(fig["per_scene"]) <= {"laboratory", "classroom"}
    sh, _ = read_model(str(out / "scenes.slm"), "scenes")
    samples = dict(zip(sh["classes"], sh["samples"]))
    assert samples["garage"] == 0 and samples["classroom"] > 0 and samples["laboratory"] > 0
    assert sh["labels"] == "room marks" and sh["features"]["layout"] == "bands"
    assert sh["features"]["mask_objects"] is True  # newly trained scene models leave the objects out (§7)
    ch, ca = read_model(str(out / "cooccurrence.slm"), "cooccurrence")
    assert ca["counts"].sum() > 0  # the detector's detections were counted
    rec = Recognizer.load(str(out))
    assert rec.scenes == sh["classes"]
    rc = main(["replay", paths[0], "--map", UC3M, "--models", str(out), "--max-frames", "15"])
    assert rc == 0


def test_scenes_only_refuses_a_mark_of_an_unknown_scene(tours, tmp_path, capsys):
    _, paths = tours
    marks = tmp_path / "bad.yaml"
    marks.write_text("version: 1\nmarks:\n  - {start: 0.0, room: r1, scene: ballroom}\n")
    rc = main(["train", "--scenes-only", paths[0], "--marks", str(marks), "--map", UC3M, "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 2 and "ballroom" in err and "laboratory" in err


def test_scenes_only_takes_the_marks_recorded_in_the_tour(tmp_path, capsys):
    world = load_map(UC3M)
    paths = []
    for start in (0, 8):  # /semloc/room_mark with scenes, from the laboratory and the garage
        paths.append(str(tmp_path / f"uc3m-152-{start}.mcap"))
        simulate(world, paths[-1], duration=8, fps=5, seed=152, start=start, marks="scenes")
    out = tmp_path / "models"
    rc = main(["train", "--scenes-only", *paths, "--map", UC3M, "--out", str(out), "--holdout-every", "0",
               "--no-mask-objects"])
    assert rc == 0, capsys.readouterr().err
    sh, _ = read_model(str(out / "scenes.slm"), "scenes")
    samples = dict(zip(sh["classes"], sh["samples"]))
    assert samples["laboratory"] > 0 and samples["garage"] > 0
    assert sh["features"]["mask_objects"] is False  # --no-mask-objects: the whole frame, as the older models


def test_scenes_only_needs_marks(tours, tmp_path, capsys):
    _, paths = tours
    rc = main(["train", "--scenes-only", paths[0], "--map", UC3M, "--out", str(tmp_path)])
    assert rc == 2 and "no room marks" in capsys.readouterr().err


def test_scene_svm_only_trains_the_scene_svm_from_ground_truth_and_keeps_the_other_two_files(tours, capsys):
    """semloc train --recordings ... --scene-svm-only (regenerate_scenes.sh, the shipped scene model's recipe):
    a new scenes.slm from the recordings' true scenes; objects.slm and cooccurrence.slm byte for byte those of
    --models; held-out figures printed; the models directory loads and the pipeline runs with it."""
    from semloc.perception.recognizer import default_models_dir

    d, paths = tours
    out = d / "svm_only"
    rc = main(["train", "--recordings", *paths, "--scene-svm-only", "--out", str(out), "--block", "5",
               "--holdout-every", "3", "--json", str(d / "svm_only.json")])
    text = capsys.readouterr().out
    assert rc == 0, text
    assert "held-out figures per room type" in text and "true objects" in text
    src = default_models_dir()
    for name in ("objects.slm", "cooccurrence.slm"):
        assert (out / name).read_bytes() == open(os.path.join(src, name), "rb").read(), name
    sh, _ = read_model(str(out / "scenes.slm"), "scenes")
    assert sh["labels"] == "ground truth" and sh["features"]["power"] == 0.5
    samples = dict(zip(sh["classes"], sh["samples"]))
    assert samples["laboratory"] > 0 and samples["garage"] > 0 and samples["office"] == 0
    assert sh["trained_on"] == [os.path.basename(p) for p in paths]
    fig = json.loads((d / "svm_only.json").read_text())["figures"]
    assert fig["frames"] > 0 and 0.0 <= fig["scene_accuracy_p0"] <= 1.0
    rec = Recognizer.load(str(out))
    assert rec.scene_features.power == 0.5
    assert main(["replay", paths[1], "--map", UC3M, "--models", str(out), "--max-frames", "15"]) == 0


def test_scene_svm_only_refuses_another_vocabulary_and_scenes_only(tours, tmp_path, capsys):
    _, paths = tours
    rc = main(["train", "--recordings", paths[0], "--scene-svm-only", "--map", UC3M, "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 2 and "co-occurrence" in err and "differ" in err and len(err.strip().splitlines()) == 1
    rc = main(["train", "--recordings", paths[0], "--scene-svm-only", "--scenes-only", paths[0],
               "--out", str(tmp_path)])
    assert rc == 2 and "give one of them" in capsys.readouterr().err
    assert not os.listdir(tmp_path)


def test_scene_c_sets_the_scene_svms_regularisation_and_refuses_a_bad_value(tours, tmp_path, capsys):
    _, paths = tours
    out = tmp_path / "c"
    rc = main(["train", "--recordings", *paths, "--scene-svm-only", "--scene-c", "0.2", "--out", str(out),
               "--holdout-every", "0"])
    assert rc == 0, capsys.readouterr().err
    sh, _ = read_model(str(out / "scenes.slm"), "scenes")
    assert sh["train_settings"]["scene_C"] == 0.2
    for bad in ("0", "-1", "nan", "inf"):
        rc = main(["train", "--recordings", paths[0], "--scene-svm-only", "--scene-c", bad,
                   "--out", str(tmp_path / "bad")])
        err = capsys.readouterr().err
        assert rc == 2 and f"--scene-c {float(bad)}" in err, err
    assert not (tmp_path / "bad").exists()


def test_object_svm_only_trains_the_object_svm_and_keeps_the_other_two_files(tours, capsys):
    """semloc train --recordings ... --object-svm-only (scripts/train_object_svm.sh): a new objects.slm from the
    recordings' boxes; scenes.slm and cooccurrence.slm byte for byte those of --models; held-out figures with
    that scene side; the directory loads and the pipeline runs with it."""
    from semloc.perception.recognizer import default_models_dir

    d, paths = tours
    out = d / "obj_only"
    rc = main(["train", "--recordings", *paths, "--object-svm-only", "--out", str(out), "--block", "5",
               "--holdout-every", "3", "--json", str(d / "obj_only.json")])
    text = capsys.readouterr().out
    assert rc == 0, text
    assert "held-out figures" in text and "the scene side of" in text
    src = default_models_dir()
    for name in ("scenes.slm", "cooccurrence.slm"):
        assert (out / name).read_bytes() == open(os.path.join(src, name), "rb").read(), name
    assert (out / "objects.slm").read_bytes() != open(os.path.join(src, "objects.slm"), "rb").read()
    oh, _ = read_model(str(out / "objects.slm"), "objects")
    assert oh["trained_on"] == [os.path.basename(p) for p in paths]
    samples = dict(zip(oh["classes"], oh["samples"]))
    assert samples["background"] > 0 and sum(samples.values()) > samples["background"]
    fig = json.loads((d / "obj_only.json").read_text())["figures"]
    assert fig["frames"] > 0 and fig["objects"] and 0.0 <= fig["scene_accuracy_p0"] <= 1.0
    Recognizer.load(str(out))
    assert main(["replay", paths[1], "--map", UC3M, "--models", str(out), "--max-frames", "15"]) == 0


def test_object_svm_only_fits_the_same_object_svm_as_full_training(tours, tmp_path, capsys):
    """Training the object SVM alone is the object half of full training, not another recipe: on the same
    recordings and seed, objects.slm is the same file byte for byte."""
    _, paths = tours
    common = ["--recordings", *paths, "--holdout-every", "0", "--seed", "3"]
    assert main(["train", *common, "--out", str(tmp_path / "full")]) == 0
    assert main(["train", *common, "--object-svm-only", "--out", str(tmp_path / "alone")]) == 0
    capsys.readouterr()
    assert (tmp_path / "full" / "objects.slm").read_bytes() == (tmp_path / "alone" / "objects.slm").read_bytes()


def test_object_svm_only_refuses_another_vocabulary_and_other_modes(tours, tmp_path, capsys):
    _, paths = tours
    rc = main(["train", "--recordings", paths[0], "--object-svm-only", "--map", UC3M, "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 2 and "co-occurrence" in err and "differ" in err and len(err.strip().splitlines()) == 1
    rc = main(["train", "--recordings", paths[0], "--object-svm-only", "--scene-svm-only", "--out", str(tmp_path)])
    assert rc == 2 and "give one of them" in capsys.readouterr().err
    rc = main(["train", "--recordings", paths[0], "--object-svm-only", "--scenes-only", paths[0],
               "--out", str(tmp_path)])
    assert rc == 2 and "--object-svm-only" in capsys.readouterr().err
    assert not os.listdir(tmp_path)
