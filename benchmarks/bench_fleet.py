"""A fleet through one Zenoh router against the same robots connected directly, on this machine.

    .venv/bin/python benchmarks/bench_fleet.py [--robots 1 5 20] [--rate 30] [--seconds 6]

For each N: N stand-in robots (``python -m semloc.bridge.demo``: the real pipeline on synthetic
events, publishing every step at --rate Hz, each in its own process) are started once; each both
listens on its own port and connects to the router's. Then, in the same run:

* **direct**: one monitor (a :class:`MonitorClient` in this process, a peer connecting to every
  robot's port; no router running);
* **router**: a ``semloc router`` process is started and the monitor (a client of the router only)
  watches the same robots through it.

Printed per N and path: bytes per robot per second (the payloads the monitor receives, Zenoh
framing excluded), publish-to-monitor latency p50 / p99 of the pose (the robot session's Zenoh
timestamp, ``--timestamping``, against the monitor's clock: one machine, one clock), the age of
each robot's newest pose at the monitor (sampled every 0.1 s: median and worst over robots and
samples), the pose rate received per robot, and CPU (% of one core) of the router, of the monitor
process and of all robots together. The machine has 2 shared cores: 20 robots + router + monitor
on it is a stress case (the robots' own pipelines compete with the router for the CPU).
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
PY = sys.executable
TICK = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            f = fh.read().rsplit(")", 1)[1].split()
        return (int(f[11]) + int(f[12])) / TICK  # utime + stime
    except OSError:
        return float("nan")


def start_robots(n, router_ep, rate):
    from semloc.util import free_port

    robots = []
    for k in range(n):
        ep = f"tcp/127.0.0.1:{free_port()}"
        p = subprocess.Popen([PY, "-m", "semloc.bridge.demo", "--robot", f"bot{k:02d}", "--rate", str(rate),
                              "--listen", ep, "--connect", router_ep, "--seed", str(200 + k), "--timestamping"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        robots.append((p, ep))
    return robots


class Probe:
    """Latency and bytes, per robot, from a subscriber beside the monitor on its session."""

    def __init__(self, session):
        self.lock = threading.Lock()
        self.reset()
        self.subs = [session.declare_subscriber("semloc/*/*", self._on)]

    def reset(self):
        with getattr(self, "lock", threading.Lock()):
            self.lat = []
            self.bytes = {}
            self.poses = {}
            self.newest = {}  # robot -> publish time (s, wall clock) of its newest pose

    def _on(self, sample):
        now = time.time()
        key = str(sample.key_expr)
        parts = key.split("/")
        if len(parts) != 3:
            return
        robot, topic = parts[1], parts[2]
        n = len(sample.payload)
        with self.lock:
            self.bytes[robot] = self.bytes.get(robot, 0) + n
            if topic == "pose" and sample.timestamp is not None:
                t_pub = sample.timestamp.get_time().timestamp()
                self.lat.append(now - t_pub)
                self.poses[robot] = self.poses.get(robot, 0) + 1
                self.newest[robot] = max(self.newest.get(robot, 0.0), t_pub)

    def close(self):
        for s in self.subs:
            s.undeclare()


def measure(session, n, seconds, procs, robot_pids):
    from semloc.bridge import MonitorClient

    mon = MonitorClient(session)
    probe = Probe(session)
    t_end = time.monotonic() + 60
    while time.monotonic() < t_end:  # every robot found and trusted
        if sum(1 for r in list(mon.robots.values()) if r.zid and r.alive) == n:
            break
        time.sleep(0.2)
    found = sum(1 for r in list(mon.robots.values()) if r.zid)
    time.sleep(1.0)  # warm-up
    probe.reset()
    cpu0 = {k: cpu_seconds(p) for k, p in procs.items()}
    rob0 = sum(cpu_seconds(p) for p in robot_pids)
    t0 = time.monotonic()
    ages = []
    while time.monotonic() - t0 < seconds:
        time.sleep(0.1)
        now = time.time()
        with probe.lock:
            ages += [now - t for t in probe.newest.values()]
        mon.snapshot()  # what a page poll costs the monitor
    dt = time.monotonic() - t0
    cpu = {k: 100 * (cpu_seconds(p) - cpu0[k]) / dt for k, p in procs.items()}
    cpu["robots"] = 100 * (sum(cpu_seconds(p) for p in robot_pids) - rob0) / dt
    with probe.lock:
        lat = np.array(probe.lat) * 1e3
        per_robot_bytes = [b / dt for b in probe.bytes.values()]
        rates = [c / dt for c in probe.poses.values()]
    probe.close()
    mon.close()
    ages = np.array(ages) * 1e3 if ages else np.array([np.nan])
    return {"found": found, "bytes": float(np.mean(per_robot_bytes)) if per_robot_bytes else 0.0,
            "p50": float(np.percentile(lat, 50)) if lat.size else np.nan,
            "p99": float(np.percentile(lat, 99)) if lat.size else np.nan,
            "age50": float(np.median(ages)), "agemax": float(np.max(ages)),
            "hz": float(np.mean(rates)) if rates else 0.0, "cpu": cpu}


def run_n(n, rate, seconds):
    from semloc.bridge import make_config
    from semloc.bridge.session import open_session
    from semloc.util import free_port

    router_ep = f"tcp/127.0.0.1:{free_port()}"
    robots = start_robots(n, router_ep, rate)
    out = {}
    router = None
    try:
        time.sleep(min(3.0 + 0.4 * n, 12.0))  # the robots start (imports, map, first steps)
        s = open_session(make_config(mode="peer", connect=[ep for _, ep in robots], listen=[],
                                     overrides={"scouting/gossip/enabled": False}))
        out["direct"] = measure(s, n, seconds, {"monitor": os.getpid()}, [p.pid for p, _ in robots])
        s.close()
        router = subprocess.Popen([PY, "-m", "semloc", "router", "--listen", router_ep],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        router.stderr.readline()
        s = open_session(make_config(mode="client", connect=[router_ep]))
        out["router"] = measure(s, n, seconds, {"monitor": os.getpid(), "router": router.pid},
                                [p.pid for p, _ in robots])
        s.close()
    finally:
        for p, _ in robots:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGINT)
        for p, _ in robots:
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
        if router is not None:
            router.terminate()
            router.wait(10)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, nargs="+", default=[1, 5, 20], metavar="N")
    ap.add_argument("--rate", type=float, default=30.0, help="steps per second per robot (default 30)")
    ap.add_argument("--seconds", type=float, default=6.0, help="measured seconds per N and path (default 6)")
    args = ap.parse_args(argv)
    print(f"bench_fleet: {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}, robots at {args.rate:g} Hz, "
          f"{args.seconds:g} s measured per row", flush=True)
    head = (f"{'N':>3} {'path':<7} {'found':>5} {'B/robot/s':>10} {'pose Hz':>8} {'lat p50 ms':>10} "
            f"{'lat p99 ms':>10} {'age p50 ms':>10} {'age max ms':>10} {'router %':>8} {'monitor %':>9} "
            f"{'robots %':>8}")
    print(head)
    rows = {}
    for n in args.robots:
        res = run_n(n, args.rate, args.seconds)
        rows[n] = res
        for path in ("direct", "router"):
            r = res[path]
            c = r["cpu"]
            print(f"{n:>3} {path:<7} {r['found']:>5} {r['bytes']:>10.0f} {r['hz']:>8.1f} {r['p50']:>10.2f} "
                  f"{r['p99']:>10.2f} {r['age50']:>10.1f} {r['agemax']:>10.1f} "
                  f"{c.get('router', float('nan')):>8.1f} {c['monitor']:>9.1f} {c['robots']:>8.1f}", flush=True)
        d, r = res["direct"], res["router"]
        print(f"    router/direct: latency p50 x{r['p50'] / d['p50']:.2f}, p99 x{r['p99'] / d['p99']:.2f}, "
              f"bytes x{r['bytes'] / max(d['bytes'], 1e-9):.2f}", flush=True)
    return rows


if __name__ == "__main__":
    main()
