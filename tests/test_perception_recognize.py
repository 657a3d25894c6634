"""Recognition on rendered RGB-D frames with the shipped models (real renderer, real models)."""
import numpy as np
import pytest

from semloc.core.scene import reclassify
from semloc.core import Detection
from semloc.perception import Recognition, Recognizer
from semloc.perception.training import iou

render = pytest.importorskip("semloc.sim.render")


@pytest.fixture(scope="module")
def rec():
    return Recognizer.load()


@pytest.fixture(scope="module")
def renderer():
    return render.Renderer(None, 320, 240, seed=500)


def _check_distributions(r: Recognition, rec):
    assert r.scenes == rec.scenes
    for p in (r.p0, r.scene):
        assert p.shape == (len(rec.scenes),)
        assert np.all(np.isfinite(p)) and np.all(p >= 0)
        assert p.sum() == pytest.approx(1.0)


def test_frame_with_no_object(rec, renderer):
    rng = np.random.default_rng(1)
    empty = 0
    for scene in ("laboratory", "garage", "kitchen", "corridor"):
        f = renderer.render_view(scene, None, 2.0, rng)
        r = rec.recognize(f.color, f.depth, renderer.intr)
        _check_distributions(r, rec)
        empty += not r.detections
        if not r.detections:
            np.testing.assert_array_equal(r.scene, r.p0)  # docs/model.md §7: no detection, P(ξ|O) = P0
    assert empty >= 3


def test_frame_with_several_objects(rec, renderer):
    rng = np.random.default_rng(2)
    hits = 0
    total = 0
    for k in range(6):
        f = renderer.render_view("classroom", "chair", 2.2, rng, extra_objects=[("table", 3.0)], visibility=1.0)
        big = [o for o in f.objects if o["bbox"][2] * o["bbox"][3] > 0.02 * 320 * 240]
        r = rec.recognize(f.color, f.depth, renderer.intr)
        _check_distributions(r, rec)
        for o in big:
            total += 1
            hits += any(d.cls == o["class"] and iou(d.bbox, o["bbox"]) >= 0.5 for d in r.detections)
        for d in r.detections:
            assert isinstance(d, Detection)
            assert set(d.probs) == set(rec.classes) and sum(d.probs.values()) == pytest.approx(1.0)
            assert d.p == pytest.approx(d.probs[d.cls]) and d.p == max(d.probs.values())
            x, y, w, h = d.bbox
            assert 0 <= x and 0 <= y and x + w <= 320 and y + h <= 240
            if d.cls == "chair":
                assert d.position[2] == pytest.approx(2.2, abs=0.5)
        # reclassification is docs/model.md §7 through semloc.core.scene, with every detection
        obs = [(rec.classes.index(d.cls), d.p) for d in r.detections]
        np.testing.assert_allclose(r.scene, reclassify(r.p0, rec.Cm, obs))
    assert total >= 8 and hits / total >= 0.75


def test_position_is_in_the_camera_optical_frame(rec, renderer):
    rng = np.random.default_rng(3)
    f = renderer.render_view("office", "cabinet", 2.5, rng, heading=0.0)
    r = rec.recognize(f.color, f.depth, renderer.intr)
    d = max(r.detections, key=lambda d: d.bbox[2] * d.bbox[3])
    x, y, z = d.position
    assert z == pytest.approx(2.5, abs=0.4)
    u = d.bbox[0] + d.bbox[2] / 2
    assert np.sign(x) == np.sign(u - renderer.intr.cx) or abs(x) < 0.2
    assert y < 0.8  # above the floor (camera 0.8 m high, y down)


def test_depth_all_holes(rec, renderer):
    rng = np.random.default_rng(4)
    f = renderer.render_view("garage", "bicycle", 2.0, rng)
    r = rec.recognize(f.color, np.zeros_like(f.depth), renderer.intr)
    assert r.detections == []
    _check_distributions(r, rec)
    np.testing.assert_array_equal(r.scene, r.p0)
    r2 = rec.recognize(f.color, None, None)  # no depth at all: the same
    np.testing.assert_allclose(r2.p0, r.p0)


def test_vga_and_bad_images(rec):
    r = render.Renderer(None, 640, 480, seed=501)
    f = r.render_view("kitchen", "sink", 2.0, np.random.default_rng(5))
    out = rec.recognize(f.color, f.depth, r.intr)
    _check_distributions(out, rec)
    with pytest.raises(ValueError, match="registered"):
        rec.recognize(f.color, f.depth[:100], r.intr)
    with pytest.raises(ValueError, match="uint8"):
        rec.recognize(f.color.astype(np.float32), f.depth, r.intr)
