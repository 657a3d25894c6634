"""Helpers for the bridge tests and benchmarks: waiting, recording on_cmd_vel, and the shipped
secure Zenoh configuration adapted to loopback (free port, certificates from make_certs.sh and a
users file in a temporary directory)."""
from __future__ import annotations

import subprocess
import threading
import time
from pathlib import Path

from semloc.bridge import make_config

REPO = Path(__file__).resolve().parents[1]
ZENOH_CONFIGS = REPO / "firmware_config" / "zenoh"
USERS = {"mobe": "robot-pw", "operator": "op-pw", "viewer": "vw-pw"}


def wait_for(pred, timeout=5.0, step=0.02):
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if pred():
            return True
        time.sleep(step)
    return pred()


def near(a, b, tol=1e-6):
    """float32 on the wire: 0.3 arrives as 0.30000001."""
    return all(abs(x - y) <= tol for x, y in zip(a, b))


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

    def moves(self):
        """How many outputs were not a stop (zero-hold repeats zeros on its own)."""
        with self.lock:
            return sum(1 for _, v, w in self.calls if (v, w) != (0.0, 0.0))

    def first_zero_after(self, t):
        with self.lock:
            return next((c[0] for c in self.calls if c[0] > t and c[1] == 0 and c[2] == 0), None)


def make_certs(directory: Path, host: str = "localhost") -> Path:
    """Run the shipped make_certs.sh into ``directory`` (CA and robot certificate for ``host``)."""
    subprocess.run(["sh", str(ZENOH_CONFIGS / "make_certs.sh"), str(directory), host], check=True,
                   capture_output=True)
    return Path(directory)


class SecureSetup:
    """The shipped robot-secure.json5 / laptop-secure.json5 on a free loopback port, with the
    certificates of ``certs`` and a users file of :data:`USERS` in ``tmp``."""

    def __init__(self, tmp: Path, certs: Path, port: int):
        self.certs, self.port = Path(certs), port
        self.users = Path(tmp) / "users.txt"
        self.users.write_text("".join(f"{u}:{p}\n" for u, p in USERS.items()))
        self.users.chmod(0o600)
        self.endpoint = f"tls/localhost:{port}"

    def robot_config(self):
        c = self.certs
        return make_config(ZENOH_CONFIGS / "robot-secure.json5", listen=[f"tls/127.0.0.1:{self.port}"], overrides={
            "transport/link/tls/root_ca_certificate": str(c / "ca.pem"),
            "transport/link/tls/listen_private_key": str(c / "robot-key.pem"),
            "transport/link/tls/listen_certificate": str(c / "robot.pem"),
            "transport/auth/usrpwd/password": USERS["mobe"],
            "transport/auth/usrpwd/dictionary_file": str(self.users),
        })

    def laptop_config(self, user, password=None, ca=None, mode=None):
        return secure_laptop_config(self.endpoint, ca or self.certs / "ca.pem", user,
                                    USERS.get(user, "") if password is None else password, mode)


def secure_laptop_config(endpoint: str, ca, user: str, password: str, mode=None):
    """The shipped laptop-secure.json5 connecting to ``endpoint`` with CA ``ca`` as ``user``."""
    return make_config(ZENOH_CONFIGS / "laptop-secure.json5", connect=[endpoint], mode=mode, overrides={
        "transport/link/tls/root_ca_certificate": str(ca),
        "transport/auth/usrpwd/user": user,
        "transport/auth/usrpwd/password": password,
    })


TELEOP_CHILD = """
import sys, time
sys.path.insert(0, sys.argv[1])
from bridge_helpers import USERS, secure_laptop_config
from semloc.bridge import TeleopClient, make_config
from semloc.bridge.session import open_session
endpoint, ca = sys.argv[2], sys.argv[3]
cfg = (secure_laptop_config(endpoint, ca, "operator", USERS["operator"]) if endpoint.startswith("tls/")
       else make_config(mode="client", connect=[endpoint]))
t = TeleopClient(open_session(cfg), "mobe", rate_hz=20, name="child")
t.start()
t.set_target(0.2, 0.0)
print("driving", flush=True)
time.sleep(60)
"""


def cut_a_driving_teleop(bridge, outputs: Outputs, endpoint: str, cut, ca=None, settle: float = 0.0):
    """Run a ``TeleopClient`` (20 Hz, target 0.2 m/s) in its own process against ``bridge`` over
    ``endpoint`` (tls/... uses the secure laptop config with CA ``ca``), then send it signal ``cut``
    (SIGSTOP: frozen, link up; SIGKILL: killed, link down). Returns (seconds from the last accepted
    command to the first zero output, seconds from the cut to it, the bridge's reason for that stop,
    the longest gap between two watchdog ticks meanwhile: how late a deadman could be)."""
    import os
    import signal
    import sys

    child = subprocess.Popen([sys.executable, "-c", TELEOP_CHILD, str(Path(__file__).parent), endpoint, str(ca)],
                             stdout=subprocess.PIPE, text=True)
    try:
        if child.stdout.readline().strip() != "driving" or not wait_for(
                lambda: near(bridge.last_output, (0.2, 0.0)), timeout=10):
            raise AssertionError("the teleop process did not drive the robot")
        time.sleep(settle)
        os.kill(child.pid, cut)
        t_cut = time.monotonic()
        if not wait_for(lambda: outputs.first_zero_after(t_cut) is not None, timeout=3, step=0.005):
            raise AssertionError("the robot did not stop")
        stop = outputs.first_zero_after(t_cut)
        reason = next(r for t, r in bridge.stop_events if t >= t_cut)
        last_cmd = bridge.lease.last_cmd_t
        return stop - last_cmd, stop - t_cut, reason, bridge.watchdog_gap(last_cmd)
    finally:
        os.kill(child.pid, signal.SIGKILL)
        child.wait(5)


def deadman_in_time(after_last_cmd: float, deadman: float, watchdog_gap: float) -> bool:
    """The deadman acted after its timeout and at the first watchdog tick past it (10 ms apart on an
    idle machine; a starved thread ticks later, and bridge.watchdog_gap() says by how much)."""
    return deadman < after_last_cmd <= deadman + max(watchdog_gap, 0.01) + 0.02


def layout_map(directory: Path) -> Path:
    """worlds/uc3m.yaml with a layout (map format 2): the three rooms side by side, 6 m x 5 m each,
    every node on a grid inside its room. For the monitor's map view."""
    import yaml

    from semloc.data import world_path

    doc = yaml.safe_load(Path(world_path("uc3m")).read_text())
    doc["semloc_map"] = 2
    rooms = [s["id"] for s in doc["supernodes"]]
    for k, s in enumerate(doc["supernodes"]):
        s["extent"] = [7.0 * k, 0.0, 7.0 * k + 6.0, 5.0]
    seen = {r: 0 for r in rooms}
    for n in doc["nodes"]:
        k, j = rooms.index(n["supernode"]), seen[n["supernode"]]
        seen[n["supernode"]] += 1
        n["position"] = [7.0 * k + 1.0 + 1.3 * (j % 4), 1.0 + 1.4 * (j // 4)]
    path = Path(directory) / "uc3m-layout.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path
