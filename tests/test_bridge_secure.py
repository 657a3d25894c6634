"""The shipped secure configuration (firmware_config/zenoh/robot-secure.json5 and laptop-secure.json5)
with real TLS (certificates made by make_certs.sh), user/password logins and access control, on loopback.

What must hold (docs/bridge.md "Who may do what"): the viewer cannot command, claim, or publish a pose
that a monitor shows, under any key expression; a second driver that knows the holder's public name
cannot move the robot or release the lease; the legitimate driver drives; the deadman and the
liveliness stop hold over TLS."""
import signal
import time

import pytest

zenoh = pytest.importorskip("zenoh")
BLOCK = zenoh.CongestionControl.BLOCK  # test puts must not be dropped on a busy machine: what is counted is the point

from bridge_helpers import (Outputs, SecureSetup, cut_a_driving_teleop, deadman_in_time, make_certs, near,  # noqa: E402
                            wait_for)
from semloc.bridge import Bridge, MonitorClient, TeleopClient, TeleopRefused, wire  # noqa: E402
from semloc.bridge.demo import default_world, synthetic_steps  # noqa: E402
from semloc.bridge.motion import Profile  # noqa: E402
from semloc.bridge.session import Keys, open_session  # noqa: E402
from semloc.util import free_port  # noqa: E402

pytestmark = pytest.mark.zenoh
KEYS = Keys("mobe")
# the key expressions testers used, and the exact ones
CMD_KEYS = [KEYS.cmd_vel, "semloc/mobe/*", "semloc/**", "**", "semloc/mobe/cmd_$*", "semloc/mobe/teleop/*"]
CLAIM_KEYS = [KEYS.claim, "semloc/mobe/teleop/*", "semloc/**", "**", "semloc/mobe/*/claim"]
POSE_KEYS = [KEYS.pose, "semloc/mobe/*", "semloc/**", "**", "semloc/mobe/pos$*"]
UC3M = default_world()


@pytest.fixture(scope="module")
def secure(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("secure")
    setup = SecureSetup(tmp, make_certs(tmp / "certs"), free_port())
    setup.outputs = Outputs()
    setup.bridge = Bridge("mobe", config=setup.robot_config(), world=UC3M, on_cmd_vel=setup.outputs,
                          profile=Profile(), status_hz=5.0)
    setup.steps = synthetic_steps(UC3M, seed=3)
    yield setup
    setup.bridge.close()


def session(secure, user, **kw):
    return open_session(secure.laptop_config(user, **kw), f"laptop {user}")


def publish(secure, n=3):
    for _ in range(n):
        secure.bridge.publish_result(next(secure.steps))
        time.sleep(0.03)


def test_only_logged_in_peers_with_the_right_ca_connect(secure, tmp_path):
    assert secure.bridge.authenticated
    with pytest.raises(ValueError, match="cannot open"):
        session(secure, "viewer", password="wrong")
    with pytest.raises(ValueError, match="cannot open"):
        session(secure, "nobody", password="x")
    other_ca = make_certs(tmp_path / "other")  # a CA that did not sign the robot's certificate
    with pytest.raises(ValueError, match="cannot open"):
        session(secure, "operator", ca=other_ca / "ca.pem")
    from semloc.bridge import make_config

    with pytest.raises(ValueError, match="cannot open"):  # plain TCP to the TLS port
        open_session(make_config(mode="client", connect=[f"tcp/127.0.0.1:{secure.port}"], user="operator",
                                 password="op-pw"))


def test_the_viewer_watches_the_map_the_posterior_and_the_samples(secure):
    v = session(secure, "viewer")
    mon = MonitorClient(v)
    try:
        assert wait_for(lambda: mon.robots.get("mobe") is not None and mon.robots["mobe"].zid == secure.bridge.zid)
        publish(secure, 5)
        assert wait_for(lambda: (mon.snapshot()["robots"][0]["nodes"] or {}).get("n") == UC3M.N
                        and mon.snapshot()["robots"][0]["status"] is not None)  # status: 5 Hz
        snap = mon.snapshot()["robots"][0]
        assert snap["map_loaded"] and snap["pose"] is not None and snap["status"]["robot"] == "mobe"
        assert mon.fetch_posterior("mobe").p.size == UC3M.N
        assert not snap["ignored"].get("foreign")
    finally:
        mon.close()
        v.close()


def test_the_viewer_cannot_command_under_any_key_expression_even_with_a_leaked_secret(secure):
    op, v = session(secure, "operator"), session(secure, "viewer")
    b, out = secure.bridge, secure.outputs
    try:
        driver = TeleopClient(op, "mobe", name="operator1")
        driver.claim()
        secret = driver.secret  # the worst case: the viewer got hold of the lease secret
        n, rejected, accepted = out.moves(), dict(b.decoder.rejected), b.cmd["accepted"]
        seq = 10_000
        for key in CMD_KEYS:
            for _ in range(30):
                seq += 1
                v.put(key, wire.encode_cmd_vel(seq, 0.0, secret, 0.4, 0.0), congestion_control=BLOCK)
            v.put(key, wire.encode_cmd_vel(seq + 1, 0.0, secret, 0.0, 0.0, release=True), congestion_control=BLOCK)
            seq += 1
        time.sleep(0.5)
        assert out.moves() == n and b.cmd["accepted"] == accepted  # 0 of 186 reached on_cmd_vel
        assert dict(b.decoder.rejected) == rejected and not b.cmd["bad_proof"]  # dropped by Zenoh, before the bridge
        assert b.holder == driver.public_name  # and the lease was not released
        driver.send(0.05, 0.0)  # the driver still drives
        assert wait_for(lambda: out.moves() == n + 1)
        driver.close()
        assert wait_for(lambda: b.holder is None)
    finally:
        op.close()
        v.close()


MARK_KEYS = [KEYS.mark, "semloc/mobe/*", "semloc/**", "**", "semloc/mobe/mar$*", "semloc/*/mark"]


def test_only_the_driver_marks_rooms_the_viewer_cannot_even_with_a_leaked_secret(secure):
    op, v = session(secure, "operator"), session(secure, "viewer")
    b = secure.bridge
    marks = []
    b.on_mark = lambda room, scene: marks.append((room, scene))
    try:
        driver = TeleopClient(op, "mobe", name="operator1")
        driver.claim()
        secret = driver.secret
        rejected, bad = dict(b.decoder.rejected), b.cmd["bad_proof"]
        seq = 20_000
        for key in MARK_KEYS:
            for _ in range(5):
                seq += 1
                v.put(key, wire.encode_mark(seq, 0.0, secret, "FAKE"), congestion_control=BLOCK)
        # the operator's own wider spellings do not pass the robot's access control either
        for key in MARK_KEYS[1:]:
            op.put(key, wire.encode_mark(driver._next_seq(), 0.0, secret, "FAKE"), congestion_control=BLOCK)
        time.sleep(0.5)
        assert marks == [] and dict(b.decoder.rejected) == rejected  # dropped by Zenoh, before the bridge
        # an operator that is not the driver: its mark reaches the bridge and fails the proof
        op2 = session(secure, "operator")
        op2.put(KEYS.mark, wire.encode_mark(1, 0.0, bytes(16), "FAKE"), congestion_control=BLOCK)
        assert wait_for(lambda: b.cmd["bad_proof"] == bad + 1)
        op2.close()
        driver.mark("lab", "laboratory")  # the driver's mark arrives
        assert wait_for(lambda: marks == [("lab", "laboratory")])
        assert b.holder == driver.public_name
        driver.close()
        assert wait_for(lambda: b.holder is None)
    finally:
        b.on_mark = None
        op.close()
        v.close()


def test_the_viewer_cannot_claim_under_any_key_expression(secure):
    v = session(secure, "viewer")
    b = secure.bridge
    try:
        granted, before = 0, b.cmd["granted"]
        for key in CLAIM_KEYS:
            for rep in v.get(key, payload=wire.encode_claim(1, 0.0, "viewer"), timeout=0.5):
                if rep.ok is not None:
                    msg = wire.Decoder()(rep.ok.payload.to_bytes(), expect=wire.CLAIM_REPLY)
                    granted += bool(msg and msg.granted)
        assert granted == 0 and b.holder is None and b.cmd["granted"] == before
        with pytest.raises(TeleopRefused, match="no bridge for robot 'mobe' answered"):
            TeleopClient(v, "mobe", name="viewer").claim(timeout=0.5)
        assert b.holder is None
    finally:
        v.close()


def test_the_viewer_cannot_publish_a_pose_or_a_map_that_a_monitor_shows(secure):
    v, w = session(secure, "viewer"), session(secure, "viewer")  # w: an operator's monitor (another login)
    mon = MonitorClient(w)
    fakes = []
    raw = w.declare_subscriber("semloc/**", lambda s: fakes.append(str(s.key_expr))
                               if b"FAKE" in s.payload.to_bytes() else None)
    robot_source = []
    spy = v.declare_subscriber(KEYS.pose, lambda s: robot_source.append(s.source_info))
    try:
        assert wait_for(lambda: mon.robots.get("mobe") is not None and mon.robots["mobe"].zid == secure.bridge.zid)
        last = None
        for _ in range(3):
            res = next(secure.steps)
            secure.bridge.publish_result(res)
            last = str(res.pose.node_id)
            time.sleep(0.03)
        # the robot's last real pose has arrived (a loaded machine may deliver the three late)
        assert wait_for(lambda: robot_source and (mon.snapshot()["robots"][0]["pose"] or {}).get("node") == last)
        real = mon.snapshot()["robots"][0]["pose"]["node"]
        forged = zenoh.SourceInfo(robot_source[-1].source_id, 10**6)  # the robot's own id, copied
        fake = wire.encode_pose(10**6, 1e9, "FAKE", "classroom", None, 1.0, 1.0, 0.0)
        pub = v.declare_publisher(KEYS.pose, congestion_control=BLOCK)
        for key in POSE_KEYS:
            for _ in range(10):
                v.put(key, fake, congestion_control=BLOCK)
                v.put(key, fake, source_info=forged, congestion_control=BLOCK)
        for _ in range(10):
            pub.put(fake, source_info=forged)
        # an impostor map queryable and liveliness token are not allowed either
        q = v.declare_queryable(KEYS.map, lambda query: query.reply(KEYS.map, wire.encode_map(
            0, 0.0, {"robot": "mobe", "zid": str(v.zid()), "node_ids": ["FAKE"]})))
        tok = v.liveliness().declare_token(KEYS.alive)
        time.sleep(0.5)
        assert fakes == []  # not one of the 110 fake poses reached the other laptop
        snap = mon.snapshot()["robots"][0]
        assert snap["pose"]["node"] == real and snap["pose"]["node"] != "FAKE"
        m = mon.fetch_map("mobe")
        assert m is not None and m["zid"] == secure.bridge.zid and "FAKE" not in m["node_ids"]
        for t in (q, tok, pub):
            t.undeclare()
    finally:
        for e in (raw, spy):
            e.undeclare()
        mon.close()
        v.close()
        w.close()


def test_a_second_driver_that_knows_the_public_name_cannot_move_or_release(secure):
    s1, s2 = session(secure, "operator"), session(secure, "operator")  # same user, two laptops
    b, out = secure.bridge, secure.outputs
    try:
        a = TeleopClient(s1, "mobe", rate_hz=20, name="alice")
        a.start()
        a.set_target(0.1, 0.0)
        assert wait_for(lambda: near(b.last_output, (0.1, 0.0)), timeout=3)
        mon = MonitorClient(s2)
        assert wait_for(lambda: (((mon.snapshot()["robots"] or [{}])[0].get("status") or {}).get("teleop") or {})
                        .get("driver") == a.public_name)
        public = mon.snapshot()["robots"][0]["status"]["teleop"]["driver"]
        mon.close()
        assert a.secret.hex() not in public
        c = TeleopClient(s2, "mobe", name="alice")  # even under the holder's own name
        with pytest.raises(TeleopRefused, match=f"robot is driven by {public}"):
            c.claim()
        tag = public.split("#")[1]
        guesses = [public.encode()[:16], tag.encode().ljust(16, b"\0"), bytes.fromhex(tag) * 4, bytes(16)]
        before = dict(b.cmd)
        for seq, g in enumerate(guesses, 5000):
            s2.put(KEYS.cmd_vel, wire.encode_cmd_vel(seq, 0.0, g, -0.5, 0.0), congestion_control=BLOCK)
            s2.put(KEYS.cmd_vel, wire.encode_cmd_vel(seq + 100, 0.0, g, 0.0, 0.0, release=True),
                   congestion_control=BLOCK)
            rep = list(s2.get(KEYS.claim, payload=wire.encode_claim(seq + 200, 0.0, "alice", g, release=True),
                              timeout=1.0))
            assert not wire.decode(rep[0].ok.payload.to_bytes()).granted
        # and a replay of the holder's own command (here rebuilt; seq 1 was its claim: too old)
        s2.put(KEYS.cmd_vel, wire.encode_cmd_vel(1, 0.0, a.secret, -0.5, 0.0), congestion_control=BLOCK)
        assert wait_for(lambda: b.cmd["bad_proof"] - before.get("bad_proof", 0) == 3 * len(guesses)
                        and b.cmd["replayed"] - before.get("replayed", 0) == 1)
        time.sleep(0.2)
        assert b.holder == public and all(v >= 0 for _, v, _ in out.calls[-20:])
        assert near(b.last_output, (0.1, 0.0))  # the legitimate driver still drives
        a.close()
        assert wait_for(lambda: b.holder is None) and b.stop_events[-1][1] == "release"
        assert c.claim()  # free now: the second driver may take it
        c.close()
    finally:
        s1.close()
        s2.close()


def test_zenoh_matches_rules_by_inclusion_not_intersection(secure):
    """docs/bridge.md "How Zenoh matches the rules": an allowed key admits nothing wider."""
    op, v, v2 = session(secure, "operator"), session(secure, "viewer"), session(secure, "viewer")
    b, out = secure.bridge, secure.outputs
    narrow, wide = [], []
    subs = [v.declare_subscriber("semloc/*/*", lambda s: narrow.append(1)),  # inside semloc/**: allowed
            v2.declare_subscriber("**", lambda s: wide.append(1))]  # not inside it: refused by the robot
    try:
        driver = TeleopClient(op, "mobe", name="operator1")
        driver.claim()
        n, rejected = out.moves(), dict(b.decoder.rejected)
        for key in ("semloc/mobe/*", "semloc/**", "**", "semloc/mobe/cmd_$*", "semloc/*/cmd_vel"):
            op.put(key, wire.encode_cmd_vel(driver._next_seq(), 0.0, driver.secret, 0.3, 0.0), congestion_control=BLOCK)
        for key in ("semloc/*/map", "semloc/mobe/*", "**"):
            assert [r for r in v.get(key, timeout=0.5) if r.ok is not None] == []
        time.sleep(0.3)
        # the operator may put cmd_vel, but no wider spelling even reaches the bridge's key check
        assert out.moves() == n and dict(b.decoder.rejected) == rejected
        publish(secure, 3)
        assert wait_for(lambda: len(narrow) >= 3)
        assert wide == [] and len(v.get(KEYS.map, timeout=1.0).recv().ok.payload.to_bytes()) > 16
        driver.close()
    finally:
        for sub in subs:
            sub.undeclare()
        for x in (op, v, v2):
            x.close()


@pytest.mark.parametrize("cut", [signal.SIGSTOP, signal.SIGKILL], ids=["frozen", "killed"])
def test_deadman_and_liveliness_stop_hold_over_tls(secure, cut):
    b = secure.bridge
    after_cmd, after_cut, reason, gap = cut_a_driving_teleop(b, secure.outputs, secure.endpoint, cut,
                                                             ca=secure.certs / "ca.pem")
    if cut == signal.SIGSTOP:
        assert reason == "deadman" and deadman_in_time(after_cmd, b.deadman_timeout, gap), (after_cmd, gap)
    else:
        assert reason == "link_drop" and after_cut <= 0.6
    assert wait_for(lambda: b.holder is None, timeout=3)  # lease freed (link drop) or expired (frozen)
