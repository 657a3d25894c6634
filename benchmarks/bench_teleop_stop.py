"""How fast the robot stops when its teleop goes quiet: deadman and liveliness stop over real Zenoh.

A teleop process (``TeleopClient`` at 20 Hz) drives a ``Bridge`` on loopback,
then is frozen (SIGSTOP: the link stays up, commands stop, the deadman must
act) or killed (SIGKILL: the TCP/TLS link closes, the driver's liveliness
token goes). Measured, per trial: the time from the last accepted command to
the bridge's first zero output (frozen), and from the kill to the first zero
(killed). Both over the shipped secure configuration (TLS, users, access
control; certificates made by make_certs.sh in a temporary directory) and
over plain TCP. The ratio column compares each figure with the deadman
timeout (0.5 s, firmware_config/robot/mobe.yaml).

    .venv/bin/python benchmarks/bench_teleop_stop.py [--trials 10]
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "src"))
sys.path.insert(0, str(HERE.parent / "tests"))  # the loopback adaptation of the shipped configs
from bridge_helpers import Outputs, SecureSetup, make_certs, near, wait_for  # noqa: E402
from semloc.bridge import Bridge, make_config  # noqa: E402
from semloc.bridge.motion import Profile  # noqa: E402
from semloc.util import free_port  # noqa: E402

CHILD = textwrap.dedent("""
    import sys, time
    sys.path.insert(0, sys.argv[1])
    from bridge_helpers import secure_laptop_config
    from semloc.bridge import TeleopClient, make_config
    from semloc.bridge.session import open_session
    endpoint, ca = sys.argv[2], sys.argv[3]
    cfg = (secure_laptop_config(endpoint, ca, "operator", "op-pw") if endpoint.startswith("tls/")
           else make_config(mode="client", connect=[endpoint]))
    t = TeleopClient(open_session(cfg), "mobe", rate_hz=20, name="bench")
    t.start()
    t.set_target(0.2, 0.0)
    print("driving", flush=True)
    time.sleep(60)
""")


def trial(bridge, out, endpoint, ca, cut) -> tuple:
    """(seconds to the first zero, the bridge's reason for that stop)."""
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(HERE.parent / "tests"), endpoint, str(ca)],
                             stdout=subprocess.PIPE, text=True)
    try:
        if child.stdout.readline().strip() != "driving" or not wait_for(
                lambda: near(bridge.last_output, (0.2, 0.0)), timeout=10):
            raise RuntimeError("the teleop process did not drive")
        time.sleep(0.3)  # steady state
        os.kill(child.pid, cut)
        t_cut = time.monotonic()
        if not wait_for(lambda: out.first_zero_after(t_cut) is not None, timeout=3, step=0.005):
            raise RuntimeError("the robot did not stop")
        stop = out.first_zero_after(t_cut)
        reason = next(r for t, r in bridge.stop_events if t >= t_cut)
        return stop - (bridge.lease.last_cmd_t if cut == signal.SIGSTOP else t_cut), reason
    finally:
        os.kill(child.pid, signal.SIGKILL)
        child.wait(5)
        wait_for(lambda: bridge.holder is None, timeout=3)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=10, help="trials per link and cut (default 10)")
    args = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="semloc-bench-"))
    setup = SecureSetup(tmp, make_certs(tmp / "certs"), free_port())
    tcp_port = free_port()
    links = {
        "TLS, shipped secure config": (setup.robot_config(), setup.endpoint, setup.certs / "ca.pem"),
        "plain TCP": (make_config(listen=[f"tcp/127.0.0.1:{tcp_port}"]), f"tcp/127.0.0.1:{tcp_port}", "-"),
    }
    rows = []
    for link, (cfg, endpoint, ca) in links.items():
        out = Outputs()
        with Bridge("mobe", config=cfg, on_cmd_vel=out, profile=Profile()) as bridge:
            for cut, what in ((signal.SIGSTOP, "deadman: last command -> zero (process frozen)"),
                              (signal.SIGKILL, "liveliness: kill -> zero (process killed)")):
                got = [trial(bridge, out, endpoint, ca, cut) for _ in range(args.trials)]
                ms = np.array([dt for dt, _ in got]) * 1e3
                reasons = ",".join(sorted({r for _, r in got}))
                rows.append((link, what, ms, reasons, bridge.deadman_timeout * 1e3))
                print(f"  {link}: {what} done", file=sys.stderr)
    print(f"\nstop latency over Zenoh on loopback, {args.trials} trials each (teleop at 20 Hz)")
    print(f"{'link':<28} {'measured':<48} {'median ms':>9} {'max ms':>8} {'x deadman':>9}  stop reason")
    for link, what, ms, reasons, deadman in rows:
        print(f"{link:<28} {what:<48} {np.median(ms):>9.1f} {ms.max():>8.1f} {np.median(ms) / deadman:>9.3f}  {reasons}")


if __name__ == "__main__":
    main()
