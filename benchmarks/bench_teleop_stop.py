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
import signal
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "src"))
sys.path.insert(0, str(HERE.parent / "tests"))  # the loopback adaptation of the shipped configs
from bridge_helpers import Outputs, SecureSetup, cut_a_driving_teleop, make_certs, wait_for  # noqa: E402
from semloc.bridge import Bridge, make_config  # noqa: E402
from semloc.bridge.motion import Profile  # noqa: E402
from semloc.util import free_port  # noqa: E402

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
    rows, gaps = [], []
    for link, (cfg, endpoint, ca) in links.items():
        out = Outputs()
        with Bridge("mobe", config=cfg, on_cmd_vel=out, profile=Profile()) as bridge:
            for cut, what in ((signal.SIGSTOP, "deadman: last command -> zero (process frozen)"),
                              (signal.SIGKILL, "liveliness: kill -> zero (process killed)")):
                got = []
                for _ in range(args.trials):
                    got.append(cut_a_driving_teleop(bridge, out, endpoint, cut, ca=ca, settle=0.3))
                    wait_for(lambda: bridge.holder is None, timeout=3)  # a frozen driver's lease expires
                ms = np.array([a if cut == signal.SIGSTOP else b for a, b, _, _ in got]) * 1e3
                reasons = ",".join(sorted({r for _, _, r, _ in got}))
                gaps.append(max(g for _, _, _, g in got) * 1e3)
                rows.append((link, what, ms, reasons, bridge.deadman_timeout * 1e3))
                print(f"  {link}: {what} done", file=sys.stderr)
    print(f"\nstop latency over Zenoh on loopback, {args.trials} trials each (teleop at 20 Hz)")
    print(f"{'link':<28} {'measured':<48} {'median ms':>9} {'max ms':>8} {'x deadman':>9}  stop reason")
    for link, what, ms, reasons, deadman in rows:
        print(f"{link:<28} {what:<48} {np.median(ms):>9.1f} {ms.max():>8.1f} {np.median(ms) / deadman:>9.3f}  "
              f"{reasons}")
    print(f"longest gap between two watchdog ticks (nominally 10 ms): {max(gaps):.1f} ms")


if __name__ == "__main__":
    main()
