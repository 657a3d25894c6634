"""``semloc experiment NAME``: the experiments beyond the paper (docs/experiments.md).

    semloc experiment kidnap --seeds 10 --out exp/
    semloc experiment all --out exp/        # every experiment, then exp/report.html

Each prints its table of figures (mean ± std over seeds) and plain findings,
and with --out writes NAME.json and NAME.png.
"""
from __future__ import annotations

import json
import os
import sys

from semloc.cli import CLIError


def add_arguments(p):
    from semloc.experiments.suite import REGISTRY

    names = ", ".join(f"{k} ({v[2]})" for k, v in REGISTRY.items())
    p.add_argument("name", metavar="NAME", help=f"the experiment, or 'all': {names}")
    p.add_argument("--seeds", type=int, metavar="N", help="number of seeds to average (default: the experiment's own, 6-10)")
    p.add_argument("--out", metavar="DIR", help="write NAME.json and NAME.png here (with 'all', also report.html)")
    p.add_argument("--quick", action="store_true", help="few seeds and short runs (for tests; seconds each)")
    p.add_argument("--json", action="store_true", help="print the figures as JSON instead of the tables")


def run(args) -> int:
    from semloc.cli.common import progress
    from semloc.experiments import NAMES, run_experiment

    if args.name != "all" and args.name not in NAMES:
        raise CLIError(f"NAME {args.name[:60]!r}: unknown experiment; choose one of {', '.join(NAMES)} or all")
    if args.seeds is not None and args.seeds < 1:
        raise CLIError(f"--seeds {args.seeds}: must be at least 1")
    if args.out:
        from semloc.util import check_output_dir

        check_output_dir(args.out, "--out")  # before any work: missing parents made, read-only or full refused
    names = NAMES if args.name == "all" else [args.name]

    def bar(iterable, desc=None):
        return progress(iterable, total=len(iterable) if hasattr(iterable, "__len__") else None, desc=desc, unit="run")

    results = []
    for name in names:
        res = run_experiment(name, seeds=args.seeds, quick=args.quick, out_dir=args.out, bar=bar)
        results.append(res)
        if args.json:
            print(json.dumps(res.to_json(), indent=2))
        else:
            print(res.text())
            print()
        sys.stdout.flush()
    if args.out and len(names) > 1:
        _write_experiments_page(results, args.out)
        print(f"experiments written to {args.out} (report.html, NAME.json, NAME.png)")
    elif args.out:
        print(f"written to {os.path.join(args.out, names[0] + '.json')} and {names[0]}.png")
    return 0


def _write_experiments_page(results, out_dir):
    """A report page of the experiments alone (no run)."""
    from semloc.report.html import render_html

    summary = {"title": "semloc experiments", "steps": 0, "steps_with_truth": 0, "lost_steps": 0,
               "map_accuracy": {}, "findings": [f for r in results for f in r.findings[:1]]}
    page = render_html(summary, [], [r.as_dict() for r in results], title="semloc experiments beyond the paper")
    # The summary table needs a run; the experiments page has none: drop it.
    start, end = page.find("<h2>Summary</h2>"), page.find("<h3>Findings</h3>")
    if start >= 0 and end > start:
        page = page[:start] + page[end:]
    from semloc.util import atomic_write

    atomic_write(os.path.join(out_dir, "report.html"), page)
