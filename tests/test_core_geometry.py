"""Camera geometry of docs/model.md §17: round trips and known points."""
import math

import numpy as np
import pytest

from semloc.core.geometry import (CameraMount, backproject, base_to_optical, base_to_world, camera_to_world,
                                  optical_to_base, project, world_to_base, world_to_camera, wrap_angle)

INTR = (285.15, 285.15, 159.5, 119.5)  # Xtion at QVGA


def test_backproject_centre_pixel_is_on_the_optical_axis():
    p = backproject(159.5, 119.5, 2.0, INTR)
    np.testing.assert_allclose(p, [0.0, 0.0, 2.0])
    # a pixel right of centre is at +x (right), below centre at +y (down)
    q = backproject(159.5 + 285.15, 119.5 + 285.15 / 2, 2.0, INTR)
    np.testing.assert_allclose(q, [2.0, 1.0, 2.0])


def test_backproject_shapes_broadcast():
    u, v = np.meshgrid(np.arange(4.0), np.arange(3.0))
    p = backproject(u, v, np.full((3, 4), 1.5), INTR)
    assert p.shape == (3, 4, 3)
    np.testing.assert_allclose(p[..., 2], 1.5)


def test_project_inverts_backproject_and_rejects_points_behind():
    rng = np.random.default_rng(0)
    u, v, z = rng.uniform(0, 320, 50), rng.uniform(0, 240, 50), rng.uniform(0.5, 8, 50)
    uv = project(backproject(u, v, z, INTR), INTR)
    np.testing.assert_allclose(uv, np.stack([u, v], -1), atol=1e-9)
    assert np.isnan(project([0.0, 0.0, -1.0], INTR)).all()


def test_known_point_camera_to_world():
    # robot at (2, 1) facing +y (yaw 90°), camera 0.8 m up: a point 3 m ahead on the axis, 0.8 m below the
    # camera (on the floor) and 0.5 m to the right of the image is at world (2 + 0.5, 1 + 3, 0)
    p = camera_to_world([0.5, 0.8, 3.0], (2.0, 1.0, math.pi / 2), CameraMount())
    np.testing.assert_allclose(p, [2.5, 4.0, 0.0], atol=1e-12)
    # the optical axis at the camera's height is base +x
    np.testing.assert_allclose(optical_to_base([0, 0, 1.0]), [1.0, 0.0, 0.8])


def test_mount_offset_and_yaw():
    m = CameraMount(x=0.2, y=-0.1, z=1.0, yaw=math.pi / 2)  # looking left
    np.testing.assert_allclose(optical_to_base([0, 0, 2.0], m), [0.2, 1.9, 1.0], atol=1e-12)


@pytest.mark.parametrize("mount", [CameraMount(), CameraMount(0.15, 0.05, 1.1, -0.4)])
def test_round_trips(mount):
    rng = np.random.default_rng(1)
    p = rng.normal(size=(7, 5, 3)) * 3
    pose = (1.3, -2.0, 2.8)
    np.testing.assert_allclose(base_to_optical(optical_to_base(p, mount), mount), p, atol=1e-12)
    np.testing.assert_allclose(world_to_base(base_to_world(p, pose), pose), p, atol=1e-12)
    np.testing.assert_allclose(world_to_camera(camera_to_world(p, pose, mount), pose, mount), p, atol=1e-12)
    assert camera_to_world(p, pose, mount).shape == p.shape


def test_wrap_angle():
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_angle(0.25) == pytest.approx(0.25)
    a = wrap_angle(np.array([-7.0, 7.0, math.pi]))
    assert a.shape == (3,) and (a >= -math.pi).all() and (a < math.pi).all()
    np.testing.assert_allclose(np.cos(a), np.cos([-7.0, 7.0, math.pi]))
