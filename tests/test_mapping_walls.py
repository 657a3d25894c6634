"""docs/model.md §16 "Wall headings": the walls' direction from one depth image (semloc.perception.walls),
and the pose graph taking the odometry's heading drift out with it (semloc.mapping)."""
import math
from dataclasses import replace

import numpy as np
import pytest

from semloc.core import load_map
from semloc.mapping import MapBuilder, MappingConfig
from semloc.mapping.compare import compare_maps
from semloc.mapping.posegraph import Stop, solve, wall_drift
from semloc.perception.walls import frame_wall_angle, vanishing_direction, wall_direction, wrap_quarter

from test_mapping_build import _walk, build, rotating_views

W, H = 320, 240
INTR = (285.0, 285.0, 159.5, 119.5)


def _depth_of_walls(walls, rng=None, noise=0.0):
    """Depth (mm, uint16) seen from the origin, camera along +x, of vertical walls given as (normal angle in
    the camera's horizontal frame, distance from the camera along it): each column's nearest wall ahead."""
    fx, _, cx, _ = INTR
    u = np.arange(W) + 0.0
    ray = np.stack([np.ones(W), -(u - cx) / fx], axis=1)  # (x forward, y left) per unit of depth
    z = np.full(W, np.inf)
    for ang, dist in walls:
        n = np.array([math.cos(ang), math.sin(ang)])
        dn = ray @ n
        with np.errstate(divide="ignore"):
            t = np.where(dn > 1e-6, dist / dn, np.inf)
        z = np.minimum(z, t)
    z = np.broadcast_to(z, (H, W)).copy()
    if rng is not None:
        z = z + rng.normal(0, noise, z.shape) * z ** 2
    return np.where(np.isfinite(z) & (z < 10), np.round(z * 1000), 0).astype(np.uint16)


@pytest.mark.parametrize("ang", [0.0, 0.3, -0.6, 0.78, -0.78])
def test_one_oblique_wall_gives_its_direction_modulo_a_right_angle(ang):
    rng = np.random.default_rng(3)
    w = wall_direction(_depth_of_walls([(ang, 5.0)], rng, 0.002), INTR)
    assert w is not None
    assert abs(wrap_quarter(w.angle - ang)) < 0.01, (w, ang)
    assert -math.pi / 4 <= w.angle < math.pi / 4
    assert w.support > 0.9 and w.length > 3.0


def test_a_corner_of_two_walls_gives_one_direction():
    w = wall_direction(_depth_of_walls([(0.5, 5.0), (0.5 - math.pi / 2, 3.0)]), INTR)
    assert w is not None and abs(wrap_quarter(w.angle - 0.5)) < 0.01


def test_millimetres_and_metres_agree():
    d = _depth_of_walls([(0.25, 6.0)], np.random.default_rng(1), 0.002)
    a, b = wall_direction(d, INTR), wall_direction(d.astype(np.float32) / 1000.0, INTR)
    assert a is not None and b is not None and a.angle == pytest.approx(b.angle, abs=1e-6)


def test_an_object_in_front_is_left_out_by_its_box():
    """A fronto-parallel board 3 m ahead over most of the view would read as a wall straight ahead (angle 0);
    its detection box leaves it out and the oblique wall behind is found."""
    d = _depth_of_walls([(0.4, 6.0)])
    box = (40, 0, 240, H)
    d[:, 40:280] = 3000
    wrong = wall_direction(d, INTR)
    assert wrong is not None and abs(wrong.angle) < 0.02
    right = wall_direction(d, INTR, boxes=[box])
    assert right is not None and abs(wrap_quarter(right.angle - 0.4)) < 0.01


def test_no_wall_in_view_is_none():
    assert wall_direction(np.zeros((H, W), np.uint16), INTR) is None  # no depth at all
    arc = np.full((H, W), 5000, np.uint16)
    fx, _, cx, _ = INTR
    a = np.arctan((np.arange(W) - cx) / fx)
    arc[:] = (5000 * np.cos(a)).astype(np.uint16)[None, :]  # a round room: range 5 m in every direction
    assert wall_direction(arc, INTR) is None
    with pytest.raises(ValueError, match="H x W"):
        wall_direction(np.zeros(10), INTR)


def _quantized(z_m):
    """Depth as a structured-light camera reports it: 1/8 px disparity steps at VGA (0.17 m at 7.7 m)."""
    k = 0.075 * 570.0 * 8.0
    return k / np.maximum(np.round(k / z_m), 1.0)


def test_a_far_wall_on_one_depth_step_is_not_a_wall():
    """Looking down a corridor: only the image's edges see its end wall, 7.7 m off and turned 0.13 rad, and at
    that range the depth has 0.17 m steps, so the points lie on one step and look like a wall square to the
    optical axis. Found on a held-out floor 0 tour, where it read 0.13 rad off for 40 s; now no direction."""
    fx, _, cx, _ = INTR
    d = _depth_of_walls([(0.13, 7.6)]).astype(float) / 1000.0
    d = np.where(d > 0, _quantized(np.where(d > 0, d, 1.0)), 0.0)
    d[:, 60:300] = 0.0  # beyond the range in the middle
    assert wall_direction(d, INTR) is None
    near = _depth_of_walls([(0.13, 3.0)]).astype(float) / 1000.0  # the same wall 3 m off is found
    w = wall_direction(np.where(near > 0, _quantized(np.where(near > 0, near, 1.0)), 0.0), INTR)
    assert w is not None and abs(wrap_quarter(w.angle - 0.13)) < 0.02


def test_a_ceiling_is_not_a_wall():
    """Only a ceiling 1.2 m above the camera in the rows above the horizon (a low ceiling, or the underside of
    a shelf): its column medians line up square to the optical axis, but its depth changes down each column,
    so it is no wall."""
    fx, fy, cx, cy = INTR
    v = np.arange(H, dtype=float)[:, None]
    with np.errstate(divide="ignore"):
        z = np.where(v < cy, 1.2 * fy / np.maximum(cy - v, 1e-6), 0.0)
    z = np.where(z < 8.0, z, 0.0)
    assert wall_direction(np.broadcast_to(z, (H, W)).copy(), INTR) is None


def test_the_simulators_frames_give_the_true_heading_modulo_a_right_angle():
    """Frames rendered at the stops of a simulated uc3m tour (dev seed 205, the first 60 s): the walls'
    direction plus the robot's true heading is the rooms' axis (0 in this layout) within 0.05 rad on 90 % of
    the frames, boxes of the objects in view left out."""
    from semloc.sim.layout import Layout
    from semloc.sim.record import walk_frames
    from semloc.sim.render import Renderer

    world = load_map("worlds/uc3m.yaml")
    lay = Layout.from_world(world)
    frames = [f for f in walk_frames(world, lay, 60.0, 5.0, 205, walk="cover")]
    rend = Renderer(world, W, H, seed=205, layout=lay)
    rng = np.random.default_rng([205, 4])
    errs = []
    for fr in frames:
        rf = rend.render(fr, rng)
        if fr.node is None:
            continue
        w = wall_direction(rf.depth, rend.intr, boxes=[o["bbox"] for o in rf.objects])
        if w is not None:
            errs.append(abs(wrap_quarter(fr.pose[2] + w.angle)))
    assert len(errs) >= 60
    assert np.median(errs) < 0.02 and np.mean(np.array(errs) < 0.05) >= 0.9, np.percentile(errs, [50, 90])


def _corridor_image(yaw, width=2.4, cam_h=0.8, ceiling=2.8, step=1.5, n_cross=6):
    """A grey image (H x W uint8) of the edges of a corridor seen by a level camera at the origin, the
    corridor's axis at ``yaw`` to the left of the optical axis: its floor–wall and ceiling–wall lines (4 lines
    along it, from 1 m to 40 m ahead) and ``n_cross`` door tops across it every ``step`` m (lines of the
    other direction), drawn 1 px wide, white on grey."""
    import cv2

    fx, fy, cx, cy = INTR
    img = np.full((H, W), 90, np.uint8)
    c, s = math.cos(yaw), math.sin(yaw)
    along, across = np.array([c, s]), np.array([-s, c])  # horizontal (x forward, y left)

    def px(p):  # (x forward, y left, z up) -> pixel
        return (cx - fx * p[1] / p[0], cy - fy * p[2] / p[0])

    def draw(a, b):
        a, b = np.asarray(a, float), np.asarray(b, float)
        if a[0] < 0.3 and b[0] < 0.3:
            return
        if a[0] < 0.3 or b[0] < 0.3:  # clip at 0.3 m in front of the camera
            t = (0.3 - a[0]) / (b[0] - a[0])
            a, b = (a + t * (b - a), b) if a[0] < 0.3 else (a, a + t * (b - a))
        cv2.line(img, tuple(int(round(v)) for v in px(a)), tuple(int(round(v)) for v in px(b)), 250, 1,
                 cv2.LINE_AA)

    for side in (-0.5 * width, 0.5 * width):
        for z in (-cam_h, ceiling - cam_h):
            p0, p1 = side * across + 1.0 * along, side * across + 40.0 * along
            draw([*p0, z], [*p1, z])
    for k in range(n_cross):  # door tops across the corridor, 2.0 m above the floor
        m = (2.0 + k * step) * along
        draw([*(m - 0.5 * width * across), 2.0 - cam_h], [*(m + 0.5 * width * across), 2.0 - cam_h])
    return img


@pytest.mark.parametrize("yaw", [0.0, 0.05, -0.2, 0.35, -0.6, 0.75])
def test_the_vanishing_points_of_a_corridor_give_its_direction_modulo_a_right_angle(yaw):
    v = vanishing_direction(_corridor_image(yaw), INTR)
    assert v is not None
    assert abs(wrap_quarter(v.angle - yaw)) < 0.01, (v, yaw)
    assert v.support > 0.5 and v.segments >= 3


def test_a_colour_image_twice_the_size_of_the_depth_is_brought_onto_its_grid():
    import cv2

    yaw = 0.2
    big = cv2.resize(_corridor_image(yaw), (2 * W, 2 * H), interpolation=cv2.INTER_LINEAR)
    a = frame_wall_angle(np.zeros((H, W), np.uint16), INTR, [], np.dstack([big] * 3))
    assert a is not None and abs(wrap_quarter(a - yaw)) < 0.01


def test_no_edges_or_edges_under_a_box_give_no_vanishing_direction():
    assert vanishing_direction(np.full((H, W), 128, np.uint8), INTR) is None
    img = _corridor_image(0.3)
    assert vanishing_direction(img, INTR, boxes=[(0, 0, W, H)]) is None


def test_frame_wall_angle_takes_depth_first_then_the_vanishing_points():
    from semloc.core import Detection

    img = np.dstack([_corridor_image(0.3)] * 3)
    walls = _depth_of_walls([(0.1, 2.0), (0.1 + math.pi / 2, 1.5)])
    # depth sees walls: its direction, whatever the image says
    assert frame_wall_angle(walls, INTR, [], img) == pytest.approx(wall_direction(walls, INTR).angle)
    nothing = np.zeros((H, W), np.uint16)  # a corridor beyond the depth range
    assert abs(wrap_quarter(frame_wall_angle(nothing, INTR, [], img) - 0.3)) < 0.01
    assert frame_wall_angle(nothing, INTR, [], img, vanishing=False) is None
    assert frame_wall_angle(nothing, INTR, [], None) is None
    everything = Detection("chair", 0.9, bbox=(0, 0, W, H))  # an object's box covers every edge
    assert frame_wall_angle(nothing, INTR, [everything], img) is None


def test_the_simulators_corridors_give_the_true_heading_by_their_vanishing_points():
    """Frames rendered along a simulated tour of building floor 0 (dev seed 203, 60 s from t = 1240 s, the
    corridor stretch where depth sees no wall): the colour image's vanishing direction plus the robot's true
    heading is the floor's axis (0) within 0.03 rad on 90 % of the frames depth gives no direction in."""
    from semloc.sim.layout import Layout
    from semloc.sim.record import walk_frames
    from semloc.sim.render import Renderer

    from semloc.mapping.evaluate import truth_world

    world = truth_world("floor0")
    lay = Layout.from_world(world)
    frames = [f for f in walk_frames(world, lay, 1300.0, 5.0, 203, walk="cover") if f.t >= 1240.0]
    rend = Renderer(world, W, H, seed=203, layout=lay)
    rng = np.random.default_rng([203, 4])
    errs, n = [], 0
    for fr in frames:
        rf = rend.render(fr, rng)
        boxes = [o["bbox"] for o in rf.objects]
        if wall_direction(rf.depth, rend.intr, boxes=boxes) is not None:
            continue
        n += 1
        v = vanishing_direction(rf.color, rend.intr, boxes=boxes)
        if v is not None:
            errs.append(abs(wrap_quarter(fr.pose[2] + v.angle)))
    assert n >= 30 and len(errs) >= 0.9 * n, (n, len(errs))
    assert np.median(errs) < 0.01 and np.mean(np.array(errs) < 0.03) >= 0.9, np.percentile(errs, [50, 90])


def test_wall_drift_unwraps_across_the_quarter_turn_and_gates_outliers():
    """The odometry's heading error grows past π/4; the walls' direction (mod π/2) wraps, the unwrapped drift
    does not. A stop whose walls disagree with the prediction (a wall off the building's axes) is left out."""
    err = np.linspace(0.0, 1.2, 25)  # rad over 25 stops, 10 s apart
    walls = [float(wrap_quarter(0.3 + e)) for e in err]
    walls[12] = float(wrap_quarter(walls[12] + 0.5))  # an outlier
    stops = [Stop("chair", (0.0, 0.0, 0.0), (1.0, 0.0), 10.0 * i, 0.0, 0, w) for i, w in enumerate(walls)]
    d = wall_drift(stops, heading_rw=0.01, gate=0.15)
    assert d[12] is None
    assert np.allclose([d[i] for i in range(25) if i != 12], [err[i] for i in range(25) if i != 12], atol=1e-9)
    stops[0] = replace(stops[0], wall=None)  # the first with walls is the reference
    assert wall_drift(stops)[1] == 0.0


def test_solve_uses_wall_headings_to_undo_drift_without_a_loop():
    """A straight out-and-back-free tour (no revisit: the pose graph alone cannot see the drift): with the
    walls, the corrected headings follow the truth."""
    rng = np.random.default_rng(4)
    n, err, stops, truth = 30, 0.0, [], []
    x = np.zeros(2)
    ox = np.zeros(2)
    for i in range(n):
        th = 0.0 if i < 15 else math.pi / 2
        if i:
            err += 0.03 * math.sqrt(10.0) * rng.normal()
            step = np.array([math.cos(th), math.sin(th)]) * 2.0
            x = x + step
            c, s = math.cos(err), math.sin(err)
            ox = ox + np.array([[c, -s], [s, c]]) @ step
        obs_local = np.array([1.0, 0.0])
        c, s = math.cos(th + err), math.sin(th + err)
        obs = ox + np.array([[c, -s], [s, c]]) @ obs_local
        stops.append(Stop(f"c{i}", (float(ox[0]), float(ox[1]), th + err), (float(obs[0]), float(obs[1])),
                          10.0 * i, 2.0 * i, 0, float(wrap_quarter(err + rng.normal(0, 0.01)))))
        truth.append(th)
    assoc = list(range(n))
    P_plain, _ = solve([replace(s, wall=None) for s in stops], assoc, heading_rw=0.03)
    P_wall, _ = solve(stops, assoc, heading_rw=0.03, wall_sigma=0.03)  # walls as good as these (0.01 rad)
    e_plain = np.abs(np.angle(np.exp(1j * (P_plain[:, 2] - truth))))
    e_wall = np.abs(np.angle(np.exp(1j * (P_wall[:, 2] - truth))))
    assert e_wall.max() < 0.05 and e_plain.max() > 0.2, (e_wall.max(), e_plain.max())


def test_the_builder_with_walls_maps_tours_the_pose_graph_alone_cannot():
    """Synthetic uc3m tours (seeds 204-211, all of them) with twice the simulator's heading drift; each view
    carries the walls' direction the odometry sees (0.01 rad noise). With ``walls`` (the default
    wall_sigma, 0.1) two more of the eight tours are mapped within 0.5 m (3 against 1) and the mean recall is
    higher (0.87 against 0.79); with wall_sigma 0.03, 6 of 8."""
    world = load_map("worlds/uc3m.yaml")
    ok_plain = ok_walls = 0
    rec_plain = rec_walls = 0.0
    for seed in range(204, 212):
        rng = np.random.default_rng(seed)
        views = rotating_views(world, rng, _walk(world, rng), rw=0.02, wall_noise=0.01)
        plain = compare_maps(build(world, views, MappingConfig(walls=False)).world(), world)
        walls = compare_maps(build(world, views).world(), world)  # walls: on by default
        ok_plain += plain["node_recall"] >= 0.95 and plain["node_precision"] >= 0.95
        ok_walls += walls["node_recall"] >= 0.95 and walls["node_precision"] >= 0.95
        rec_plain += plain["node_recall"] / 8
        rec_walls += walls["node_recall"] / 8
    assert ok_walls >= ok_plain + 2 and rec_walls > rec_plain + 0.05, (ok_plain, ok_walls, rec_plain, rec_walls)


def test_a_frames_walls_reach_its_view_and_stop():
    """add_frame's ``wall`` (camera frame) plus the odometry yaw is the view's walls direction (mod π/2)."""
    from semloc.core import Detection

    b = MapBuilder(["chair", "table"], ["office"], MappingConfig(wall_odometry=False))
    for k in range(10):
        b.add_frame(0.1 * k, [Detection("chair", 0.9, position=(0.0, 0.0, 2.0))], (0.0, 0.0, 1.0), k,
                    wall=-0.2 + 0.001 * k)
    b.flush()
    assert b.views[0].wall == pytest.approx(wrap_quarter(0.8 + 0.0045), abs=0.001)
    assert b.stops[0][0].wall == pytest.approx(b.views[0].wall)


def _drifting_tour(seed, n=3000, dt=0.2, rw=0.01, wall_every=1, gap=None):
    """A robot driving a square loop 20 m a side at 0.5 m/s in a right-angled building: true poses, odometry
    whose heading error is a random walk (translation integrated along it, as semloc.sim.motion does), and
    each frame's walls in the odometry frame (mod π/2, 0.005 rad noise; None inside ``gap`` (t0, t1))."""
    rng = np.random.default_rng(seed)
    x = y = th = 0.0
    ox = oy = 0.0
    bias = 0.0
    out = []
    for k in range(n):
        t = k * dt
        if k:
            bias += rw * math.sqrt(dt) * rng.standard_normal()
            if (k % 200) == 0:
                th += math.pi / 2  # a corner
            step = 0.5 * dt
            x, y = x + step * math.cos(th), y + step * math.sin(th)
            ox, oy = ox + step * math.cos(th + bias), oy + step * math.sin(th + bias)
        wall = None
        if k % wall_every == 0 and not (gap and gap[0] <= t <= gap[1]):
            wall = wrap_quarter(th + bias + 0.005 * rng.standard_normal() - th)  # the walls: along x and y
        out.append((t, (x, y, th), (ox, oy, th + bias), wall))
    return out


def _traj_error(est, true):
    from semloc.mapping.register import fit_rigid

    E, T = np.asarray(est)[:, :2], np.asarray(true)[:, :2]
    R, t = fit_rigid(E, T)
    return float(np.median(np.hypot(*(E @ R.T + t - T).T)))


def test_wall_odometry_straightens_a_drifting_tour_and_the_smoother_bridges_gaps():
    """The frame-by-frame filter takes the heading drift out of the odometry and the translation it bent; with
    80 s without walls, smoothing (the walls after the stretch count too) does better than the filter."""
    from semloc.mapping.posegraph import WallOdometry

    filt_gap = smooth_gap = 0.0
    for seed in range(1, 7):
        tour = _drifting_tour(seed)
        wo = WallOdometry(heading_rw=0.01)
        causal = [wo.step(t, odo, wall) for t, _, odo, wall in tour]
        true = [p for _, p, _, _ in tour]
        raw = _traj_error([odo for _, _, odo, _ in tour], true)
        _, again, smooth, _ = wo.smoothed()
        assert np.allclose(again, causal)
        assert _traj_error(causal, true) < 0.1 * raw and _traj_error(smooth, true) < 0.1 * raw
        assert wo.used > 0.95 * len(tour) and wo.relocks == 0
        tour = _drifting_tour(seed, gap=(150.0, 230.0))
        wo = WallOdometry(heading_rw=0.01)
        causal = [wo.step(t, odo, wall) for t, _, odo, wall in tour]
        filt_gap += _traj_error(causal, true) / 6
        smooth_gap += _traj_error(wo.smoothed()[2], true) / 6
    assert smooth_gap < 0.7 * filt_gap, (filt_gap, smooth_gap)


def test_wall_odometry_relocks_after_a_first_value_that_was_no_wall():
    from semloc.mapping.posegraph import WallOdometry

    wo = WallOdometry(heading_rw=0.01, sigma=0.01, gate=0.05, relock=5)
    wo.step(0.0, (0.0, 0.0, 0.0), 0.3)  # the first frame's "walls" were a sofa's face
    for k in range(1, 20):
        wo.step(0.2 * k, (0.1 * k, 0.0, 0.0), 0.0)
    assert wo.relocks == 1 and abs(wo.error - (-0.3)) < 0.02  # relative to the bad axis; constant offset only
    pose = wo.step(4.0, (2.0, 0.0, 0.0), 0.0)
    assert abs(pose[2] - 0.3) < 0.02
    # a 0.3 rad jump in 1 s is no drift: the first value was the wrong reference, so when the tour is smoothed
    # the frames before the relock are re-based too and the whole tour is turned alike (straight, as driven)
    _, causal, smooth, _ = wo.smoothed()
    assert abs(causal[0, 2]) < 1e-9 and np.ptp(smooth[:, 2]) < 0.02 and abs(smooth[0, 2] - 0.3) < 0.02
    assert np.ptp(np.arctan2(np.diff(smooth[:, 1]), np.diff(smooth[:, 0]))) < 0.02


def test_wall_odometry_rebases_every_frame_on_a_wrong_reference_even_after_an_earlier_rebase():
    """Two wrong references in a row (the first frame's "walls" 0.3 rad off, then 1.4 s of another non-wall
    0.15 rad off, then the walls): each relock is a jump no drift explains over a reference that fewer frames
    agreed with than a relock needs, and every frame before it shares the reference it corrects (the first
    re-base moved the first frames onto the second reference), so the smoothed tour is turned alike
    throughout. Re-basing only the frames since the previous re-base left the first ones 0.15 rad apart."""
    from semloc.mapping.posegraph import WallOdometry

    wo = WallOdometry(heading_rw=0.01, sigma=0.01, gate=0.05, relock=5)
    walls = [0.3] + [0.15] * 7 + [0.0] * 20
    for k, w in enumerate(walls):
        wo.step(0.2 * k, (0.1 * k, 0.0, 0.0), w)
    assert wo.relocks == 2 and len(wo._rebase) == 2
    _, _, smooth, _ = wo.smoothed()
    assert np.ptp(smooth[:, 2]) < 0.02 and abs(smooth[0, 2] - 0.3) < 0.02


def test_wall_odometry_keeps_a_well_supported_reference_when_a_few_wrong_walls_relock_it():
    """Development tour floor 0 204: the filter had followed the walls for 2400 frames when five corridor frames
    of wrong "walls" relocked it (a jump no drift explains), and the walls soon pulled it back. The reference was
    right: more frames had agreed with it than a relock needs, so the frames before the relock are not re-based
    (that turned the first 8 minutes 0.14 rad and built the tour at 0.21)."""
    from semloc.mapping.posegraph import WallOdometry

    wo = WallOdometry(heading_rw=0.01, sigma=0.01, gate=0.05, relock=5)
    walls = [0.0] * 50 + [-0.15] * 5 + [math.nan] * 250 + [0.0] * 50
    for k, w in enumerate(walls):
        wo.step(0.2 * k, (0.1 * k, 0.0, 0.0), None if math.isnan(w) else w)
    assert wo.relocks == 1 and wo._rebase == []
    _, _, smooth, _ = wo.smoothed()
    assert np.abs(smooth[:50, 2]).max() < 0.02 and np.abs(smooth[-40:, 2]).max() < 0.02


def test_wall_odometry_rebases_only_the_frames_on_a_wrong_reference_left_soon_after():
    """Development tour floor 0 207: after 3800 frames on the walls, five wrong "walls" relocked the filter
    0.43 rad away (the old reference kept, rightly), and seven frames later the walls relocked it back: a jump
    no drift explains over a reference that fewer frames used than a relock needs. Only the frames since the
    wrong reference was set are re-based; re-basing every frame before the relock turned the first 12 minutes
    0.42 rad and built the tour at 0.77/0.80."""
    from semloc.mapping.posegraph import WallOdometry

    wo = WallOdometry(heading_rw=0.01, sigma=0.01, gate=0.05, relock=5)
    walls = [0.0] * 50 + [0.4] * 7 + [0.0] * 30
    for k, w in enumerate(walls):
        wo.step(0.2 * k, (0.1 * k, 0.0, 0.0), w)
    assert wo.relocks == 2 and [(a, b) for a, b, _ in wo._rebase] == [(54, 61)]
    _, _, smooth, _ = wo.smoothed()
    assert np.abs(smooth[:, 2]).max() < 0.02
    assert np.ptp(np.arctan2(np.diff(smooth[:, 1]), np.diff(smooth[:, 0]))) < 0.02


def test_vanishing_point_walls_are_used_within_the_gate_but_never_relock():
    """Development tour floor 0 205: the camera faced a sofa turned 0.3 rad against the walls, which the
    detector missed, for 5-15 frames at a time; its edges gave a consistent wrong vanishing direction, and
    with depth's rule they relocked the filter 12 times (the map fell from 0.82 to 0.64). A vanishing-point
    frame outside the gate is only rejected: a run of them changes nothing, and does not break a run of depth
    frames either; inside the gate it corrects the estimate like a depth frame."""
    from semloc.mapping.posegraph import WallOdometry

    def run(source):
        wo = WallOdometry(heading_rw=0.01, sigma=0.01, gate=0.05, relock=5)
        for k in range(50):
            wo.step(0.2 * k, (0.1 * k, 0.0, 0.0), 0.0)
        for k in range(50, 65):  # 15 frames of a wrong direction
            wo.step(0.2 * k, (0.1 * k, 0.0, 0.0), -0.3, relock=source == "depth")
        return wo

    depth, vanish = run("depth"), run("vanishing")
    assert depth.relocks == 1 and abs(depth.error + 0.3) < 0.01
    assert vanish.relocks == 0 and abs(vanish.error) < 0.01 and vanish.rejected == 15
    # they do not break a run of depth frames: 3 depth, 4 vanishing, 2 depth frames outside still relock
    wo = WallOdometry(heading_rw=0.01, sigma=0.01, gate=0.05, relock=5)
    for k in range(50):
        wo.step(0.2 * k, (0.1 * k, 0.0, 0.0), 0.0)
    for k, relock in enumerate([True] * 3 + [False] * 4 + [True] * 2):
        wo.step(10.0 + 0.2 * k, (5.0 + 0.1 * k, 0.0, 0.0), -0.3, relock=relock)
    assert wo.relocks == 1
    # within the gate they correct the estimate
    wo = WallOdometry(heading_rw=0.01, sigma=0.01, gate=0.05, relock=5)
    wo.step(0.0, (0.0, 0.0, 0.0), 0.0)
    for k in range(1, 40):
        wo.step(0.2 * k, (0.1 * k, 0.0, 0.0), 0.03, relock=False)
    assert wo.used == 39 and abs(wo.error - 0.03) < 0.005


def test_the_builder_counts_vanishing_point_frames_and_keeps_them_from_relocking():
    from semloc.core import Detection

    b = MapBuilder(["chair", "table"], ["office"])
    for k in range(30):
        b.add_frame(0.2 * k, [Detection("chair", 0.9, position=(0.0, 0.0, 2.0))], (0.0, 0.0, 0.0), k,
                    wall=0.0 if k < 20 else 0.3, wall_source="depth" if k < 20 else "vanishing")
    b.flush()
    w = b.walls_summary()
    assert w["frames"] == 30 and w["frames_vanishing"] == 10
    assert w["odometry"]["relocks"] == 0 and w["odometry"]["frames_rejected"] == 10
    with pytest.raises(ValueError, match="wall_source"):
        b.add_frame(7.0, [], (0.0, 0.0, 0.0), 99, wall=0.0, wall_source="image")


def test_map_building_uses_the_wall_odometry_and_reports_it():
    """With walls on (the default), add_frame's poses are corrected; the summary counts the frames."""
    from semloc.core import Detection

    cfg = MappingConfig()
    assert cfg.walls and cfg.wall_odometry and cfg.wall_smooth
    b = MapBuilder(["chair", "table"], ["office"])
    for k in range(30):  # the odometry's yaw drifts 0.003 rad a frame while the walls stay put in the camera
        b.add_frame(0.2 * k, [Detection("chair", 0.9, position=(0.0, 0.0, 2.0))], (0.0, 0.0, 0.003 * k), k,
                    wall=0.0)
    b.flush()
    v = b.views[0]
    assert abs(v.pose[2]) < 0.02  # the corrected yaw: the drift taken out (0.045 in the middle of it)
    wo = b.walls_summary()["odometry"]
    assert wo["on"] and wo["frames_used"] == 29 and wo["relocks"] == 0


def test_the_wall_odometry_summary_of_merged_tours_counts_both():
    """A later tour merged in (MapBuilder.merge) brings its wall-odometry counts to the summary; they are kept
    apart from the builder's own per-tour filters (whose keys are its tours)."""
    from semloc.core import Detection

    def tour():
        b = MapBuilder(["chair", "table"], ["office"])
        for k in range(30):
            dets = [Detection("chair", 0.9, position=(0.0, 0.0, 2.0))] if k < 12 else \
                [Detection("table", 0.9, position=(0.0, 0.0, 2.0))] if k >= 18 else []
            b.add_frame(0.2 * k, dets, (0.0, 0.0, 1.5708 * (k >= 15)), k, wall=0.0)
        b.flush()
        return b

    a = tour()
    a.merge(tour())
    assert list(a.wall_odom) == [0]
    wo = a.walls_summary()["odometry"]
    assert wo["frames_used"] == 2 * tour().walls_summary()["odometry"]["frames_used"] > 0
