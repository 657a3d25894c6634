"""Convert recordings between MCAP (ROS 1 profile) and ROS 1 bags: what ``semloc convert`` does.

Every message of every topic is copied with its log time (the bag's record
time), in the order of the source file, through the same readers the replay
drivers use, so a damaged source gives what can be read: a skipped chunk or
a truncated end is reported as a problem (file and byte offset) and the rest
is converted.  The output is written to a temporary file beside it and
renamed only when it is complete (:func:`semloc.util.atomic_output`); an
interrupted or failed conversion leaves an existing output untouched.
"""
from __future__ import annotations

import io
import os
import time
from dataclasses import dataclass, field
from typing import Callable, Iterator, Optional

from semloc.drivers.base import DriverError
from semloc.drivers.recording import Problem, RecordMessage, recording_format

FORMATS = ("mcap", "bag")
BAG_COMPRESSION = ("none", "bz2", "lz4")


@dataclass
class ConvertSummary:
    src: str
    dst: str
    src_format: str
    dst_format: str
    messages: int = 0
    topics: dict = field(default_factory=dict)  # topic -> message count
    problems: list = field(default_factory=list)  # Problem
    seconds: float = 0.0

    def __str__(self) -> str:
        size = os.path.getsize(self.dst) / 1e6 if os.path.exists(self.dst) else 0.0
        return (f"converted {self.messages} messages on {len(self.topics)} topics from {self.src} "
                f"({self.src_format}) to {self.dst} ({self.dst_format}, {size:.1f} MB) in {self.seconds:.1f} s")


def output_format(path: str) -> str:
    low = os.fspath(path).lower()
    for fmt in FORMATS:
        if low.endswith("." + fmt):
            return fmt
    raise DriverError(f"output {path}: name it .mcap or .bag (the format follows the suffix)")


def _messages(path: str, fmt: str) -> Iterator[object]:
    if fmt == "mcap":
        from semloc.drivers.mcap_replay import _RecordScanner

        return _RecordScanner(path, topics=None).scan()
    from semloc.drivers.bag_replay import _BagScanner

    return _BagScanner(path, topics=None).scan()


class _KeepOpen(io.RawIOBase):
    """The output file for rosbag, whose close() would close it under atomic_output (which renames it)."""

    mode = "w+b"  # rosbag checks that its file is binary

    def __init__(self, fh):
        super().__init__()
        self._fh = fh

    def write(self, b):
        return self._fh.write(b)

    def read(self, n=-1):
        return self._fh.read(n)

    def seek(self, pos, whence=0):
        return self._fh.seek(pos, whence)

    def tell(self):
        return self._fh.tell()

    def readable(self):
        return True

    def writable(self):
        return True

    def seekable(self):
        return True

    def flush(self):
        self._fh.flush()

    def close(self):  # rosbag closes its file: only flush ours
        self._fh.flush()


class _BagSink:
    def __init__(self, fh, compression: str):
        import rosbag

        self.bag = rosbag.Bag(_KeepOpen(fh), "w", compression=compression)

    def write(self, m: RecordMessage) -> None:
        import genpy

        t = genpy.Time(m.log_time // 1_000_000_000, m.log_time % 1_000_000_000)
        self.bag.write(m.topic, m.decoded, t)

    def close(self) -> None:
        self.bag.close()


class _MCAPSink:
    def __init__(self, fh):
        from mcap_ros1.writer import Writer

        self.writer = Writer(fh)

    def write(self, m: RecordMessage) -> None:
        self.writer.write_message(m.topic, m.decoded, log_time=m.log_time, publish_time=m.log_time)

    def close(self) -> None:
        self.writer.finish()


def convert_recording(src: str, dst: str, compression: str = "none",
                      on_problem: Optional[Callable[[Problem], None]] = None,
                      progress: Optional[Callable] = None) -> ConvertSummary:
    """Copy every message of ``src`` (MCAP or bag, by content) into ``dst`` (by suffix).

    ``compression``: chunk compression of a bag output (none, bz2, lz4).
    ``on_problem(problem)`` is called for each damaged place of the source;
    ``progress`` wraps the message iterator."""
    src, dst = os.fspath(src), os.fspath(dst)
    if not os.path.isfile(src):
        raise DriverError(f"recording {src} does not exist (or is not a file)")
    src_fmt = recording_format(src)
    if src_fmt is None:
        raise DriverError(f"recording {src} is neither an MCAP file nor a ROS 1 bag (bad magic at byte offset 0)")
    dst_fmt = output_format(dst)
    if compression not in BAG_COMPRESSION:
        raise DriverError(f"bag compression {compression!r}: use one of {', '.join(BAG_COMPRESSION)}")
    if os.path.abspath(src) == os.path.abspath(dst):
        raise DriverError(f"output {dst} is the input; write the conversion to another file")
    d = os.path.dirname(os.path.abspath(dst))
    if not os.path.isdir(d):
        raise DriverError(f"output {dst}: directory {d} does not exist")
    if not os.access(d, os.W_OK):
        raise DriverError(f"output {dst}: directory {d} is not writable")
    summary = ConvertSummary(src, dst, src_fmt, dst_fmt)
    t0 = time.perf_counter()
    from semloc.util import atomic_output

    with atomic_output(dst, "w+b", flag="output") as fh:  # renamed over dst only when complete
        sink = _BagSink(fh, compression) if dst_fmt == "bag" else _MCAPSink(fh)
        items = _messages(src, src_fmt)
        if progress is not None:
            items = progress(items)
        for item in items:
            if isinstance(item, Problem):
                summary.problems.append(item)
                if on_problem is not None:
                    on_problem(item)
                continue
            sink.write(item)
            summary.messages += 1
            summary.topics[item.topic] = summary.topics.get(item.topic, 0) + 1
        if summary.messages == 0:
            first = summary.problems[0].text if summary.problems else "has no message"
            raise DriverError(f"recording {src} {first}; nothing to convert")
        sink.close()
    summary.seconds = time.perf_counter() - t0
    return summary
