import os
import signal
import sys

import pytest

# A suite started as a background job (`make test &`, nohup) inherits SIGINT ignored, and so would every
# program a test starts: the tests that interrupt one (Ctrl-C's SIGINT, expecting a clean stop) need the
# default. A Python handler here becomes the default disposition in the programs the tests exec.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
WORLDS = os.path.join(ROOT, "worlds")


@pytest.fixture
def uc3m_path():
    return os.path.join(WORLDS, "uc3m.yaml")


@pytest.fixture
def building_path():
    return os.path.join(WORLDS, "building.yaml")


@pytest.fixture
def semloc_cmd():
    """The installed `semloc` command (the venv's console script)."""
    exe = os.path.join(os.path.dirname(sys.executable), "semloc")
    return [exe] if os.path.exists(exe) else [sys.executable, "-m", "semloc"]


try:  # the real-roscore fixture shared by every tests/test_ros_*.py (one roscore per session)
    import rosgraph  # noqa: F401

    from ros_fixtures import ros  # noqa: F401
except ImportError:  # no ROS on this machine: the ROS tests skip themselves
    pass


def load_script(name: str):
    """scripts/<name>.py imported as a module (the scripts are commands, not package modules)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(name, os.path.join(ROOT, "scripts", f"{name}.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod
