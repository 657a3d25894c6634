"""A fleet through a real Zenoh router on loopback (issue #15): a `semloc router` process, three
stand-in robots (`python -m semloc.bridge.demo`: the real pipeline on synthetic events) connected
to it, and a `semloc monitor --record` process connected to it, read through its web API.

One scenario, in order (module fixtures, one set of processes): discovery of all three; a robot
that exits goes offline and comes back online when it returns; the router is killed and restarted
— the robots go on localizing and publishing locally, the monitor shows them offline and recovers
without a restart, a teleop through the router stops its robot by the liveliness/deadman stop when
the router goes, and no stale backlog arrives when it comes back; the monitor's MCAP, finished on
SIGINT, is read by the `mcap` package's own reader with every robot's channels, and `semloc report`
reads one robot out of it."""
import json
import signal
import subprocess
import sys
import threading
import time
import urllib.request

import pytest

zenoh = pytest.importorskip("zenoh")
mcap_reader = pytest.importorskip("mcap.reader")

from bridge_helpers import wait_for  # noqa: E402
from semloc.bridge import TeleopClient, make_config, wire  # noqa: E402
from semloc.bridge.session import open_session  # noqa: E402
from semloc.util import free_port  # noqa: E402

pytestmark = [pytest.mark.zenoh, pytest.mark.slow]
PY = sys.executable
ROBOTS = ["mobe", "mobe2", "mobe3"]
TOPICS = ["pose", "supernodes", "nodes", "nodes_g", "scene", "status", "map", "alive"]


class Proc:
    """A child process whose stdout lines are collected with their arrival time."""

    def __init__(self, argv, name):
        self.name = name
        self.p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, bufsize=1)
        self.lines, self.err = [], []
        threading.Thread(target=self._read, args=(self.p.stdout, self.lines), daemon=True).start()
        threading.Thread(target=self._read, args=(self.p.stderr, self.err), daemon=True).start()

    @staticmethod
    def _read(stream, into):
        for line in stream:
            into.append((time.monotonic(), line.rstrip("\n")))

    def stop(self, sig=signal.SIGTERM, timeout=10):
        if self.p.poll() is None:
            self.p.send_signal(sig)
            try:
                self.p.wait(timeout)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait(5)
        return self.p.returncode


class Fleet:
    def __init__(self, tmp):
        self.tmp = tmp
        self.port = free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.direct = f"tcp/127.0.0.1:{free_port()}"  # mobe also listens: a local subscriber watches it
        self.web = free_port()
        self.record = tmp / "fleet.mcap"
        self.robots = {}
        self.router = None
        self.monitor = None

    def start_router(self):
        self.router = Proc([PY, "-m", "semloc", "router", "--listen", self.endpoint], "router")
        assert wait_for(lambda: any("listening on" in ln for _, ln in self.router.err), timeout=20), self.router.err

    def start_robot(self, name):
        extra = ["--listen", self.direct] if name == "mobe" else []
        self.robots[name] = Proc([PY, "-m", "semloc.bridge.demo", "--connect", self.endpoint, "--robot", name,
                                  "--rate", "20", "--seed", str(ROBOTS.index(name)), *extra], name)

    def start_monitor(self):
        self.monitor = Proc([PY, "-m", "semloc", "monitor", "--connect", self.endpoint, "--robot", "mobe*",
                             "--web-port", str(self.web), "--no-terminal", "--record", str(self.record)], "monitor")

    def state(self):
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{self.web}/api/state", timeout=2) as r:
                return {x["name"]: x for x in json.load(r)["robots"]}
        except OSError:
            return {}

    def online(self):
        return {n for n, r in self.state().items() if r["online"] and r["map_loaded"] and r["pose"]}

    def pose_stamp(self, name):
        r = self.state().get(name) or {}
        return (r.get("pose") or {}).get("stamp")


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    f = Fleet(tmp_path_factory.mktemp("fleet"))
    f.start_router()
    for name in ROBOTS:
        f.start_robot(name)
    f.start_monitor()
    try:
        yield f
    finally:
        for p in [f.monitor, *f.robots.values(), f.router]:
            if p is not None:
                p.stop(signal.SIGKILL if p is not f.monitor else signal.SIGINT)


def test_1_the_monitor_discovers_every_robot_through_the_router(fleet):
    assert wait_for(lambda: fleet.online() == set(ROBOTS), timeout=30), (fleet.state(), fleet.monitor.err)
    st = fleet.state()
    for name in ROBOTS:
        assert st[name]["link"] == "ok" and st[name]["zid"]  # trusted: its own session answered its map
        assert st[name]["supernodes"] and st[name]["nodes"]["n"] == 20
    assert len({st[n]["zid"] for n in ROBOTS}) == 3


def test_2_a_robot_that_exits_goes_offline_and_comes_back_online(fleet):
    fleet.robots["mobe2"].stop(signal.SIGTERM)
    assert wait_for(lambda: not fleet.state()["mobe2"]["online"], timeout=5)
    st = fleet.state()
    assert st["mobe2"]["link"] == "gone" and st["mobe2"]["offline_since"]
    assert st["mobe"]["online"] and st["mobe3"]["online"]  # the others are not affected
    fleet.start_robot("mobe2")
    assert wait_for(lambda: "mobe2" in fleet.online(), timeout=30)
    st = fleet.state()["mobe2"]
    assert st["comebacks"] == 1 and [e for _, e in st["events"]][-2:] == ["offline", "online"]


def test_3_the_router_restarts_and_everyone_recovers_without_a_restart(fleet):
    assert wait_for(lambda: fleet.online() == set(ROBOTS), timeout=30)
    # a local observer of mobe (directly on its listen endpoint) and a teleop through the router
    local = open_session(make_config(mode="client", connect=[fleet.direct]))
    seen = []  # (monotonic, stamp) of every pose mobe publishes, as a local observer sees it
    sub = local.declare_subscriber("semloc/mobe/pose",
                                   lambda s: seen.append((time.monotonic(), wire.decode(s.payload.to_bytes()).stamp)))
    driver_session = open_session(make_config(mode="client", connect=[fleet.endpoint]))
    driver = TeleopClient(driver_session, "mobe", rate_hz=20, name="fleet-test")
    try:
        driver.start()
        driver.set_target(0.1, 0.0)
        robot = fleet.robots["mobe"]

        def moving():
            moves = [ln for _, ln in robot.lines if ln.startswith("cmd_vel") and "+0.000 angular" not in ln]
            return bool(moves)

        assert wait_for(moving, timeout=5), robot.lines[-5:]
        comebacks = {n: fleet.state()[n]["comebacks"] for n in ROBOTS}

        t_down = time.monotonic()
        fleet.router.stop(signal.SIGKILL)
        # the teleop's token went with the router: the robot stops at once (link_drop), else by its deadman
        assert wait_for(lambda: any(t > t_down and "linear_x=+0.000" in ln for t, ln in robot.lines), timeout=2)
        t_stop = next(t for t, ln in robot.lines if t > t_down and "linear_x=+0.000" in ln)
        assert t_stop - t_down <= 0.6
        # the monitor shows every robot offline (its link to the router went)
        assert wait_for(lambda: not any(r["online"] for r in fleet.state().values()), timeout=5)
        # the robots go on localizing and publishing locally
        n0 = len(seen)
        time.sleep(1.5)
        assert len(seen) - n0 >= 15  # 20 Hz
        for name in ROBOTS:
            assert fleet.robots[name].p.poll() is None
        t_up = time.monotonic()
        outage = [st for t, st in seen if t_down + 0.3 < t < t_up]  # published while no router existed
        fleet.start_router()
        assert wait_for(lambda: fleet.online() == set(ROBOTS), timeout=20), fleet.state()
        st = fleet.state()
        for name in ROBOTS:
            assert st[name]["comebacks"] == comebacks[name] + 1
        # newest pose wins: the monitor's current pose is fresh, and no pose of the outage ever reached it
        time.sleep(0.5)
        assert fleet.pose_stamp("mobe") >= max(outage)
        fleet.outage = (min(outage), max(outage))
    finally:
        driver.close()
        sub.undeclare()
        local.close()
        driver_session.close()


def test_4_the_fleet_recording_is_read_by_the_mcap_reader_with_every_robots_channels(fleet, tmp_path):
    time.sleep(0.5)
    assert fleet.monitor.stop(signal.SIGINT, timeout=20) == 0, fleet.monitor.err
    assert fleet.record.exists() and not (fleet.tmp / "fleet.mcap.partial").exists()
    assert not list(fleet.tmp.glob(".fleet.mcap.*.tmp"))
    with open(fleet.record, "rb") as fh:
        reader = mcap_reader.make_reader(fh)  # the mcap package's reader, not semloc's
        summary = reader.get_summary()
        topics = {c.topic for c in summary.channels.values()}
        for name in ROBOTS:
            for t in TOPICS:
                assert f"semloc/{name}/{t}" in topics
        assert {c.message_encoding for c in summary.channels.values()} == {"json"}
        assert {s.encoding for s in summary.schemas.values()} == {"jsonschema"}
        counts = {summary.channels[cid].topic: n for cid, n in summary.statistics.channel_message_counts.items()}
        for name in ROBOTS:
            assert counts[f"semloc/{name}/pose"] > 20
        poses = []
        alive = []
        for schema, channel, msg in reader.iter_messages(topics=["semloc/mobe/pose", "semloc/mobe2/alive"]):
            obj = json.loads(msg.data)
            (poses if channel.topic.endswith("pose") else alive).append(obj)
    # no pose published during the outage reached the monitor (nothing queued, nothing replayed)
    lo, hi = fleet.outage
    assert not [p for p in poses if lo <= p["stamp"] <= hi]
    assert [p["stamp"] for p in poses] == sorted(p["stamp"] for p in poses)
    assert [a["online"] for a in alive][:3] == [True, False, True]  # mobe2's exit and return

    out = tmp_path / "report"
    r = subprocess.run([PY, "-m", "semloc", "report", str(fleet.record), "--robot", "mobe", "--out", str(out),
                        "--json"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary["steps"] >= 20 and (out / "report.html").exists() and (out / "fig7.png").exists()
    r = subprocess.run([PY, "-m", "semloc", "report", str(fleet.record), "--out", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "3 robots recorded (mobe, mobe2, mobe3): choose one with --robot" in r.stderr
