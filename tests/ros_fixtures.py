"""Shared by the real-roscore tests: a roscore of our own on a free loopback port
(module-scoped fixture ``ros``), roslaunch processes stopped like Ctrl-C, topic
collectors, and the checks that no process of ours is left behind."""
from __future__ import annotations

import os
import subprocess
import threading
import time

import pytest

from semloc.util import free_port, stop_process_group

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
UC3M = os.path.join(ROOT, "worlds", "uc3m.yaml")


def _procs_with(uri: str) -> list[int]:
    """Processes (other than this one) whose environment names our master."""
    key = f"ROS_MASTER_URI={uri}".encode()
    out = []
    for pid in os.listdir("/proc"):
        if not pid.isdigit() or int(pid) == os.getpid():
            continue
        try:
            with open(f"/proc/{pid}/environ", "rb") as f:
                if key in f.read().split(b"\0"):
                    with open(f"/proc/{pid}/stat") as st:
                        if st.read().split(") ", 1)[1].startswith("Z"):
                            continue  # a zombie already exited
                    out.append(int(pid))
        except OSError:
            pass
    return out


def _wait(cond, timeout: float, what: str, step: float = 0.05):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        v = cond()
        if v:
            return v
        time.sleep(step)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


class Launch:
    """A roslaunch process of ours (its own session), stopped with SIGINT like a user's Ctrl-C."""

    def __init__(self, env, log_dir, *args, cwd=None):
        self.log = open(os.path.join(log_dir, f"roslaunch-{args[1] if len(args) > 1 else 'x'}-{time.time():.0f}.log"), "w")
        if cwd is not None:  # as a shell in that directory would start it
            env = dict(env, PWD=str(cwd))
        self.proc = subprocess.Popen(["roslaunch", *args], env=env, stdout=self.log, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, start_new_session=True, cwd=cwd)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def output(self) -> str:
        self.log.flush()
        with open(self.log.name) as f:
            return f.read()

    def stop(self):
        stop_process_group(self.proc)
        self.log.close()


@pytest.fixture(scope="session")
def ros(tmp_path_factory):
    """roscore on a free loopback port; this process is a rospy node on it. One for the whole
    session (tests/conftest.py): rospy.init_node can be called once per process, and rospy is
    dead after its shutdown."""
    import rosgraph
    import rospy

    tmp = tmp_path_factory.mktemp("ros")
    port = free_port()
    uri = f"http://127.0.0.1:{port}"
    env = dict(os.environ, ROS_MASTER_URI=uri, ROS_IP="127.0.0.1", ROS_LOG_DIR=str(tmp / "log"),
               ROS_HOME=str(tmp / "home"), PYTHONUNBUFFERED="1")
    env.pop("ROS_HOSTNAME", None)
    core_log = open(tmp / "roscore.log", "w")
    core = subprocess.Popen(["roscore", "-p", str(port)], env=env, stdout=core_log, stderr=subprocess.STDOUT,
                            stdin=subprocess.DEVNULL, start_new_session=True)
    master = rosgraph.Master("/semloc_test", master_uri=uri)

    def up():
        try:
            master.getPid()
            return True
        except Exception:
            return False

    saved = {k: os.environ.get(k) for k in ("ROS_MASTER_URI", "ROS_IP", "ROS_HOSTNAME")}
    try:
        _wait(up, 30, "roscore")
        os.environ.update(ROS_MASTER_URI=uri, ROS_IP="127.0.0.1")
        os.environ.pop("ROS_HOSTNAME", None)
        rospy.init_node("semloc_test", anonymous=True, disable_signals=True)
        yield {"env": env, "uri": uri, "tmp": tmp, "master": master}
    finally:
        rospy.signal_shutdown("tests done")
        stop_process_group(core)
        core_log.close()
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        left = _wait(lambda: not _procs_with(uri) or None, 20, "every ROS process to exit") if _procs_with(uri) else True
        assert left and not _procs_with(uri)


class Collector:
    def __init__(self, topic, cls):
        import rospy

        self.msgs = []
        self.lock = threading.Lock()
        self.sub = rospy.Subscriber(topic, cls, self._cb, queue_size=1000)

    def _cb(self, m):
        import rospy

        with self.lock:
            self.msgs.append((rospy.get_time(), m))

    def snapshot(self):
        with self.lock:
            return list(self.msgs)

    def close(self):
        self.sub.unregister()


def _nodes(ros):
    try:
        import rosnode

        return set(rosnode.get_node_names())
    except Exception:
        return set()


def _node_procs(uri):
    """Our processes on the master other than roscore's own (rosmaster, rosout)."""
    out = []
    for pid in _procs_with(uri):
        try:
            cmd = open(f"/proc/{pid}/cmdline", "rb").read()
        except OSError:
            continue
        if not any(k in cmd for k in (b"rosmaster", b"rosout", b"roscore")):
            out.append(pid)
    return out


def _describe(pids):
    out = []
    for pid in pids:
        try:
            out.append(f"{pid}: " + open(f"/proc/{pid}/cmdline", "rb").read().replace(b"\0", b" ").decode()[:200])
        except OSError:
            out.append(f"{pid}: (gone)")
    return "; ".join(out)


def _stamp(i):
    import rospy

    return rospy.Time(1_000 + i // 30, (i % 30) * 33_000_000)


def _detections(i, cls, p=0.9, probs=None, names=()):
    from semloc.msg import Detection, DetectionArray

    m = DetectionArray(class_names=list(names))
    m.header.stamp, m.header.frame_id = _stamp(i), "camera_rgb_optical_frame"
    if cls is not None:
        m.detections.append(Detection(class_name=cls, probability=p, class_probs=list(probs or [])))
    return m


def positioned_map(src: str, dst) -> str:
    """``src`` with node positions (docs/model.md §15): as it is when it has them, else its rooms
    8 m apart along x with their nodes on a 2.5 m circle. Written to ``dst``; returns its path."""
    import math
    from dataclasses import replace

    from semloc.core import load_map, save_map

    w = load_map(src)
    if w.positions() is None:
        pos = {}
        for m in range(w.M):
            members = [i for i in range(w.N) if w.node_supernode[i] == m]
            for k, i in enumerate(members):
                a = 2 * math.pi * k / len(members)
                pos[i] = (round(8.0 * m + 2.5 * math.cos(a), 3), round(2.5 * math.sin(a), 3))
        w = replace(w, nodes=[replace(n, position=pos[i]) for i, n in enumerate(w.nodes)])
    save_map(w, str(dst))
    return str(dst)


def resolve(robot_ns: str, node: str, name: str) -> str:
    """A name of a node's INTERFACE (docs/ros.md) as the graph has it."""
    if name.startswith("~"):
        return node + "/" + name[1:]
    if name.startswith("/"):
        return name
    return robot_ns.rstrip("/") + "/" + name


#: what rospy gives every node by itself
ROSPY_OWN = {("pub", "/rosout"), ("srv", "~get_loggers"), ("srv", "~set_logger_level")}


def check_interface(master, node: str, robot_ns: str, interface, unmet=()) -> None:
    """The node advertises exactly what its INTERFACE (docs/ros.md's table) says, with those types;
    ``unmet``: the ``when`` conditions that do not hold in this graph (those entries must be absent)."""
    import rosservice

    pubs, subs, srvs = master.getSystemState()
    types = dict(master.getTopicTypes())
    have = {("pub", t) for t, ns in pubs if node in ns} | {("sub", t) for t, ns in subs if node in ns} | \
        {("srv", s) for s, ns in srvs if node in ns}
    want = {}
    for i in interface:
        if i.kind == "tf" or i.when in unmet:
            continue
        want[(i.kind, resolve(robot_ns, node, i.name))] = i.type
    own = {(k, resolve(robot_ns, node, n)) for k, n in ROSPY_OWN}
    missing = sorted(set(want) - have)
    extra = sorted(have - set(want) - own)
    assert not missing and not extra, f"{node}: documented but not there: {missing}; there but not documented: {extra}"
    for (kind, name), typ in want.items():
        got = rosservice.get_service_type(name) if kind == "srv" else types.get(name)
        assert got == typ, f"{node}: {kind} {name} is {got}, docs/ros.md says {typ}"


def localization_launch(ros, robot: str, map_path: str):
    """localization.launch in namespace ``robot`` on ``map_path``, for a module fixture:
    ``yield from localization_launch(...)``; checks at the end that none of its processes is left."""
    launch = Launch(ros["env"], ros["tmp"], "semloc", "localization.launch", f"robot:={robot}", f"map:={map_path}")
    try:
        _wait(lambda: f"/{robot}/localization_node" in _nodes(ros) or not launch.alive(), 60, "localization_node")
        assert launch.alive(), launch.output()
        yield launch
    finally:
        launch.stop()
        left = _node_procs(ros["uri"])
        assert not left, f"processes of localization.launch survived: {_describe(left)}"
