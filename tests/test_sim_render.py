"""The renderer: classes and scenes, exact boxes, Xtion-like depth, determinism."""
import math

import numpy as np
import pytest

from semloc.core import load_map
from semloc.drivers import CameraIntrinsics
from semloc.sim.render import CLASSES, SCENES, Renderer, make_sprite, true_scene
from semloc.sim.walk import FrameTruth, frame_schedule, teleop_walk

UC3M = "worlds/uc3m.yaml"
BUILDING = "worlds/building.yaml"


@pytest.fixture(scope="module")
def world():
    return load_map(UC3M)


@pytest.fixture(scope="module")
def renderer(world):
    return Renderer(world, 320, 240, seed=7)


def test_true_scene_rule(world, tmp_path):
    assert [true_scene(world, m) for m in range(world.M)] == ["laboratory", "garage", "classroom"]
    b = load_map(BUILDING)
    m = b.supernode_index["f0r03_laboratory"]
    assert true_scene(b, m) == "laboratory"
    assert {true_scene(b, m) for m in range(b.M)} == set(SCENES)
    p = tmp_path / "w.yaml"
    p.write_text(
        "semloc_map: 1\nobjects: [door, chair]\nscenes: [office, kitchen]\n"
        "supernodes:\n- {id: roomA}\n- {id: roomB, scene: kitchen}\n"
        "nodes:\n- {id: 0, supernode: roomA, object: chair}\n- {id: 1, supernode: roomA, object: door, kind: door}\n"
        "- {id: 2, supernode: roomB, object: chair}\n"
        "edges:\n- {from: 0, to: 1}\n- {from: 1, to: 2}\n")
    w = load_map(str(p))
    assert true_scene(w, 1) == "kitchen"  # preset label wins
    with pytest.raises(ValueError, match="roomA.*--scene-of"):
        true_scene(w, 0)
    assert true_scene(w, 0, {"roomA": "office"}) == "office"


@pytest.mark.parametrize("cls", CLASSES)
def test_every_class_renders_in_front_of_the_wall(renderer, cls):
    rng = np.random.default_rng(CLASSES.index(cls))
    for scene in ("laboratory", "kitchen"):
        fr = renderer.render_view(scene, cls, 2.0, rng)
        assert fr.color.shape == (240, 320, 3) and fr.color.dtype == np.uint8
        assert fr.depth.shape == (240, 320) and fr.depth.dtype == np.uint16
        assert [o["class"] for o in fr.objects] == [cls]
        x, y, w, h = fr.objects[0]["bbox"]
        assert 0 <= x and 0 <= y and x + w <= 320 and y + h <= 240 and w * h > 500
        inside = fr.depth[y:y + h, x:x + w]
        valid = inside[inside > 0]
        # the object stands out: a good share of the box reads about 2 m, and
        # the background wall reads much farther
        near = np.abs(valid.astype(int) - 2000) < 700
        assert near.sum() > 0.15 * w * h
        out = np.ones((240, 320), bool)
        out[y:y + h, x:x + w] = False
        out[100:] = False  # above the horizon, outside the box: walls
        wall = fr.depth[out & (fr.depth > 0)]
        assert len(wall) > 0.2 * out.sum()  # the wall is seen beside and above the object ...
        assert np.median(wall) > 4300  # ... and far behind it


def test_boxes_are_exact_visible_extent(renderer):
    """The box equals the extent of the pixels the object changed (same noise
    with and without it)."""
    rng = np.random.default_rng(5)
    for k in range(12):
        cls = CLASSES[k % len(CLASSES)]
        sp = make_sprite(cls, rng, renderer.ppm_ref)
        vis = 1.0 if k % 3 else 0.5
        placed = [renderer._place(sp, float(rng.uniform(1.0, 3.8)), vis, 1 if k % 2 else -1, 0.05, cls, k)]
        pano = renderer.panorama(k % 3)
        h = float(rng.uniform(-math.pi, math.pi))
        a = renderer._compose(pano, h, placed, np.random.default_rng(99), 1.0, (1, 1, 1), "x")
        b = renderer._compose(pano, h, [], np.random.default_rng(99), 1.0, (1, 1, 1), "x")
        ys, xs = np.nonzero(np.any(a.color != b.color, axis=2))
        assert len(a.objects) == 1
        x, y, w, hh = a.objects[0]["bbox"]
        assert [x, y, w, hh] == [xs.min(), ys.min(), xs.max() - xs.min() + 1, ys.max() - ys.min() + 1]
        if vis < 1:  # partly out of the frame, at the side it enters from
            assert x == 0 or x + w == 320


def test_depth_like_an_xtion(renderer):
    rng = np.random.default_rng(3)
    near_steps, far_steps, holes = [], [], []
    for k in range(6):
        fr = renderer.render_view("office", "cabinet", 1.0 + 0.4 * k, rng, heading=0.3 * k)
        d = fr.depth
        holes.append((d == 0).mean())
        assert d[d > 0].min() >= 500 and d.max() <= 8000
        x, y, w, h = fr.objects[0]["bbox"]
        v = np.unique(d[y:y + h, x:x + w])
        v = v[(v > 0)]
        near_steps.append(np.median(np.diff(v[np.abs(v.astype(int) - int(np.median(v))) < 300])) if len(v) > 3 else 0)
        wall = np.unique(d[:60][d[:60] > 4500])
        far_steps.append(np.median(np.diff(wall)) if len(wall) > 3 else 0)
    # disparity quantisation: steps of tens of mm at 4.5+ m, a few mm at 1-3 m
    assert np.median(far_steps) > 3 * np.median(near_steps) > 0
    # holes (shadows, edges, dark and shiny surfaces, range) but mostly valid
    assert 0.01 < np.mean(holes) < 0.5


def test_shiny_and_dark_surfaces_lose_depth(renderer):
    rng = np.random.default_rng(11)
    frac = {}
    for cls in ("monitor", "table", "bicycle"):
        f = []
        for _ in range(6):
            fr = renderer.render_view("laboratory", cls, 1.6, rng)
            x, y, w, h = fr.objects[0]["bbox"]
            f.append((fr.depth[y:y + h, x:x + w] == 0).mean())
        frac[cls] = np.mean(f)
    assert frac["monitor"] > 0.2  # the screen reflects
    assert frac["bicycle"] > frac["table"] * 0.5  # dark tyres, thin tubes with shadows


def test_walk_frames_and_determinism(world):
    def run(seed):
        rng = np.random.default_rng(seed)
        frames = frame_schedule(teleop_walk(world, 8, rng), 30, rng)
        r = Renderer(world, 320, 240, seed=seed)
        rr = np.random.default_rng(1)
        return frames, [r.render(f, rr) for f in frames]

    frames, out = run(4)
    _, again = run(4)
    _, other = run(5)
    assert all(np.array_equal(a.color, b.color) and np.array_equal(a.depth, b.depth) and a.objects == b.objects
               for a, b in zip(out, again))
    assert not all(np.array_equal(a.color, b.color) for a, b in zip(out, other))
    for f, o in zip(frames, out):
        if f.node is None:
            assert o.objects == []  # transit: nothing in view
        else:
            assert world.nodes[f.node].id in [x["node"] for x in o.objects]
            main = next(x for x in o.objects if x["node"] == world.nodes[f.node].id)
            assert main["class"] == world.nodes[f.node].object
        assert o.scene == true_scene(world, int(world.node_supernode[f.at_node]))


def test_second_object_same_room(world):
    rng = np.random.default_rng(0)
    frames = frame_schedule(teleop_walk(world, 60, rng), 30, rng)
    r = Renderer(world, 320, 240, seed=0)
    rr = np.random.default_rng(0)
    seen_two = 0
    for f in frames[::5]:
        o = r.render(f, rr)
        if len(o.objects) == 2:
            seen_two += 1
            sn = {world.node_supernode[world.node_index[x["node"]]] for x in o.objects}
            assert len(sn) == 1
    assert seen_two > 3


def test_scenes_differ_but_lab_and_classroom_overlap(renderer):
    """Colour statistics: a garage is far from a lab, a classroom is close to it."""
    rng = np.random.default_rng(2)

    def mean_rgb(scene):
        return np.mean([renderer.render_view(scene, None, 2.0, rng).color.reshape(-1, 3).mean(0) for _ in range(16)],
                       axis=0)

    lab, cls, gar = mean_rgb("laboratory"), mean_rgb("classroom"), mean_rgb("garage")
    assert np.linalg.norm(lab - cls) < np.linalg.norm(lab - gar)


def test_vga_and_intrinsics(world):
    r = Renderer(world, 640, 480, seed=1)
    assert r.intr == CameraIntrinsics.xtion(640, 480)
    fr = r.render(FrameTruth(0.0, 3, 3, 1.9, 1.0, 2.0, False, 0), np.random.default_rng(0))
    assert fr.color.shape == (480, 640, 3) and fr.objects[0]["class"] == "cabinet"


def test_unknown_names_are_rejected(renderer):
    with pytest.raises(ValueError, match="toaster"):
        renderer.render_view("office", "toaster", 2.0, np.random.default_rng(0))
    with pytest.raises(ValueError, match="bathroom"):
        renderer.render_view("bathroom", "chair", 2.0, np.random.default_rng(0))
