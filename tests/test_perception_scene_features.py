"""Scene features with the detected objects left out (SceneFeatureSettings.mask_objects, docs/model.md §7)."""
from dataclasses import replace

import numpy as np
import pytest

from semloc.perception.features import (SceneFeatureSettings, _band_features, frame_features, object_mask,
                                       power_normalise)


def _frame(seed=0, h=240, w=320):
    rng = np.random.default_rng(seed)
    color = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    depth = rng.integers(300, 6000, (h, w), dtype=np.uint16)
    return color, depth


def test_masking_nothing_is_the_unmasked_layout():
    """A box wholly outside the image masks no pixel: the masked path gives the unmasked features (the
    same statistics, in the same order, computed another way)."""
    color, depth = _frame()
    s = SceneFeatureSettings()
    plain = power_normalise(_band_features(color, depth, s), s.power)
    np.testing.assert_allclose(frame_features(color, depth, s, [(-200, -200, 50, 50)]), plain, atol=1e-5)
    np.testing.assert_array_equal(frame_features(color, depth, s, []), plain)
    np.testing.assert_array_equal(frame_features(color, depth, s, None), plain)


def test_what_is_inside_a_box_does_not_change_the_features():
    """The cause of issue #13's lab read as a classroom: a close chair filled the frame's lower bands. With
    masking, whatever is drawn inside the object's box leaves the scene features as they were."""
    color, depth = _frame(1)
    box = (60, 90, 150, 140)  # x, y, w, h
    other = color.copy()
    other[90:230, 60:210] = (230, 40, 120)  # a big pink chair where there was none
    odepth = depth.copy()
    odepth[90:230, 60:210] = 900
    s = SceneFeatureSettings()
    a = frame_features(color, depth, s, [box])
    b = frame_features(other, odepth, s, [box])
    np.testing.assert_array_equal(a, b)
    # without masking (the models before it) the chair moves the features
    off = replace(s, mask_objects=False)
    assert np.abs(frame_features(color, depth, off, [box]) - frame_features(other, odepth, off, [box])).max() > 0.05
    assert a.shape == frame_features(color, depth, s).shape  # the length never depends on the boxes


def test_a_band_covered_by_boxes_uses_the_rest_of_the_frame():
    color, depth = _frame(2)
    s = SceneFeatureSettings()
    f = frame_features(color, depth, s, [(0, 120, 320, 120)])  # the two lower bands wholly covered
    assert np.all(np.isfinite(f))
    f_all = frame_features(color, depth, s, [(0, 0, 320, 240)])  # everything covered: the unmasked frame
    np.testing.assert_allclose(f_all, power_normalise(_band_features(color, depth, s), s.power), atol=1e-5)


def test_object_mask_grows_each_box_by_one_cell():
    keep = object_mask([(40, 40, 40, 40)], (240, 320), (60, 80))  # 4 px per cell
    assert not keep[10:20, 10:20].any()
    assert not keep[9, 9] and keep[8, 8] and keep[21, 21] and not keep[20, 20]
    assert keep.sum() == 80 * 60 - 12 * 12


def test_models_written_before_masking_read_it_as_off():
    d = SceneFeatureSettings().to_json()
    assert d["mask_objects"] is True
    del d["mask_objects"]
    assert SceneFeatureSettings.from_json(d).mask_objects is False
    assert SceneFeatureSettings.from_json(SceneFeatureSettings().to_json()) == SceneFeatureSettings()


def test_the_recognizer_masks_its_detections_boxes_when_its_model_does():
    """P0 from Recognizer.recognize is the scene SVM on the features of the frame with the detections'
    boxes left out, when the scene model was trained that way; a model without masking ignores them."""
    from semloc.perception import Recognizer
    from semloc.sim.render import Renderer

    rec = Recognizer.load()
    rend = Renderer(None, 320, 240, seed=500)
    f = rend.render_view("laboratory", "chair", 1.4, np.random.default_rng(3), visibility=1.0)
    r = rec.recognize(f.color, f.depth, rend.intr)
    assert r.detections, "the chair was not detected"
    boxes = [d.bbox for d in r.detections]
    s = rec.scene_features
    want = rec.scene_prior_from_features(frame_features(f.color, f.depth, s, boxes if s.mask_objects else None))
    np.testing.assert_allclose(r.p0, want)
    if s.mask_objects:
        unmasked = rec.scene_prior_from_features(frame_features(f.color, f.depth, replace(s, mask_objects=False)))
        assert np.abs(unmasked - r.p0).max() > 0  # the boxes made a difference
    with pytest.raises(ValueError, match="unknown scene feature layout"):
        SceneFeatureSettings.from_json({**s.to_json(), "layout": "rings"})


def test_power_normalisation_compresses_every_feature_and_older_models_read_it_as_none():
    """SceneFeatureSettings.power (docs/model.md §7): each feature x becomes sign(x)·|x|^power; 0.5 for models
    trained now, 1 (the features as they were) for models written before the setting existed."""
    color, depth = _frame(4)
    s = SceneFeatureSettings()
    assert s.power == 0.5
    raw = frame_features(color, depth, replace(s, power=1.0))
    f = frame_features(color, depth, s)
    np.testing.assert_allclose(f, np.sign(raw) * np.sqrt(np.abs(raw)), rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(power_normalise(np.array([-4.0, 0.0, 0.25], np.float32), 0.5), [-2.0, 0.0, 0.5])
    assert np.abs(f - raw).max() > 0.05
    np.testing.assert_array_equal(power_normalise(raw, 1.0), raw)
    d = s.to_json()
    del d["power"]
    assert SceneFeatureSettings.from_json(d).power == 1.0
    for bad in (0, -0.5, 1.5, "half", True):
        with pytest.raises(ValueError, match="scene feature power"):
            SceneFeatureSettings.from_json({**s.to_json(), "power": bad})


def test_a_model_with_a_bad_power_is_refused_in_one_line(tmp_path):
    import shutil

    from semloc.perception import ModelError, Recognizer
    from semloc.perception.model_io import encode_model, read_model
    from semloc.perception.recognizer import default_models_dir

    src = default_models_dir()
    for name in ("objects.slm", "cooccurrence.slm"):
        shutil.copy(f"{src}/{name}", tmp_path / name)
    h, a = read_model(f"{src}/scenes.slm", "scenes")
    h = {k: v for k, v in h.items() if k not in ("arrays", "payload_size", "format_version", "kind")}
    h["features"] = {**h["features"], "power": 2.0}
    (tmp_path / "scenes.slm").write_bytes(encode_model("scenes", h, a))
    with pytest.raises(ModelError, match="scene feature power 2.0") as e:
        Recognizer.load(str(tmp_path))
    assert "\n" not in str(e.value)
