"""Figures say what code made them: semloc.util.source_version in make evaluate's and semloc map evaluate's
summaries (a quoted figure can be checked against its commit)."""
import json
import os
import shutil
import subprocess

import pytest

from semloc.experiments.heldout import format_markdown, summarize
from semloc.mapping.evaluate import main as map_evaluate
from semloc.util import source_line, source_version

needs_git = pytest.mark.skipif(shutil.which("git") is None, reason="git is not installed")

# one row of a real run (held-out uc3m 400), its step-by-step detail left out
ROW = {'world': 'uc3m',
       'seed': 400,
       'walk': 'cover',
       'frames': 3000,
       'nodes_context_relabelled': 0,
       'doors_not_passed': 0,
       'nodes_passage_relabelled': 0,
       'node_precision': 1.0,
       'node_recall': 1.0,
       'rooms_right': 1.0,
       'all_rooms_right': True,
       'edge_recall': 1.0,
       'edge_spurious': 0.0,
       'built_nodes': 20,
       'true_nodes': 20,
       'built_edges': 25,
       'true_edges': 25,
       'built_rooms': 3,
       'true_rooms': 3,
       'position_error_mean': 0.0366028207974388,
       'bearing_error_mean': 0.13957082457436684,
       'node_precision_scaled': 1.0,
       'node_recall_scaled': 1.0,
       'edge_recall_scaled': 1.0,
       'odometry_scale': 1.002870360678768,
       'node_precision_rooms': 1.0,
       'node_recall_rooms': 1.0,
       'edge_recall_rooms': 1.0,
       'edge_spurious_rooms': 0.0,
       'all_rooms_right_rooms': True,
       'drift_floor': 1.0,
       'drift_floor_rooms': 1.0,
       'drift_floor_odometry': 0.75,
       'nodes_viewed': 20,
       'edges_driven': 25,
       'node_recall_viewed': 1.0,
       'edge_recall_driven': 1.0,
       'loc_seed': 401,
       'loc_truth': {'steps': 93, 'node_accuracy': 0.7741935483870968, 'supernode_accuracy': 0.967741935483871},
       'loc_built': {'steps': 93, 'node_accuracy': 0.7741935483870968, 'supernode_accuracy': 0.967741935483871},
       'loc_built_rooms': {'steps': 93, 'node_accuracy': 0.7741935483870968, 'supernode_accuracy': 0.967741935483871}}


def _git(d, *args):
    return subprocess.run(["git", "-C", str(d), *args], check=True, capture_output=True, text=True).stdout.strip()


def _checkout(tmp_path, with_package=True):
    d = tmp_path / "repo"
    (d / "src" / ("semloc" if with_package else "other")).mkdir(parents=True)
    (d / "src" / ("semloc" if with_package else "other") / "__init__.py").write_text("x = 1\n")
    _git(d, "init", "-q")
    _git(d, "add", "-A")
    _git(d, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "one")
    return d


@needs_git
def test_a_checkout_gives_its_commit_and_whether_tracked_files_changed(tmp_path):
    d = _checkout(tmp_path)
    s = source_version(d / "src" / "semloc")
    assert s["commit"] == _git(d, "rev-parse", "HEAD") and s["dirty"] is False
    (d / "notes.txt").write_text("untracked files do not count\n")
    assert source_version(d)["dirty"] is False
    (d / "src" / "semloc" / "__init__.py").write_text("x = 2\n")
    s = source_version(d)
    assert s["dirty"] is True
    assert source_line(s) == f"Measured at commit {s['commit'][:7]} (with uncommitted changes), {s['measured']}."


@needs_git
def test_another_projects_checkout_is_not_taken_for_semlocs(tmp_path):
    """semloc installed inside a user's own git repository (a catkin workspace under git) has no commit."""
    d = _checkout(tmp_path, with_package=False)
    s = source_version(d / "src" / "other")
    assert "commit" not in s and "measured" in s
    assert source_line(s).endswith("not from a git checkout.")


def test_outside_any_checkout_only_the_time(tmp_path):
    s = source_version(tmp_path)
    assert set(s) == {"measured"} and s["measured"].endswith("Z")


def test_the_evaluation_summary_names_its_commit():
    rows = [{"world": "w", "seed": 1, "steps": 3, "p0": 1.0, "post": 1.0, "node_pp": 0.0, "room_pp": 0.0,
             "acc_node": 0.5, "acc_node_g": 0.5, "acc_room": 0.9, "acc_room_g": 0.9, "classes": ["chair"],
             "object_confusion": [[3, 0], [0, 0]]}]
    s = summarize(rows)
    s["settings"] = {"source": {"commit": "cc8288a" + "0" * 33, "dirty": False, "measured": "2026-12-24T18:04:27Z"}}
    md = format_markdown(s)
    assert md.splitlines()[2] == "Measured at commit cc8288a, 2026-12-24T18:04:27Z."
    assert "Measured" not in format_markdown(summarize(rows))  # an old summary without a source


def test_from_results_keeps_the_commit_of_every_results_file(tmp_path, capsys):
    paths = []
    for k, (sha, dirty) in enumerate((("a" * 40, False), ("b" * 40, True))):
        p = tmp_path / f"run{k}" / "results.json"
        p.parent.mkdir()
        row = dict(ROW, seed=ROW["seed"] + k)
        p.write_text(json.dumps({"rows": [row], "summary": {}, "config": {},
                                 "source": {"commit": sha, "dirty": dirty, "measured": "2026-12-24T18:00:00Z"}}))
        paths.append(str(p))
    old = tmp_path / "old" / "results.json"  # results written before sources were: still read
    old.parent.mkdir()
    old.write_text(json.dumps({"rows": [dict(ROW, seed=ROW["seed"] + 2)], "summary": {}}))
    out = tmp_path / "all"
    assert map_evaluate(["--from-results", *paths, str(old), "--out-dir", str(out)]) == 0
    printed = capsys.readouterr().out
    assert printed.splitlines()[0] == "Measured at commit(s) aaaaaaa, bbbbbbb+ ('+': with uncommitted changes)."
    doc = json.loads((out / "summary.json").read_text())
    assert [x["commit"] for x in doc["sources"]] == ["a" * 40, "b" * 40] and len(doc["rows"]) == 3
    assert [x["results"] for x in doc["sources"]] == paths


def test_from_results_names_a_missing_file_as_missing_not_as_a_format_error(tmp_path, capsys):
    missing = tmp_path / "nope" / "results.json"
    assert map_evaluate(["--from-results", str(missing), "--out-dir", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.endswith(f"--from-results {missing}: no such file") and "not the results" not in err
    assert map_evaluate(["--from-results", str(tmp_path), "--out-dir", str(tmp_path / "o")]) == 2
    assert "not a readable file" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
