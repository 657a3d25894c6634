"""``semloc localize``: the filter of docs/model.md on an event log from any detector.

    semloc localize --map worlds/uc3m.yaml --events run.events.jsonl --out run.jsonl

Events are JSON Lines, one observation step a line (docs/localize.md).
"""
from __future__ import annotations

import json
import sys

from semloc.cli import CLIError
from semloc.cli.common import (JsonlWriter, add_map_arguments, load_world, open_input, parse_param_overrides,
                               progress)


def add_arguments(p):
    add_map_arguments(p)
    p.add_argument("--events", required=True, metavar="EVENTS.jsonl", help="observation steps, one JSON object a line ('-' = stdin)")
    p.add_argument("--out", metavar="OUT.jsonl", help="write one result per step here ('-' = stdout)")
    p.add_argument("--no-semantic", action="store_true", help="the HMM alone: no scene assignment, fusion or propagation")
    p.add_argument("--skip-bad", action="store_true", help="count, report and skip bad lines instead of stopping")
    p.add_argument("--initial-node", metavar="ID", help="start certain at this node instead of uniform")
    p.add_argument("--save-map", metavar="MAP.yaml", help="write the map with the scene labels learned in the run")
    p.add_argument("--json", action="store_true", help="print the figures as JSON instead of a table")


#: Bad lines --skip-bad reports one by one (the rest are counted).
MAX_SKIP_REPORTS = 20


def _count_lines(path):
    """Lines of a regular file (for the progress bar's total); None for a pipe or
    FIFO, which must not be read twice."""
    from semloc.util import is_regular_file

    if path == "-" or not is_regular_file(path):
        return None
    with open(path, "rb") as fh:
        return sum(1 for _ in fh)


def _initial_node(world, initial, map_path):
    if initial is None:
        return None
    cand = [int(initial)] if len(initial) < 20 and initial.lstrip("-").isdigit() else []
    for c in cand + [initial]:
        if c in world.node_index:
            return c
    raise CLIError(f"--initial-node {initial[:60]!r}: no such node in {map_path}")


def run(args) -> int:
    from semloc.core import SemanticLocalizer, format_figures, run_figures, save_map, step_record
    from semloc.core.events import MAX_LINE_BYTES, EventError, parse_event_line
    from semloc.errors import SemlocError
    from semloc.util import atomic_output, bounded_lines, check_output_file

    # Outputs first: a run that cannot write its result is refused before any work.
    if args.out:
        check_output_file(args.out, "--out")
    if args.save_map:
        check_output_file(args.save_map, "--save-map")
    world = load_world(args.map, parse_param_overrides(args.param))
    initial = _initial_node(world, args.initial_node, args.map)
    loc = SemanticLocalizer(world, semantic=not args.no_semantic, initial_node=initial)
    src = open_input(args.events, "--events")
    total = _count_lines(args.events)
    name = "<stdin>" if args.events == "-" else args.events

    records, bad = [], 0
    with atomic_output(args.out, "w", flag="--out") as fh, src:
        out = JsonlWriter(fh)
        for lineno, raw in progress(bounded_lines(src, MAX_LINE_BYTES), total=total, desc="localize"):
            if not raw.strip():
                continue
            try:
                ev = parse_event_line(raw, world)
                res = loc.step(ev.detections, ev.heading, ev.scene)
            except (EventError, SemlocError) as exc:
                msg = f"{name}:{lineno}: {exc}"
                if not args.skip_bad:
                    raise CLIError(msg + " (use --skip-bad to skip bad lines)") from None
                bad += 1
                if bad <= MAX_SKIP_REPORTS:
                    more = "; further bad lines are only counted" if bad == MAX_SKIP_REPORTS else ""
                    print(f"semloc localize: skipped {msg}{more}", file=sys.stderr)
                continue
            extra = {"scene": ev.scene.tolist()} if ev.scene is not None else None  # P(ξ|O), for the report's Fig. 6
            rec = step_record(world, res, ev.t, ev.truth, kidnap=ev.kidnap, header=not records, extra=extra)
            out.write(rec)
            records.append({k: rec[k] for k in rec if k not in ("node", "node_g")})
        if not records:
            what = f"all {bad} lines were bad" if bad else "it has no event line"
            raise CLIError(f"--events {name}: no observation step ({what}); nothing was written")
        if args.save_map:
            save_map(loc.world_with_labels(), args.save_map)

    fig = run_figures(records)
    fig["bad_lines"] = bad
    if args.json:
        print(json.dumps(fig, indent=2))
    else:
        print(f"semloc localize: {len(records)} steps on {args.map}" + (f", {bad} bad lines skipped" if bad else ""))
        if fig["steps_with_truth"]:
            print(format_figures(fig))
        labels = loc.label_names()
        print("scene labels: " + ", ".join(f"{sid}={lab or '?'}" for sid, lab in zip(world.supernode_ids, labels)))
    if args.save_map:
        print(f"map with learned labels written to {args.save_map}")
    return 0
