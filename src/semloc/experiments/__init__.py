"""Experiments beyond the paper: ``semloc experiment NAME`` and their Python API.

    from semloc.experiments import NAMES, run_experiment
    res = run_experiment("kidnap", seeds=10, out_dir="exp/")   # ExperimentResult
    res.figures, res.findings, res.png                          # mean ± std over seeds
    write_report(records, "demo-report", experiments=[res])     # semloc.report

Names: baseline, kidnap, repeated-scenes, levels, multi-object, feedback,
noise (``all`` runs every one). Each averages several seeds of event-level
synthetic runs (:mod:`semloc.sim.events`); ``quick=True`` uses a few seeds
and short runs (tests). docs/experiments.md describes each.
"""
from __future__ import annotations

from typing import Callable, Optional, Sequence, Union

from semloc.experiments.base import ExperimentResult, seeds_for
from semloc.experiments.suite import REGISTRY

NAMES = list(REGISTRY)
QUICK_SEEDS = 3

__all__ = ["NAMES", "ExperimentResult", "REGISTRY", "run_experiment", "run_experiments"]


def _no_bar(iterable, desc=None):
    return iterable


def run_experiment(name: str, seeds: Union[int, Sequence[int], None] = None, quick: bool = False,
                   out_dir: Optional[str] = None, bar: Optional[Callable] = None) -> ExperimentResult:
    """Run one experiment. ``seeds``: a count (seeds 1000, 1001, ...) or a list;
    default: the experiment's own count (3 with ``quick``). Writes NAME.json
    and NAME.png into ``out_dir`` if given."""
    if name not in REGISTRY:
        raise KeyError(f"unknown experiment {name!r}; known: {', '.join(NAMES)}")
    fn, default_n, _ = REGISTRY[name]
    if seeds is None:
        seeds = QUICK_SEEDS if quick else default_n
    seed_list = seeds_for(seeds) if isinstance(seeds, int) else [int(s) for s in seeds]
    if not seed_list:
        raise ValueError("at least one seed is needed")
    res = fn(seed_list, quick, bar or _no_bar)
    if out_dir:
        res.write(out_dir)
    return res


def run_experiments(names: Sequence[str], **kw) -> list[ExperimentResult]:
    return [run_experiment(n, **kw) for n in names]
