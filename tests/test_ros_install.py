"""``catkin_make install`` gives an install space from which ``roslaunch semloc replay.launch``
runs (issue #14): built into a temporary workspace in an environment with only Debian's ROS,
launched with only that install space sourced, on a roscore of our own."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

from ros_fixtures import ROOT, UC3M, Collector, _describe, _node_procs, _wait  # noqa: F401
from semloc.util import stop_process_group

pytestmark = [pytest.mark.ros, pytest.mark.slow]
pytest.importorskip("semloc.msg", reason="catkin devel space not on PYTHONPATH (source scripts/semloc_env.sh)")

ROS_ENV = "for f in /etc/catkin/profile.d/*.sh; do . \"$f\"; done"


def clean_env(**extra) -> dict:
    """Debian's ROS and nothing of this checkout: no devel space, no venv on PATH."""
    env = {k: os.environ[k] for k in ("HOME", "LANG", "TERM") if k in os.environ}
    env["PATH"] = "/usr/local/bin:/usr/bin:/bin"
    env.update(extra)
    return env


@pytest.fixture(scope="module")
def install_space(tmp_path_factory):
    ws = tmp_path_factory.mktemp("ws")
    (ws / "src").mkdir()
    os.symlink(ROOT, ws / "src" / "semloc")
    cmd = f"{ROS_ENV}; catkin_make install -DPYTHON_EXECUTABLE=/usr/bin/python3 -DCATKIN_ENABLE_TESTING=OFF"
    out = subprocess.run(["bash", "-c", cmd], cwd=ws, env=clean_env(), capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, (out.stdout + out.stderr)[-4000:]
    inst = ws / "install"
    for f in ("lib/semloc/localization_node", "share/semloc/launch/replay.launch", "share/semloc/worlds/uc3m.yaml",
              "share/semloc/rviz/semloc.rviz", "share/semloc/firmware_config/robot/mobe.yaml",
              "lib/python3/dist-packages/semloc/cfg/ModelParamsConfig.py",
              "lib/python3/dist-packages/semloc/msg/_SemanticPose.py",
              "lib/python3/dist-packages/semloc/data/models/objects.slm"):
        assert (inst / f).exists(), f"not installed: {f}"
    assert not (inst / "share/semloc/firmware_config/robot/mobe.yaml").is_symlink()
    return inst


def test_replay_launch_runs_from_the_install_space(ros, install_space, tmp_path):
    from semloc.msg import SemanticPose

    rec = tmp_path / "rec.mcap"
    semloc = os.path.join(os.path.dirname(sys.executable), "semloc")
    out = subprocess.run([semloc, "simulate", "--world", UC3M, "--seed", "3", "--duration", "12", "--fps", "10",
                          "--out", str(rec)], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    env = clean_env(ROS_MASTER_URI=ros["uri"], ROS_IP="127.0.0.1", ROS_LOG_DIR=str(tmp_path / "log"),
                    ROS_HOME=str(tmp_path / "home"), PYTHONUNBUFFERED="1", PWD=str(tmp_path))
    cmd = f"{ROS_ENV}; . {install_space}/setup.bash; exec roslaunch semloc replay.launch recording:=rec.mcap robot:=tinst"
    log = open(tmp_path / "roslaunch.log", "w")
    before = set(_node_procs(ros["uri"]))
    poses = Collector("/tinst/semantic_pose", SemanticPose)
    proc = subprocess.Popen(["bash", "-c", cmd], cwd=tmp_path, env=env, stdout=log, stderr=subprocess.STDOUT,
                            stdin=subprocess.DEVNULL, start_new_session=True)
    try:
        _wait(lambda: len(poses.snapshot()) >= 3 or proc.poll() is not None, 120, "poses from the install space", 0.5)
        text = open(log.name).read()
        assert proc.poll() is None, text[-3000:]
        assert str(install_space / "share/semloc/worlds/uc3m.yaml") in text  # $(find semloc) is the install space
        cmdlines = [open(f"/proc/{p}/cmdline", "rb").read().decode(errors="replace")
                    for p in set(_node_procs(ros["uri"])) - before if os.path.exists(f"/proc/{p}")]
        assert any(str(install_space / "lib/semloc/localization_node") in c for c in cmdlines), cmdlines
    finally:
        poses.close()
        stop_process_group(proc)
        log.close()
    left = set(_node_procs(ros["uri"])) - before
    assert not left, f"processes of the installed replay.launch survived: {_describe(left)}"
