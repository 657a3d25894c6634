"""Run a node executable with the project's venv interpreter.

catkin's devel space runs node scripts through a relay whose shebang is the
``PYTHON_EXECUTABLE`` catkin was configured with (Debian's /usr/bin/python3),
which has neither the venv's packages (opencv-python-headless, scikit-learn,
zenoh, ...) nor semloc's dependencies at their pinned versions. Each node
script therefore calls :func:`ensure_venv` before importing anything heavy: if
a venv is found and is not the running interpreter, the process re-executes
itself with that venv's python (same argv, same environment), so ``rosrun``,
``roslaunch`` and systemd all get the same interpreter whatever PATH says.

The venv is ``$SEMLOC_PYTHON`` if set (an interpreter path; ``SEMLOC_PYTHON=``
empty disables the re-exec), else ``<repository>/.venv/bin/python`` next to
the source tree this module lives in, else — in a catkin install space, where
this module is a copy — the interpreter named in the file ``semloc_python``
beside it (written by ``catkin_make install``; CMake variable
``SEMLOC_PYTHON``, default the source tree's venv). Only the standard
library is used here.
"""
from __future__ import annotations

import os
import sys


def venv_python() -> str | None:
    """The interpreter the nodes should run with, or None to keep the current one."""
    env = os.environ.get("SEMLOC_PYTHON")
    if env is not None:
        return env or None
    here = os.path.realpath(os.path.dirname(__file__))  # <repo>/src/semloc/ros
    root = os.path.dirname(os.path.dirname(os.path.dirname(here)))
    cand = os.path.join(root, ".venv", "bin", "python")
    if os.path.exists(cand):
        return cand
    recorded = os.path.join(here, "semloc_python")  # an install space
    try:
        with open(recorded, encoding="utf-8") as fh:
            cand = fh.read().strip()
    except OSError:
        return None
    return cand or None


def ensure_venv() -> None:
    target = venv_python()
    if os.environ.pop("_SEMLOC_REEXEC", None) == "1" or not target:
        return
    target_prefix = os.path.realpath(os.path.dirname(os.path.dirname(target)))
    if os.path.realpath(sys.prefix) == target_prefix:
        return
    if not os.access(target, os.X_OK):
        sys.stderr.write(f"semloc: SEMLOC_PYTHON={target!r} is not an executable interpreter; "
                         f"running with {sys.executable}\n")
        return
    os.environ["_SEMLOC_REEXEC"] = "1"  # never loop, whatever sys.prefix says
    script = os.path.abspath(sys.argv[0])
    os.execv(target, [target, script] + sys.argv[1:])
