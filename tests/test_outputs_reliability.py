"""Nothing good is lost (docs/reliability.md): outputs are written beside their target and renamed over it
only when the run succeeds; a failure, Ctrl-C or SIGTERM leaves the old file untouched and the partial
result in <target>.partial; missing, read-only and full directories are refused before any work (real
read-only and full file systems: tmpfs mounts in a private mount namespace); input from pipes and FIFOs."""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
UC3M = os.path.join(ROOT, "worlds", "uc3m.yaml")
EVENTS = os.path.join(ROOT, "worlds", "uc3m.events.jsonl")
OLD = '{"old": "result"}\n'


def semloc():
    exe = os.path.join(os.path.dirname(sys.executable), "semloc")
    return [exe] if os.path.exists(exe) else [sys.executable, "-m", "semloc"]


def run(*args, **kw):
    return subprocess.run(semloc() + [str(a) for a in args], capture_output=True, text=True, timeout=300, **kw)


def one_error_line(r, cmd):
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert "Traceback" not in r.stderr and len(lines) == 1 and lines[0].startswith(f"semloc {cmd}: error: "), r.stderr
    return lines[0]


def leftovers(d):
    """Temporary files left in a directory (atomic_output's and atomic_write's are hidden .NAME.*.tmp)."""
    return sorted(f for f in os.listdir(d) if f.endswith(".tmp"))


def test_a_failing_run_keeps_the_old_output_and_the_partial_one(tmp_path):
    ev = tmp_path / "ev.jsonl"
    lines = open(EVENTS).read().splitlines()
    ev.write_text("\n".join(lines[:49] + ['{"heading": "north"}'] + lines[49:]) + "\n")  # line 50 is bad
    out = tmp_path / "out.jsonl"
    out.write_text(OLD)
    r = run("localize", "--map", UC3M, "--events", ev, "--out", out)
    assert r.returncode == 2
    line = one_error_line(r, "localize")
    assert "ev.jsonl:50: field 'heading'" in line and f"{out}.partial" in line
    assert out.read_text() == OLD
    part = (tmp_path / "out.jsonl.partial").read_text().splitlines()
    assert len(part) == 49 and all(json.loads(x)["t"] is not None for x in part)
    assert leftovers(tmp_path) == []
    # the same run with the bad line fixed replaces the output (and leaves the old .partial alone)
    ev.write_text("\n".join(lines) + "\n")
    r = run("localize", "--map", UC3M, "--events", ev, "--out", out)
    assert r.returncode == 0, r.stderr
    assert len(out.read_text().splitlines()) == len(lines) and leftovers(tmp_path) == []


def test_replaying_a_non_mcap_file_costs_no_result(tmp_path):
    out, evs = tmp_path / "run.jsonl", tmp_path / "run.events.jsonl"
    out.write_text(OLD)
    evs.write_text(OLD)
    notmcap = tmp_path / "x.mcap"
    notmcap.write_text("not a recording\n")
    r = run("replay", notmcap, "--map", UC3M, "--out", out, "--events-out", evs)
    assert r.returncode == 2 and "not an MCAP file" in one_error_line(r, "replay")
    assert out.read_text() == OLD and evs.read_text() == OLD
    assert sorted(os.listdir(tmp_path)) == ["run.events.jsonl", "run.jsonl", "x.mcap"]  # no partial: nothing written


def test_missing_directory_is_refused_before_any_work(tmp_path):
    for cmd, args in (("localize", ["--map", UC3M, "--events", EVENTS, "--out"]),
                      ("localize", ["--map", UC3M, "--events", EVENTS, "--save-map"]),
                      ("simulate", ["--world", UC3M, "--duration", "3000", "--out"]),
                      ("replay", [EVENTS, "--map", UC3M, "--out"])):
        t = time.monotonic()
        r = run(cmd, *args, tmp_path / "no" / "such" / "out")
        assert r.returncode == 2 and "does not exist" in one_error_line(r, cmd)
        assert time.monotonic() - t < 30  # simulate --duration 3000 would take minutes: nothing ran
    assert os.listdir(tmp_path) == []


def _interrupt_localize(tmp_path, sig):
    """localize reading a FIFO, interrupted while it waits for more lines."""
    fifo = tmp_path / "events.fifo"
    os.mkfifo(fifo)
    out = tmp_path / "out.jsonl"
    out.write_text(OLD)
    proc = subprocess.Popen(semloc() + ["localize", "--map", UC3M, "--events", str(fifo), "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    lines = open(EVENTS).read().splitlines()[:30]
    with open(fifo, "w") as w:
        w.write("\n".join(lines) + "\n")
        w.flush()
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:  # the 30 steps are in the temporary file beside the target
            tmps = [f for f in os.listdir(tmp_path) if f.endswith(".tmp")]
            if tmps and len(open(tmp_path / tmps[0]).read().splitlines()) == 30:
                break
            time.sleep(0.05)
        else:
            proc.kill()
            pytest.fail("localize did not write the 30 steps it was given")
        os.kill(proc.pid, sig)
        _, err = proc.communicate(timeout=60)
    return proc.returncode, err, out


@pytest.mark.parametrize("sig,code,word", [(signal.SIGINT, 130, "interrupted"),
                                           (signal.SIGTERM, 128 + signal.SIGTERM, "terminated")])
def test_an_interrupted_run_keeps_the_old_output_and_the_partial_one(tmp_path, sig, code, word):
    rc, err, out = _interrupt_localize(tmp_path, sig)
    assert rc == code and word in err and "Traceback" not in err, err
    assert out.read_text() == OLD
    assert len((tmp_path / "out.jsonl.partial").read_text().splitlines()) == 30
    assert leftovers(tmp_path) == []


def test_an_interrupted_recording_is_kept_as_a_readable_partial(tmp_path):
    from semloc.drivers import MCAPReplayDriver

    out = tmp_path / "rec.mcap"
    out.write_text("an old recording")
    proc = subprocess.Popen(semloc() + ["simulate", "--world", UC3M, "--duration", "600", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        tmps = [f for f in os.listdir(tmp_path) if f.endswith(".tmp")]
        if tmps and os.path.getsize(tmp_path / tmps[0]) > 3_000_000:  # a few chunks of frames are on disk
            break
        time.sleep(0.1)
    else:
        proc.kill()
        pytest.fail("simulate wrote nothing")
    os.kill(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "Traceback" not in err, err
    assert out.read_text() == "an old recording" and leftovers(tmp_path) == []
    with MCAPReplayDriver(tmp_path / "rec.mcap.partial", rate=0) as drv:
        frames = list(drv)
        assert drv.truncated and len(frames) >= 10


def test_events_from_a_pipe_and_stdin_are_read_once(tmp_path):
    n = len(open(EVENTS).read().splitlines())
    bash = shutil.which("bash")
    cmd = " ".join(semloc()) + f" localize --map {UC3M} --events <(cat {EVENTS}) --json"
    r = subprocess.run([bash, "-c", cmd], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["steps"] == n
    with open(EVENTS) as fh:
        r = subprocess.run(semloc() + ["localize", "--map", UC3M, "--events", "-", "--json"], stdin=fh,
                           capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and json.loads(r.stdout)["steps"] == n
    # an empty pipe has no step: an error, not "0 steps"
    r = subprocess.run([bash, "-c", " ".join(semloc()) + f" localize --map {UC3M} --events <(true)"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "no observation step" in one_error_line(r, "localize")


# ------------------------------------------------------------------ real read-only and full file systems
def _can_mount() -> bool:
    if os.geteuid() != 0 or not shutil.which("unshare"):
        return False
    r = subprocess.run(["unshare", "-m", "sh", "-c", "mount -t tmpfs -o size=64k tmpfs /mnt && umount /mnt"],
                       capture_output=True)
    return r.returncode == 0


needs_mount = pytest.mark.skipif(not _can_mount(), reason="needs root and unshare -m (private tmpfs mounts)")


def in_namespace(tmp_path, script: str) -> subprocess.CompletedProcess:
    """Run a shell script in a private mount namespace with a small tmpfs at $D (tmp_path/fs)."""
    d = tmp_path / "fs"
    d.mkdir()
    env = dict(os.environ, D=str(d), SEMLOC=" ".join(semloc()), MAP=UC3M, EVENTS=EVENTS)
    return subprocess.run(["unshare", "-m", "bash", "-euc", script], capture_output=True, text=True, env=env,
                          timeout=300)


@needs_mount
def test_read_only_directory_is_refused_before_any_work(tmp_path):
    r = in_namespace(tmp_path, """
        mount -t tmpfs -o size=1m tmpfs "$D"
        printf '%s\\n' '{"old": "result"}' > "$D/out.jsonl"
        mount -o remount,ro "$D"
        rc=0; $SEMLOC localize --map "$MAP" --events "$EVENTS" --out "$D/out.jsonl" 2> "$D.err" || rc=$?
        rc2=0; $SEMLOC report "$EVENTS" --out "$D/report" 2> "$D.err2" || rc2=$?
        echo "rc=$rc rc2=$rc2"; cat "$D/out.jsonl"; ls -a "$D"
    """)
    assert r.returncode == 0, r.stderr
    assert "rc=2 rc2=2" in r.stdout and '{"old": "result"}' in r.stdout
    assert ".tmp" not in r.stdout and "partial" not in r.stdout
    err = (tmp_path / "fs.err").read_text()
    assert "is not writable" in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert "is not writable" in (tmp_path / "fs.err2").read_text()


@needs_mount
def test_full_disk_is_refused_before_work_and_while_writing(tmp_path):
    r = in_namespace(tmp_path, """
        mount -t tmpfs -o size=160k tmpfs "$D"
        printf '%s\\n' '{"old": "result"}' > "$D/out.jsonl"
        # 1. a disk with room for some of the output: ENOSPC while writing
        rc=0; $SEMLOC localize --map "$MAP" --events "$EVENTS" --out "$D/out.jsonl" 2> "$D.err1" || rc=$?
        echo "rc1=$rc"; cat "$D/out.jsonl"; ls -a "$D" | tr '\\n' ' '; echo
        rm -f "$D/out.jsonl.partial"
        # 2. a full disk: refused before the run
        dd if=/dev/zero of="$D/filler" bs=4k 2>/dev/null || true
        rc=0; $SEMLOC localize --map "$MAP" --events "$EVENTS" --out "$D/out.jsonl" 2> "$D.err2" || rc=$?
        echo "rc2=$rc"; cat "$D/out.jsonl"
    """)
    assert r.returncode == 0, r.stderr
    out = r.stdout
    assert "rc1=2" in out and "rc2=2" in out and out.count('{"old": "result"}') == 2
    assert ".tmp" not in out  # no temporary file left
    err1 = (tmp_path / "fs.err1").read_text()
    assert "Traceback" not in err1 and len(err1.strip().splitlines()) == 1, err1
    assert "no space left on the device (disk full) while writing; the old file is untouched" in err1
    err2 = (tmp_path / "fs.err2").read_text()
    assert "no space left on the device" in err2 and "bytes free" in err2 and len(err2.strip().splitlines()) == 1
