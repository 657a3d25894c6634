"""Bridge, monitor and teleop over real Zenoh sessions on loopback."""
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time

import numpy as np
import pytest

zenoh = pytest.importorskip("zenoh")

from semloc.bridge import Bridge, MonitorClient, TeleopClient, TeleopRefused, make_config, wire  # noqa: E402
from semloc.bridge.demo import default_world, synthetic_steps  # noqa: E402
from semloc.bridge.motion import Profile  # noqa: E402
from semloc.bridge.session import Keys, open_session  # noqa: E402
from semloc.util import free_port  # noqa: E402

pytestmark = pytest.mark.zenoh
Q = 1.0 / wire.QMAX
NODE_IDS = [str(i) for i in range(20)]
SUP_IDS = ["laboratory", "garage", "classroom"]
NODE_SUP = ["laboratory"] * 8 + ["garage"] * 5 + ["classroom"] * 7
WORLD = {"node_ids": NODE_IDS, "supernode_ids": SUP_IDS, "scenes": SUP_IDS, "node_supernode": NODE_SUP}
UC3M = default_world()  # the same ids as WORLD
PY = sys.executable


def near(a, b, tol=1e-6):
    """float32 on the wire: 0.3 arrives as 0.30000001."""
    return all(abs(x - y) <= tol for x, y in zip(a, b))


def wait_for(pred, timeout=5.0, step=0.02):
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if pred():
            return True
        time.sleep(step)
    return pred()


class Outputs:
    """Records on_cmd_vel calls with their time."""

    def __init__(self):
        self.calls = []
        self.lock = threading.Lock()

    def __call__(self, v, w):
        with self.lock:
            self.calls.append((time.monotonic(), v, w))

    def last(self):
        with self.lock:
            return self.calls[-1] if self.calls else None

    def first_zero_after(self, t):
        with self.lock:
            return next((c[0] for c in self.calls if c[0] > t and c[1] == 0 and c[2] == 0), None)


@pytest.fixture
def robot():
    port = free_port()
    out = Outputs()
    b = Bridge("mobe", config=make_config(listen=[f"tcp/127.0.0.1:{port}"]), world=WORLD, on_cmd_vel=out,
               profile=Profile(), status_hz=5.0)
    b.outputs = out
    b.endpoint = f"tcp/127.0.0.1:{port}"
    yield b
    b.close()


def laptop(endpoint, **kw):
    return open_session(make_config(mode="client", connect=[endpoint], **kw))


def test_posteriors_arrive_decoded_and_equal_to_what_was_published(robot):
    s = laptop(robot.endpoint)
    got = {}
    prios = {}

    def on(sample):
        topic = str(sample.key_expr).rsplit("/", 1)[-1]
        got.setdefault(topic, []).append(wire.decode(sample.payload.to_bytes()))
        prios[topic] = (sample.priority, sample.congestion_control)

    sub = s.declare_subscriber("semloc/mobe/*", on)
    time.sleep(0.3)
    steps = synthetic_steps(UC3M, seed=1)
    sent = []
    for _ in range(10):
        res = next(steps)
        sent.append(res)
        robot.publish_result(res)
        time.sleep(0.04)
    assert wait_for(lambda: len(got.get("nodes_g", [])) == 10 and len(got.get("supernodes", [])) == 10)
    for res, nodes, nodes_g, sup, pose in zip(sent, got["nodes"], got["nodes_g"], got["supernodes"], got["pose"]):
        st = res.step
        assert nodes.stamp == res.t and not nodes.semantic and nodes_g.semantic
        assert np.max(np.abs(nodes.full() - st.node)) <= Q
        assert np.max(np.abs(nodes_g.full() - st.node_g)) <= Q
        assert np.max(np.abs(sup.p - st.supernode)) <= Q and np.max(np.abs(sup.p_g - st.supernode_g)) <= Q
        assert pose.node == str(res.pose.node_id) and pose.supernode == res.pose.supernode_id
    scene = got["scene"][-1]
    assert scene.names == SUP_IDS and np.max(np.abs(scene.p - sent[-1].scene)) <= Q
    assert [m.seq for m in got["nodes"]] == list(range(1, 11))
    # QoS: pose above the posteriors, stale samples dropped rather than queued
    assert prios["pose"] == (zenoh.Priority.INTERACTIVE_HIGH, zenoh.CongestionControl.DROP)
    assert prios["nodes"] == (zenoh.Priority.DATA, zenoh.CongestionControl.DROP)
    assert got["status"][-1].data["robot"] == "mobe"
    # queryables: the map and the full current node posterior
    mon = MonitorClient(s)
    m = mon.fetch_map("mobe")
    assert m["node_ids"] == NODE_IDS and m["profile"]["max_linear"] == 0.5
    full = mon.fetch_posterior("mobe")
    np.testing.assert_allclose(full.p, sent[-1].step.node, atol=1e-6)
    np.testing.assert_allclose(full.p_g, sent[-1].step.node_g, atol=1e-6)
    mon.close()
    sub.undeclare()
    s.close()


def test_rate_limit_drops_excess_and_counts(robot):
    robot._buckets["nodes"].rate = 20.0
    sent = sum(robot.publish_nodes(NODE_IDS, np.full(20, 0.05), stamp=i) for i in range(50))
    assert sent < 10 and robot.rate_limited["nodes"] == 50 - sent


MONITOR_CHILD = textwrap.dedent("""
    import sys, time
    from semloc.bridge import MonitorClient, make_config
    from semloc.bridge.session import open_session
    s = open_session(make_config(mode="client", connect=[sys.argv[1]]))
    m = MonitorClient(s)
    while True:
        snap = m.snapshot()
        if snap["robots"] and snap["robots"][0]["nodes"]:
            print("receiving", flush=True)
        time.sleep(0.1)
""")


def _publish_for(b, seconds, steps):
    t_end = time.monotonic() + seconds
    worst = 0.0
    while time.monotonic() < t_end:
        t0 = time.monotonic()
        b.publish_result(next(steps))
        worst = max(worst, time.monotonic() - t0)
        time.sleep(1 / 30)
    return worst


def test_killed_monitor_restarts_and_resumes_and_robot_side_keeps_running(robot):
    steps = synthetic_steps(UC3M, seed=2)
    child = subprocess.Popen([PY, "-c", MONITOR_CHILD, robot.endpoint], stdout=subprocess.PIPE, text=True)
    try:
        pub = threading.Thread(target=_publish_for, args=(robot, 1.5, steps))
        pub.start()
        assert child.stdout.readline().strip() == "receiving"
        pub.join()
        os.kill(child.pid, signal.SIGKILL)  # the peer vanishes without a goodbye
        child.wait(5)
    finally:
        if child.poll() is None:
            child.kill()
    before = dict(robot.sent)
    worst = _publish_for(robot, 1.0, steps)  # robot side: keeps publishing, never blocks
    assert robot.sent["nodes"] > before["nodes"] + 20
    assert worst < 0.2 and not robot.errors
    # a restarted monitor finds the robot through liveliness history and resumes
    s = laptop(robot.endpoint)
    mon = MonitorClient(s)
    try:
        pub = threading.Thread(target=_publish_for, args=(robot, 1.5, steps))
        pub.start()
        assert wait_for(lambda: mon.snapshot()["robots"] and mon.snapshot()["robots"][0]["nodes"] is not None)
        pub.join()
        r = mon.snapshot()["robots"][0]
        assert r["alive"] and r["map_loaded"] and r["nodes"]["ids"] == NODE_IDS and r["history"]
    finally:
        mon.close()
        s.close()


def test_monitor_sees_robot_leave(robot):
    s = laptop(robot.endpoint)
    mon = MonitorClient(s)
    try:
        assert wait_for(lambda: mon.robots.get("mobe") is not None and mon.robots["mobe"].alive)
        robot._token.undeclare()
        assert wait_for(lambda: not mon.robots["mobe"].alive)
        assert mon.snapshot()["robots"][0]["link"] == "gone"
    finally:
        mon.close()
        s.close()


def test_malformed_and_oversized_payloads_are_dropped_and_counted(robot):
    s = laptop(robot.endpoint)
    try:
        time.sleep(0.3)
        good = wire.encode_cmd_vel(1, 0.0, 5, 0.1, 0.0)
        for payload in (b"junk", good[:-1], good + b"\0" * 4, bytes([9]) + good[1:], bytes(wire.MAX_PAYLOAD + 10),
                        wire.encode_pose(1, 0, "a", "b", None, 0.1, 0.1, 0.0)):
            s.put(Keys("mobe").cmd_vel, payload)
        assert wait_for(lambda: robot.decoder.total_rejected == 6)
        assert robot.decoder.rejected == {"short": 2, "long": 1, "version": 1, "oversize": 1, "type": 1}
        assert robot.outputs.last() is None  # nothing reached cmd_vel
        # and the monitor side: a bad posterior is counted, not shown
        mon = MonitorClient(s)
        assert wait_for(lambda: "mobe" in mon.robots)
        s.put("semloc/mobe/nodes", wire.encode_nodes(1, 0.0, [0.5, 0.5])[:-2] + b"\xff\xff")
        assert wait_for(lambda: mon.robots["mobe"].decoder.rejected.get("sum") == 1)
        assert mon.snapshot()["robots"][0]["nodes"] is None
        mon.close()
    finally:
        s.close()


# ---------------------------------------------------------------- teleop
def test_commands_are_clamped_to_the_profile(robot):
    s = laptop(robot.endpoint)
    try:
        t = TeleopClient(s, "mobe", Profile(), rate_hz=50)
        t.claim()
        t.limiter.profile = Profile(max_linear=9, max_angular=9, max_linear_accel=1e6, max_angular_accel=1e6)
        for _ in range(40):  # a misbehaving client asks for 9 m/s at once
            t.send(9.0, -9.0)
            time.sleep(0.02)
        assert wait_for(lambda: robot.outputs.last() is not None and robot.outputs.last()[1] == 0.5)
        calls = robot.outputs.calls
        assert max(c[1] for c in calls) == 0.5 and min(c[2] for c in calls) == -1.5
        dv = np.diff([0.0] + [c[1] for c in calls])
        assert np.all(dv <= 0.8 * 0.1 + 1e-9)  # acceleration limit over the (capped) step
        assert robot.cmd["clamped"] > 0
        t.close()
    finally:
        s.close()


def test_deadman_stops_within_half_a_second_of_the_last_command(robot):
    s = laptop(robot.endpoint)
    try:
        t = TeleopClient(s, "mobe", Profile(), rate_hz=20)
        t.start()
        t.set_target(0.3, 0.5)
        assert wait_for(lambda: near(robot.last_output, (0.3, 0.5)), timeout=3)
        t.pause()  # commands stop, link stays up
        last_cmd = robot._last_cmd_t
        assert wait_for(lambda: robot.last_output == (0.0, 0.0), timeout=2)
        stop_t, reason = robot.stop_events[-1]
        assert reason == "deadman"
        assert stop_t - last_cmd <= 0.5 + 0.1
        time.sleep(0.5)  # and it stays stopped (zero re-sent)
        assert robot.last_output == (0.0, 0.0) and robot.cmd["zero_hold"] >= 1
        t.close()
    finally:
        s.close()


TELEOP_CHILD = textwrap.dedent("""
    import sys, time
    from semloc.bridge import TeleopClient, make_config
    from semloc.bridge.session import open_session
    s = open_session(make_config(mode="client", connect=[sys.argv[1]]))
    t = TeleopClient(s, "mobe", rate_hz=20)
    t.start()
    t.set_target(0.2, 0.0)
    print("driving", flush=True)
    time.sleep(60)
""")


@pytest.mark.parametrize("cut", [signal.SIGSTOP, signal.SIGKILL], ids=["frozen", "killed"])
def test_deadman_stops_on_link_cut(robot, cut):
    child = subprocess.Popen([PY, "-c", TELEOP_CHILD, robot.endpoint], stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == "driving"
        assert wait_for(lambda: near(robot.last_output, (0.2, 0.0)), timeout=5)
        os.kill(child.pid, cut)
        t_cut = time.monotonic()
        assert wait_for(lambda: robot.outputs.first_zero_after(t_cut) is not None, timeout=2)
        assert robot.outputs.first_zero_after(t_cut) - robot._last_cmd_t <= 0.6
        assert robot.outputs.first_zero_after(t_cut) - t_cut <= 0.6
        assert robot.stop_events[-1][1] in ("deadman", "link_drop")
    finally:
        os.kill(child.pid, signal.SIGKILL)
        child.wait(5)


def test_second_driver_is_refused_until_the_first_lets_go_or_times_out(robot):
    s1, s2 = laptop(robot.endpoint), laptop(robot.endpoint)
    try:
        a = TeleopClient(s1, "mobe", rate_hz=20)
        b = TeleopClient(s2, "mobe", rate_hz=20)
        a.start()
        a.set_target(0.1, 0.0)
        with pytest.raises(TeleopRefused, match="driven by"):
            b.claim()
        for _ in range(5):  # its commands are ignored too
            b.send(-0.4, 0.0)
            time.sleep(0.02)
        assert wait_for(lambda: robot.cmd["refused"] >= 6)
        assert all(c[1] >= 0 for c in robot.outputs.calls)
        a.close()  # lets go: zero at once, lease free
        assert wait_for(lambda: robot.holder is None)
        assert robot.last_output == (0.0, 0.0)
        assert b.claim()
        b.send(-0.05, 0.0)
        assert wait_for(lambda: robot.last_output[0] < 0)
        b.pause()  # b goes silent: after the lease timeout a third driver may take over
        time.sleep(robot.lease_timeout + 0.1)
        c = TeleopClient(s1, "mobe", rate_hz=20)
        assert c.claim()
        c.close()
        b.close()
    finally:
        s1.close()
        s2.close()


def test_only_authenticated_peers_reach_the_robot(tmp_path):
    users = tmp_path / "users.txt"
    users.write_text("operator:s3cret\n")
    port = free_port()
    out = Outputs()
    cfg = make_config(listen=[f"tcp/127.0.0.1:{port}"], user="mobe", password="x", dictionary_file=users)
    with Bridge("mobe", config=cfg, world=WORLD, on_cmd_vel=out) as b:
        assert b.authenticated
        ep = f"tcp/127.0.0.1:{port}"
        with pytest.raises(ValueError, match="cannot open"):
            laptop(ep, user="operator", password="wrong")
        with pytest.raises(ValueError, match="cannot open"):
            laptop(ep)
        s = laptop(ep, user="operator", password="s3cret")
        t = TeleopClient(s, "mobe")
        t.start()
        t.set_target(0.1, 0.0)
        assert wait_for(lambda: near(b.last_output, (0.1, 0.0)), timeout=3)
        t.close()
        s.close()
    # a bridge told to require authentication on a session without it refuses commands
    port = free_port()
    with Bridge("mobe", config=make_config(listen=[f"tcp/127.0.0.1:{port}"]), require_auth=True,
                on_cmd_vel=out) as b:
        s = laptop(f"tcp/127.0.0.1:{port}")
        with pytest.raises(TeleopRefused, match="authentication"):
            TeleopClient(s, "mobe").claim()
        s.close()


def test_teleop_cli_drives_from_piped_keys(robot):
    cmd = [PY, "-m", "semloc", "teleop", "--connect", robot.endpoint, "--robot", "mobe"]
    p = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        p.stdin.write("ww")
        p.stdin.flush()
        assert wait_for(lambda: robot.last_output[0] == pytest.approx(0.2), timeout=6)
        p.stdin.write("q")
        p.stdin.flush()
        assert p.wait(10) == 0
        assert robot.last_output == (0.0, 0.0) and robot.stop_events[-1][1] == "release"
    finally:
        if p.poll() is None:
            p.kill()
    bad = subprocess.run([PY, "-m", "semloc", "teleop", "--connect", robot.endpoint, "--robot", "nosuch",
                          "--wait", "0.5"], capture_output=True, text=True, stdin=subprocess.DEVNULL)
    assert bad.returncode == 2 and "no liveliness token from robot 'nosuch'" in bad.stderr


def test_access_control_lets_viewers_watch_but_not_drive(tmp_path):
    import json

    users = tmp_path / "users.txt"
    users.write_text("operator:op\nviewer:vw\n")
    port = free_port()
    cfg = make_config(listen=[f"tcp/127.0.0.1:{port}"], user="mobe", password="x", dictionary_file=users)
    acl = {"enabled": True, "default_permission": "allow",
           "rules": [{"id": "no-driving", "permission": "deny", "flows": ["ingress"], "messages": ["put", "query"],
                      "key_exprs": ["semloc/*/cmd_vel", "semloc/*/teleop/claim"]}],
           "subjects": [{"id": "viewers", "usernames": ["viewer"]}],
           "policies": [{"rules": ["no-driving"], "subjects": ["viewers"]}]}
    cfg.insert_json5("access_control", json.dumps(acl))
    out = Outputs()
    with Bridge("mobe", config=cfg, world=WORLD, on_cmd_vel=out) as b:
        ep = f"tcp/127.0.0.1:{port}"
        viewer = laptop(ep, user="viewer", password="vw")
        mon = MonitorClient(viewer)
        assert wait_for(lambda: mon.fetch_map("mobe") is not None)  # may watch
        t = TeleopClient(viewer, "mobe")
        with pytest.raises(TeleopRefused):
            t.claim(timeout=1.0)
        for _ in range(5):
            t.send(0.1, 0.0)
        time.sleep(0.3)
        assert out.last() is None and b.holder is None  # may not drive
        mon.close()
        viewer.close()
        op = laptop(ep, user="operator", password="op")
        t = TeleopClient(op, "mobe")
        assert t.claim()
        t.send(0.05, 0.0)
        assert wait_for(lambda: out.last() is not None)
        t.close()
        op.close()


def test_through_the_real_pipeline_on_uc3m():
    from semloc import pipeline
    from semloc.core import Detection, load_map

    world = load_map("worlds/uc3m.yaml")
    pipe = pipeline.Pipeline(world, load_models=False)
    port = free_port()
    with Bridge("mobe", config=make_config(listen=[f"tcp/127.0.0.1:{port}"]), world=world) as b:
        s = laptop(f"tcp/127.0.0.1:{port}")
        got = []
        sub = s.declare_subscriber("semloc/mobe/nodes_g", lambda smp: got.append(wire.decode(smp.payload.to_bytes())))
        time.sleep(0.3)
        results = []
        for k in range(60):
            det = Detection(["chair", "table", "monitor"][(k // 3) % 3], 0.9)
            res = pipe.localize(detections=[det], scene=None, heading=None, t=0.1 * k)
            if res.stepped:
                results.append(res)
                b.publish_result(res)
                time.sleep(0.05)
            if len(results) == 5:
                break
        assert len(results) == 5, "the pipeline made fewer than 5 steps"
        assert wait_for(lambda: len(got) == 5)
        for res, msg in zip(results, got):
            assert np.max(np.abs(msg.full() - res.step.node_g)) <= Q
        sub.undeclare()
        s.close()
