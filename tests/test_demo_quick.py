"""A shortened `semloc demo`: the report's files exist and summary.json agrees
with the run's JSONL, recomputed here independently of semloc.core.metrics."""
import json
import os
import subprocess

import numpy as np
import pytest

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def demo_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    exe = os.path.join(os.path.dirname(os.sys.executable), "semloc")
    r = subprocess.run([exe, "demo", "--quick", "--duration", "25", "--out", str(out), "--experiments", "baseline,kidnap"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    return out, r


def test_report_files_exist(demo_dir):
    out, r = demo_dir
    for name in ("report.html", "summary.json", "run.jsonl", "run.events.jsonl", "fig6.png", "fig7.png", "fig8.png"):
        assert (out / name).stat().st_size > 0, name
    assert any(p.name.startswith("frames_") for p in out.iterdir())
    html = (out / "report.html").read_text()
    assert "data:image/png;base64," in html and "Fig. 6" in html
    assert "7.72" in r.stdout and "6.18" in r.stdout
    assert not (out / "recording.mcap").exists()  # removed unless --keep-recording


def test_summary_matches_jsonl_recomputed_independently(demo_dir):
    out, _ = demo_dir
    recs = [json.loads(line) for line in (out / "run.jsonl").read_text().splitlines()]
    summary = json.loads((out / "summary.json").read_text())
    assert recs, "the demo made no observation step"
    node_ids, sup_ids = recs[0]["node_ids"], recs[0]["supernode_ids"]
    dn, ds, ok = [], [], {"n": [], "ng": [], "s": [], "sg": []}
    for r in recs:
        t = r["truth"]
        i = node_ids.index(t["node"])
        m = sup_ids.index(t["supernode"])
        dn.append(r["node_g"][i] - r["node"][i])
        ds.append(r["supernode_g"][m] - r["supernode"][m])
        ok["n"].append(int(np.argmax(r["node"])) == i)
        ok["ng"].append(int(np.argmax(r["node_g"])) == i)
        ok["s"].append(int(np.argmax(r["supernode"])) == m)
        ok["sg"].append(int(np.argmax(r["supernode_g"])) == m)
        assert abs(sum(r["node_g"]) - 1) < 1e-6 and abs(sum(r["supernode_g"]) - 1) < 1e-6
    assert summary["steps"] == len(recs)
    assert summary["node_improvement_pp"] == pytest.approx(100 * np.mean(dn), abs=1e-9)
    assert summary["supernode_improvement_pp"] == pytest.approx(100 * np.mean(ds), abs=1e-9)
    acc = summary["map_accuracy"]
    assert acc["node"] == pytest.approx(np.mean(ok["n"]))
    assert acc["node_g"] == pytest.approx(np.mean(ok["ng"]))
    assert acc["supernode"] == pytest.approx(np.mean(ok["s"]))
    assert acc["supernode_g"] == pytest.approx(np.mean(ok["sg"]))
    assert list(summary["experiments"]) == ["mapping", "baseline", "kidnap"]
    assert summary["replay"]["frames"] == 25 * 30
    # the figures over time (docs/model.md §10): every one of the replay's frames has a room truth
    assert summary["time_frames"]["supernode"] == 25 * 30 and 0 < summary["time_frames"]["node"] < 25 * 30
    assert 0 <= summary["time_accuracy"]["supernode_g"] <= 1


def test_the_demo_prints_the_figures_over_time(demo_dir):
    _, r = demo_dir
    assert "supernode MAP, over time" in r.stdout and "of 750 frames" in r.stdout


def test_the_demo_builds_a_map_and_localizes_on_it(demo_dir):
    """Issue #12: the demo draws the built map beside the true one and localizes its recording on both."""
    from semloc.core.maps import load_map
    from semloc.mapping.compare import compare_maps

    out, r = demo_dir
    built = load_map(str(out / "built_map.yaml"))
    truth = load_map(os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "worlds", "uc3m.yaml"))
    assert built.N >= 3 and all(n.position is not None for n in built.nodes)
    summary = json.loads((out / "summary.json").read_text())
    m = summary["experiments"]["mapping"]["figures"]
    cmp = compare_maps(built, truth)
    assert m["built_nodes"] == built.N and m["node_precision"] == pytest.approx(cmp["node_precision"])
    assert m["localization_truth"]["steps"] == summary["steps"]  # the same recording, the same steps
    assert m["localization_built"]["steps"] > 0
    assert m["localization_truth"]["supernode_accuracy"] == pytest.approx(summary["map_accuracy"]["supernode_g"],
                                                                          abs=0.15)
    html = (out / "report.html").read_text()
    assert "A map built from a teleoperated tour" in html
    assert (out / "exp_mapping.png").stat().st_size > 10_000
    assert "localized on the true / built map" in r.stdout
