"""What every experiment shares: the result type, a fast runner, seed statistics."""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from typing import Callable, Optional, Sequence

import numpy as np

from semloc.core import Params, SemanticLocalizer, WorldMap, load_map
from semloc.core.events import Event, parse_event
from semloc.core.metrics import convergence
from semloc.sim.events import SynthConfig, synth_events

from semloc.data import world_path  # noqa: F401  (a bundled world by name, or a path)


_WORLD_CACHE: dict = {}


def get_world(name: str) -> WorldMap:
    path = world_path(name)
    if path not in _WORLD_CACHE:
        _WORLD_CACHE[path] = load_map(path)
    return _WORLD_CACHE[path]


@dataclass
class ExperimentResult:
    """One experiment's outcome: figures averaged over seeds (mean ± std), a
    table for the report, plain findings (saying where semantics hurts), a PNG."""

    name: str
    title: str
    description: str
    figures: dict
    table: dict  # {"columns": [...], "rows": [[...], ...]}
    findings: list[str]
    png: Optional[bytes] = None
    seeds: list[int] = field(default_factory=list)
    config: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {"name": self.name, "title": self.title, "description": self.description, "figures": self.figures,
                "table": self.table, "findings": self.findings, "png": self.png, "seeds": self.seeds,
                "config": self.config}

    def to_json(self) -> dict:
        d = self.as_dict()
        d.pop("png")
        d["png_file"] = f"{self.name}.png" if self.png else None
        return clean(d)

    def write(self, out_dir: str) -> list[str]:
        """NAME.json and NAME.png into out_dir; returns the paths."""
        from semloc.util import atomic_write_many

        os.makedirs(out_dir, exist_ok=True)
        files = {os.path.join(out_dir, f"{self.name}.json"): json.dumps(self.to_json(), indent=2, allow_nan=False) + "\n"}
        if self.png:
            files[os.path.join(out_dir, f"{self.name}.png")] = self.png
        atomic_write_many(files)  # both on disk before either replaces its old version
        return list(files)

    def text(self) -> str:
        """The table and findings for the terminal."""
        cols = self.table["columns"]
        rows = [[("" if v is None else str(v)) for v in r] for r in self.table["rows"]]
        widths = [max(len(str(c)), *(len(r[j]) for r in rows)) if rows else len(str(c)) for j, c in enumerate(cols)]
        line = lambda cells: "  ".join(str(c).ljust(w) if j == 0 else str(c).rjust(w)  # noqa: E731
                                       for j, (c, w) in enumerate(zip(cells, widths)))
        out = [f"== {self.title}", line(cols)] + [line(r) for r in rows]
        out += [f"- {f}" for f in self.findings]
        return "\n".join(out)


def clean(o):
    """JSON-safe: NaN/inf → None, numpy → Python."""
    if isinstance(o, dict):
        return {str(k): clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [clean(v) for v in o]
    if isinstance(o, np.ndarray):
        return clean(o.tolist())
    if isinstance(o, np.generic):
        o = o.item()
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return o


def stat(values: Sequence) -> dict:
    """mean ± std over seeds (None values left out; n says how many were used)."""
    xs = [float(v) for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]
    if not xs:
        return {"mean": None, "std": None, "n": 0}
    return {"mean": float(np.mean(xs)), "std": float(np.std(xs)), "n": len(xs)}


def pct(s: dict) -> str:
    return "n/a" if s.get("mean") is None else f"{100 * s['mean']:.1f} ± {100 * s['std']:.1f} %"


def ppf(s: dict) -> str:
    return "n/a" if s.get("mean") is None else f"{s['mean']:+.2f} ± {s['std']:.2f} pp"


@dataclass
class Trace:
    """Per-step arrays of one run, at every level l (0 = node, 1 = room, ...)."""

    p_true: list[np.ndarray]  # P(true entity) without semantics, per level
    p_true_g: list[np.ndarray]  # ... with semantics
    ok: list[np.ndarray]  # MAP correct without semantics
    ok_g: list[np.ndarray]
    max_g: list[np.ndarray]  # probability of the MAP entity with semantics
    max_: list[np.ndarray]
    sup: np.ndarray  # T x M  P(S)
    sup_g: np.ndarray  # T x M  P(S^G)
    true_sup: np.ndarray  # T
    starts: list[int]
    tie_node: np.ndarray
    tie_node_g: np.ndarray
    labels: list

    @property
    def T(self) -> int:
        return len(self.true_sup)

    def improvement_pp(self, level: int) -> float:
        return 100.0 * float(np.mean(self.p_true_g[level] - self.p_true[level]))

    def accuracy(self, level: int, semantic: bool) -> float:
        return float(np.mean((self.ok_g if semantic else self.ok)[level]))

    def convergence(self, semantic: bool, level: int = 1) -> list[Optional[int]]:
        ok = (self.ok_g if semantic else self.ok)[level]
        return convergence([bool(v) for v in ok], self.starts)

    def recovery(self, semantic: bool, level: int = 1, hold: int = 5) -> list[Optional[int]]:
        """Per start/kidnap: steps until the MAP is right for ``hold`` steps in a
        row (a robust companion of docs/model.md §10's convergence, which a single
        late error resets); None if that never happens before the next start."""
        ok = (self.ok_g if semantic else self.ok)[level]
        bounds = list(self.starts) + [len(ok)]
        out: list[Optional[int]] = []
        for s, e in zip(bounds[:-1], bounds[1:]):
            k = next((j for j in range(s, e - hold + 1) if ok[j:j + hold].all()), None)
            out.append(None if k is None else k - s)
        return out

    def confidently_wrong(self, semantic: bool, level: int = 1, conf: float = 0.8) -> tuple[float, int]:
        """(fraction of steps, longest run of consecutive steps) whose MAP is
        wrong with probability >= conf."""
        ok = (self.ok_g if semantic else self.ok)[level]
        mx = (self.max_g if semantic else self.max_)[level]
        bad = (~ok) & (mx >= conf)
        longest = run = 0
        for b in bad:
            run = run + 1 if b else 0
            longest = max(longest, run)
        return float(np.mean(bad)), int(longest)


def parse_all(world: WorldMap, events: Sequence[dict]) -> list[Event]:
    return [parse_event(e, world) for e in events]


def run_trace(world: WorldMap, events: Sequence[Event], params: Optional[Params] = None, semantic: bool = True,
              scene: bool = True, level_evidence: Optional[Callable[[int, Event], Optional[dict]]] = None) -> Trace:
    """Run the filter on parsed events and keep what the experiments measure.

    ``scene=False`` drops the scene posterior from every step (no level-1
    semantics); ``level_evidence(k, event)`` gives {level: weights} per step.
    """
    loc = SemanticLocalizer(world, params or world.params, semantic=semantic)
    L = len(world.levels)
    T = len(events)
    p_true = [np.zeros(T) for _ in range(L)]
    p_true_g = [np.zeros(T) for _ in range(L)]
    ok = [np.zeros(T, bool) for _ in range(L)]
    ok_g = [np.zeros(T, bool) for _ in range(L)]
    mx = [np.zeros(T) for _ in range(L)]
    mxg = [np.zeros(T) for _ in range(L)]
    sup = np.zeros((T, world.M))
    sup_g = np.zeros((T, world.M))
    true_sup = np.zeros(T, dtype=np.int64)
    tie, tie_g = np.zeros(T, bool), np.zeros(T, bool)
    starts = [0]
    for k, ev in enumerate(events):
        le = level_evidence(k, ev) if level_evidence else None
        res = loc.step(ev.detections, ev.heading, ev.scene if scene else None, level_evidence=le)
        i = world.find_node(ev.truth["node"])
        if ev.kidnap and k > 0:
            starts.append(k)
        for lvl, (lv, est) in enumerate(zip(world.levels, res.levels)):
            j = int(lv.of_node[i])
            p_true[lvl][k], p_true_g[lvl][k] = est.p[j], est.p_g[j]
            ok[lvl][k], ok_g[lvl][k] = est.map == j, est.map_g == j
            mx[lvl][k], mxg[lvl][k] = est.p[est.map], est.p_g[est.map_g]
        sup[k], sup_g[k] = res.supernode, res.supernode_g
        true_sup[k] = world.node_supernode[i]
        tie[k], tie_g[k] = res.levels[0].tie, res.levels[0].tie_g
    return Trace(p_true, p_true_g, ok, ok_g, mxg, mx, sup, sup_g, true_sup, starts, tie, tie_g, loc.label_names())


def seeds_for(n: int, base: int = 1000) -> list[int]:
    """Seeds of the experiments: 1000, 1001, ... (never the bundled log's 7)."""
    return [base + k for k in range(n)]


def make_events(world: WorldMap, seed: int, steps: int, config: Optional[SynthConfig] = None, **kw) -> list[Event]:
    return parse_all(world, synth_events(world, seed, steps=steps, config=config, **kw))
