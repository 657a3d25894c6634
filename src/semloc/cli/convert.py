"""``semloc convert``: a recording from MCAP to a ROS 1 bag, or back.

    semloc convert rec.mcap rec.bag              # what `semloc simulate` wrote, for rosbag play
    semloc convert run.bag run.mcap              # a rosbag record of the robot, for Foxglove & co
    semloc convert rec.mcap rec.bag --compression lz4

The input format is read from the file's first bytes, the output format from
its suffix. Every message of every topic is copied with its time; a damaged
input is converted as far as it can be read, each damaged place reported on
one line (byte offset), and the command then exits 1.
"""
from __future__ import annotations

import sys

from semloc.cli import CLIError
from semloc.cli.common import progress


def add_arguments(p):
    p.add_argument("input", metavar="IN", help="an MCAP recording (ROS 1 profile) or a ROS 1 bag")
    p.add_argument("output", metavar="OUT", help="the file to write: OUT.bag or OUT.mcap")
    p.add_argument("--compression", choices=["none", "bz2", "lz4"], default="none",
                   help="chunk compression of a bag output (default none, as rosbag record)")


def run(args) -> int:
    from semloc.drivers import DriverError
    from semloc.drivers.transcode import convert_recording

    def warn(problem):
        print(f"semloc convert: warning: recording {args.input} {problem.text}", file=sys.stderr)

    try:
        summary = convert_recording(args.input, args.output, compression=args.compression, on_problem=warn,
                                    progress=lambda it: progress(it, desc="convert", unit="msg"))
    except DriverError as exc:
        raise CLIError(str(exc)) from None
    print(summary)
    if summary.problems:
        print(f"semloc convert: {len(summary.problems)} damaged place(s) in {args.input} were skipped",
              file=sys.stderr)
        return 1
    return 0
