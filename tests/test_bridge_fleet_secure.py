"""The shipped secure fleet configuration through a real router session on loopback: router-secure.json5
(TLS with certificates from make_certs.sh, user/password logins, access control) with two robots on
robot-fleet-secure.json5 and laptops on laptop-secure.json5, all connected to the router only.

What must hold through the router (docs/bridge.md, "A fleet through routers"): every robot is seen by
a viewer; the operator drives; the viewer cannot command (even with a leaked lease secret) or claim
under any key expression; neither the viewer nor another robot can publish a pose under a robot's
keys; and a robot's own access control (robot-secure.json5) refuses everything that comes through a
router — which is why the rules are enforced on the router."""
import time

import pytest

zenoh = pytest.importorskip("zenoh")

from bridge_helpers import ZENOH_CONFIGS, Outputs, make_certs, secure_laptop_config, wait_for  # noqa: E402
from semloc.bridge import Bridge, MonitorClient, TeleopClient, TeleopRefused, make_config, wire  # noqa: E402
from semloc.bridge.demo import default_world, synthetic_steps  # noqa: E402
from semloc.bridge.motion import Profile  # noqa: E402
from semloc.bridge.session import open_session  # noqa: E402
from semloc.util import free_port  # noqa: E402

pytestmark = pytest.mark.zenoh
USERS = {"mobe": "r1-pw", "mobe2": "r2-pw", "operator": "op-pw", "viewer": "vw-pw"}
CMD_KEYS = ["semloc/mobe/cmd_vel", "semloc/mobe/*", "semloc/**", "**", "semloc/*/cmd_vel", "semloc/mobe/cmd_$*"]
CLAIM_KEYS = ["semloc/mobe/teleop/claim", "semloc/mobe/teleop/*", "semloc/**", "**"]
POSE_KEYS = ["semloc/mobe/pose", "semloc/mobe/*", "semloc/**", "**"]
UC3M = default_world()


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fleet-secure")
    certs = make_certs(tmp / "certs")
    import subprocess

    subprocess.run(["sh", str(ZENOH_CONFIGS / "make_certs.sh"), str(certs), "localhost", "127.0.0.1", "router"],
                   check=True, capture_output=True)
    users = tmp / "users.txt"
    users.write_text("".join(f"{u}:{p}\n" for u, p in USERS.items()))
    users.chmod(0o600)
    port = free_port()
    f = type("F", (), {})()
    f.certs, f.users, f.endpoint = certs, users, f"tls/localhost:{port}"
    f.router = open_session(make_config(ZENOH_CONFIGS / "router-secure.json5", listen=[f"tls/127.0.0.1:{port}"],
                                        overrides={
        "transport/link/tls/root_ca_certificate": str(certs / "ca.pem"),
        "transport/link/tls/listen_private_key": str(certs / "router-key.pem"),
        "transport/link/tls/listen_certificate": str(certs / "router.pem"),
        "transport/auth/usrpwd/dictionary_file": str(users)}), "the router")
    f.outputs = {n: Outputs() for n in ("mobe", "mobe2")}
    f.bridges = {n: Bridge(n, config=robot_config(f, n), world=UC3M, on_cmd_vel=f.outputs[n], profile=Profile(),
                           status_hz=5.0) for n in ("mobe", "mobe2")}
    f.steps = {n: synthetic_steps(UC3M, seed=i) for i, n in enumerate(f.bridges)}
    yield f
    for b in f.bridges.values():
        b.close()
    f.router.close()


def robot_config(f, name):
    return make_config(ZENOH_CONFIGS / "robot-fleet-secure.json5", connect=[f.endpoint], overrides={
        "transport/link/tls/root_ca_certificate": str(f.certs / "ca.pem"),
        "transport/auth/usrpwd/user": name, "transport/auth/usrpwd/password": USERS[name]})


def laptop(f, user):
    return open_session(secure_laptop_config(f.endpoint, f.certs / "ca.pem", user, USERS[user]), f"laptop {user}")


def publish(f, n=3):
    for _ in range(n):
        for name, b in f.bridges.items():
            b.publish_result(next(f.steps[name]))
        time.sleep(0.03)


def test_a_viewer_sees_every_robot_through_the_router(fleet):
    assert all(b.authenticated for b in fleet.bridges.values())  # logged in to the router, its only link
    v = laptop(fleet, "viewer")
    mon = MonitorClient(v)
    try:
        assert wait_for(lambda: {n for n, r in mon.robots.items() if r.zid} == {"mobe", "mobe2"}, timeout=10)
        publish(fleet, 5)
        assert wait_for(lambda: all(r["pose"] for r in mon.snapshot()["robots"]))
        snap = {r["name"]: r for r in mon.snapshot()["robots"]}
        for name, b in fleet.bridges.items():
            assert snap[name]["zid"] == b.zid and not snap[name]["ignored"].get("foreign")
        assert mon.fetch_posterior("mobe2").p.size == UC3M.N
    finally:
        mon.close()
        v.close()


def test_the_operator_drives_and_the_viewer_cannot_command_or_claim_through_the_router(fleet):
    op, v = laptop(fleet, "operator"), laptop(fleet, "viewer")
    b, out = fleet.bridges["mobe"], fleet.outputs["mobe"]
    try:
        driver = TeleopClient(op, "mobe", name="op1")
        driver.claim()
        driver.send(0.05, 0.0)
        assert wait_for(lambda: out.moves() >= 1)
        n, accepted = out.moves(), b.cmd["accepted"]
        seq = 50_000
        for key in CMD_KEYS:  # the worst case: the viewer holds the driver's secret
            for _ in range(10):
                seq += 1
                v.put(key, wire.encode_cmd_vel(seq, 0.0, driver.secret, 0.4, 0.0))
        granted = 0
        for key in CLAIM_KEYS:
            for rep in v.get(key, payload=wire.encode_claim(1, 0.0, "viewer"), timeout=0.5):
                granted += rep.ok is not None
        marks = []
        b.on_mark = lambda room, scene: marks.append((room, scene))
        for key in ["semloc/mobe/mark", "semloc/mobe/*", "semloc/**", "semloc/*/mark"]:  # room marks likewise
            for _ in range(5):
                seq += 1
                v.put(key, wire.encode_mark(seq, 0.0, driver.secret, "FAKE"))
        time.sleep(0.4)
        assert out.moves() == n and b.cmd["accepted"] == accepted  # 0 of 60 reached the robot
        assert granted == 0 and b.holder == driver.public_name
        assert marks == [] and not b.cmd["marks"]
        driver.mark("lab", "laboratory")  # the operator's marks pass the router
        assert wait_for(lambda: marks == [("lab", "laboratory")])
        b.on_mark = None
        with pytest.raises(TeleopRefused, match="no bridge for robot 'mobe' answered"):
            TeleopClient(v, "mobe", name="viewer").claim(timeout=0.5)
        driver.close()
        assert wait_for(lambda: b.holder is None)
    finally:
        op.close()
        v.close()


def test_neither_a_viewer_nor_another_robot_can_publish_under_a_robots_keys(fleet):
    v, w = laptop(fleet, "viewer"), laptop(fleet, "viewer")
    fakes = []
    raw = w.declare_subscriber("semloc/*/*", lambda s: fakes.append(str(s.key_expr))
                               if b"FAKE" in s.payload.to_bytes() else None)
    other = fleet.bridges["mobe2"].session  # robot mobe2's own logged-in session
    try:
        time.sleep(0.3)
        fake = wire.encode_pose(10**6, 1e9, "FAKE", "classroom", None, 1.0, 1.0, 0.0)
        for key in POSE_KEYS:
            for _ in range(5):
                v.put(key, fake)
                other.put(key, fake)
        other.put("semloc/mobe2/pose", wire.encode_pose(10**6, 1e9, "FAKE-OWN", "garage", None, 1.0, 1.0, 0.0))
        time.sleep(0.5)
        # 40 fakes under mobe's keys dropped at the router; mobe2 may publish under its own prefix
        assert fakes == ["semloc/mobe2/pose"]
    finally:
        raw.undeclare()
        v.close()
        w.close()


def test_a_robots_own_access_control_refuses_everything_through_a_router(fleet, tmp_path):
    """robot-secure.json5 with `connect` to the router: the router logged in as nobody to the robot,
    so the robot's rules by user name deny it all (the reason for robot-fleet-secure.json5)."""
    rp = free_port()
    cfg = make_config(ZENOH_CONFIGS / "robot-secure.json5", listen=[f"tls/127.0.0.1:{rp}"], connect=[fleet.endpoint],
                      overrides={
        "transport/link/tls/root_ca_certificate": str(fleet.certs / "ca.pem"),
        "transport/link/tls/listen_private_key": str(fleet.certs / "robot-key.pem"),
        "transport/link/tls/listen_certificate": str(fleet.certs / "robot.pem"),
        "transport/auth/usrpwd/password": USERS["mobe"],
        "transport/auth/usrpwd/dictionary_file": str(fleet.users)})
    out = Outputs()
    # a third robot name would need router rules: reuse mobe's user on a second bridge named mobe
    b = Bridge("mobe", config=cfg, world=UC3M, on_cmd_vel=out, profile=Profile())
    op = laptop(fleet, "operator")
    try:
        time.sleep(1.0)
        answers = [r for r in op.get("semloc/mobe/map", timeout=1.0, target=zenoh.QueryTarget.ALL,
                                     consolidation=zenoh.ConsolidationMode.NONE) if r.ok is not None]
        zids = {str(r.replier_id.zid) for r in answers}
        assert b.zid not in zids and fleet.bridges["mobe"].zid in zids  # only the fleet robot answers
    finally:
        op.close()
        b.close()
