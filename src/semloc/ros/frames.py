"""tf bookkeeping for the nodes: transforms as 4×4 matrices, and AMCL's map → odom.

    map→odom = T(map→base at the step) · T(odom→base at the step's stamp)⁻¹

so that map→odom · odom→base = map→base at the step, and the odometry carries
the pose between steps. Only numpy; the messages are built by the callers.
"""
from __future__ import annotations

import math
from typing import Optional

import numpy as np


def quaternion_from_yaw(yaw: float) -> tuple:
    """(x, y, z, w) of a rotation by ``yaw`` about z."""
    return (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def matrix(translation, quaternion) -> np.ndarray:
    """The 4×4 homogeneous matrix of a translation (x, y, z) and a unit quaternion (x, y, z, w)."""
    x, y, z, w = (float(v) for v in quaternion)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not math.isfinite(n) or n < 1e-12:
        raise ValueError(f"quaternion {tuple(quaternion)} is not a rotation")
    x, y, z, w = x / n, y / n, z / n, w / n
    T = np.eye(4)
    T[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                 [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                 [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    T[:3, 3] = [float(v) for v in translation]
    return T


def planar(x: float, y: float, yaw: float) -> np.ndarray:
    return matrix((x, y, 0.0), quaternion_from_yaw(yaw))


def translation_quaternion(T: np.ndarray) -> tuple:
    """((x, y, z), (qx, qy, qz, qw)) of a 4×4 rigid transform."""
    R = T[:3, :3]
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = ((R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s)
    else:
        i = int(np.argmax([R[0, 0], R[1, 1], R[2, 2]]))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(max(1.0 + R[i, i] - R[j, j] - R[k, k], 1e-300))
        v = [0.0, 0.0, 0.0]
        v[i] = 0.25 * s
        v[j] = (R[j, i] + R[i, j]) / s
        v[k] = (R[k, i] + R[i, k]) / s
        q = (v[0], v[1], v[2], (R[k, j] - R[j, k]) / s)
    return tuple(float(c) for c in T[:3, 3]), tuple(float(c) for c in q)


def map_to_odom(x: float, y: float, yaw: Optional[float], odom_base: np.ndarray) -> np.ndarray:
    """AMCL's map → odom from the pose of base in map (x, y, yaw) and odom → base at the same time.

    ``yaw`` None (no node with a heading, docs/model.md §15): the base keeps
    its odometry heading, i.e. map and odom are taken as aligned in rotation."""
    if yaw is None:
        yaw = yaw_from_quaternion(*translation_quaternion(odom_base)[1])
    return planar(x, y, yaw) @ np.linalg.inv(odom_base)
