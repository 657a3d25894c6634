"""semloc train end to end on small simulated recordings: models load, held-out figures are reported."""
import json
import os

import numpy as np
import pytest

from semloc.cli import main
from semloc.core import load_map
from semloc.perception import Recognizer
from semloc.sim.record import simulate

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
UC3M = os.path.join(ROOT, "worlds", "uc3m.yaml")


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    d = tmp_path_factory.mktemp("train")
    world = load_map(UC3M)
    paths = []
    # two starts (laboratory chair, garage shelf) so the scene model has at least two scenes to learn
    for start, name in ((0, "lab"), (8, "garage")):
        p = str(d / f"uc3m-150-{name}.mcap")
        simulate(world, p, duration=6, fps=5, seed=150, start=start)
        paths.append(p)
    return d, paths


def test_train_writes_loadable_models_and_reports_held_out_figures(recordings, capsys):
    d, paths = recordings
    out = d / "models"
    out.mkdir()
    fig_path = d / "figures.json"
    rc = main(["train", "--recordings", *paths, "--map", UC3M, "--out", str(out), "--block", "5",
               "--holdout-every", "3", "--json", str(fig_path)])
    assert rc == 0
    text = capsys.readouterr().out
    assert "held-out figures" in text and "scene accuracy: P0" in text
    for name in ("door", "chair", "table", "monitor", "cabinet", "shelf", "bicycle", "whiteboard"):
        assert any(line.startswith(name) for line in text.splitlines()), name
    figures = json.loads(fig_path.read_text())["figures"]
    assert figures["frames"] > 0
    assert 0.0 <= figures["scene_accuracy_p0"] <= 1.0 and 0.0 <= figures["scene_accuracy_post"] <= 1.0
    conf = np.asarray(figures["p0_confusion"]["matrix"])
    assert conf.shape == (3, 3) and conf.sum() == figures["frames"]

    rec = Recognizer.load(str(out))
    assert rec.model_classes == load_map(UC3M).objects and rec.model_scenes == load_map(UC3M).scenes
    assert rec.describe()["trained_on"] == [os.path.basename(p) for p in paths]
    assert rec.objects_header["figures"]["frames"] == figures["frames"]
    r = rec.recognize(np.full((240, 320, 3), 120, np.uint8), np.full((240, 320), 2000, np.uint16))
    assert r.p0.shape == (3,) and abs(r.p0.sum() - 1) < 1e-6 and abs(r.scene.sum() - 1) < 1e-6

    # the trained models evaluate on a recording (here one of the training ones: the mechanics only)
    rc = main(["train", "--evaluate", paths[0], "--models", str(out), "--map", UC3M])
    assert rc == 0
    text = capsys.readouterr().out
    assert "scene accuracy: P0" in text and "object confusion" in text


def test_train_refuses_a_missing_recording(tmp_path, capsys):
    rc = main(["train", "--recordings", str(tmp_path / "nope.mcap"), "--out", str(tmp_path)])
    assert rc == 2
    assert "nope.mcap" in capsys.readouterr().err
