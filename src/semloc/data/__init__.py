"""Files shipped inside the package (package data), found relative to this module.

* ``worlds/``  the bundled maps (``uc3m``, ``building``); the repository's
  top-level ``worlds/`` is a link to this folder.
* ``robot/mobe.yaml``  the MOB-E base profile (``firmware_config/robot/mobe.yaml``
  links to it).
* ``models/``  the default trained recognizers.
"""
from __future__ import annotations

import os

__all__ = ["DATA_DIR", "models_dir", "profile_path", "world_names", "world_path"]

DATA_DIR = os.path.dirname(os.path.abspath(__file__))


def world_path(name: str) -> str:
    """The path of a bundled world by name (``"uc3m"``), or ``name`` itself if it is an existing file."""
    if os.path.isfile(name):
        return name
    path = os.path.join(DATA_DIR, "worlds", f"{name}.yaml")
    if not os.path.isfile(path):
        raise FileNotFoundError(f"no bundled world {name!r}; the bundled worlds are {', '.join(world_names())}")
    return path


def world_names() -> list[str]:
    return sorted(f[:-5] for f in os.listdir(os.path.join(DATA_DIR, "worlds")) if f.endswith(".yaml"))


def profile_path() -> str:
    """The shipped MOB-E base profile."""
    return os.path.join(DATA_DIR, "robot", "mobe.yaml")


def models_dir() -> str:
    """The shipped default models."""
    return os.path.join(DATA_DIR, "models")
