"""Model files and vocabularies: the shipped defaults, mismatches, corrupt and foreign files."""
import json
import os
import shutil
import struct

import numpy as np
import pytest

from semloc.core import load_map
from semloc.perception import FORMAT_VERSION, ModelError, Recognizer, default_models_dir, load_recognizer
from semloc.perception.classifier import LinearProbSVM
from semloc.perception.model_io import MAGIC, read_model, write_model

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
WORLDS = [os.path.join(ROOT, "worlds", w) for w in ("uc3m.yaml", "building.yaml")]


@pytest.fixture(scope="module")
def shipped():
    return Recognizer.load()


@pytest.fixture
def models_copy(tmp_path):
    d = tmp_path / "models"
    shutil.copytree(default_models_dir(), d, ignore=shutil.ignore_patterns("*.sh", "*.md"))
    return d


def test_shipped_models_cover_both_bundled_worlds(shipped):
    total = sum(os.path.getsize(os.path.join(default_models_dir(), f)) for f in os.listdir(default_models_dir()))
    assert total < 5e6
    for path in WORLDS:
        w = load_map(path)
        shipped.check_vocabulary(w.objects, w.scenes)
        r = load_recognizer(None, world=w)
        assert r.classes == w.objects and r.scenes == w.scenes
        assert r.Cm.shape == (w.C, w.K)
        np.testing.assert_allclose(r.Cm.sum(0), 1.0)


def test_vocabulary_mismatch_names_what_differs(shipped):
    with pytest.raises(ModelError, match="'toaster'"):
        shipped.check_vocabulary(["chair", "toaster"], ["kitchen"])
    with pytest.raises(ModelError, match="'bathroom'"):
        shipped.for_world(["chair"], ["kitchen", "bathroom"])


def test_map_with_foreign_class_is_refused(tmp_path):
    text = open(WORLDS[0]).read().replace("- bicycle\n", "- tricycle\n").replace("object: bicycle", "object: tricycle")
    p = tmp_path / "odd.yaml"
    p.write_text(text)
    with pytest.raises(ModelError, match="tricycle"):
        load_recognizer(None, world=load_map(str(p)))


def test_scene_subset_restricts_and_renormalizes(shipped):
    color = np.full((240, 320, 3), 128, np.uint8)
    depth = np.zeros((240, 320), np.uint16)
    full = shipped.recognize(color, depth, None)
    sub = shipped.for_world(["chair", "table"], ["garage", "kitchen"]).recognize(color, depth, None)
    assert sub.scenes == ["garage", "kitchen"]
    k = [full.scenes.index(s) for s in sub.scenes]
    np.testing.assert_allclose(sub.p0, full.p0[k] / full.p0[k].sum())


def test_not_a_model_file(models_copy):
    (models_copy / "objects.slm").write_text("just some text\n")
    with pytest.raises(ModelError, match="not a semloc model"):
        Recognizer.load(str(models_copy))


def test_corrupt_payload_is_detected(models_copy):
    p = models_copy / "scenes.slm"
    data = bytearray(p.read_bytes())
    data[-100] ^= 0xFF
    p.write_bytes(bytes(data))
    with pytest.raises(ModelError, match="corrupt"):
        Recognizer.load(str(models_copy))


def test_truncated_file_is_detected(models_copy):
    p = models_copy / "cooccurrence.slm"
    p.write_bytes(p.read_bytes()[:-10])
    with pytest.raises(ModelError, match="truncated|corrupt"):
        Recognizer.load(str(models_copy))


def test_wrong_format_version(models_copy):
    p = models_copy / "objects.slm"
    data = p.read_bytes()
    (n,) = struct.unpack("<I", data[len(MAGIC):len(MAGIC) + 4])
    head = json.loads(data[len(MAGIC) + 4:len(MAGIC) + 4 + n])
    head["format_version"] = FORMAT_VERSION + 1
    hb = json.dumps(head).encode()
    p.write_bytes(MAGIC + struct.pack("<I", len(hb)) + hb + data[len(MAGIC) + 4 + n:])
    with pytest.raises(ModelError, match="format version"):
        Recognizer.load(str(models_copy))


def test_missing_directory_and_file(tmp_path, models_copy):
    with pytest.raises(ModelError, match="does not exist"):
        Recognizer.load(str(tmp_path / "nowhere"))
    os.remove(models_copy / "scenes.slm")
    with pytest.raises(ModelError, match="scenes.slm does not exist"):
        Recognizer.load(str(models_copy))


def test_models_that_do_not_belong_together(tmp_path, models_copy):
    p = str(models_copy / "cooccurrence.slm")
    head, arrays = read_model(p, "cooccurrence")
    head["scenes"] = head["scenes"][:-1]
    write_model(p, "cooccurrence", {k: v for k, v in head.items() if k not in ("arrays",)},
                {"counts": arrays["counts"][:, :-1]})
    with pytest.raises(ModelError, match="do not belong together"):
        Recognizer.load(str(models_copy))


def test_classifier_round_trip_and_probabilities(tmp_path):
    rng = np.random.default_rng(0)
    X = np.concatenate([rng.normal(m, 0.3, (40, 5)) for m in (0.0, 2.0, 4.0)])
    y = np.repeat([0, 1, 2], 40)
    clf = LinearProbSVM.fit(X, y, ["a", "b", "c"])
    P = clf.predict_proba(X)
    np.testing.assert_allclose(P.sum(1), 1.0)
    assert (P.argmax(1) == y).mean() > 0.95
    path = str(tmp_path / "m.slm")
    write_model(path, "scenes", {"classes": ["a", "b", "c"]}, clf.arrays())
    head, arrays = read_model(path, "scenes")
    np.testing.assert_allclose(LinearProbSVM.from_arrays(head["classes"], arrays).predict_proba(X), P, rtol=1e-6)
    with pytest.raises(ModelError, match="holds a 'scenes' model"):
        read_model(path, "objects")
