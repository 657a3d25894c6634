"""A stand-in robot for trying ``semloc monitor`` and ``semloc teleop`` without a robot.

    python -m semloc.bridge.demo --listen tcp/127.0.0.1:7447 [--map worlds/uc3m.yaml]

It publishes synthetic step results (a posterior bump walking along the map's
nodes, the scene posterior favouring the true room) through a real
:class:`~semloc.bridge.Bridge` and logs teleop commands. These numbers are
made up for display; the real ones come from ``semloc.pipeline``.
"""
from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from typing import Optional

import numpy as np

from semloc.core.model import entropy
from semloc.pipeline.pipeline import SemanticPose


@dataclass
class SyntheticResult:
    """Shaped like the pipeline's FrameResult: ``.record()``, ``.pose``, ``.p0``, ``.scene``, ``.seq``."""

    t: float
    node: np.ndarray
    node_g: np.ndarray
    supernode: np.ndarray
    supernode_g: np.ndarray
    node_ids: list
    supernode_ids: list
    p0: Optional[np.ndarray] = None
    scene: Optional[np.ndarray] = None
    labels: Optional[list] = None
    seq: int = 0

    def record(self) -> dict:
        i, ig = int(np.argmax(self.node)), int(np.argmax(self.node_g))
        m, mg = int(np.argmax(self.supernode)), int(np.argmax(self.supernode_g))
        return {"t": self.t, "node": self.node.tolist(), "supernode": self.supernode.tolist(),
                "node_g": self.node_g.tolist(), "supernode_g": self.supernode_g.tolist(),
                "map_node": self.node_ids[i], "map_node_g": self.node_ids[ig],
                "map_supernode": self.supernode_ids[m], "map_supernode_g": self.supernode_ids[mg],
                "labels": self.labels, "lost": False, "tie_node": False, "tie_supernode": False}

    @property
    def pose(self) -> SemanticPose:
        ig, mg = int(np.argmax(self.node_g)), int(np.argmax(self.supernode_g))
        label = self.labels[mg] if self.labels else None
        return SemanticPose(self.node_ids[ig], self.supernode_ids[mg], label, float(self.node_g[ig]),
                            float(self.supernode_g[mg]), entropy(self.node_g), tie=False, lost=False)


def synthetic_steps(node_ids, node_sup, supernode_ids, scenes, seed: int = 0, dt: float = 1 / 30):
    """Endless synthetic results: a bump of probability walking along the nodes."""
    rng = np.random.default_rng(seed)
    n, m = len(node_ids), len(supernode_ids)
    sup_idx = np.array([supernode_ids.index(s) for s in node_sup])
    labels = [s if s in scenes else None for s in supernode_ids]
    pos = 0.0
    k = 0
    while True:
        k += 1
        pos = (pos + 0.02 + 0.01 * rng.standard_normal()) % n
        d = np.minimum(np.abs(np.arange(n) - pos), n - np.abs(np.arange(n) - pos))
        p = np.exp(-0.5 * (d / 1.3) ** 2) + 0.02 * rng.random(n)
        p /= p.sum()
        true_sup = sup_idx[int(round(pos)) % n]
        ps = np.bincount(sup_idx, weights=p, minlength=m)
        scene = None
        p0 = None
        w = np.full(m, 1.0 / max(1, len(scenes)))
        if scenes:
            p0 = rng.dirichlet(np.ones(len(scenes)) * 2)
            lab = labels[true_sup]
            if lab is not None:
                p0[scenes.index(lab)] += 1.0
            p0 /= p0.sum()
            scene = p0 * (1 + rng.random(len(scenes)))
            scene /= scene.sum()
            w = np.array([scene[scenes.index(lab)] if lab else 1.0 / len(scenes) for lab in labels])
        psg = ps * w
        psg /= psg.sum()
        pg = p * (psg / np.where(ps > 0, ps, 1))[sup_idx]
        pg /= pg.sum()
        yield SyntheticResult(k * dt, p, pg, ps, psg, list(node_ids), list(supernode_ids), p0, scene, labels, k)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m semloc.bridge.demo", description=__doc__.splitlines()[0])
    ap.add_argument("--listen", action="append", default=None, metavar="ENDPOINT",
                    help="Zenoh endpoint to listen on (default tcp/127.0.0.1:7447)")
    ap.add_argument("--config", metavar="FILE.json5", help="Zenoh config (e.g. firmware_config/zenoh/robot.json5)")
    ap.add_argument("--robot", default="mobe", help="robot name (default mobe)")
    ap.add_argument("--map", default=None, metavar="MAP.yaml", help="map whose ids to use (default: 20 nodes, 3 rooms)")
    ap.add_argument("--rate", type=float, default=10.0, help="steps per second (default 10)")
    ap.add_argument("--duration", type=float, default=0.0, help="stop after S seconds (default: run until Ctrl-C)")
    args = ap.parse_args(argv)
    from .bridge import Bridge
    from .session import make_config

    if args.map:
        from semloc.core import load_map

        w = load_map(args.map)
        node_ids = [str(x) for x in w.node_ids]
        sup_ids = [str(x) for x in w.supernode_ids]
        node_sup = [sup_ids[int(i)] for i in w.node_supernode]
        scenes = [str(x) for x in w.scenes]
    else:
        sup_ids = ["laboratory", "garage", "classroom"]
        node_sup = ["laboratory"] * 8 + ["garage"] * 5 + ["classroom"] * 7
        node_ids = [str(i) for i in range(20)]
        scenes = list(sup_ids)
    world = {"node_ids": node_ids, "supernode_ids": sup_ids, "scenes": scenes, "node_supernode": node_sup}
    listen = args.listen if args.listen is not None else (None if args.config else ["tcp/127.0.0.1:7447"])
    cfg = make_config(args.config, listen=listen)
    bridge = Bridge(args.robot, config=cfg, world=world,
                    on_cmd_vel=lambda v, w: print(f"cmd_vel linear_x={v:+.3f} angular_z={w:+.3f}", flush=True))
    print(f"demo robot {args.robot!r} publishing on {listen or args.config}", file=sys.stderr, flush=True)
    t_end = time.monotonic() + args.duration if args.duration > 0 else None
    try:
        for res in synthetic_steps(node_ids, node_sup, sup_ids, scenes, dt=1.0 / args.rate):
            bridge.publish_result(res)
            bridge.publish_status(rates={"pipeline": args.rate})
            if t_end is not None and time.monotonic() >= t_end:
                break
            time.sleep(1.0 / args.rate)
    except KeyboardInterrupt:
        pass
    finally:
        bridge.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
