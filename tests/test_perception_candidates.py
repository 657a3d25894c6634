"""Candidate regions (floor extension, column splits, merges) and non-maximum suppression, on synthetic depth."""
import numpy as np
import pytest

from semloc.perception import Recognizer
from semloc.perception.regions import RegionSettings, propose_regions
from semloc.perception.training import iou

W, H = 320, 240
FX = FY = 570.3 * W / 640.0
CX, CY = (W - 1) / 2.0, (H - 1) / 2.0
CAM_H = 0.8


def _room(wall_m=5.5):
    """A level camera 0.8 m above a floor, a wall beyond the object range: depth in mm, grey colour."""
    v = np.arange(H, dtype=np.float64)[:, None] - CY
    z = np.full((H, W), wall_m)
    floor = v > 0
    zf = np.where(floor, CAM_H * FY / np.maximum(v, 1e-6), np.inf)
    z = np.where(floor & (zf < wall_m), zf, z)
    return z, np.full((H, W, 3), 150, np.uint8)


def _block(z, x0, x1, top_m, bottom_m, dist):
    """A box from top_m to bottom_m above the floor at dist metres, columns x0..x1."""
    v0 = int(round(CY + (CAM_H - top_m) * FY / dist))
    v1 = int(round(CY + (CAM_H - bottom_m) * FY / dist))
    z[v0:v1, x0:x1] = dist
    return v0, v1


def _mm(z):
    return (z * 1000).clip(0, 65535).astype(np.uint16)


def _has(boxes, want, thr=0.8):
    return max((iou(b, want) for b in boxes), default=0.0) >= thr


def test_region_on_holes_is_also_proposed_down_to_the_floor():
    """A chair seat and back with legs that the IR misses (holes): one candidate reaches the floor."""
    z, color = _room()
    v0, v1 = _block(z, 140, 190, 0.9, 0.45, 2.0)
    v_floor = int(round(CY + CAM_H * FY / 2.0))
    z[v1:v_floor, 140:190] = 0.0  # the legs: holes
    depth = _mm(z)
    depth[v1:v_floor, 140:190] = 0
    full = (140, v0, 50, v_floor - v0)
    boxes, _ = propose_regions(depth, FX, FY, CX, CY, RegionSettings(), color)
    assert _has(boxes, full)
    assert _has(boxes, (140, v0, 50, v1 - v0))  # the seat and back alone stay a candidate
    off, _ = propose_regions(depth, FX, FY, CX, CY, RegionSettings(to_floor=0), color)
    assert not _has(off, full)


def test_touching_objects_of_different_height_are_also_split():
    """A table touching a taller whiteboard at the same depth is one component; the column split
    proposes each of them too."""
    z, color = _room()
    _block(z, 40, 160, 0.75, 0.0, 2.5)
    _block(z, 160, 280, 1.5, 0.0, 2.5)
    boxes, _ = propose_regions(_mm(z), FX, FY, CX, CY, RegionSettings(), color)
    v = lambda top: int(round(CY + (CAM_H - top) * FY / 2.5))  # noqa: E731
    vb = v(0.0)
    assert _has(boxes, (40, v(0.75), 120, vb - v(0.75)), 0.7)
    assert _has(boxes, (160, v(1.5), 120, vb - v(1.5)), 0.7)
    assert _has(boxes, (40, v(1.5), 240, vb - v(1.5)), 0.7)  # and the component as it is
    single, _ = propose_regions(_mm(z), FX, FY, CX, CY, RegionSettings(col_split=0, col_split_m=0), color)
    assert not _has(single, (40, v(0.75), 120, vb - v(0.75)), 0.7)


def test_fragments_at_the_same_depth_are_also_merged():
    """Two wheels of a bicycle seen as separate components (the frame between them lost) at the same
    depth: their union is a candidate; a far-apart pair at different depths is not merged."""
    z, color = _room()
    a0, a1 = _block(z, 100, 150, 0.7, 0.0, 2.0)
    _block(z, 165, 215, 0.7, 0.0, 2.0)
    _block(z, 260, 300, 0.7, 0.0, 3.4)
    boxes, _ = propose_regions(_mm(z), FX, FY, CX, CY, RegionSettings(), color)
    assert _has(boxes, (100, a0, 115, a1 - a0))
    assert not any(b[0] <= 110 and b[0] + b[2] >= 290 for b in boxes)


def test_candidates_are_bounded_and_inside_the_image():
    z, color = _room()
    for k in range(10):
        _block(z, 10 + 30 * k, 30 + 30 * k, 0.5 + 0.1 * k, 0.0, 1.5 + 0.2 * k)
    s = RegionSettings()
    boxes, masks = propose_regions(_mm(z), FX, FY, CX, CY, s, color)
    assert 0 < len(boxes) <= s.max_candidates
    for (x, y, w, h), m in zip(boxes, masks):
        assert 0 <= x and 0 <= y and x + w <= W and y + h <= H
        assert m.shape == (h, w) and m.any()


@pytest.fixture(scope="module")
def rec():
    return Recognizer.load()


def test_non_maximum_suppression_keeps_the_most_probable_of_overlapping_candidates(rec):
    """The same region proposed twice (and a sliver inside it) gives one detection; a region elsewhere
    gives its own."""
    sim = pytest.importorskip("semloc.sim.render")
    r = sim.Renderer(None, W, H, seed=502)
    rng = np.random.default_rng(7)
    for _ in range(20):
        f = r.render_view("office", "cabinet", 2.2, rng, visibility=1.0)
        dets = rec.detect(f.color, f.depth, r.intr)
        if dets:
            break
    assert dets, "no cabinet detected in 20 rendered views"
    from semloc.perception.features import region_features

    b = dets[0].bbox
    x, y, w, h = b
    boxes = [b, b, (x + 2, y + 2, w - 4, h - 4)]
    X = region_features(f.color, f.depth, boxes, None, r.intr.fx, r.intr.fy, r.intr.cx, r.intr.cy,
                        rec.object_features)
    out = rec.decide(X, boxes)
    assert len(out) == 1
    none = object.__new__(type(rec.detector))  # the svm detector without suppression: every candidate is reported
    none.__dict__.update(rec.detector.__dict__)
    none.nms_iou = none.nms_inside = none.nms_inside_any = 1.0
    assert len(none.decide(X, boxes)) >= 2  # the two identical candidates at least
