"""Small helpers every layer may use (no semloc imports but :mod:`semloc.errors`).

Outputs (docs/reliability.md): :func:`atomic_write` writes a whole buffer,
:func:`atomic_output` streams into a temporary file beside the target; both
rename over the target only on success, so a fault never costs the old file.
A streamed output that fails keeps what it wrote as ``<target>.partial``.
:func:`check_output_file` / :func:`check_output_dir` refuse an output that
cannot be written before any work is done. :func:`short_repr` is a bounded
``repr`` for error messages (never huge, never recursive).
"""
from __future__ import annotations

import contextlib
import errno
import os
import reprlib
import stat
import tempfile
from typing import IO, Iterator, Optional, Union

from semloc.errors import SemlocError

#: Free space (bytes) below which an output directory counts as full before any work starts.
MIN_FREE_BYTES = 64 * 1024
#: Suffix of a streamed output's partial result after a failure or an interruption.
PARTIAL_SUFFIX = ".partial"


class OutputError(SemlocError, OSError):
    """An output that cannot be written (missing or read-only directory, full disk); names the file."""


class _ShortRepr(reprlib.Repr):
    def __init__(self):
        super().__init__()
        self.maxlevel, self.maxlist, self.maxtuple, self.maxdict, self.maxset = 2, 4, 4, 3, 4
        self.maxstring, self.maxlong, self.maxother = 40, 24, 40

    def repr_int(self, x, level):
        if x.bit_length() > 96:  # repr() of a 5000-digit integer raises; nobody wants to read it anyway
            return f"<an integer of about {int(x.bit_length() * 0.30103) + 1} digits>"
        return super().repr_int(x, level)

    def repr_instance(self, x, level):
        try:
            return super().repr_instance(x, level)
        except Exception:  # a repr that fails is no reason to lose the error message
            return f"<{type(x).__name__}>"


_SHORT = _ShortRepr()


def short_repr(v, limit: int = 60) -> str:
    """``repr(v)`` cut to ``limit`` characters, nested containers elided: safe on any input."""
    try:
        r = _SHORT.repr(v)
    except (RecursionError, ValueError, TypeError):
        r = f"<{type(v).__name__}>"
    return r if len(r) <= limit else r[:limit - 3] + "..."


def atomic_write(path: Union[str, os.PathLike], data: Union[bytes, str], mode: int = 0o644,
                 make_dirs: bool = False) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same
    directory renamed over it: a fault never leaves a half-written file.
    A missing directory is an error unless ``make_dirs`` (a mistyped path
    should not quietly create directories). An OSError (missing directory,
    full disk) is raised as :class:`OutputError` naming the file; the old file
    is untouched and no temporary file is left."""
    path = os.fspath(path)
    try:
        fd, tmp = _tmp_beside(path, make_dirs)
    except OSError as exc:
        raise OutputError(f"{path}: cannot write: {_oserror_text(exc)}") from None
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data.encode("utf-8") if isinstance(data, str) else data)
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(exc, OSError) and not isinstance(exc, SemlocError):
            raise OutputError(f"{path}: {_oserror_text(exc)} while writing; the old file is untouched") from None
        raise


def _oserror_text(exc: OSError) -> str:
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        return "no space left on the device (disk full)"
    return exc.strerror or str(exc)


def check_output_file(path: Union[str, os.PathLike], flag: str = "--out", make_dirs: bool = False) -> str:
    """Refuse, before any work, an output file that cannot be written: a directory
    in its place, a missing or read-only directory, a full disk. Returns the path.
    ``-`` (stdout) passes. Raises :class:`OutputError` naming ``flag`` and the file."""
    path = os.fspath(path)
    if path == "-":
        return path
    if path == "":
        raise OutputError(f"{flag}: empty file name")
    if os.path.isdir(path):
        raise OutputError(f"{flag} {path}: is a directory (give a file name)")
    d = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(d):
        if make_dirs and not os.path.exists(d):
            check_output_dir(d, flag)
            return path
        what = "is not a directory" if os.path.exists(d) else "does not exist"
        raise OutputError(f"{flag} {path}: directory {d} {what}")
    _check_writable_dir(d, f"{flag} {path}")
    if os.path.exists(path) and not os.path.isfile(path):
        st = os.stat(path)
        if not (stat.S_ISFIFO(st.st_mode) or stat.S_ISCHR(st.st_mode)):  # /dev/null, a pipe: written in place
            raise OutputError(f"{flag} {path}: exists and is not a regular file")
    return path


def check_output_dir(path: Union[str, os.PathLike], flag: str = "--out", create: bool = True) -> str:
    """Refuse, before any work, an output directory that cannot be written (its
    nearest existing ancestor read-only or full, a file in its place); create it
    (with missing parents) when ``create``. Raises :class:`OutputError`."""
    path = os.fspath(path)
    if path == "":
        raise OutputError(f"{flag}: empty directory name")
    if os.path.exists(path) and not os.path.isdir(path):
        raise OutputError(f"{flag} {path}: exists and is not a directory")
    probe = os.path.abspath(path)
    while not os.path.exists(probe):
        parent = os.path.dirname(probe)
        if parent == probe:
            break
        probe = parent
    if not os.path.isdir(probe):
        raise OutputError(f"{flag} {path}: {probe} is not a directory")
    _check_writable_dir(probe, f"{flag} {path}")
    if create:
        try:
            os.makedirs(path, exist_ok=True)
        except OSError as exc:
            raise OutputError(f"{flag} {path}: cannot create the directory: {_oserror_text(exc)}") from None
    return path


def _check_writable_dir(d: str, what: str) -> None:
    if not os.access(d, os.W_OK | os.X_OK):
        raise OutputError(f"{what}: directory {d} is not writable")
    try:
        st = os.statvfs(d)
    except OSError:
        return
    if st.f_bavail * st.f_frsize < MIN_FREE_BYTES:
        raise OutputError(f"{what}: no space left on the device of {d} "
                          f"({st.f_bavail * st.f_frsize} bytes free)")


def _tmp_beside(path: str, make_dirs: bool) -> tuple[int, str]:
    d = os.path.dirname(os.path.abspath(path))
    if make_dirs:
        os.makedirs(d, exist_ok=True)
    return tempfile.mkstemp(dir=d, prefix=f".{os.path.basename(path)}.", suffix=".tmp")


def _default_mode() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


@contextlib.contextmanager
def atomic_output(path: Union[str, os.PathLike], mode: str = "w", flag: str = "--out", partial: bool = True,
                  make_dirs: bool = False, encoding: str = "utf-8") -> Iterator[Optional[IO]]:
    """Stream an output into a temporary file beside ``path``; rename it over
    ``path`` when the ``with`` block ends normally.

    On an exception (an error, Ctrl-C, SIGTERM turned into an exception by the
    CLI) the old ``path`` is untouched and what was written is kept as
    ``path + ".partial"`` (``partial=False``: removed); an empty result leaves
    nothing. ``path`` None or "" yields None (no output); ``-`` yields stdout
    (binary modes: its buffer), written in place. A write error (a full disk)
    raises :class:`OutputError` naming ``flag``, the file and what was kept.
    """
    import sys

    if path in (None, ""):
        yield None
        return
    path = os.fspath(path)
    if path == "-":
        fh = sys.stdout.buffer if "b" in mode else sys.stdout
        yield fh
        fh.flush()
        return
    if os.path.exists(path) and not os.path.isfile(path):  # /dev/null, a FIFO: nothing to replace
        with open(path, mode, **({} if "b" in mode else {"encoding": encoding})) as fh:
            yield fh
        return
    if os.path.islink(path):  # replace the file the link points to, not the link
        path = os.path.realpath(path)
    keep_mode = os.stat(path).st_mode & 0o7777 if os.path.isfile(path) else None
    try:
        fd, tmp = _tmp_beside(path, make_dirs)
    except OSError as exc:
        raise OutputError(f"{flag} {path}: cannot create a file beside it: {_oserror_text(exc)}") from None
    fh = os.fdopen(fd, mode, **({} if "b" in mode else {"encoding": encoding}))
    try:
        yield fh
        fh.flush()
        os.fsync(fh.fileno())
        fh.close()
        os.chmod(tmp, _default_mode() if keep_mode is None else keep_mode)  # an existing file keeps its mode
        os.replace(tmp, path)
    except BaseException as exc:
        kept = _keep_partial(fh, tmp, path, partial)
        if isinstance(exc, OSError) and not isinstance(exc, SemlocError):
            raise OutputError(f"{flag} {path}: {_oserror_text(exc)} while writing; the old file is untouched"
                              + (f", what was written is in {kept}" if kept else "")) from None
        raise


_KEPT: list = []


def take_kept_partials() -> list:
    """The ``.partial`` files kept since the last call (the CLI names them in its error line)."""
    out = list(_KEPT)
    _KEPT.clear()
    return out


def _keep_partial(fh, tmp: str, path: str, partial: bool) -> Optional[str]:
    try:
        fh.close()
    except OSError:  # the buffered tail could not be written (disk full): what is on disk stays
        pass
    try:
        if partial and os.path.getsize(tmp) > 0:
            os.chmod(tmp, _default_mode())
            os.replace(tmp, path + PARTIAL_SUFFIX)
            _KEPT.append(path + PARTIAL_SUFFIX)
            return path + PARTIAL_SUFFIX
        os.unlink(tmp)
    except OSError:
        pass
    return None


def atomic_write_many(files: dict, mode: int = 0o644) -> None:
    """Write several whole files ``{path: bytes}``: every one goes to a
    temporary file first and only when all are on disk are they renamed into
    place (a full disk half way leaves every old file as it was)."""
    tmps = []
    try:
        for path, data in files.items():
            fd, tmp = _tmp_beside(os.fspath(path), False)
            tmps.append((tmp, os.fspath(path)))
            with os.fdopen(fd, "wb") as fh:
                fh.write(data.encode("utf-8") if isinstance(data, str) else data)
            os.chmod(tmp, mode)
    except BaseException as exc:
        for tmp, _ in tmps:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        if isinstance(exc, OSError):
            where = tmps[-1][1] if tmps else next(iter(files), "")
            raise OutputError(f"{where}: {_oserror_text(exc)} while writing; no file was changed") from None
        raise
    for tmp, path in tmps:
        os.replace(tmp, path)


def bounded_lines(fh, limit: int) -> Iterator[tuple[int, bytes]]:
    """(line number, bytes) of each line of a binary stream, reading at most
    ``limit + 1`` bytes of a line: a longer one is yielded as its first
    ``limit + 1`` bytes (the caller refuses it) and the rest is skipped, so
    memory stays bounded whatever the input. Works on pipes (reads once)."""
    lineno = 0
    while True:
        line = fh.readline(limit + 1)
        if not line:
            return
        lineno += 1
        if len(line) > limit and not line.endswith(b"\n"):
            while True:  # drop the rest of the over-long line
                rest = fh.readline(1 << 16)
                if not rest or rest.endswith(b"\n"):
                    break
        yield lineno, line


def is_regular_file(path) -> bool:
    """A regular file (not a pipe, a FIFO such as ``<(cmd)``, a device or a directory)."""
    try:
        return stat.S_ISREG(os.stat(path).st_mode)
    except (OSError, ValueError):
        return False


def json_default(o):
    """``json.dumps(default=...)`` for numpy scalars and arrays."""
    import numpy as np

    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serializable: {type(o).__name__}")


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port free on ``host`` right now (for tests and benchmarks on loopback)."""
    import socket

    with socket.socket() as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def stop_process_group(proc, timeout: float = 30.0) -> None:
    """SIGINT the process group of ``proc`` (started with start_new_session=True),
    SIGKILL it if it has not ended after ``timeout`` seconds."""
    import signal
    import subprocess

    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(5)


def source_version(root: Union[str, os.PathLike]) -> dict:
    """What the code that made a figure was: ``{"commit": sha, "dirty": bool, "measured": UTC time}`` when
    ``root`` is semloc's own git checkout (its top level holds ``src/semloc``), else ``{"measured": ...}`` only
    (an installed package, no git). ``dirty``: tracked files differ from the commit (None if git cannot say).
    Written into the summaries of ``make evaluate`` and ``semloc map evaluate`` so that a quoted figure can be
    checked against the commit it came from."""
    import datetime
    import subprocess

    out: dict = {"measured": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")}

    def git(*args) -> Optional[str]:
        try:
            r = subprocess.run(["git", "-C", os.fspath(root), *args], capture_output=True, text=True, timeout=10)
        except (OSError, subprocess.SubprocessError):
            return None
        return r.stdout.strip() if r.returncode == 0 else None

    top = git("rev-parse", "--show-toplevel")
    if not top or not os.path.isfile(os.path.join(top, "src", "semloc", "__init__.py")):
        return out
    sha = git("rev-parse", "HEAD")
    if sha:
        status = git("status", "--porcelain", "--untracked-files=no")
        out.update(commit=sha, dirty=None if status is None else bool(status))
    return out


def source_line(src: dict) -> str:
    """One line for a summary of :func:`source_version`'s dict:
    "Measured at commit 1a2b3c4 (with uncommitted changes), 2026-12-24T18:09:55Z."."""
    when = src.get("measured", "an unknown time")
    if not src.get("commit"):
        return f"Measured {when}, not from a git checkout."
    dirty = {True: " (with uncommitted changes)", None: " (uncommitted changes unknown)"}.get(src.get("dirty"), "")
    return f"Measured at commit {src['commit'][:7]}{dirty}, {when}."
