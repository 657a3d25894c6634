"""Event-level synthetic runs: a teleoperated walk turned into ``semloc localize`` events.

No images are rendered: a synthetic object detector and a synthetic scene
recognizer produce, for each view of the walk, what the recognizers would
emit, with their accuracy under control. This is what the experiments and the
noise sweeps run on, and what ``worlds/uc3m.events.jsonl`` was made with::

    python -m semloc.sim.events --map worlds/uc3m.yaml --seed 7 --steps 150 \\
        --out worlds/uc3m.events.jsonl

One event per *view* of the walk (the robot facing an object or a door); a
*transit* gives no event, or, with probability ``transit_step_prob``, a
prediction step (no detection). Every event is a line of the ``semloc
localize`` input (docs/localize.md)::

    {"t": 3.1, "detections": [{"class": "chair", "p": 0.87, "probs": {...}}],
     "heading": 0.02, "scene": {"laboratory": 0.81, "garage": 0.07, "classroom": 0.12},
     "truth": {"node": 0, "supernode": "laboratory", "scene": "laboratory"}}

The detector (accuracy ``det_acc``) is calibrated: each detection's
confidence p is drawn from a Beta distribution of mean ``det_acc`` and the
reported class is right with probability p, so that the fraction of right
detections is ``det_acc`` and a confident detection is more often right. A
wrong class is mostly one that looks alike (chair/table/sofa, monitor/
whiteboard, cabinet/shelf, ...). The remaining probability mass of ``probs``
favours the true class, then the look-alikes. The scene recognizer (accuracy
``scene_acc``) is built the same way over the map's scenes, confusing
laboratory, classroom and office with each other.

Randomness: the walk, the detector, the scene recognizer and the odometry
draw from separate streams of one seed, so that changing ``det_acc`` changes
the detections and nothing else (noise sweeps compare like with like).
"""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from typing import Optional

import numpy as np

from semloc.core.maps import WorldMap
from semloc.sim.scenes import scene_of_room
from semloc.sim.walk import OdometryDrift, Segment, teleop_walk
from semloc.util import atomic_write

# Classes that look alike to a detector (the first choice of a confusion).
SIMILAR_OBJECTS = {
    "chair": ["table", "sofa"],
    "table": ["chair", "cabinet"],
    "sofa": ["chair", "bed"],
    "bed": ["sofa", "table"],
    "monitor": ["whiteboard", "cabinet"],
    "whiteboard": ["monitor", "door"],
    "cabinet": ["shelf", "door"],
    "shelf": ["cabinet", "bicycle"],
    "door": ["cabinet", "whiteboard"],
    "bicycle": ["shelf", "chair"],
    "sink": ["table", "cabinet"],
}
# Scenes a scene classifier mixes up.
SIMILAR_SCENES = {
    "laboratory": ["classroom", "office"],
    "classroom": ["laboratory", "office"],
    "office": ["laboratory", "classroom"],
    "garage": ["laboratory", "corridor"],
    "kitchen": ["office", "laboratory"],
    "corridor": ["office", "garage"],
}


@dataclass(frozen=True)
class SynthConfig:
    """The synthetic recognizers and the event stream.

    det_acc            fraction of detections whose class is right (mean confidence)
    scene_acc          fraction of steps whose most probable scene is right
    det_conc           Beta concentration of detection confidences (higher: less spread)
    scene_conc         Beta concentration of the scene recognizer's top probability
    similar_share      share of wrong classes/scenes drawn from the look-alikes
    transit_step_prob  probability that a transit yields a prediction step (no detection)
    miss_prob          probability that a view yields no detection at all
    extra_detections   extra detections per step (the multi-object experiment)
    extra_mode         "room": the extras are other objects of the same room seen in the
                       background; "same": repeated independent looks at the viewed object
    odom_sigma         odometry heading drift (rad/sqrt(s), random walk)
    odom_noise         odometry heading white noise (rad)
    """

    det_acc: float = 0.85
    scene_acc: float = 0.8
    det_conc: float = 8.0
    scene_conc: float = 8.0
    similar_share: float = 0.8
    transit_step_prob: float = 0.0
    miss_prob: float = 0.0
    extra_detections: int = 0
    extra_mode: str = "room"
    odom_sigma: float = 0.01
    odom_noise: float = 0.02

    def __post_init__(self):
        for name in ("det_acc", "scene_acc", "similar_share", "transit_step_prob", "miss_prob"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0.0 <= v <= 1.0):
                raise ValueError(f"SynthConfig.{name}={v!r}: must be a number in [0, 1]")
        if self.extra_mode not in ("room", "same"):
            raise ValueError(f"SynthConfig.extra_mode={self.extra_mode!r}: must be 'room' or 'same'")
        if not (isinstance(self.extra_detections, int) and self.extra_detections >= 0):
            raise ValueError(f"SynthConfig.extra_detections={self.extra_detections!r}: must be an integer >= 0")
        for name in ("det_conc", "scene_conc"):
            if not getattr(self, name) > 0:
                raise ValueError(f"SynthConfig.{name}: must be > 0")


def true_scene(world: WorldMap, m: int) -> Optional[str]:
    """The true scene of supernode m: its preset ``scene``, else the longest
    scene name of the map contained in its id (uc3m ids are scene names,
    building ids look like ``f0r03_laboratory``); None if neither. The rule is
    :func:`semloc.sim.scenes.scene_of_room`, shared with the renderer."""
    return scene_of_room(world, m)


def true_scenes(world: WorldMap) -> list[Optional[str]]:
    return [true_scene(world, m) for m in range(world.M)]


def _beta(rng: np.random.Generator, mean: float, conc: float, lo: float, hi: float) -> float:
    mean = min(max(mean, 1e-3), 1 - 1e-3)
    return float(np.clip(rng.beta(mean * conc, (1.0 - mean) * conc), lo, hi))


def _spread(rng: np.random.Generator, names: list[str], top: int, truth: int, p: float,
            similar: list[int]) -> np.ndarray:
    """A probability vector with ``p`` on ``top`` (kept the maximum); the rest
    favours the true index (if different), then the look-alikes."""
    n = len(names)
    v = np.zeros(n)
    v[top] = p
    others = [j for j in range(n) if j != top]
    if not others:
        v[top] = 1.0
        return v
    w = np.full(n, 0.2)
    for j in similar:
        w[j] += 1.0
    if truth != top:
        w[truth] += 3.0 * float(rng.uniform(0.5, 1.5))
    w = w * rng.uniform(0.5, 1.5, size=n)
    w[top] = 0.0
    rest = (1.0 - p) * w / w.sum()
    # Keep the reported index the most probable one: mix towards uniform.
    uni = np.zeros(n)
    uni[others] = (1.0 - p) / len(others)
    u = (1.0 - p) / len(others)
    cap = p - 0.3 * (p - u)  # strictly below p (u < p since p > 1/n)
    if rest.max() > cap:
        lam = min(1.0, (rest.max() - cap) / max(rest.max() - u, 1e-12))
        rest = (1.0 - lam) * rest + lam * uni
    v[others] = rest[others]
    return v / v.sum()


class SyntheticDetector:
    """A calibrated object detector over the map's classes (see the module doc)."""

    def __init__(self, world: WorldMap, rng: np.random.Generator, acc: float, conc: float = 8.0,
                 similar_share: float = 0.8):
        self.names = list(world.objects)
        self.rng, self.acc, self.conc, self.share = rng, acc, conc, similar_share
        idx = {c: k for k, c in enumerate(self.names)}
        self.similar = [[idx[s] for s in SIMILAR_OBJECTS.get(c, []) if s in idx] for c in self.names]

    def __call__(self, true_cls: int, conf_scale: float = 1.0) -> dict:
        C, rng = len(self.names), self.rng
        p = _beta(rng, self.acc, self.conc, 1.0 / C + 0.02, 0.99)
        if rng.random() < p:
            k = true_cls
        else:
            sim = self.similar[true_cls]
            pool = sim if sim and rng.random() < self.share else [j for j in range(C) if j != true_cls]
            k = int(rng.choice(pool))
        p_rep = max(p * conf_scale, 1.0 / C + 0.01)
        v = _spread(rng, self.names, k, true_cls, p_rep, self.similar[k])
        return {"class": self.names[k], "p": _r(v[k]), "probs": _rounded(self.names, v, k)}


class SyntheticSceneRecognizer:
    """P(ξ | O) of a step with top-1 accuracy ``acc`` over the map's scenes."""

    def __init__(self, world: WorldMap, rng: np.random.Generator, acc: float, conc: float = 8.0,
                 similar_share: float = 0.8):
        self.names = list(world.scenes)
        self.rng, self.acc, self.conc, self.share = rng, acc, conc, similar_share
        idx = {c: k for k, c in enumerate(self.names)}
        self.similar = [[idx[s] for s in SIMILAR_SCENES.get(c, []) if s in idx] for c in self.names]

    def __call__(self, true_k: Optional[int]) -> dict:
        K, rng = len(self.names), self.rng
        if true_k is None:  # a room of unknown type: an uninformative guess
            v = rng.dirichlet(np.full(K, 4.0))
            return _rounded(self.names, v, int(np.argmax(v)))
        p = _beta(rng, self.acc, self.conc, 1.0 / K + 0.02, 0.98)
        if rng.random() < p:
            k = true_k
        else:
            sim = self.similar[true_k]
            pool = sim if sim and rng.random() < self.share else [j for j in range(K) if j != true_k]
            k = int(rng.choice(pool))
        v = _spread(rng, self.names, k, true_k, p, self.similar[k])
        return _rounded(self.names, v, k)


def _r(x: float) -> float:
    return round(float(x), 5)


def _rounded(names: list[str], v: np.ndarray, top: int) -> dict:
    """{name: p} rounded to 5 decimals, still summing to 1 (residual on ``top``)."""
    r = np.round(v, 5)
    r[top] = round(1.0 - (r.sum() - r[top]), 5)
    return {n: float(x) for n, x in zip(names, r)}


def synth_events(world: WorldMap, seed: int, steps: Optional[int] = None, duration: Optional[float] = None,
                 config: Optional[SynthConfig] = None, start: Optional[int] = None,
                 kidnap_at: Optional[float] = None, walk: Optional[list[Segment]] = None) -> list[dict]:
    """Events of a synthetic teleoperated run, deterministic in ``seed``.

    ``steps`` caps the number of events (the walk is made long enough);
    ``duration`` (seconds) is the walk's length otherwise (default 400 s);
    ``kidnap_at`` (seconds) carries the robot to another room (the event right
    after it has ``"kidnap": true``); ``walk`` reuses a given walk.
    """
    cfg = config or SynthConfig()
    ss = np.random.SeedSequence(int(seed))
    r_walk, r_det, r_scene, r_odo, r_misc = (np.random.default_rng(s) for s in ss.spawn(5))
    if walk is None:
        dur = duration if duration is not None else (3.2 * steps + 20.0 if steps else 400.0)
        walk = teleop_walk(world, dur, r_walk, start=start, kidnap_at=kidnap_at)
    det = SyntheticDetector(world, r_det, cfg.det_acc, cfg.det_conc, cfg.similar_share)
    rec = SyntheticSceneRecognizer(world, r_scene, cfg.scene_acc, cfg.scene_conc, cfg.similar_share)
    odo = OdometryDrift(r_odo, cfg.odom_sigma, cfg.odom_noise)
    scenes = true_scenes(world)
    room_nodes: dict[int, list[int]] = {}
    for i, m in enumerate(world.node_supernode):
        room_nodes.setdefault(int(m), []).append(i)

    def truth_of(i: int) -> dict:
        m = int(world.node_supernode[i])
        tr = {"node": _plain(world.node_ids[i]), "supernode": _plain(world.supernode_ids[m])}
        if scenes[m] is not None:
            tr["scene"] = scenes[m]
        return tr

    def scene_of(i: int) -> dict:
        sc = scenes[int(world.node_supernode[i])]
        return rec(None if sc is None else world.scene_index[sc])

    events: list[dict] = []
    t = 0.0
    for s in walk:
        t += s.duration
        if steps is not None and len(events) >= steps:
            break
        if s.kind == "transit":
            if cfg.transit_step_prob > 0 and r_misc.random() < cfg.transit_step_prob:
                j = s.next_node if s.next_node is not None else s.node
                events.append({"t": round(t, 3), "detections": [], "heading": round(odo(t, s.heading), 5),
                               "scene": scene_of(j), "truth": truth_of(j)})
            continue
        i = s.node
        dets = []
        if not (cfg.miss_prob > 0 and r_misc.random() < cfg.miss_prob):
            dets.append(det(int(world.node_class[i])))
        for _ in range(cfg.extra_detections):
            if cfg.extra_mode == "same":
                dets.append(det(int(world.node_class[i])))
            else:
                pool = [j for j in room_nodes[int(world.node_supernode[i])] if j != i]
                if pool:  # a background object: seen smaller, so less confidently
                    j = int(r_misc.choice(pool))
                    dets.append(det(int(world.node_class[j]), conf_scale=float(r_misc.uniform(0.6, 0.95))))
        ev = {"t": round(t, 3), "detections": dets, "heading": round(odo(t, s.heading), 5),
              "scene": scene_of(i), "truth": truth_of(i)}
        if s.kidnap:
            ev["kidnap"] = True
        events.append(ev)
    return events


def _plain(v):
    return v.item() if isinstance(v, np.generic) else v


def measured_accuracy(world: WorldMap, events: list[dict]) -> dict:
    """The accuracies the synthetic recognizers actually reached in ``events``:
    detector (first detection's class == true node's class) and scene (argmax
    of ``scene`` == true scene)."""
    d_ok, s_ok = [], []
    for ev in events:
        tr = ev.get("truth") or {}
        if ev.get("detections") and tr.get("node") is not None:
            i = world.find_node(tr["node"])
            d_ok.append(ev["detections"][0]["class"] == world.objects[world.node_class[i]])
        if ev.get("scene") and tr.get("scene"):
            s_ok.append(max(ev["scene"], key=ev["scene"].get) == tr["scene"])
    return {"detector": float(np.mean(d_ok)) if d_ok else None, "scene": float(np.mean(s_ok)) if s_ok else None}


def write_events(events: list[dict], path: str) -> None:
    """Write events as JSON Lines (atomically: a temporary file, then renamed)."""
    atomic_write(path, "".join(json.dumps(ev, separators=(",", ":")) + "\n" for ev in events), make_dirs=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m semloc.sim.events",
                                 description="write a synthetic event log (semloc localize input) for a map")
    ap.add_argument("--map", required=True, metavar="MAP.yaml", help="the hierarchical map")
    ap.add_argument("--seed", type=int, default=7, help="random seed (default 7)")
    ap.add_argument("--steps", type=int, default=150, help="number of observation steps (default 150)")
    ap.add_argument("--out", required=True, metavar="EVENTS.jsonl", help="output file ('-' = stdout)")
    ap.add_argument("--kidnap-at", type=float, metavar="SECONDS", help="kidnap the robot at this time")
    for f in ("det_acc", "scene_acc", "transit_step_prob", "miss_prob"):
        ap.add_argument("--" + f.replace("_", "-"), type=float, default=getattr(SynthConfig, f),
                        help=f"SynthConfig.{f} (default {getattr(SynthConfig, f)})")
    ap.add_argument("--extra-detections", type=int, default=0, help="extra detections per step (default 0)")
    ap.add_argument("--extra-mode", choices=("room", "same"), default="room", help="what the extra detections are")
    a = ap.parse_args(argv)
    from semloc.core import MapError, load_map
    from semloc.util import OutputError, check_output_file

    if a.steps < 1:
        ap.error(f"--steps {a.steps}: must be at least 1")
    if a.kidnap_at is not None and not (0 <= a.kidnap_at < float("inf")):
        ap.error(f"--kidnap-at {a.kidnap_at:g}: must be a time in seconds, >= 0")
    try:
        check_output_file(a.out, "--out")  # a missing directory is refused, as by semloc replay's --out
        world = load_map(a.map)
        cfg = SynthConfig(det_acc=a.det_acc, scene_acc=a.scene_acc, transit_step_prob=a.transit_step_prob,
                          miss_prob=a.miss_prob, extra_detections=a.extra_detections, extra_mode=a.extra_mode)
    except (MapError, ValueError, OSError, OutputError) as exc:
        print(f"semloc.sim.events: error: {exc}", file=sys.stderr)
        return 2
    events = synth_events(world, a.seed, steps=a.steps, config=cfg, kidnap_at=a.kidnap_at)
    if a.out == "-":
        for ev in events:
            print(json.dumps(ev, separators=(",", ":")))
    else:
        write_events(events, a.out)
        acc = measured_accuracy(world, events)
        print(f"{len(events)} events written to {a.out} (detector accuracy {acc['detector']:.2f}, "
              f"scene accuracy {acc['scene']:.2f})", file=sys.stderr)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
