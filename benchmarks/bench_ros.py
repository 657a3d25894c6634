#!/usr/bin/env python3
"""ROS end to end and the embedded budget: each node's CPU share with the camera at 30 Hz VGA,
image -> pose latency and drops, and the same graph held to one core at half speed.

    source scripts/semloc_env.sh && .venv/bin/python benchmarks/bench_ros.py [--duration 20] [--resolution vga]

Runs, on a simulated recording (uc3m, seed 7):

1. the offline pipeline (Pipeline.process, no ROS, as fast as it goes): the baseline;
2. replay.launch at rate 1 (the camera at the recording's 30 Hz): per-node CPU time from
   /proc/<pid>/stat over the run (share of one core), the semantic pose rate and the latency
   image stamp -> pose seen by a subscriber in this process, and every node's drops by reason;
3. the same with the whole graph (roslaunch and every node it starts) on one core at half
   speed: CPU 0 only (sched_setaffinity) and a CPU quota of 50 % of it, through the first
   mechanism this machine allows: cgroup v2 ``cpu.max`` in a sub-cgroup, cgroup v1
   ``cpu.cfs_quota_us``, ``systemd-run --scope -p CPUQuota=50%``, else a duty-cycle throttler
   (SIGSTOP/SIGCONT of the launch's process group, 10 ms of every 20 ms). The camera replays
   like a live camera there (``skip_late``: frames the graph is too slow for are dropped, not
   queued), so the figures show whether the graph drops frames and keeps its latency bounded;
4. optionally replay.launch at ``--fast-rate`` (the graph's ceiling).

Starts its own roscore on a free loopback port and stops everything it started; this process
(the subscriber) and roscore stay outside the quota.
"""
from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np
from semloc.util import free_port, stop_process_group  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
UC3M = os.path.join(ROOT, "worlds", "uc3m.yaml")
NODES = ("camera_node", "recognition_node", "localization_node")
TICK = os.sysconf("SC_CLK_TCK")


def make_recording(path, duration, resolution, fps):
    semloc = os.path.join(os.path.dirname(sys.executable), "semloc")
    subprocess.run([semloc, "simulate", "--world", UC3M, "--seed", "7", "--duration", str(duration), "--fps", str(fps),
                    "--resolution", resolution, "--out", path], check=True, stdout=subprocess.DEVNULL)


def offline_rate(path, models=None) -> tuple[float, int, float]:
    """Pipeline.process over every frame (rate 0): frames/s, frames, perception share."""
    from semloc.core import load_map
    from semloc.drivers import recording_driver
    from semloc.pipeline import Pipeline

    pipe = Pipeline(load_map(UC3M), models_dir=models)
    frames, t_rec, t_all = 0, 0.0, 0.0
    with recording_driver(path, rate=0) as drv:
        for frame in drv:
            t0 = time.perf_counter()
            rec = pipe.recognize(frame)
            t1 = time.perf_counter()
            pipe.localize(rec.detections, rec.scene, frame.odom_heading, frame.t, truth=frame.truth, seq=frame.seq,
                          p0=rec.p0)
            t_all += time.perf_counter() - t0
            t_rec += t1 - t0
            frames += 1
    return frames / t_all, frames, t_rec / t_all


# --------------------------------------------------------------------------- CPU: /proc and limits
def node_pids(uri: str) -> dict:
    """{node name: pid} of the processes on our master started by roslaunch (``__name:=...``)."""
    key = f"ROS_MASTER_URI={uri}".encode()
    out = {}
    for pid in os.listdir("/proc"):
        if not pid.isdigit():
            continue
        try:
            with open(f"/proc/{pid}/environ", "rb") as f:
                if key not in f.read().split(b"\0"):
                    continue
            cmd = open(f"/proc/{pid}/cmdline", "rb").read().split(b"\0")
        except OSError:
            continue
        for a in cmd:
            if a.startswith(b"__name:="):
                out[a[8:].decode()] = int(pid)
    return out


def cpu_seconds(pid: int) -> float:
    """utime + stime of a process (all its threads), seconds."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / TICK
    except (OSError, IndexError, ValueError):
        return float("nan")


class Limit:
    """One core at half speed for a process tree: affinity CPU 0 + a 50 % quota (see the module doc)."""

    def __init__(self, share: float = 0.5, period_us: int = 100_000):
        self.share, self.period_us = share, period_us
        self.method, self.cgroup, self._stop, self._thread = None, None, threading.Event(), None
        name = f"semloc_bench_{os.getpid()}"
        quota = int(share * period_us)
        v2 = "/sys/fs/cgroup"
        v1 = "/sys/fs/cgroup/cpu"
        try:
            if "cpu" in open(os.path.join(v2, "cgroup.controllers")).read().split() and \
                    "cpu" in open(os.path.join(v2, "cgroup.subtree_control")).read().split():
                d = os.path.join(v2, name)
                os.mkdir(d)
                open(os.path.join(d, "cpu.max"), "w").write(f"{quota} {period_us}")
                self.cgroup, self.method = d, f"cgroup v2 cpu.max = {quota} {period_us}"
        except OSError:
            self.cgroup = None
        if self.cgroup is None and os.path.isfile(os.path.join(v1, "cpu.cfs_quota_us")):
            d = os.path.join(v1, name)
            try:
                os.mkdir(d)
                open(os.path.join(d, "cpu.cfs_period_us"), "w").write(str(period_us))
                open(os.path.join(d, "cpu.cfs_quota_us"), "w").write(str(quota))
                self.cgroup, self.method = d, f"cgroup v1 cpu.cfs_quota_us = {quota} / cpu.cfs_period_us = {period_us}"
            except OSError:
                try:
                    os.rmdir(d)
                except OSError:
                    pass
        if self.cgroup is None and shutil.which("systemd-run") and \
                subprocess.run(["systemd-run", "--scope", "--quiet", "true"], capture_output=True).returncode == 0:
            self.method = f"systemd-run --scope -p CPUQuota={int(100 * share)}%"
        if self.method is None:
            self.method = f"duty cycle: SIGSTOP/SIGCONT of the process group, {share:.0%} of every 20 ms"
        self.method = "taskset CPU 0 + " + self.method

    def command(self, cmd: list) -> list:
        if self.method.startswith("taskset CPU 0 + systemd-run"):
            return ["systemd-run", "--scope", "--quiet", "-p", f"CPUQuota={int(100 * self.share)}%"] + cmd
        return cmd

    def preexec(self):
        """Runs in the child before exec: CPU 0 only, and into the cgroup (children inherit both)."""
        os.sched_setaffinity(0, {0})
        if self.cgroup:
            with open(os.path.join(self.cgroup, "cgroup.procs"), "w") as f:
                f.write(str(os.getpid()))

    def started(self, proc) -> None:
        if self.method.startswith("taskset CPU 0 + duty"):
            self._thread = threading.Thread(target=self._duty, args=(proc,), daemon=True)
            self._thread.start()

    def _duty(self, proc):
        on, off = 0.020 * self.share, 0.020 * (1 - self.share)
        while not self._stop.is_set() and proc.poll() is None:
            time.sleep(on)
            try:
                os.killpg(proc.pid, signal.SIGSTOP)
                time.sleep(off)
            finally:
                try:
                    os.killpg(proc.pid, signal.SIGCONT)
                except ProcessLookupError:
                    return

    def throttling(self) -> dict:
        """cpu.stat of the cgroup: periods, throttled periods (the quota was binding), throttled seconds."""
        if not self.cgroup:
            return {}
        try:
            st = dict(line.split() for line in open(os.path.join(self.cgroup, "cpu.stat")) if line.strip())
        except OSError:
            return {}
        out = {"periods": int(st.get("nr_periods", 0)), "throttled": int(st.get("nr_throttled", 0))}
        if "throttled_time" in st:  # v1: ns
            out["throttled_s"] = int(st["throttled_time"]) * 1e-9
        elif "throttled_usec" in st:  # v2
            out["throttled_s"] = int(st["throttled_usec"]) * 1e-6
        return out

    def close(self):
        self._stop.set()
        if self._thread:
            self._thread.join(1.0)
        if self.cgroup:
            for _ in range(50):
                try:
                    os.rmdir(self.cgroup)
                    break
                except OSError:
                    time.sleep(0.1)


# --------------------------------------------------------------------------- one run
def ros_run(path, rate, duration, env, tmp, uri, models=None, limit: Limit = None, live=False):
    """replay.launch at ``rate``: per-node CPU shares, latency of every pose, rates and drops."""
    import rospy
    from sensor_msgs.msg import CameraInfo

    from semloc.msg import SemanticPose

    lock = threading.Lock()
    lat, arrival, pose_stamps, cam_stamps = [], [], set(), []

    def on_pose(m):
        now = rospy.Time.now()
        with lock:
            lat.append((now - m.header.stamp).to_sec())
            arrival.append(time.monotonic())
            pose_stamps.add(m.header.stamp.to_nsec())

    def on_cam(m):
        with lock:
            cam_stamps.append(m.header.stamp.to_sec())

    for n in NODES:  # fresh counters for this run
        for ns in ("/mobe/camera/", "/mobe/"):
            try:
                rospy.delete_param(f"{ns}{n}/stats")
            except KeyError:
                pass
    subs = [rospy.Subscriber("/mobe/semantic_pose", SemanticPose, on_pose, queue_size=1000),
            rospy.Subscriber("/mobe/camera/rgb/camera_info", CameraInfo, on_cam, queue_size=1000)]
    log = open(os.path.join(tmp, f"roslaunch-{rate}-{bool(limit)}.log"), "w")
    cmd = ["roslaunch", "semloc", "replay.launch", f"recording:={path}", f"rate:={rate}", f"models:={models or ''}",
           f"skip_late:={'true' if live else 'false'}"]
    if limit is not None:
        cmd = limit.command(cmd)
    launch = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                              start_new_session=True, preexec_fn=limit.preexec if limit else None)
    if limit is not None:
        limit.started(launch)
    cpu0 = cpu1 = None
    try:
        t_end = time.monotonic() + duration / max(rate, 1e-9) + 120
        while time.monotonic() < t_end:
            time.sleep(0.25)
            with lock:
                n_poses = len(pose_stamps)
            if cpu0 is None and n_poses:  # the graph is up and running: start the CPU clock
                pids = node_pids(uri)
                if all(n in pids for n in NODES):
                    pids["roslaunch"] = launch.pid
                    cpu0 = (time.monotonic(), {n: cpu_seconds(p) for n, p in pids.items()})
                    throttle0 = limit.throttling() if limit is not None else {}
            with open(log.name) as f:
                if "end of recording" in f.read():
                    break
            if launch.poll() is not None:
                raise RuntimeError(f"roslaunch exited; see {log.name}")
        if cpu0 is not None:
            cpu1 = (time.monotonic(), {n: cpu_seconds(pids[n]) for n in cpu0[1]})
            throttle1 = limit.throttling() if limit is not None else {}
        time.sleep(1.5)
        stats = {}
        for n, ns in (("camera_node", "/mobe/camera/"), ("recognition_node", "/mobe/"), ("localization_node", "/mobe/")):
            try:
                stats[n] = rospy.get_param(f"{ns}{n}/stats")
            except KeyError:
                stats[n] = {}
    finally:
        for s in subs:
            s.unregister()
        stop_process_group(launch)
        log.close()
    share = {n: (cpu1[1][n] - cpu0[1][n]) / (cpu1[0] - cpu0[0]) for n in cpu1[1]} if cpu0 and cpu1 else {}
    throttle = {k: throttle1[k] - throttle0.get(k, 0) for k in throttle1} if cpu0 and cpu1 and limit else {}
    with lock:
        cams = np.array(sorted(cam_stamps))
        span = cams[-1] - cams[0] if len(cams) > 1 else float("nan")
        return {"latency": np.array(lat), "arrival": np.array(arrival), "camera_hz": (len(cams) - 1) / span,
                "poses_hz": len(pose_stamps) / span, "frames": len(cams), "poses": len(pose_stamps), "cpu": share,
                "stats": stats, "throttle": throttle}


def _drops(stats: dict) -> str:
    parts = []
    cam = stats.get("camera_node", {})
    if cam.get("skipped_frames"):
        parts.append(f"camera skipped {cam['skipped_frames']}")
    for n in ("recognition_node", "localization_node"):
        d = {k: v for k, v in stats.get(n, {}).get("dropped", {}).items() if v}
        if d:
            parts.append(f"{n.split('_')[0]} " + ", ".join(f"{k} {v}" for k, v in sorted(d.items())))
    return "; ".join(parts) or "none"


def report(name, r, off_fps, w=46):
    lat_ms = r["latency"] * 1e3
    q = np.percentile(lat_ms, [50, 90, 99]) if len(lat_ms) else [float("nan")] * 3
    print(f"\n{name}")
    print(f"  {'camera rate published through ROS':<{w}} {r['camera_hz']:>8.1f} Hz   ({r['frames']} frames)")
    print(f"  {'semantic pose rate':<{w}} {r['poses_hz']:>8.1f} Hz   ({r['poses']} poses; "
          f"{r['poses_hz'] / r['camera_hz']:.2f} of the camera, {r['poses_hz'] / off_fps:.2f} of offline)")
    print(f"  {'latency image stamp -> pose p50 / p90 / p99':<{w}} {q[0]:>8.1f} / {q[1]:.1f} / {q[2]:.1f} ms"
          f"   (max {lat_ms.max() if len(lat_ms) else float('nan'):.1f} ms)")
    if len(lat_ms) >= 20:  # queueing would show as a latency growing over the run
        half = len(lat_ms) // 2
        order = np.argsort(r["arrival"])
        a, b = np.median(lat_ms[order[:half]]), np.median(lat_ms[order[half:]])
        print(f"  {'latency p50, first half / second half of the run':<{w}} {a:>8.1f} / {b:.1f} ms")
    total = 0.0
    for n in NODES + ("roslaunch",):
        v = r["cpu"].get(n, float("nan"))
        total += v
        print(f"  {'CPU ' + n + ' (share of one core)':<{w}} {100 * v:>8.1f} %")
    print(f"  {'CPU the graph (the above)':<{w}} {100 * total:>8.1f} %")
    t = r.get("throttle") or {}
    if t.get("periods"):
        print(f"  {'quota periods throttled (the quota was binding)':<{w}} {t['throttled']:>8d} of {t['periods']}"
              f"   ({t.get('throttled_s', float('nan')):.1f} s held back)")
    print(f"  {'dropped (by reason)':<{w}} {_drops(r['stats'])}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="seconds of simulated recording (default 20)")
    ap.add_argument("--resolution", choices=["qvga", "vga"], default="vga", help="image size (default vga)")
    ap.add_argument("--fps", type=float, default=30.0, help="camera rate of the recording (default 30)")
    ap.add_argument("--models", metavar="DIR", help="trained models (default: the shipped ones)")
    ap.add_argument("--share", type=float, default=0.5, help="CPU quota of the constrained run, of one core (default 0.5)")
    ap.add_argument("--fast-rate", type=float, default=0.0,
                    help="also replay at this speed to find the rate ROS sustains at most (default 0: skip)")
    args = ap.parse_args(argv)

    import rosgraph
    import rospy

    with tempfile.TemporaryDirectory(prefix="bench_ros_") as tmp:
        rec = os.path.join(tmp, "rec.mcap")
        print(f"simulating {args.duration:.0f} s of uc3m at {args.resolution.upper()} {args.fps:.0f} Hz ...", file=sys.stderr)
        make_recording(rec, args.duration, args.resolution, args.fps)
        print("offline pipeline (no ROS) ...", file=sys.stderr)
        off_fps, off_frames, rec_share = offline_rate(rec, args.models)

        port = free_port()
        uri = f"http://127.0.0.1:{port}"
        env = dict(os.environ, ROS_MASTER_URI=uri, ROS_IP="127.0.0.1", ROS_LOG_DIR=os.path.join(tmp, "log"),
                   ROS_HOME=os.path.join(tmp, "home"))
        env.pop("ROS_HOSTNAME", None)
        core = subprocess.Popen(["roscore", "-p", str(port)], env=env, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL, start_new_session=True)
        limit = None
        try:
            for _ in range(300):
                try:
                    rosgraph.Master("/bench", master_uri=uri).getPid()
                    break
                except Exception:
                    time.sleep(0.1)
            os.environ.update(ROS_MASTER_URI=uri, ROS_IP="127.0.0.1")
            rospy.init_node("bench_ros", anonymous=True, disable_signals=True)
            print("replay.launch at rate 1 (real time) ...", file=sys.stderr)
            rt = ros_run(rec, 1.0, args.duration, env, tmp, uri, args.models)
            limit = Limit(args.share)
            print(f"replay.launch at rate 1 on one core at {args.share:.0%} ({limit.method}) ...", file=sys.stderr)
            slow = ros_run(rec, 1.0, args.duration, env, tmp, uri, args.models, limit=limit, live=True)
            fast = None
            if args.fast_rate > 0:
                print(f"replay.launch at rate {args.fast_rate:g} (the graph's ceiling) ...", file=sys.stderr)
                fast = ros_run(rec, args.fast_rate, args.duration, env, tmp, uri, args.models)
        finally:
            if limit is not None:
                limit.close()
            rospy.signal_shutdown("done")
            stop_process_group(core)

    print(f"\nsemloc ROS benchmark: uc3m, {args.resolution.upper()} {args.fps:.0f} Hz, {args.duration:.0f} s simulated, "
          f"{os.cpu_count()} cores")
    print(f"  {'offline Pipeline.process rate (no ROS)':<46} {off_fps:>8.1f} Hz   ({off_frames} frames, "
          f"{100 * rec_share:.0f} % in perception, {1e3 / off_fps:.1f} ms a frame)")
    report("replay.launch at rate 1 (the camera at 30 Hz), the whole machine", rt, off_fps)
    report(f"the same on one core at {args.share:.0%} ({slow and limit.method}), camera replayed live (skip_late)",
           slow, off_fps)
    if fast is not None:
        report(f"replay.launch at rate {args.fast_rate:g} (the ceiling)", fast, off_fps)
    q_rt = np.percentile(rt["latency"], 99) if len(rt["latency"]) else float("nan")
    q_slow = np.percentile(slow["latency"], 99) if len(slow["latency"]) else float("nan")
    print(f"\n  {'p99 latency, constrained / unconstrained':<46} {q_slow / q_rt:>8.2f}")
    print(f"  {'pose rate, constrained / unconstrained':<46} {slow['poses_hz'] / rt['poses_hz']:>8.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
