"""Robot motion profile (firmware_config/robot/*.yaml) and velocity clamping.

Shared by the bridge (the authority: it clamps every command before it
reaches ``cmd_vel``) and by ``semloc teleop`` (which clamps too, so that the
operator sees what the robot will do).
"""
from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Optional

PROFILE_ENV = "SEMLOC_ROBOT_PROFILE"
from semloc.data import profile_path as _shipped_profile

_REPO_PROFILE = Path(_shipped_profile())


@dataclass(frozen=True)
class Profile:
    """Speed and acceleration limits (m/s, rad/s, m/s^2, rad/s^2) and the deadman timeout (s)."""

    name: str = "MOB-E"
    drive: str = "differential"
    max_linear: float = 0.5
    max_angular: float = 1.5
    max_linear_accel: float = 0.8
    max_angular_accel: float = 2.5
    deadman_timeout: float = 0.5

    def as_dict(self) -> dict:
        return asdict(self)


def default_profile_path() -> Optional[Path]:
    """$SEMLOC_ROBOT_PROFILE, else the shipped MOB-E profile (package data, linked from firmware_config/robot/mobe.yaml)."""
    env = os.environ.get(PROFILE_ENV)
    if env:
        return Path(env)
    return _REPO_PROFILE if _REPO_PROFILE.is_file() else None


def load_profile(path=None) -> Profile:
    """Load a profile YAML; ``None`` means :func:`default_profile_path` (or the built-in MOB-E values)."""
    from semloc.core.maps import MapError, load_yaml_document, read_yaml_text
    from semloc.util import short_repr

    if path is None:
        path = default_profile_path()
        if path is None:
            return Profile()
    path = Path(path)
    try:  # the bounded YAML reader of map files: size, UTF-8, nesting and aliases checked
        data = load_yaml_document(read_yaml_text(path, "robot profile", limit=1 << 20), str(path))
    except MapError as exc:
        raise ValueError(f"robot profile {exc}") from None
    if not isinstance(data, dict):
        raise ValueError(f"robot profile {path}: expected a mapping of limits")
    fields = Profile.__dataclass_fields__
    unknown = sorted(map(short_repr, set(data) - set(fields)))
    if unknown:
        raise ValueError(f"robot profile {path}: unknown key(s) {', '.join(unknown)[:300]}")
    kw = {}
    for key, value in data.items():
        if key in ("name", "drive"):
            if not isinstance(value, (str, int)) or isinstance(value, bool):
                raise ValueError(f"robot profile {path}: {key} must be a name")
            kw[key] = str(value)
            continue
        try:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise TypeError(value)  # "0.5" and true are not numbers
            v = float(value)
        except (TypeError, ValueError, OverflowError):
            raise ValueError(f"robot profile {path}: {key} = {short_repr(value)} is not a number") from None
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"robot profile {path}: {key} = {short_repr(value)} must be a positive number")
        kw[key] = v
    return Profile(**kw)


def _clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


class VelocityLimiter:
    """Clamps (linear_x, angular_z) to the profile's speed limits and, against the
    previous output, to its acceleration limits over the elapsed time.

    ``dt`` is capped at ``max_dt`` so that the first command after a pause
    cannot jump straight to full speed. :meth:`stop` resets to zero at once
    (the deadman is not acceleration-limited).
    """

    def __init__(self, profile: Profile, max_dt: float = 0.1):
        self.profile = profile
        self.max_dt = max_dt
        self.v = 0.0
        self.w = 0.0
        self._t: Optional[float] = None

    def __call__(self, v: float, w: float, now: float) -> tuple:
        p = self.profile
        v = _clamp(float(v), -p.max_linear, p.max_linear)
        w = _clamp(float(w), -p.max_angular, p.max_angular)
        dt = self.max_dt if self._t is None else _clamp(now - self._t, 0.0, self.max_dt)
        self.v = _clamp(v, self.v - p.max_linear_accel * dt, self.v + p.max_linear_accel * dt)
        self.w = _clamp(w, self.w - p.max_angular_accel * dt, self.w + p.max_angular_accel * dt)
        self._t = now
        return self.v, self.w

    def stop(self, now: Optional[float] = None):
        self.v = self.w = 0.0
        self._t = now
