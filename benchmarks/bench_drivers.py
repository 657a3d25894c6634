#!/usr/bin/env python
"""Frames per second of MCAPReplayDriver decoding as fast as possible (rate=0), on one core.

Writes textured test recordings (QVGA and VGA; raw rgb8 + 16UC1, and JPEG +
compressedDepth PNG as image_transport records them) to a temporary
directory, then for each prints:

* driver FPS: MCAPReplayDriver(path, rate=0) iterated to the end (framing,
  CRC, zstd, ROS decoding, stamp sync, image decoding into Frame arrays);
* baseline FPS: the mcap library's own reader
  (make_reader + mcap_ros1 DecoderFactory, iter_decoded_messages over the
  same topics) - message decoding only, no pixels - measured in the same run;
* driver/baseline ratio and driver FPS / 30 (the Xtion's rate).

Usage: .venv/bin/python benchmarks/bench_drivers.py [--frames N] [--repeat R]
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "tests"))  # the recording writer lives with the tests

import cv2  # noqa: E402

import mcap_fixtures as mf  # noqa: E402
from semloc.drivers import MCAPReplayDriver  # noqa: E402


def driver_fps(path: str) -> tuple[float, int]:
    t = time.perf_counter()
    with MCAPReplayDriver(path, rate=0) as drv:
        n = sum(1 for _ in drv)
    return n / (time.perf_counter() - t), n


def baseline_fps(path: str, n_frames: int, topics: list[str]) -> float:
    from mcap.reader import make_reader
    from mcap_ros1.decoder import DecoderFactory

    t = time.perf_counter()
    with open(path, "rb") as f:
        for _ in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(topics=topics):
            pass
    return n_frames / (time.perf_counter() - t)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=150, help="frames per recording (default 150 = 5 s at 30 Hz)")
    ap.add_argument("--repeat", type=int, default=3, help="runs per case; the best is reported (default 3)")
    ap.add_argument("--all-cores", action="store_true", help="do not pin the process to one CPU core")
    args = ap.parse_args(argv)
    if not args.all_cores and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    cv2.setNumThreads(1)
    cases = [("QVGA", 320, 240), ("VGA", 640, 480)]
    codecs = [("raw", "raw", [mf.COLOR_RAW, mf.DEPTH_RAW, mf.INFO]),
              ("jpeg", "compressedDepth", [mf.COLOR_JPEG, mf.DEPTH_CD, mf.INFO])]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, w, h in cases:
            for color, depth, topics in codecs:
                path = os.path.join(tmp, f"{name}_{color}.mcap")
                print(f"writing {args.frames} {name} frames ({color}/{depth}) ...", file=sys.stderr)
                mf.write_recording(path, n=args.frames, width=w, height=h, color=color, depth=depth, texture=True)
                drv = max(driver_fps(path)[0] for _ in range(args.repeat))
                base = max(baseline_fps(path, args.frames, topics) for _ in range(args.repeat))
                rows.append((name, f"{color}+{depth}", os.path.getsize(path) / args.frames / 1024, drv, base))
    print(f"\nMCAPReplayDriver, rate=0, {'all cores' if args.all_cores else 'one core'}, {args.frames} frames, best of {args.repeat}")
    hdr = f"{'mode':<5} {'encoding':<22} {'kB/frame':>9} {'driver FPS':>11} {'baseline FPS':>13} {'drv/base':>9} {'drv/30Hz':>9}"
    print(hdr)
    print("-" * len(hdr))
    for name, enc, kb, drv, base in rows:
        print(f"{name:<5} {enc:<22} {kb:>9.0f} {drv:>11.0f} {base:>13.0f} {drv / base:>9.2f} {drv / 30:>9.1f}")
    print("\nbaseline = mcap's make_reader + mcap_ros1 DecoderFactory over the same topics (no pixel decoding)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
