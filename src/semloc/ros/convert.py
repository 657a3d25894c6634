"""Conversions between semloc's Python objects and ROS messages.

No cv_bridge: a sensor_msgs/Image is a reshape of its data buffer. Every
``*_from_msg`` function checks what it reads and raises :class:`BadMessage`
with a message naming the offending field, so a node can log the message,
count it and drop it instead of dying or feeding NaN to the filter.
"""
from __future__ import annotations

import json
import math
from typing import Iterable, Mapping, Optional, Sequence

import numpy as np


class BadMessage(ValueError):
    """An incoming message whose content cannot be used; the text names the field."""


# --------------------------------------------------------------------------- time

def stamp_from_ns(stamp_ns: int):
    import rospy

    return rospy.Time(int(stamp_ns) // 1_000_000_000, int(stamp_ns) % 1_000_000_000)


def stamp_to_ns(stamp) -> int:
    return int(stamp.secs) * 1_000_000_000 + int(stamp.nsecs)


def _header(stamp, frame_id: str):
    from std_msgs.msg import Header

    return Header(stamp=stamp, frame_id=frame_id)


# -------------------------------------------------------------------------- images

_COLOR_ENCODINGS = {"rgb8": (3, False), "bgr8": (3, True)}


def image_to_msg(array: np.ndarray, stamp, frame_id: str, encoding: Optional[str] = None):
    """An H×W×3 uint8 RGB image (rgb8) or an H×W uint16 depth image in mm (16UC1)."""
    from sensor_msgs.msg import Image

    a = np.ascontiguousarray(array)
    if encoding is None:
        if a.ndim == 3 and a.shape[2] == 3 and a.dtype == np.uint8:
            encoding = "rgb8"
        elif a.ndim == 2 and a.dtype == np.uint16:
            encoding = "16UC1"
        else:
            raise ValueError(f"image_to_msg: no ROS encoding for an array of shape {a.shape} and dtype {a.dtype}")
    h, w = a.shape[:2]
    msg = Image(header=_header(stamp, frame_id), height=h, width=w, encoding=encoding,
                is_bigendian=0, step=a.strides[0])
    msg.data = a.tobytes()
    return msg


def _buffer(msg, dtype, channels: int) -> np.ndarray:
    itemsize = np.dtype(dtype).itemsize
    if msg.height == 0 or msg.width == 0:
        raise BadMessage(f"image is empty ({msg.width}x{msg.height})")
    row = msg.width * channels * itemsize
    if msg.step < row:
        raise BadMessage(f"image step {msg.step} is shorter than a row of {msg.width} {msg.encoding} pixels ({row} bytes)")
    data = msg.data if isinstance(msg.data, (bytes, bytearray)) else bytes(msg.data)
    if len(data) < msg.step * msg.height:
        raise BadMessage(f"image data has {len(data)} bytes, {msg.height} rows of step {msg.step} need {msg.step * msg.height}")
    flat = np.frombuffer(data, dtype=np.uint8, count=msg.step * msg.height).reshape(msg.height, msg.step)
    a = flat[:, :row].copy().view(dtype)
    if itemsize > 1:
        big = bool(msg.is_bigendian)
        if big != (np.little_endian is False):
            a = a.byteswap()
    return a.reshape(msg.height, msg.width, channels) if channels > 1 else a.reshape(msg.height, msg.width)


def color_from_msg(msg) -> np.ndarray:
    """H×W×3 uint8 RGB from an rgb8 or bgr8 image."""
    if msg.encoding not in _COLOR_ENCODINGS:
        raise BadMessage(f"colour image encoding {msg.encoding!r} is not one of {', '.join(_COLOR_ENCODINGS)}")
    _, swap = _COLOR_ENCODINGS[msg.encoding]
    a = _buffer(msg, np.uint8, 3)
    return np.ascontiguousarray(a[:, :, ::-1]) if swap else a


def depth_from_msg(msg) -> np.ndarray:
    """H×W uint16 depth in millimetres (0 = no reading) from 16UC1 (mm) or 32FC1 (m)."""
    if msg.encoding in ("16UC1", "mono16"):
        return _buffer(msg, np.uint16, 1)
    if msg.encoding == "32FC1":
        m = _buffer(msg, np.float32, 1)
        mm = np.where(np.isfinite(m) & (m > 0), np.round(m * 1000.0), 0.0)
        return np.clip(mm, 0, 65535).astype(np.uint16)
    raise BadMessage(f"depth image encoding {msg.encoding!r} is not 16UC1 (mm) or 32FC1 (m)")


def camera_info_msg(intrinsics, stamp, frame_id: str):
    from sensor_msgs.msg import CameraInfo

    k = intrinsics
    msg = CameraInfo(header=_header(stamp, frame_id), width=k.width, height=k.height)
    msg.distortion_model = "plumb_bob"
    msg.D = [0.0] * 5
    msg.K = [k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0]
    msg.R = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    msg.P = [k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    return msg


def intrinsics_from_msg(msg):
    from semloc.drivers.base import CameraIntrinsics

    K = list(msg.K)
    if len(K) != 9 or not all(math.isfinite(v) for v in K) or K[0] <= 0 or K[4] <= 0:
        raise BadMessage(f"camera_info K={K} is not a valid pinhole matrix")
    if msg.width <= 0 or msg.height <= 0:
        raise BadMessage(f"camera_info size {msg.width}x{msg.height} is empty")
    return CameraIntrinsics(int(msg.width), int(msg.height), float(K[0]), float(K[4]), float(K[2]), float(K[5]))


# ------------------------------------------------------------------------ odometry

def odometry_msg(heading: float, stamp, frame_id: str = "odom", child_frame_id: str = "base_link"):
    """nav_msgs/Odometry carrying only the heading (yaw about z, radians)."""
    from nav_msgs.msg import Odometry

    msg = Odometry(header=_header(stamp, frame_id), child_frame_id=child_frame_id)
    msg.pose.pose.orientation.z = math.sin(heading / 2.0)
    msg.pose.pose.orientation.w = math.cos(heading / 2.0)
    return msg


def heading_from_odometry(msg) -> float:
    """Yaw (radians) of an Odometry's orientation quaternion."""
    q = msg.pose.pose.orientation
    vals = (q.x, q.y, q.z, q.w)
    if not all(math.isfinite(v) for v in vals) or sum(v * v for v in vals) < 1e-12:
        raise BadMessage(f"odometry orientation {vals} is not a valid quaternion")
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


# ---------------------------------------------------------------------- detections

def detections_to_msg(detections: Iterable, stamp, frame_id: str, class_names: Sequence[str] = ()):
    """semloc.core.Detection list -> semloc/DetectionArray.

    ``class_probs`` is filled (aligned with ``class_names``) for detections
    that carry a probability vector.
    """
    from semloc.msg import Detection, DetectionArray

    names = list(class_names)
    out = DetectionArray(header=_header(stamp, frame_id), class_names=names)
    for d in detections:
        m = Detection(class_name=str(d.cls), probability=float(d.p))
        probs = getattr(d, "probs", None)
        if probs and names:
            m.class_probs = [float(probs.get(c, 0.0)) for c in names]
        bbox = getattr(d, "bbox", None)
        if bbox is not None:
            x, y, w, h = (int(round(v)) for v in bbox)
            m.bbox.x_offset, m.bbox.y_offset = max(x, 0), max(y, 0)
            m.bbox.width, m.bbox.height = max(w, 0), max(h, 0)
        pos = getattr(d, "position", None)
        if pos is not None:
            m.position.x, m.position.y, m.position.z = (float(v) for v in pos)
            m.has_position = True
        out.detections.append(m)
    return out


def detections_from_msg(msg, vocabulary: Sequence[str], unknown_class: str = "drop"):
    """semloc/DetectionArray -> list of semloc.core.Detection (checked by ``Detection.checked``).

    vocabulary: the map's object classes. A detection whose class is not in
    it makes the whole message bad (``unknown_class="drop"``) or is skipped
    (``"ignore"``, for detectors with a larger vocabulary than the map).
    Probability vectors keep only the vocabulary's classes; an all-zero one
    makes the message bad.
    """
    from semloc.core.detection import Detection, ProbabilityError

    vocab = list(vocabulary)
    names = list(msg.class_names)
    if len(set(names)) != len(names):
        raise BadMessage(f"class_names has duplicates: {names}")
    out = []
    for n, d in enumerate(msg.detections):
        where = f"detections[{n}]"
        probs = None
        if len(d.class_probs):
            if len(d.class_probs) != len(names):
                raise BadMessage(f"{where}.class_probs has {len(d.class_probs)} values for {len(names)} class_names")
            probs = dict(zip(names, (float(v) for v in d.class_probs)))
        bbox = None
        if d.bbox.width > 0 and d.bbox.height > 0:
            bbox = (int(d.bbox.x_offset), int(d.bbox.y_offset), int(d.bbox.width), int(d.bbox.height))
        position = (float(d.position.x), float(d.position.y), float(d.position.z)) if d.has_position else None
        try:
            det = Detection(cls=d.class_name, p=float(d.probability), probs=probs, bbox=bbox, position=position,
                            source="topic").checked(vocab, where, unknown=unknown_class.replace("drop", "error"))
        except ProbabilityError as exc:
            raise BadMessage(str(exc)) from None
        if det is not None:
            out.append(det)
    return out


# -------------------------------------------------------------------------- scenes

def scene_to_msg(scene_names: Sequence[str], p0, posterior, stamp, frame_id: str):
    from semloc.msg import SceneEstimate

    msg = SceneEstimate(header=_header(stamp, frame_id), scene_names=list(scene_names))
    msg.p0 = [float(v) for v in (p0 if p0 is not None else [])]
    msg.posterior = [float(v) for v in (posterior if posterior is not None else [])]
    return msg


def scene_from_msg(msg, scene_names: Sequence[str]) -> Optional[np.ndarray]:
    """P(ξ | O) in the map's scene order (None for an empty estimate).

    The message may list the scenes in any order but must name every scene of
    the map and no other; ``posterior`` falls back to ``p0`` when empty.
    """
    vec = list(msg.posterior) if len(msg.posterior) else list(msg.p0)
    if not vec and not len(msg.scene_names):
        return None
    names = list(msg.scene_names)
    if len(vec) != len(names):
        raise BadMessage(f"scene estimate has {len(vec)} probabilities for {len(names)} scene_names")
    if sorted(names) != sorted(scene_names):
        raise BadMessage(f"scene_names {names} are not the map's scenes {list(scene_names)}")
    from semloc.core.detection import ProbabilityError, check_distribution

    try:
        return check_distribution(dict(zip(names, (float(v) for v in vec))), list(scene_names), "scene posterior",
                                  require_sum=False)
    except ProbabilityError as exc:
        raise BadMessage(str(exc)) from None


# ---------------------------------------------------------------- filter outputs

def distribution_msg(level: str, semantic: bool, ids: Sequence, probabilities, stamp, frame_id: str):
    from semloc.msg import Distribution

    return Distribution(header=_header(stamp, frame_id), level=level, semantic=bool(semantic),
                        ids=[str(i) for i in ids], probabilities=[float(p) for p in probabilities])


def pose_msg(pose, stamp, frame_id: str, step: int = -1):
    """semloc.pipeline's SemanticPose dataclass -> semloc/SemanticPose."""
    from semloc.msg import SemanticPose

    def s(v):
        return "" if v is None else str(v)

    return SemanticPose(header=_header(stamp, frame_id), node=s(pose.node_id), supernode=s(pose.supernode_id),
                        scene_label=s(pose.scene_label), p_node=float(pose.p_node),
                        p_supernode=float(pose.p_supernode), entropy=float(pose.entropy),
                        tie=bool(pose.tie), lost=bool(pose.lost), step=int(step))


def pose_from_msg(msg):
    """semloc/SemanticPose -> semloc.pipeline's SemanticPose (what the Zenoh bridge publishes)."""
    from semloc.pipeline import SemanticPose

    vals = (msg.p_node, msg.p_supernode, msg.entropy)
    if not all(math.isfinite(v) for v in vals) or not (0 <= msg.p_node <= 1 and 0 <= msg.p_supernode <= 1):
        raise BadMessage(f"semantic pose probabilities {vals[:2]} / entropy {vals[2]} are not valid")
    return SemanticPose(node_id=msg.node, supernode_id=msg.supernode, scene_label=msg.scene_label or None,
                        p_node=float(msg.p_node), p_supernode=float(msg.p_supernode), entropy=float(msg.entropy),
                        tie=bool(msg.tie), lost=bool(msg.lost), step_index=int(msg.step))


def truth_msg(truth: Mapping, stamp) -> "object":
    """Ground truth of a labelled recording as std_msgs/String JSON, keyed by the image stamp."""
    from std_msgs.msg import String

    doc = dict(truth)
    if "stamp_ns" in doc:
        doc["recorded_stamp_ns"] = doc["stamp_ns"]
    doc["stamp_ns"] = stamp_to_ns(stamp)
    return String(data=json.dumps(doc, default=str))


# ------------------------------------------------------------ metric pose, tf
def pose_cov_msg(pose, stamp, frame_id: str):
    """A SemanticPose with a metric pose (docs/model.md §15) -> geometry_msgs/PoseWithCovarianceStamped.

    Covariance row-major over (x, y, z, roll, pitch, yaw), as AMCL's: x/y from
    the pose, yaw's variance at [35], the rest 0. An unknown yaw (None) is
    sent as 0 with the variance of a uniform angle."""
    from geometry_msgs.msg import PoseWithCovarianceStamped

    from semloc.ros.frames import quaternion_from_yaw

    msg = PoseWithCovarianceStamped(header=_header(stamp, frame_id))
    p = msg.pose.pose
    p.position.x, p.position.y = (float(v) for v in pose.position)
    q = quaternion_from_yaw(pose.yaw if pose.yaw is not None else 0.0)
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = q
    cov = [0.0] * 36
    (sxx, sxy), (syx, syy) = pose.covariance
    cov[0], cov[1], cov[6], cov[7] = float(sxx), float(sxy), float(syx), float(syy)
    cov[35] = float(pose.yaw_variance)
    msg.pose.covariance = cov
    return msg


def initialpose_from_msg(msg):
    """geometry_msgs/PoseWithCovarianceStamped (RViz's "2D Pose Estimate") -> ((x, y), 2x2 covariance, yaw)."""
    from semloc.ros.frames import yaw_from_quaternion

    p = msg.pose.pose
    xy = (float(p.position.x), float(p.position.y))
    q = (p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w)
    cov = list(msg.pose.covariance)
    vals = list(xy) + list(q) + cov
    if not all(math.isfinite(v) for v in vals):
        raise BadMessage(f"initial pose {xy} / orientation {q} / covariance has a non-finite value")
    if len(cov) != 36:
        raise BadMessage(f"initial pose covariance has {len(cov)} values, not 36")
    yaw = yaw_from_quaternion(*q) if sum(v * v for v in q) > 1e-12 else None
    return xy, np.array([[cov[0], cov[1]], [cov[6], cov[7]]]), yaw


def transform_msg(T, parent: str, child: str, stamp):
    """A 4x4 rigid transform (parent -> child) as geometry_msgs/TransformStamped."""
    from geometry_msgs.msg import TransformStamped

    from semloc.ros.frames import translation_quaternion

    (x, y, z), (qx, qy, qz, qw) = translation_quaternion(T)
    msg = TransformStamped(header=_header(stamp, parent), child_frame_id=child)
    t, r = msg.transform.translation, msg.transform.rotation
    t.x, t.y, t.z = x, y, z
    r.x, r.y, r.z, r.w = qx, qy, qz, qw
    return msg


def matrix_from_transform(msg):
    """geometry_msgs/TransformStamped -> 4x4 matrix."""
    from semloc.ros.frames import matrix

    t, r = msg.transform.translation, msg.transform.rotation
    return matrix((t.x, t.y, t.z), (r.x, r.y, r.z, r.w))


def odometry_transform_msg(odom_msg):
    """The odom -> base transform that a nav_msgs/Odometry message describes."""
    from geometry_msgs.msg import TransformStamped

    msg = TransformStamped(header=odom_msg.header, child_frame_id=odom_msg.child_frame_id)
    p = odom_msg.pose.pose
    msg.transform.translation.x, msg.transform.translation.y, msg.transform.translation.z = (
        p.position.x, p.position.y, p.position.z)
    msg.transform.rotation = p.orientation
    return msg


# ----------------------------------------------------------------- evidence
def evidence_from_msg(msg) -> tuple:
    """semloc/Evidence -> (level, ids or None, likelihoods, default); the pipeline checks them
    against the map (docs/model.md §13)."""
    level = msg.level.strip()
    if not level:
        raise BadMessage("evidence level is empty (node, supernode, a level name of the map, or its index)")
    ids = [str(i) for i in msg.ids] or None
    lik = [float(v) for v in msg.likelihoods]
    if ids is not None and len(ids) != len(lik):
        raise BadMessage(f"evidence has {len(lik)} likelihoods for {len(ids)} ids")
    return level, ids, lik, float(msg.default_likelihood)
