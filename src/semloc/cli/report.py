"""``semloc report``: the HTML/PNG report (the paper's Figs. 6-8) from a run's JSON Lines.

    semloc localize --map worlds/uc3m.yaml --events worlds/uc3m.events.jsonl --out run.jsonl
    semloc report run.jsonl --out report/
    semloc report fleet.mcap --robot mobe --out report/     # a `semloc monitor --record` recording

Works on the output of ``semloc localize`` and of ``semloc replay``; the
perception-only parts (scene accuracy of P0 and P(ξ|O)) appear when the
records carry them. See docs/report.md.
"""
from __future__ import annotations

import json
import os

from semloc.cli import CLIError


def add_arguments(p):
    p.add_argument("run", metavar="RUN.jsonl|FLEET.mcap",
                   help="a run's records (semloc localize --out or semloc replay output), or a fleet recording "
                        "of semloc monitor --record (MCAP; choose the robot with --robot)")
    p.add_argument("--robot", metavar="NAME",
                   help="the robot to report on from a fleet recording (default: its only robot)")
    p.add_argument("--out", required=True, metavar="DIR", help="directory to write report.html, the PNGs and summary.json into")
    p.add_argument("--title", help="the report's title (default: the run file's name)")
    p.add_argument("--experiment", action="append", metavar="NAME.json",
                   help="add an experiment written by `semloc experiment NAME --out DIR` (its DIR/NAME.json; repeatable)")
    p.add_argument("--max-instants", type=int, default=40, metavar="N",
                   help="at most N instants in Fig. 6 (evenly spaced; default 40)")
    p.add_argument("--json", action="store_true", help="print summary.json instead of the table")


def load_experiment(path: str) -> dict:
    """An experiment's JSON (from semloc experiment --out) with its PNG beside it."""
    import re

    from semloc.core.events import EventError, decode_json_line

    if os.path.isdir(path):
        raise CLIError(f"--experiment {path}: is a directory, not an experiment's JSON")
    try:
        with open(path, "rb") as fh:
            data = fh.read((16 << 20) + 1)
    except OSError as exc:
        raise CLIError(f"--experiment {path}: {exc.strerror}") from None
    if len(data) > 16 << 20:
        raise CLIError(f"--experiment {path}: larger than 16 MiB, not an experiment result")
    try:
        e = decode_json_line(data, "experiment", limit=16 << 20)
    except EventError as exc:
        raise CLIError(f"--experiment {path}: {str(exc).split(': ', 1)[-1]}") from None
    if not isinstance(e, dict) or not isinstance(e.get("name"), str):
        raise CLIError(f"--experiment {path}: not an experiment result (no 'name')")
    if not re.fullmatch(r"[A-Za-z0-9_.-]{1,64}", e["name"]) or e["name"].startswith("."):
        raise CLIError(f"--experiment {path}: experiment name {e['name'][:40]!r} is not a plain name")
    png_file = e.get("png_file") or f"{e['name']}.png"
    if not isinstance(png_file, str) or os.path.basename(png_file) != png_file or png_file.startswith("."):
        raise CLIError(f"--experiment {path}: 'png_file' must be a file name beside it")
    png = os.path.join(os.path.dirname(os.path.abspath(path)), png_file)
    if os.path.isfile(png):
        with open(png, "rb") as fh:
            e["png"] = fh.read(32 << 20)
    return e


def _is_mcap(path: str) -> bool:
    """Whether ``path`` starts with the MCAP magic (a fleet recording) rather than JSON Lines."""
    try:
        with open(path, "rb") as fh:
            return fh.read(8) == b"\x89MCAP0\r\n"
    except OSError:
        return False  # load_records names the error


def run(args) -> int:
    from semloc.report import ReportError, format_summary, load_records, write_report
    from semloc.util import check_output_dir

    if args.max_instants < 1:
        raise CLIError(f"--max-instants {args.max_instants}: must be at least 1")
    check_output_dir(args.out, "--out", create=False)  # before any work: a read-only or full disk
    if _is_mcap(args.run):
        from semloc.bridge.record import RecordingError, fleet_records

        try:
            records = fleet_records(args.run, args.robot)
        except RecordingError as exc:
            raise CLIError(str(exc)) from None
        default_title = f"semloc report: {records[0]['robot']} in {os.path.basename(args.run)}"
    else:
        if args.robot is not None:
            raise CLIError(f"--robot {args.robot}: only for a fleet recording (MCAP); {args.run} is a run's JSON Lines")
        try:
            records = load_records(args.run)
        except ReportError as exc:
            raise CLIError(str(exc)) from None
        default_title = f"semloc report: {os.path.basename(args.run)}"
    exps = [load_experiment(p) for p in args.experiment or []]
    try:
        summary = write_report(records, args.out, experiments=exps,
                               title=args.title or default_title,
                               max_instants=args.max_instants)
    except ReportError as exc:
        raise CLIError(str(exc)) from None
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(format_summary(summary))
        print(f"report written to {os.path.join(args.out, 'report.html')}")
    return 0
