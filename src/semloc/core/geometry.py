"""Camera geometry: pixels with depth → camera optical frame → robot base → map (docs/model.md §17).

Frames (REP 103 / REP 105 conventions):

* **optical** (``camera_rgb_optical_frame``): x right, y down, z forward (along the optical axis).
* **base** (``base_link``): x forward, y left, z up; origin on the floor under the robot's centre.
* **world** (``map`` or ``odom``): x, y on the floor, z up; a robot pose is ``(x, y, yaw)`` with yaw
  counter-clockwise from the world x axis.

The camera is mounted on the base at :class:`CameraMount` ``(x, y, z, yaw)``: its optical axis is horizontal,
turned ``yaw`` from the base's x axis (no pitch or roll). The simulator's camera is 0.8 m above the floor, on
the robot's centre, looking forward (the defaults).

Intrinsics ``intr`` are anything with attributes ``fx, fy, cx, cy`` (e.g.
:class:`semloc.drivers.base.CameraIntrinsics`) or a sequence ``(fx, fy, cx, cy)``. Pure numpy; every function
takes arrays of points with any leading shape ``(..., 3)``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence, Union

import numpy as np

__all__ = ["CameraMount", "backproject", "base_to_optical", "base_to_world", "camera_to_world", "optical_to_base",
           "project", "world_to_base", "world_to_camera", "wrap_angle"]


@dataclass(frozen=True)
class CameraMount:
    """Where the camera sits on the robot base (m, rad): position of the optical centre in ``base_link`` and the
    optical axis' yaw from the base's x axis (horizontal axis, no pitch/roll)."""

    x: float = 0.0
    y: float = 0.0
    z: float = 0.8
    yaw: float = 0.0


Pose = Union[Sequence[float], np.ndarray]


def wrap_angle(a):
    """Angle(s) wrapped to [-π, π) — scalar or array, same shape."""
    w = (np.asarray(a, float) + math.pi) % (2 * math.pi) - math.pi
    return float(w) if np.ndim(w) == 0 else w


def _intr(intr):
    if hasattr(intr, "fx"):
        return float(intr.fx), float(intr.fy), float(intr.cx), float(intr.cy)
    fx, fy, cx, cy = intr
    return float(fx), float(fy), float(cx), float(cy)


def backproject(u, v, depth_m, intr) -> np.ndarray:
    """Pixel(s) (u column, v row) with depth along the optical axis ``depth_m`` (m) → points in the optical frame.

    ``u, v, depth_m``: broadcastable arrays of shape (...); returns (..., 3) ``[X, Y, Z]`` with Z = depth,
    X = (u − cx)·Z/fx, Y = (v − cy)·Z/fy."""
    fx, fy, cx, cy = _intr(intr)
    u, v, z = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float), np.asarray(depth_m, float))
    return np.stack([(u - cx) * z / fx, (v - cy) * z / fy, z], axis=-1)


def project(p_opt, intr) -> np.ndarray:
    """Points (..., 3) in the optical frame → pixels (..., 2) ``[u, v]`` (u = cx + fx·X/Z, v = cy + fy·Y/Z);
    NaN where Z ≤ 0 (behind the camera)."""
    fx, fy, cx, cy = _intr(intr)
    p = np.asarray(p_opt, float)
    z = p[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        zz = np.where(z > 0, z, np.nan)
        return np.stack([cx + fx * p[..., 0] / zz, cy + fy * p[..., 1] / zz], axis=-1)


def _rot2(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


def optical_to_base(p, mount: CameraMount = CameraMount()) -> np.ndarray:
    """Points (..., 3) optical → base_link (..., 3). The optical z (forward) is the camera's heading, optical x
    (right) is −y of the camera's horizontal frame, optical y (down) is −z."""
    p = np.asarray(p, float)
    cam = np.stack([p[..., 2], -p[..., 0], -p[..., 1]], axis=-1)  # camera body frame: x fwd, y left, z up
    xy = cam[..., :2] @ _rot2(mount.yaw).T
    return np.concatenate([xy + [mount.x, mount.y], cam[..., 2:3] + mount.z], axis=-1)


def base_to_optical(p, mount: CameraMount = CameraMount()) -> np.ndarray:
    """Inverse of :func:`optical_to_base`: points (..., 3) base_link → optical."""
    p = np.asarray(p, float)
    xy = (p[..., :2] - [mount.x, mount.y]) @ _rot2(mount.yaw)  # R^T applied row-wise
    z = p[..., 2] - mount.z
    return np.stack([-xy[..., 1], -z, xy[..., 0]], axis=-1)


def base_to_world(p, pose: Pose) -> np.ndarray:
    """Points (..., 3) in base_link → world, for the robot at ``pose = (x, y, yaw)``."""
    x, y, yaw = (float(v) for v in pose)
    p = np.asarray(p, float)
    return np.concatenate([p[..., :2] @ _rot2(yaw).T + [x, y], p[..., 2:3]], axis=-1)


def world_to_base(p, pose: Pose) -> np.ndarray:
    """Inverse of :func:`base_to_world`: points (..., 3) world → base_link."""
    x, y, yaw = (float(v) for v in pose)
    p = np.asarray(p, float)
    return np.concatenate([(p[..., :2] - [x, y]) @ _rot2(yaw), p[..., 2:3]], axis=-1)


def camera_to_world(p_opt, pose: Pose, mount: CameraMount = CameraMount()) -> np.ndarray:
    """Points (..., 3) in the optical frame → world (..., 3), robot at ``pose = (x, y, yaw)``."""
    return base_to_world(optical_to_base(p_opt, mount), pose)


def world_to_camera(p_world, pose: Pose, mount: CameraMount = CameraMount()) -> np.ndarray:
    """Points (..., 3) in the world → optical frame (..., 3), robot at ``pose``; inverse of
    :func:`camera_to_world`. With :func:`project` this gives a world point's pixel."""
    return base_to_optical(world_to_base(p_world, pose), mount)
