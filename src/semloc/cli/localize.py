"""``semloc localize``: the filter of docs/model.md on an event log from any detector.

    semloc localize --map worlds/uc3m.yaml --events run.events.jsonl --out run.jsonl

Events are JSON Lines, one observation step a line (docs/localize.md).
"""
from __future__ import annotations

import json
import sys

from semloc.cli import CLIError
from semloc.cli.common import JsonlWriter, add_map_arguments, load_world, parse_param_overrides, progress


def add_arguments(p):
    add_map_arguments(p)
    p.add_argument("--events", required=True, metavar="EVENTS.jsonl", help="observation steps, one JSON object a line ('-' = stdin)")
    p.add_argument("--out", metavar="OUT.jsonl", help="write one result per step here ('-' = stdout)")
    p.add_argument("--no-semantic", action="store_true", help="the HMM alone: no scene assignment, fusion or propagation")
    p.add_argument("--skip-bad", action="store_true", help="count, report and skip bad lines instead of stopping")
    p.add_argument("--initial-node", metavar="ID", help="start certain at this node instead of uniform")
    p.add_argument("--save-map", metavar="MAP.yaml", help="write the map with the scene labels learned in the run")
    p.add_argument("--json", action="store_true", help="print the figures as JSON instead of a table")


def _count_lines(path):
    if path == "-":
        return None
    with open(path, "rb") as fh:
        return sum(1 for _ in fh)


def run(args) -> int:
    from semloc.core import (EventError, SemanticLocalizer, format_figures, parse_event, run_figures, save_map,
                             step_record)

    world = load_world(args.map, parse_param_overrides(args.param))
    initial = args.initial_node
    if initial is not None:
        try:
            world.find_node(int(initial) if initial.lstrip("-").isdigit() else initial)
        except KeyError:
            raise CLIError(f"--initial-node {initial!r}: no such node in {args.map}") from None
        initial = int(initial) if initial.lstrip("-").isdigit() and int(initial) in world.node_index else initial
    loc = SemanticLocalizer(world, semantic=not args.no_semantic, initial_node=initial)

    try:
        src = sys.stdin if args.events == "-" else open(args.events, "r", encoding="utf-8")
        total = _count_lines(args.events)
    except OSError as exc:
        raise CLIError(f"--events {args.events}: {exc.strerror}") from None

    records, bad = [], []
    with JsonlWriter(args.out) as out, src:
        for lineno, line in enumerate(progress(src, total=total, desc="localize"), start=1):
            if not line.strip():
                continue
            try:
                try:
                    obj = json.loads(line)
                except json.JSONDecodeError as exc:
                    raise EventError("<json>", f"invalid JSON: {exc.msg} at column {exc.colno}") from None
                ev = parse_event(obj, world)
            except EventError as exc:
                msg = f"{args.events}:{lineno}: {exc}"
                if not args.skip_bad:
                    raise CLIError(msg + " (use --skip-bad to skip bad lines)") from None
                bad.append(msg)
                print(f"semloc localize: skipped {msg}", file=sys.stderr)
                continue
            res = loc.step(ev.detections, ev.heading, ev.scene)
            extra = {"scene": ev.scene.tolist()} if ev.scene is not None else None  # P(ξ|O), for the report's Fig. 6
            rec = step_record(world, res, ev.t, ev.truth, kidnap=ev.kidnap, header=not records, extra=extra)
            out.write(rec)
            records.append({k: rec[k] for k in rec if k not in ("node", "node_g")})

    fig = run_figures(records)
    fig["bad_lines"] = len(bad)
    if args.json:
        print(json.dumps(fig, indent=2))
    else:
        print(f"semloc localize: {len(records)} steps on {args.map}" + (f", {len(bad)} bad lines skipped" if bad else ""))
        if fig["steps_with_truth"]:
            print(format_figures(fig))
        labels = loc.label_names()
        print("scene labels: " + ", ".join(f"{sid}={lab or '?'}" for sid, lab in zip(world.supernode_ids, labels)))
    if args.save_map:
        save_map(loc.world_with_labels(), args.save_map)
        print(f"map with learned labels written to {args.save_map}")
    return 0
