"""Bridge, monitor and teleop over real Zenoh sessions on loopback (open configuration; the shipped
secure configuration is tested in test_bridge_secure.py)."""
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
BLOCK = zenoh.CongestionControl.BLOCK  # test puts must not be dropped on a busy machine: what is counted is the point

from bridge_helpers import Outputs, cut_a_driving_teleop, deadman_in_time, near, wait_for  # noqa: E402
from semloc.bridge import Bridge, MonitorClient, TeleopClient, TeleopRefused, make_config, wire  # noqa: E402
from semloc.bridge.demo import default_world, synthetic_steps  # noqa: E402
from semloc.bridge.motion import Profile  # noqa: E402
from semloc.bridge.session import Keys, open_session  # noqa: E402
from semloc.util import free_port  # noqa: E402

pytestmark = pytest.mark.zenoh
Q = 1.0 / wire.QMAX
UC3M = default_world()
NODE_IDS = [str(x) for x in UC3M.node_ids]
PY = sys.executable
HOSTILE_KEYS = ["semloc/mobe/*", "semloc/**", "**", "semloc/mobe/cmd_$*", "semloc/*/cmd_vel", "semloc/mobe/**"]


@pytest.fixture
def robot():
    port = free_port()
    out = Outputs()
    b = Bridge("mobe", config=make_config(listen=[f"tcp/127.0.0.1:{port}"]), world=UC3M, on_cmd_vel=out,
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
    sources = set()

    def on(sample):
        topic = str(sample.key_expr).rsplit("/", 1)[-1]
        got.setdefault(topic, []).append(wire.decode(sample.payload.to_bytes()))
        prios[topic] = (sample.priority, sample.congestion_control)
        sources.add(str(sample.source_info.source_id.zid))

    sub = s.declare_subscriber("semloc/mobe/*", on)
    time.sleep(0.3)
    steps = synthetic_steps(UC3M, seed=1)
    sent = []
    for _ in range(10):
        res = next(steps)
        sent.append(res)
        robot.publish_result(res)
        time.sleep(0.04)
    assert wait_for(lambda: all(len(got.get(t, [])) == 10 for t in ("nodes", "nodes_g", "supernodes", "pose"))), \
        {t: [m.stamp for m in got.get(t, [])] for t in ("nodes", "pose")}
    for res, nodes, nodes_g, sup, pose in zip(sent, got["nodes"], got["nodes_g"], got["supernodes"], got["pose"]):
        assert pose.stamp == res.t
        st = res.step
        assert nodes.stamp == res.t and not nodes.semantic and nodes_g.semantic
        assert np.max(np.abs(nodes.full() - st.node)) <= Q
        assert np.max(np.abs(nodes_g.full() - st.node_g)) <= Q
        assert np.max(np.abs(sup.p - st.supernode)) <= Q and np.max(np.abs(sup.p_g - st.supernode_g)) <= Q
        assert pose.node == str(res.pose.node_id) and pose.supernode == res.pose.supernode_id
    scene = got["scene"][-1]
    assert scene.names == list(UC3M.scenes) and np.max(np.abs(scene.p - sent[-1].scene)) <= Q
    assert [m.seq for m in got["nodes"]] == list(range(1, 11))
    # every sample names the robot's session in its source info (what monitors check)
    assert sources == {robot.zid}
    # QoS: pose above the posteriors, stale samples dropped rather than queued
    assert prios["pose"] == (zenoh.Priority.INTERACTIVE_HIGH, zenoh.CongestionControl.DROP)
    assert prios["nodes"] == (zenoh.Priority.DATA, zenoh.CongestionControl.DROP)
    assert got["status"][-1].data["robot"] == "mobe"
    # queryables: the map (with the robot's session id) and the full current node posterior
    mon = MonitorClient(s)
    m = mon.fetch_map("mobe")
    assert m["node_ids"] == [int(x) for x in NODE_IDS] or m["node_ids"] == NODE_IDS
    assert m["profile"]["max_linear"] == 0.5 and m["zid"] == robot.zid and m["wire_version"] == 2
    assert mon.robots["mobe"].zid == robot.zid
    full = mon.fetch_posterior("mobe")
    np.testing.assert_allclose(full.p, sent[-1].step.node, atol=1e-6)
    np.testing.assert_allclose(full.p_g, sent[-1].step.node_g, atol=1e-6)
    mon.close()
    sub.undeclare()
    s.close()


def test_a_bad_status_field_is_refused_and_the_watchdog_keeps_the_deadman(robot):
    for bad in (object(), float("nan")):
        with pytest.raises(ValueError, match="status field 'weird': not JSON"):
            robot.publish_status(weird=bad)
    assert "weird" not in robot.status()
    s = laptop(robot.endpoint)
    try:
        t = TeleopClient(s, "mobe", name="alice")
        t.claim()
        t.send(0.05, 0.0)
        assert wait_for(lambda: robot.lease.active)
        assert wait_for(lambda: robot.stop_events and robot.stop_events[-1][1] == "deadman", timeout=2)
        t.close()
    finally:
        s.close()


def test_rate_limit_drops_excess_and_counts(robot):
    robot._buckets["nodes"].rate = 20.0
    sent = sum(robot.publish_nodes(UC3M.node_ids, np.full(20, 0.05), stamp=i) for i in range(50))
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
        assert r["alive"] and r["map_loaded"] and [str(i) for i in r["nodes"]["ids"]] == NODE_IDS and r["history"]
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
        good = wire.encode_cmd_vel(1, 0.0, b"k" * 16, 0.1, 0.0)
        for payload in (b"junk", good[:-1], good + b"\0" * 4, bytes([9]) + good[1:], bytes(wire.MAX_PAYLOAD + 10),
                        wire.encode_pose(1, 0, "a", "b", None, 0.1, 0.1, 0.0)):
            s.put(Keys("mobe").cmd_vel, payload, congestion_control=BLOCK)
        assert wait_for(lambda: robot.decoder.total_rejected == 6)
        assert robot.decoder.rejected == {"short": 2, "long": 1, "version": 1, "oversize": 1, "type": 1}
        assert robot.outputs.last() is None  # nothing reached cmd_vel
        # and the monitor side: a bad posterior from the robot's own session is counted, not shown
        mon = MonitorClient(s)
        assert wait_for(lambda: mon.robots.get("mobe") is not None and mon.robots["mobe"].zid == robot.zid)
        pub = robot._pubs["nodes"]
        pub.put(wire.encode_nodes(1, 0.0, [0.5, 0.5])[:-2] + b"\xff\xff", source_info=zenoh.SourceInfo(pub.id, 1))
        assert wait_for(lambda: mon.robots["mobe"].decoder.rejected.get("sum") == 1)
        assert mon.snapshot()["robots"][0]["nodes"] is None
        mon.close()
    finally:
        s.close()


def test_monitor_shows_only_what_the_robots_own_session_published(robot):
    """Another session (no access control here) publishes a well-formed pose on the robot's key,
    with no source info and with its own: ignored and counted. With the robot's source id copied
    from a received sample it gets through: the limit of the check (docs/bridge.md)."""
    s, intruder = laptop(robot.endpoint), laptop(robot.endpoint)
    mon = MonitorClient(s)
    try:
        assert wait_for(lambda: mon.robots.get("mobe") is not None and mon.robots["mobe"].zid == robot.zid)
        robot.publish_pose("3", "garage", None, 0.5, 0.6, 1.0, stamp=1.0)
        assert wait_for(lambda: (mon.snapshot()["robots"][0]["pose"] or {}).get("node") == "3")
        fake = wire.encode_pose(1, 2.0, "FAKE", "classroom", None, 0.99, 0.99, 0.0)
        pub = intruder.declare_publisher(Keys("mobe").pose, congestion_control=BLOCK)
        time.sleep(0.2)
        for _ in range(5):
            intruder.put(Keys("mobe").pose, fake, congestion_control=BLOCK)
            pub.put(fake, source_info=zenoh.SourceInfo(pub.id, 1))
        assert wait_for(lambda: mon.robots["mobe"].ignored["foreign"] == 10)
        snap = mon.snapshot()["robots"][0]
        assert snap["pose"]["node"] == "3" and snap["ignored"]["foreign"] == 10
        assert intruder.zid() and str(intruder.zid()) in snap["last_foreign"]
        robot.publish_pose("4", "garage", None, 0.5, 0.6, 1.0, stamp=3.0)  # the robot still gets through
        assert wait_for(lambda: mon.snapshot()["robots"][0]["pose"]["node"] == "4")
        # the limit: a session allowed to publish can copy the robot's source id from a sample it got
        # (only access control on the path stops that: test_bridge_secure.py). If this ever fails,
        # Zenoh checks source info itself and docs/bridge.md should say so.
        seen = []
        spy = intruder.declare_subscriber(Keys("mobe").pose, lambda smp: seen.append(smp.source_info))
        assert wait_for(lambda: robot.publish_pose("5", "garage", None, 0.5, 0.6, 1.0, stamp=4.0) and seen)
        pub.put(wire.encode_pose(9, 5.0, "FORGED", "classroom", None, 0.9, 0.9, 0.0),
                source_info=zenoh.SourceInfo(seen[-1].source_id, 99))
        assert wait_for(lambda: mon.snapshot()["robots"][0]["pose"]["node"] == "FORGED")
        spy.undeclare()
        pub.undeclare()
    finally:
        mon.close()
        s.close()
        intruder.close()


def test_a_second_session_answering_as_the_robot_makes_the_monitor_trust_neither(robot):
    s, impostor = laptop(robot.endpoint), laptop(robot.endpoint)
    q = impostor.declare_queryable(Keys("mobe").map, lambda query: query.reply(
        Keys("mobe").map, wire.encode_map(0, 0.0, {"robot": "mobe", "zid": str(impostor.zid()), "node_ids": []})))
    mon = MonitorClient(s)
    try:
        time.sleep(0.3)
        assert mon.fetch_map("mobe") is None
        r = mon.robots["mobe"]
        assert r.zid is None and "2 sessions answer as robot 'mobe'" in r.map_error
        robot.publish_pose("3", "garage", None, 0.5, 0.6, 1.0, stamp=1.0)
        time.sleep(0.3)
        assert mon.snapshot()["robots"][0]["pose"] is None and r.ignored["unverified"] >= 1
        q.undeclare()  # the impostor goes: the robot is trusted again
        assert wait_for(lambda: mon.fetch_map("mobe") is not None and r.zid == robot.zid)
    finally:
        mon.close()
        s.close()
        impostor.close()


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
        last_cmd = robot.lease.last_cmd_t
        assert wait_for(lambda: robot.last_output == (0.0, 0.0), timeout=2)
        stop_t, reason = robot.stop_events[-1]
        assert reason == "deadman"
        assert deadman_in_time(stop_t - last_cmd, 0.5, robot.watchdog_gap(last_cmd)), stop_t - last_cmd
        time.sleep(0.5)  # and it stays stopped (zero re-sent)
        assert robot.last_output == (0.0, 0.0) and robot.cmd["zero_hold"] >= 1
        t.close()
    finally:
        s.close()


@pytest.mark.parametrize("cut", [signal.SIGSTOP, signal.SIGKILL], ids=["frozen", "killed"])
def test_deadman_stops_on_link_cut(robot, cut):
    after_cmd, after_cut, reason, gap = cut_a_driving_teleop(robot, robot.outputs, robot.endpoint, cut)
    if cut == signal.SIGSTOP:  # frozen: the link stays up, the deadman stops it
        assert reason == "deadman" and deadman_in_time(after_cmd, robot.deadman_timeout, gap), (after_cmd, gap)
    else:  # killed: its liveliness token goes at once
        assert reason == "link_drop" and after_cut <= 0.6


def test_second_driver_is_refused_until_the_first_lets_go_or_times_out(robot):
    s1, s2 = laptop(robot.endpoint), laptop(robot.endpoint)
    try:
        a = TeleopClient(s1, "mobe", rate_hz=20, name="alice")
        b = TeleopClient(s2, "mobe", rate_hz=20, name="bob")
        a.start()
        a.set_target(0.1, 0.0)
        public = a.public_name
        assert public.startswith("alice#") and robot.holder == public
        with pytest.raises(TeleopRefused, match=f"driven by {public}"):
            b.claim()
        assert b.holder == public and b.secret is None
        assert wait_for(lambda: near(robot.last_output, (0.1, 0.0)), timeout=3)
        st = robot.status()["teleop"]
        assert st["driver"] == public and a.secret.hex() not in repr(robot.status())
        a.close()  # lets go: zero at once, lease free
        assert wait_for(lambda: robot.holder is None)
        assert robot.last_output == (0.0, 0.0)
        assert b.claim()
        b.send(-0.05, 0.0)
        assert wait_for(lambda: robot.last_output[0] < 0)
        b.pause()  # b goes silent: after the lease timeout a third driver may take over
        time.sleep(robot.lease_timeout + 0.1)
        c = TeleopClient(s1, "mobe", rate_hz=20, name="carol")
        assert c.claim()
        c.close()
        b.close()
    finally:
        s1.close()
        s2.close()


def test_commands_and_claims_count_only_on_their_exact_keys(robot):
    """Even with the holder's secret, a command or claim on a key expression that merely intersects
    semloc/mobe/cmd_vel or semloc/mobe/teleop/claim is rejected by the bridge and counted."""
    s = laptop(robot.endpoint)
    try:
        t = TeleopClient(s, "mobe", name="alice")
        t.claim()
        n = robot.outputs.moves()
        for key in HOSTILE_KEYS:
            for _ in range(3):
                s.put(key, wire.encode_cmd_vel(t._next_seq(), 0.0, t.secret, 0.3, 0.0), congestion_control=BLOCK)
        # each of the bridge's subscribers a stray put reaches (cmd_vel, and mark for the wider spellings) counts it
        reached = sum(1 + zenoh.KeyExpr(key).intersects(zenoh.KeyExpr(Keys("mobe").mark)) for key in HOSTILE_KEYS)
        assert reached == len(HOSTILE_KEYS) + 4
        assert wait_for(lambda: robot.decoder.rejected["key"] == 3 * reached)
        for key in ("semloc/mobe/teleop/*", "semloc/**", "semloc/mobe/teleop/cl$*"):
            replies = list(s.get(key, payload=wire.encode_claim(t._next_seq(), 0.0, "mallory", None, release=True),
                                 timeout=1.0))
            errs = [r.err.payload.to_bytes().decode() for r in replies if r.err is not None]
            assert any("claims are accepted on semloc/mobe/teleop/claim only" in e for e in errs), errs
        assert robot.decoder.rejected["key"] == 3 * reached + 3
        assert robot.outputs.moves() == n and robot.holder == t.public_name  # nothing moved, lease kept
        t.send(0.05, 0.0)  # the exact key still works
        assert wait_for(lambda: robot.outputs.moves() == n + 1)
        t.close()
    finally:
        s.close()


def test_the_drivers_room_mark_arrives_and_only_on_its_exact_key(robot):
    """A MARK proving the lease on exactly semloc/mobe/mark reaches on_mark; other spellings are rejected
    and counted, a mark without the secret is refused (bad_proof), and a mark moves nothing."""
    marks = []
    robot.on_mark = lambda room, scene: marks.append((room, scene))
    s, s2 = laptop(robot.endpoint), laptop(robot.endpoint)
    try:
        t = TeleopClient(s, "mobe", name="alice")
        t.claim()
        t.mark("lab", "laboratory")
        assert wait_for(lambda: marks == [("lab", "laboratory")])
        t.mark("")  # the end of the room
        assert wait_for(lambda: marks[-1:] == [("", None)])
        assert robot.status()["teleop"]["mark"] == ["", None] and robot.cmd["marks"] == 2
        assert wait_for(lambda: t.marks_confirmed() == 2)  # the robot's status (5 Hz) confirms them
        key_before = robot.decoder.rejected["key"]
        for key in ["semloc/mobe/mar$*", "semloc/*/mark", "semloc/mobe/m$*k"]:  # reach the mark subscriber only
            s.put(key, wire.encode_mark(t._next_seq(), 0.0, t.secret, "garage"), congestion_control=BLOCK)
        assert wait_for(lambda: robot.decoder.rejected["key"] - key_before == 3)
        bad = robot.cmd["bad_proof"]
        s2.put(Keys("mobe").mark, wire.encode_mark(10**6, 0.0, bytes(16), "garage"), congestion_control=BLOCK)
        assert wait_for(lambda: robot.cmd["bad_proof"] == bad + 1)
        time.sleep(0.2)
        assert marks == [("lab", "laboratory"), ("", None)] and robot.outputs.moves() == 0
        t.close()
        with pytest.raises(TeleopRefused, match="claim"):
            t.mark("lab")  # no lease any more
    finally:
        robot.on_mark = None
        s.close()
        s2.close()


def built(n):
    """The map info of a map being built with ``n`` nodes in a row (what mapping mode serves)."""
    ids = [str(i) for i in range(n)]
    return {"node_ids": ids, "supernode_ids": ["lab"], "scenes": list(UC3M.scenes), "node_supernode": ["lab"] * n,
            "node_objects": ["chair"] * n, "positions": [[float(i), 0.5 * i] for i in range(n)],
            "edges": [[a, b] for a, b in zip(ids, ids[1:])], "frame": "odom"}


def test_a_map_being_built_is_served_and_the_monitor_fetches_each_new_version(robot):
    """Bridge.set_map (mapping live): the status names the new map_version at once, the monitor asks the
    robot's own session for the map again, and its snapshot (what the web page draws) is the new map."""
    s = laptop(robot.endpoint)
    mon = MonitorClient(s)
    try:
        assert wait_for(lambda: mon.robots.get("mobe") is not None and mon.robots["mobe"].map is not None)
        snap = mon.snapshot()["robots"][0]
        assert snap["layout"]["node_ids"] == NODE_IDS and snap["map_version"] == 0
        for n, version in ((3, 1), (5, 2)):
            assert robot.set_map(built(n)) == version and robot.status()["map_version"] == version
            assert wait_for(lambda: (mon.snapshot()["robots"][0]["layout"] or {}).get("node_ids") == built(n)["node_ids"],
                            timeout=5)
            snap = mon.snapshot()["robots"][0]
            assert snap["map_version"] == version and snap["zid"] == robot.zid
            assert snap["layout"]["positions"] == built(n)["positions"] and snap["layout"]["edges"] == built(n)["edges"]
        assert not snap["ignored"].get("foreign")
    finally:
        mon.close()
        s.close()


def test_a_version_1_teleop_is_told_to_upgrade(robot):
    s = laptop(robot.endpoint)
    try:
        import struct

        v1_claim = struct.pack("<BBHId", 1, wire.CLAIM, 0, 1, 0.0) + struct.pack("<Q", 0xE613)
        replies = list(s.get(Keys("mobe").claim, payload=v1_claim, timeout=1.0))
        body = replies[0].ok.payload.to_bytes()
        # a v1 CLAIM_REPLY a v1 client decodes: not granted, holder 0, the reason
        assert body[0] == 1 and body[1] == wire.CLAIM_REPLY and body[25:].decode() == wire.V1_REFUSAL
        v1_cmd = struct.pack("<BBHId", 1, wire.CMD_VEL, 0, 2, 0.0) + struct.pack("<Qff", 0xE613, 0.2, 0.0)
        s.put(Keys("mobe").cmd_vel, v1_cmd, congestion_control=BLOCK)
        assert wait_for(lambda: robot.decoder.rejected["version"] == 2)
        assert robot.decoder.last_error == "version: " + wire.V1_REFUSAL and robot.outputs.last() is None
    finally:
        s.close()


def test_only_authenticated_peers_reach_the_robot(tmp_path):
    users = tmp_path / "users.txt"
    users.write_text("operator:s3cret\n")
    port = free_port()
    out = Outputs()
    cfg = make_config(listen=[f"tcp/127.0.0.1:{port}"], user="mobe", password="x", dictionary_file=users)
    with Bridge("mobe", config=cfg, world=UC3M, on_cmd_vel=out) as b:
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
        assert b.decoder.rejected["auth"] == 1
        s.close()


def test_teleop_cli_drives_from_piped_keys(robot):
    cmd = [PY, "-m", "semloc", "teleop", "--connect", robot.endpoint, "--robot", "mobe"]
    p = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        marks = []
        robot.on_mark = lambda room, scene: marks.append((room, scene))
        p.stdin.write("ww")
        p.stdin.flush()
        assert wait_for(lambda: robot.last_output[0] == pytest.approx(0.2), timeout=6)
        # m, a line (room/scene), Enter: a mark; Esc cancels one; the robot keeps driving meanwhile
        p.stdin.write("mlab/laboratory\nmgarx\x7fage\nmnope\x1bm\n")
        p.stdin.flush()
        assert wait_for(lambda: len(marks) == 3, timeout=6)
        assert marks == [("lab", "laboratory"), ("garage", None), ("", None)]
        assert robot.last_output[0] == pytest.approx(0.2)
        time.sleep(0.5)  # a status (5 Hz) confirms them
        p.stdin.write("q")
        p.stdin.flush()
        assert p.wait(10) == 0
        err = p.stderr.read()
        assert "mark sent: room 'lab', scene 'laboratory'" in err and "mark cancelled" in err
        assert "the robot took the mark" in err
        assert robot.last_output == (0.0, 0.0) and robot.stop_events[-1][1] == "release"
    finally:
        robot.on_mark = None
        if p.poll() is None:
            p.kill()
    bad = subprocess.run([PY, "-m", "semloc", "teleop", "--connect", robot.endpoint, "--robot", "nosuch",
                          "--wait", "0.5"], capture_output=True, text=True, stdin=subprocess.DEVNULL)
    assert bad.returncode == 2 and "no liveliness token from robot 'nosuch'" in bad.stderr
    bad = subprocess.run([PY, "-m", "semloc", "teleop", "--connect", robot.endpoint, "--name", "a b"],
                         capture_output=True, text=True, stdin=subprocess.DEVNULL)
    assert bad.returncode == 2 and "--name: driver name 'a b'" in bad.stderr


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
