"""No command prints a traceback for a bad input (docs/reliability.md): every subcommand of
``semloc.cli.COMMANDS`` — the ones other engineers add included — run on bad inputs (a missing file, a
directory instead of a file, garbage bytes, a file of the wrong format, bad flag values) prints exactly one
line ``semloc <cmd>: error: ...`` on stderr and exits 2."""
from __future__ import annotations

import os

import pytest

from semloc.cli import COMMANDS, main

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
UC3M = os.path.join(ROOT, "worlds", "uc3m.yaml")
EVENTS = os.path.join(ROOT, "worlds", "uc3m.events.jsonl")


@pytest.fixture(scope="module")
def bad(tmp_path_factory):
    """Bad input files of every kind."""
    d = tmp_path_factory.mktemp("bad")
    files = {
        "missing": str(d / "no-such-file"),
        "dir": str(d),
        "garbage": str(d / "garbage.bin"),
        "text": str(d / "text.txt"),
        "yaml_not_map": str(d / "list.yaml"),
        "empty": str(d / "empty"),
        "jsonl_not_run": str(d / "other.jsonl"),
        "deep": str(d / "deep.json"),
        "no_dir_out": str(d / "no" / "such" / "dir" / "out"),
    }
    rng = __import__("random").Random(0)
    with open(files["garbage"], "wb") as fh:
        fh.write(bytes(rng.randrange(256) for _ in range(4096)))
    with open(files["text"], "w") as fh:
        fh.write("this is not any kind of semloc file\n")
    with open(files["yaml_not_map"], "w") as fh:
        fh.write("- 1\n- 2\n")
    open(files["empty"], "w").close()
    with open(files["jsonl_not_run"], "w") as fh:
        fh.write('{"a": 1}\n{"b": [1, 2]}\n')
    with open(files["deep"], "w") as fh:
        fh.write("[" * 50000 + "]" * 50000 + "\n")
    models = d / "models"
    models.mkdir()
    for name in ("objects.slm", "scenes.slm", "cooccurrence.slm"):
        (models / name).write_bytes(open(files["garbage"], "rb").read())
    files["models"] = str(models)
    return files


def cases(b, out):
    """command -> list of argv (after the command) that are bad inputs."""
    ev, mp = EVENTS, UC3M
    maps = [b["missing"], b["dir"], b["garbage"], b["text"], b["yaml_not_map"], b["empty"], b["deep"]]
    recs = [b["missing"], b["dir"], b["garbage"], b["text"], b["empty"], mp]
    return {
        "localize": [["--map", m, "--events", ev] for m in maps]
        + [["--map", mp, "--events", e] for e in (b["missing"], b["dir"], b["garbage"], b["empty"], b["deep"], mp)]
        + [["--map", mp, "--events", b["garbage"], "--skip-bad"],
           ["--map", mp, "--events", ev, "--param", "kappa=.inf"],
           ["--map", mp, "--events", ev, "--param", "feedback=maybe"],
           ["--map", mp, "--events", ev, "--param", "nope=1"],
           ["--map", mp, "--events", ev, "--param", "kappa=" + "9" * 500],
           ["--map", mp, "--events", ev, "--initial-node", "99"],
           ["--map", mp, "--events", ev, "--initial-node", "9" * 5000],
           ["--map", mp, "--events", ev, "--out", b["no_dir_out"]],
           ["--map", mp, "--events", ev, "--out", b["dir"]],
           ["--map", mp, "--events", ev, "--save-map", b["no_dir_out"]],
           ["--map", mp, "--events", ev, "--bogus-flag"]],
        "simulate": [["--world", m, "--out", out] for m in maps]
        + [["--world", mp, "--out", b["no_dir_out"]], ["--world", mp, "--out", b["dir"]],
           ["--world", mp, "--out", out, "--duration", "-1"], ["--world", mp, "--out", out, "--duration", "nan"],
           ["--world", mp, "--out", out, "--duration", "1e12"], ["--world", mp, "--out", out, "--fps", "0"],
           ["--world", mp, "--out", out, "--kidnap-at", "500", "--duration", "10"],
           ["--world", mp, "--out", out, "--start-node", "9" * 5000],
           ["--world", mp, "--out", out, "--jpeg-quality", "0"],
           ["--world", mp, "--out", out, "--scene-of", "x"]],
        "train": [["--recordings", r, "--out", out] for r in recs]
        + [["--evaluate", r] for r in recs]
        + [["--evaluate", mp, "--models", m] for m in (b["missing"], b["models"], b["garbage"])]
        + [["--recordings", b["garbage"], "--out", b["garbage"]],
           ["--recordings", b["garbage"], "--map", b["garbage"]],
           ["--recordings", b["garbage"], "--holdout-every", "1"], ["--recordings", b["garbage"], "--block", "0"],
           ["--recordings", b["garbage"], "--min-visible", "2"], []],
        "convert": [[r, out + ".bag"] for r in recs]
        + [[b["garbage"], out + ".txt"], [b["garbage"], b["no_dir_out"] + ".bag"], [b["garbage"], b["dir"]],
           [b["garbage"], out + ".bag", "--compression", "zip"]],
        "replay": [[r, "--map", mp] for r in recs]
        + [[b["garbage"], "--map", m] for m in maps]
        + [[b["garbage"], "--map", mp, "--models", b["models"]],
           [b["garbage"], "--map", mp, "--out", b["no_dir_out"]],
           [b["garbage"], "--map", mp, "--events-out", b["dir"]],
           [b["garbage"], "--map", mp, "--rate", "nan"], [b["garbage"], "--map", mp, "--rate", "-1"],
           [b["garbage"], "--map", mp, "--max-frames", "0"],
           [b["garbage"], "--map", mp, "--setting", "step_policy=nope"],
           [b["garbage"], "--map", mp, "--setting", "x"]]
        + [[b["garbage"], "--map", mp, flag, f] for flag in ("--class-map", "--detections-in", "--model")
           for f in (b["missing"], b["dir"], b["garbage"], b["deep"], b["yaml_not_map"])]
        + [[b["garbage"], "--map", mp, "--detector", "onnx"], [b["garbage"], "--map", mp, "--conf", "nan"],
           [b["garbage"], "--map", mp, "--input-size", "9" * 400]],
        "report": [[r, "--out", out] for r in (b["missing"], b["dir"], b["garbage"], b["text"], b["empty"],
                                               b["jsonl_not_run"], b["deep"], mp)]
        + [[EVENTS, "--out", out], [b["garbage"], "--out", b["garbage"]],
           [b["garbage"], "--out", out, "--max-instants", "0"],
           [b["garbage"], "--out", out, "--experiment", b["garbage"]]],
        "demo": [["--world", m, "--out", out, "--quick", "--experiments", "none"] for m in maps]
        + [["--out", b["garbage"], "--quick"], ["--duration", "-5", "--out", out],
           ["--duration", "nan", "--out", out], ["--pipeline-seeds", "-1", "--out", out],
           ["--models", b["models"], "--out", out, "--quick", "--experiments", "none", "--duration", "1"],
           ["--experiments", "nope", "--out", out, "--quick", "--duration", "1"]],
        "experiment": [["nope"], ["kidnap", "--seeds", "0"], ["kidnap", "--out", b["garbage"]],
                       ["kidnap", "--seeds", "x"]],
        "monitor": [["--web-port", "70000"], ["--interval", "0"], ["--robot", "a/b"], ["--no-web", "--no-terminal"],
                    ["--config", b["missing"]], ["--config", b["garbage"]], ["--config", b["dir"]],
                    ["--password", "x"], ["--mode", "router"]],
        "map": [[]] + [["build", r, "--out", out, "--template", mp] for r in recs]
        + [["build", b["garbage"], "--out", out, "--template", m] for m in maps]
        + [["build", b["garbage"], "--out", b["no_dir_out"]], ["build", mp, "--out", out, "--setting", "nope=1"],
           ["build", mp, "--out", out, "--setting", "gate=nan"], ["build", mp, "--out", out, "--max-frames", "0"],
           ["build", mp, "--out", out, "--objects", ","], ["build", mp, "--out", out, "--marks", mp, "--marks", mp]]
        + [["show", m, "--out", out] for m in maps] + [["show", mp, "--out", b["no_dir_out"]]]
        + [["compare", m, mp] for m in maps] + [["compare", mp, m] for m in maps]
        + [["compare", mp, mp, "--match", "0"], ["evaluate", "--seeds", "x"], ["evaluate", "--worlds", "nope"],
           ["evaluate", "--from-results", b["garbage"]], ["evaluate", "--from-results", b["text"]],
           ["evaluate", "--from-results", b["empty"]], ["evaluate", "--from-results", b["missing"]],
           ["evaluate", "--from-results", b["dir"]], ["evaluate", "--drift-floor", b["missing"]],
           ["evaluate", "--drift-floor", b["garbage"]], ["evaluate", "--worlds", "nope", "--drift-floor", b["garbage"]],
           ["evaluate", "--models", b["models"], "--out-dir", out], ["evaluate", "--models", b["missing"], "--out-dir", out]],
        "teleop": [["--profile", b["missing"]], ["--profile", b["garbage"]], ["--profile", b["yaml_not_map"]],
                   ["--profile", b["deep"]], ["--profile", b["dir"]], ["--rate", "0"], ["--config", b["garbage"]],
                   ["--robot", "a/b", "--config", b["missing"]]],
    }


def _run(capsys, argv):
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse
        code = exc.code
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def _one_line_error(cmd, argv, code, out, err):
    # --skip-bad reports each skipped line (that is its job); everything else is the one error line
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith(f"semloc {cmd}: skipped ")]
    where = f"semloc {' '.join(argv)[:300]}"
    assert "Traceback" not in err and "Traceback" not in out, f"{where}: a traceback:\n{err[-2000:]}"
    assert code == 2, f"{where}: exit code {code}, stderr {err[-600:]!r}"
    assert len(lines) == 1, f"{where}: {len(lines)} lines on stderr:\n{err[-1500:]}"
    assert lines[0].startswith(f"semloc {cmd}: error: "), f"{where}: {lines[0]!r}"
    assert len(lines[0]) < 1500


def test_every_command_has_bad_input_cases(bad, tmp_path):
    known = cases(bad, str(tmp_path / "out"))
    missing = sorted(set(COMMANDS) - set(known))
    # new commands still get the generic cases below; list the ones without their own here
    assert set(known) <= set(COMMANDS), sorted(set(known) - set(COMMANDS))
    print("commands with only the generic cases:", missing)


@pytest.mark.parametrize("cmd", sorted(COMMANDS))
def test_no_traceback_for_bad_input(cmd, bad, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("SEMLOC_PROGRESS", "0")
    monkeypatch.chdir(tmp_path)
    out = str(tmp_path / "out")
    generic = [["--no-such-flag"], [bad["garbage"], "--no-such-flag"]]
    for argv in cases(bad, out).get(cmd, []) + generic:
        code, stdout, err = _run(capsys, [cmd] + argv)
        _one_line_error(cmd, [cmd] + argv, code, stdout, err)
    # and nothing was written where a bad run might have left something
    assert not os.path.exists(out) or os.path.isdir(out)
    assert not os.path.exists(bad["no_dir_out"])


def test_top_level_errors_are_one_line(capsys):
    code, out, err = _run(capsys, ["no-such-command"])
    assert code == 2 and len(err.strip().splitlines()) == 1 and err.startswith("semloc: error: ")
