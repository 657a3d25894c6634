"""Bridge wire format: bytes per message and publish-to-receive latency on loopback.

For a 20-node world and a 10^5-node world, the node posterior is sent at
30 Hz between two real Zenoh sessions on 127.0.0.1 in three encodings:
the compact semloc format (docs/bridge.md, dense for 20 nodes, top 32 + rest
for 10^5), the plain float32 array, and JSON. Latency runs from before
encoding on the robot side to after decoding on the laptop side.

    .venv/bin/python benchmarks/bench_bridge.py [--seconds 3] [--rate 30]
"""
from __future__ import annotations

import argparse
import json
import sys
import threading
import time

import numpy as np
import zenoh

sys.path.insert(0, "src")
from semloc.bridge import make_config, wire  # noqa: E402
from semloc.bridge.bridge import qos  # noqa: E402
from semloc.bridge.session import open_session  # noqa: E402
from semloc.util import free_port  # noqa: E402


ENCODINGS = {
    "semloc compact": (lambda seq, p: wire.encode_nodes(seq, 0.0, p, k=32), lambda b: wire.decode(b).seq),
    "float32 array": (lambda seq, p: np.int32(seq).tobytes() + p.astype("<f4").tobytes(),
                      lambda b: int(np.frombuffer(b[:4], "<i4")[0] + 0 * np.frombuffer(b[4:], "<f4").sum())),
    "JSON": (lambda seq, p: json.dumps({"seq": seq, "p": p.tolist()}).encode(), lambda b: json.loads(b)["seq"]),
}


def run(pub_s, sub_s, key, n_nodes, encoding, seconds, rate, rng):
    enc, dec = ENCODINGS[encoding]
    sent_t, recv_t, sizes = {}, {}, []
    lock = threading.Lock()

    def on(sample):
        seq = dec(sample.payload.to_bytes())
        t = time.perf_counter()
        with lock:
            recv_t[seq] = t

    sub = sub_s.declare_subscriber(key, on)
    pub = pub_s.declare_publisher(key, **qos("nodes"))
    time.sleep(0.3)
    posts = [rng.dirichlet(np.full(n_nodes, 0.05)) for _ in range(8)]
    n = int(seconds * rate)
    t_next = time.perf_counter()
    for seq in range(1, n + 1):
        t0 = time.perf_counter()
        payload = enc(seq, posts[seq % len(posts)])
        sizes.append(len(payload))
        sent_t[seq] = t0
        pub.put(payload)
        t_next += 1.0 / rate
        time.sleep(max(0.0, t_next - time.perf_counter()))
    time.sleep(0.5)
    sub.undeclare()
    pub.undeclare()
    lat = np.array([recv_t[s] - sent_t[s] for s in sent_t if s in recv_t]) * 1e3
    return {"bytes": float(np.mean(sizes)), "received": len(lat), "sent": n,
            "median_ms": float(np.median(lat)) if lat.size else float("nan"),
            "p99_ms": float(np.percentile(lat, 99)) if lat.size else float("nan")}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="seconds per run (default 3)")
    ap.add_argument("--rate", type=float, default=30.0, help="messages per second (default 30)")
    args = ap.parse_args(argv)
    port = free_port()
    robot = open_session(make_config(listen=[f"tcp/127.0.0.1:{port}"]))
    laptop = open_session(make_config(mode="client", connect=[f"tcp/127.0.0.1:{port}"]))
    rng = np.random.default_rng(0)
    run(robot, laptop, "bench/warmup", 20, "semloc compact", 1.0, args.rate, rng)  # connection warm-up
    rows = []
    for n_nodes in (20, 100_000):
        for encoding in ENCODINGS:
            r = run(robot, laptop, f"bench/{n_nodes}/{encoding.split()[0]}", n_nodes, encoding, args.seconds,
                    args.rate, rng)
            rows.append((n_nodes, encoding, r))
            print(f"  {n_nodes:>7} nodes  {encoding:<15} done", file=sys.stderr)
    laptop.close()
    robot.close()
    print(f"\nnode posterior over Zenoh on loopback at {args.rate:g} Hz, {args.seconds:g} s per run")
    print(f"{'nodes':>7}  {'encoding':<15} {'bytes/msg':>10} {'x compact':>9} {'median ms':>10} {'p99 ms':>8} "
          f"{'received':>9}")
    for n_nodes, encoding, r in rows:
        base = next(x for n, e, x in rows if n == n_nodes and e == "semloc compact")
        print(f"{n_nodes:>7}  {encoding:<15} {r['bytes']:>10.0f} {r['bytes'] / base['bytes']:>9.1f} "
              f"{r['median_ms']:>10.3f} {r['p99_ms']:>8.3f} {r['received']:>4}/{r['sent']:<4}")


if __name__ == "__main__":
    main()
