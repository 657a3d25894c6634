"""semloc report on a semloc localize run: the files, and figures recomputed independently from the JSONL."""
import base64
import json
import os
import re

import numpy as np
import pytest

from semloc.cli import main
from semloc.core import load_map
from semloc.report import POOR_SCENE_ACCURACY, findings, load_records, poor_scene_warning, write_report
from semloc.sim.events import SynthConfig, synth_events, write_events

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
UC3M = os.path.join(ROOT, "worlds", "uc3m.yaml")
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def run_jsonl(tmp_path_factory):
    d = tmp_path_factory.mktemp("run")
    ev = d / "events.jsonl"
    write_events(synth_events(load_map(UC3M), 21, steps=90, config=SynthConfig(det_acc=0.6), kidnap_at=120.0), str(ev))
    out = d / "run.jsonl"
    assert main(["localize", "--map", UC3M, "--events", str(ev), "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def report(run_jsonl, tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    assert main(["report", str(run_jsonl), "--out", str(out), "--title", "test run"]) == 0
    return out


def recompute(path):
    """The docs/model.md §10 figures straight from the JSONL (no semloc.core.metrics)."""
    recs = [json.loads(line) for line in open(path, encoding="utf-8") if line.strip()]
    nids, sids, scenes = recs[0]["node_ids"], recs[0]["supernode_ids"], recs[0]["scenes"]
    dn, ds, acc = [], [], {"node": [], "node_g": [], "supernode": [], "supernode_g": []}
    scene_ok = []
    for r in recs:
        i = [str(x) for x in nids].index(str(r["truth"]["node"]))
        m = [str(x) for x in sids].index(str(r["truth"]["supernode"]))
        dn.append(r["node_g"][i] - r["node"][i])
        ds.append(r["supernode_g"][m] - r["supernode"][m])
        for key, idx in (("node", i), ("node_g", i), ("supernode", m), ("supernode_g", m)):
            v = np.asarray(r[key])
            top = np.flatnonzero(v >= v.max() - 1e-9)
            acc[key].append(int(top[0]) == idx)  # first on a tie, as map_estimate
        scene_ok.append(scenes[int(np.argmax(r["scene"]))] == r["truth"]["scene"])
    return recs, {"node_pp": 100 * np.mean(dn), "supernode_pp": 100 * np.mean(ds),
                  "acc": {k: float(np.mean(v)) for k, v in acc.items()}, "scene": float(np.mean(scene_ok))}


def test_report_files_exist_and_html_is_self_contained(report):
    for name in ("report.html", "summary.json", "fig6.png", "fig7.png", "fig8.png", "fig_truth.png"):
        assert (report / name).exists(), name
    for name in ("fig6.png", "fig7.png", "fig8.png"):
        assert (report / name).read_bytes()[:8] == PNG
    html = (report / "report.html").read_text(encoding="utf-8")
    imgs = re.findall(r'src="([^"]+)"', html)
    assert len(imgs) >= 4 and all(s.startswith("data:image/png;base64,") for s in imgs)  # opens from disk
    assert base64.b64decode(imgs[0].split(",", 1)[1])[:8] == PNG
    assert "<link" not in html and "<script" not in html and "test run" in html
    assert "Fig. 6" in html and "Fig. 7" in html and "Fig. 8" in html


def test_summary_matches_figures_recomputed_from_the_jsonl(run_jsonl, report):
    s = json.loads((report / "summary.json").read_text())
    recs, mine = recompute(run_jsonl)
    assert s["steps"] == len(recs) == s["steps_with_truth"]
    assert s["node_improvement_pp"] == pytest.approx(mine["node_pp"], abs=1e-9)
    assert s["supernode_improvement_pp"] == pytest.approx(mine["supernode_pp"], abs=1e-9)
    for k, v in mine["acc"].items():
        assert s["map_accuracy"][k] == pytest.approx(v, abs=1e-12), k
    assert s["scene_accuracy"]["posterior"] == pytest.approx(mine["scene"])
    assert s["scene_accuracy"]["p0"] is None  # a localize run has no P0
    assert s["paper"] == {"node_improvement_pp": 7.72, "supernode_improvement_pp": 6.18}
    kid = [k for k, r in enumerate(recs) if r.get("kidnap")]
    assert s["convergence"]["starts"] == [0] + kid and len(kid) == 1
    broken = sum(1 for r in recs if r["tie_node"] and not r["tie_node_g"])
    assert s["ties_broken"]["node"] == broken
    assert s["findings"] and s["fig7_steps"]["clear"] != s["fig7_steps"]["tie"]


def test_report_prints_the_table(run_jsonl, tmp_path, capsys):
    assert main(["report", str(run_jsonl), "--out", str(tmp_path / "r")]) == 0
    out = capsys.readouterr().out
    assert "node MAP accuracy" in out and "7.72" in out and "6.18" in out and "P(xi|O)" in out


def test_bad_input_names_the_line(tmp_path, run_jsonl, capsys):
    bad = tmp_path / "bad.jsonl"
    lines = open(run_jsonl, encoding="utf-8").read().splitlines()
    bad.write_text("\n".join(lines[:3] + ["{not json"] + lines[3:5]) + "\n")
    assert main(["report", str(bad), "--out", str(tmp_path / "r")]) == 2
    assert "bad.jsonl:4" in capsys.readouterr().err
    assert main(["report", str(tmp_path / "missing.jsonl"), "--out", str(tmp_path / "r")]) == 2
    notrun = tmp_path / "notrun.jsonl"
    notrun.write_text('{"t": 1}\n')
    assert main(["report", str(notrun), "--out", str(tmp_path / "r")]) == 2
    assert "node_ids" in capsys.readouterr().err


def test_write_report_api_with_frames_and_experiment(run_jsonl, tmp_path):
    recs = load_records(str(run_jsonl))
    rgb = np.zeros((120, 160, 3), np.uint8)
    rgb[30:90, 40:100] = (200, 120, 40)
    exp = {"name": "demo-exp", "title": "An experiment", "figures": {"x": {"mean": 1.0, "std": 0.1, "n": 5}},
           "table": {"columns": ["a", "b"], "rows": [["r", "1.0 ± 0.1"]]}, "findings": ["semantics HURTS here"],
           "png": None}
    s = write_report(recs, str(tmp_path / "rep"), frames=[(rgb, [{"class": "chair", "p": 0.9, "bbox": [40, 30, 60, 60]}], "frame 3")],
                     experiments=[exp], title="api")
    assert (tmp_path / "rep" / "frames_00.png").read_bytes()[:8] == PNG
    assert s["experiments"]["demo-exp"]["figures"]["x"]["mean"] == 1.0
    html = (tmp_path / "rep" / "report.html").read_text(encoding="utf-8")
    assert "An experiment" in html and "frame 3" in html and 'class="hurt"' in html
    on_disk = json.loads((tmp_path / "rep" / "summary.json").read_text())
    assert on_disk["node_improvement_pp"] == s["node_improvement_pp"]


def test_findings_say_plainly_when_semantics_hurts():
    fig = {"node_improvement_pp": -1.5, "supernode_improvement_pp": 2.0, "ties_broken": {"node": 0, "supernode": 0},
           "map_accuracy": {"node": 0.9, "node_g": 0.85, "supernode": 0.9, "supernode_g": 0.95}}
    text = " ".join(findings(fig))
    assert "HURT at the node level" in text and "HURT node MAP accuracy" in text
    assert "Supernode MAP accuracy rose from 90.0 % to 95.0 %" in text
    assert "raised the probability of the true supernode by +2.00 pp" in text


def test_findings_flag_poor_scene_recognition_in_plain_words():
    fig = {"node_improvement_pp": 1.0, "supernode_improvement_pp": 1.0, "ties_broken": {},
           "map_accuracy": {"node": 0.9, "node_g": 0.9, "supernode": 0.9, "supernode_g": 0.9}}
    bad = " ".join(findings(fig, {"p0": 0.0, "p0_steps": 40, "posterior": 0.1, "posterior_steps": 40}))
    assert "Scene recognition was poor on this run (P0 0.0 % of steps right): semantics may hurt" in bad
    good = " ".join(findings(fig, {"p0": 0.9, "p0_steps": 40, "posterior": 0.95, "posterior_steps": 40}))
    assert "poor" not in good
    assert poor_scene_warning(None) is None and poor_scene_warning(POOR_SCENE_ACCURACY) is None
    assert "P0 69.0 % of frames right" in poor_scene_warning(0.69, "frames")


def test_report_embeds_an_experiment_written_by_semloc_experiment(run_jsonl, tmp_path):
    assert main(["experiment", "kidnap", "--quick", "--out", str(tmp_path / "exp")]) == 0
    out = tmp_path / "rep"
    assert main(["report", str(run_jsonl), "--out", str(out), "--experiment", str(tmp_path / "exp" / "kidnap.json")]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert "kidnap" in s["experiments"] and s["experiments"]["kidnap"]["figures"]["alpha=0.0"]["runs"] == 3
    assert (out / "exp_kidnap.png").read_bytes()[:8] == PNG
    assert "Kidnapped robot" in (out / "report.html").read_text(encoding="utf-8")
