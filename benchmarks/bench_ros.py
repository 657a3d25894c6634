#!/usr/bin/env python3
"""ROS end to end: latency (image stamp -> semantic pose) and the rate sustained
through ROS on a replay at VGA 30 Hz, beside the offline pipeline's rate on the
same recording (Pipeline.process, no ROS, as fast as it goes).

    source scripts/semloc_env.sh && .venv/bin/python benchmarks/bench_ros.py [--duration 20] [--resolution vga]

Starts its own roscore on a free loopback port and stops everything it started.
"""
from __future__ import annotations

import argparse
import os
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


def make_recording(path, duration, resolution, fps):
    semloc = os.path.join(os.path.dirname(sys.executable), "semloc")
    subprocess.run([semloc, "simulate", "--world", UC3M, "--seed", "7", "--duration", str(duration), "--fps", str(fps),
                    "--resolution", resolution, "--out", path], check=True, stdout=subprocess.DEVNULL)


def offline_rate(path, models=None) -> tuple[float, int, float]:
    """Pipeline.process over every frame (rate 0): frames/s, frames, perception share."""
    from semloc.core import load_map
    from semloc.drivers.mcap_replay import MCAPReplayDriver
    from semloc.pipeline import Pipeline

    pipe = Pipeline(load_map(UC3M), models_dir=models)
    drv = MCAPReplayDriver(path, rate=0)
    drv.open()
    drv.start()
    frames, t_rec, t_all = 0, 0.0, 0.0
    for frame in drv:
        t0 = time.perf_counter()
        rec = pipe.recognize(frame)
        t1 = time.perf_counter()
        pipe.localize(rec.detections, rec.scene, frame.odom_heading, frame.t, truth=frame.truth, seq=frame.seq, p0=rec.p0)
        t_all += time.perf_counter() - t0
        t_rec += t1 - t0
        frames += 1
    drv.close()
    return frames / t_all, frames, t_rec / t_all


def ros_run(path, rate, duration, env, tmp, models=None):
    """replay.launch at ``rate``: latency of every pose and the rates seen by a subscriber."""
    import rospy
    from sensor_msgs.msg import CameraInfo

    from semloc.msg import SemanticPose

    lock = threading.Lock()
    lat, pose_stamps, cam_stamps = [], set(), []

    def on_pose(m):
        now = rospy.Time.now()
        with lock:
            lat.append((now - m.header.stamp).to_sec())
            pose_stamps.add(m.header.stamp.to_nsec())

    def on_cam(m):
        with lock:
            cam_stamps.append(m.header.stamp.to_sec())

    subs = [rospy.Subscriber("/mobe/semantic_pose", SemanticPose, on_pose, queue_size=1000),
            rospy.Subscriber("/mobe/camera/rgb/camera_info", CameraInfo, on_cam, queue_size=1000)]
    log = open(os.path.join(tmp, "roslaunch.log"), "w")
    launch = subprocess.Popen(["roslaunch", "semloc", "replay.launch", f"recording:={path}", f"rate:={rate}",
                               f"models:={models or ''}"], env=env,
                              stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True)
    try:
        t_end = time.monotonic() + duration / max(rate, 1e-9) + 60
        while time.monotonic() < t_end:
            time.sleep(0.5)
            with open(log.name) as f:
                if "end of recording" in f.read():
                    break
            if launch.poll() is not None:
                raise RuntimeError(f"roslaunch exited; see {log.name}")
        time.sleep(1.5)
        dropped = rospy.get_param("/mobe/recognition_node/stats/dropped_frames", None)
    finally:
        for s in subs:
            s.unregister()
        stop_process_group(launch)
        log.close()
    with lock:
        cams = np.array(sorted(cam_stamps))
        span = cams[-1] - cams[0] if len(cams) > 1 else float("nan")
        return {"latency": np.array(lat), "camera_hz": (len(cams) - 1) / span, "poses_hz": len(pose_stamps) / span,
                "frames": len(cams), "poses": len(pose_stamps), "dropped": dropped}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="seconds of simulated recording (default 20)")
    ap.add_argument("--resolution", choices=["qvga", "vga"], default="vga", help="image size (default vga)")
    ap.add_argument("--fps", type=float, default=30.0, help="camera rate of the recording (default 30)")
    ap.add_argument("--models", metavar="DIR", help="trained models (default: the shipped ones)")
    ap.add_argument("--fast-rate", type=float, default=4.0,
                    help="also replay at this speed to find the rate ROS sustains at most (0: skip; default 4)")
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
            rt = ros_run(rec, 1.0, args.duration, env, tmp, args.models)
            fast = None
            if args.fast_rate > 0:
                print(f"replay.launch at rate {args.fast_rate:g} (the graph's ceiling) ...", file=sys.stderr)
                fast = ros_run(rec, args.fast_rate, args.duration, env, tmp, args.models)
        finally:
            rospy.signal_shutdown("done")
            stop_process_group(core)

    lat_ms = rt["latency"] * 1e3
    q = np.percentile(lat_ms, [50, 90, 99]) if len(lat_ms) else [float("nan")] * 3
    w = 44
    print(f"\nsemloc ROS benchmark: uc3m, {args.resolution.upper()} {args.fps:.0f} Hz, {args.duration:.0f} s simulated, "
          f"{os.cpu_count()} cores")
    print(f"{'figure':<{w}} {'value':>12}")
    print("-" * (w + 13))
    print(f"{'offline Pipeline.process rate (no ROS)':<{w}} {off_fps:>9.1f} Hz   ({off_frames} frames, "
          f"{100 * rec_share:.0f} % in perception)")
    print(f"{'camera rate published through ROS':<{w}} {rt['camera_hz']:>9.1f} Hz")
    print(f"{'semantic pose rate sustained through ROS':<{w}} {rt['poses_hz']:>9.1f} Hz   "
          f"({rt['poses']} poses for {rt['frames']} frames; recognition dropped {rt['dropped']})")
    print(f"{'ROS rate / offline rate':<{w}} {rt['poses_hz'] / off_fps:>12.2f}")
    print(f"{'ROS rate / camera rate':<{w}} {rt['poses_hz'] / rt['camera_hz']:>12.2f}")
    if fast is not None:
        print(f"{f'camera rate offered at replay rate {args.fast_rate:g}':<{w}} {fast['camera_hz']:>9.1f} Hz")
        print(f"{'semantic pose rate sustained there':<{w}} {fast['poses_hz']:>9.1f} Hz   "
              f"(recognition dropped {fast['dropped']}; ROS / offline {fast['poses_hz'] / off_fps:.2f})")
        fq = np.percentile(fast["latency"] * 1e3, 50) if len(fast["latency"]) else float("nan")
        print(f"{'latency there, median':<{w}} {fq:>9.1f} ms")
    print(f"{'latency image stamp -> pose, median':<{w}} {q[0]:>9.1f} ms")
    print(f"{'latency, 90th percentile':<{w}} {q[1]:>9.1f} ms")
    print(f"{'latency, 99th percentile':<{w}} {q[2]:>9.1f} ms")
    print(f"{'offline time per frame (1 / rate)':<{w}} {1e3 / off_fps:>9.1f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
