"""semloc experiment: every experiment in --quick form, the CLI, and the multi-seed baseline claim."""
import json

import pytest

from semloc.cli import main
from semloc.experiments import NAMES, run_experiment

PNG = b"\x89PNG\r\n\x1a\n"


def stats_in(obj):
    """Every mean ± std dict in a figures tree."""
    if isinstance(obj, dict):
        if set(obj) == {"mean", "std", "n"}:
            yield obj
        else:
            for v in obj.values():
                yield from stats_in(v)
    elif isinstance(obj, list):
        for v in obj:
            yield from stats_in(v)


def test_registry_has_every_experiment_of_the_issue():
    assert set(NAMES) == {"baseline", "kidnap", "repeated-scenes", "levels", "multi-object", "feedback", "noise",
                          "relabel"}


@pytest.mark.parametrize("name", ["baseline", "kidnap", "repeated-scenes", "levels", "multi-object", "feedback", "noise",
                                  "relabel"])
def test_quick_experiment_reports_mean_and_spread_over_seeds(name, tmp_path):
    res = run_experiment(name, quick=True, out_dir=str(tmp_path))
    assert res.seeds == [1000, 1001, 1002]
    st = list(stats_in(res.figures))
    # averaged over the seeds (a per-scene-type figure may miss a seed whose walk never enters such a room)
    assert st and sum(s["n"] == 3 for s in st) >= 0.75 * len(st)
    assert any(s["std"] is not None and s["std"] > 0 for s in st)  # with their spread
    assert res.findings and res.table["rows"]
    assert res.png[:8] == PNG
    on_disk = json.loads((tmp_path / f"{name}.json").read_text())
    assert on_disk["name"] == name and on_disk["png_file"] == f"{name}.png"
    assert (tmp_path / f"{name}.png").read_bytes()[:8] == PNG


def test_baseline_semantics_improves_at_both_levels_over_five_seeds():
    """The issue's claim, on full-length runs of uc3m over 5 seeds."""
    res = run_experiment("baseline", seeds=5)
    f = res.figures
    assert f["node_pp"]["n"] == 5 and f["supernode_pp"]["n"] == 5
    assert f["node_pp"]["mean"] > 0 and f["supernode_pp"]["mean"] > 0
    assert f["node_pp"]["std"] > 0
    assert f["seeds_helped"]["node"] >= 4


def test_levels_floor_evidence_helps_the_floor_and_propagates_down():
    f = run_experiment("levels", quick=True).figures
    assert f["floor only"]["acc_floor"]["mean"] >= f["hmm"]["acc_floor"]["mean"]
    assert f["floor only"]["pp_floor"]["mean"] > 0
    assert f["floor only"]["pp_room"]["mean"] > 0  # evidence at level 2 moves level 1


def test_cli(tmp_path, capsys):
    assert main(["experiment", "bogus"]) == 2
    assert "unknown experiment" in capsys.readouterr().err
    assert main(["experiment", "feedback", "--seeds", "0"]) == 2
    assert main(["experiment", "multi-object", "--quick", "--seeds", "2", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "single" in out and "product" in out
    assert json.loads((tmp_path / "multi-object.json").read_text())["seeds"] == [1000, 1001]


def test_relabel_recovers_labels_that_a_misread_first_visit_froze():
    f = run_experiment("relabel", quick=True).figures
    bad, usual = f["first visits misread"], f["scene model as usual"]
    assert bad["relabel=true"]["labels_right"]["mean"] > bad["relabel=false"]["labels_right"]["mean"]
    # with a scene model as usual the revision changes nothing for the worse
    assert usual["relabel=true"]["labels_right"]["mean"] >= usual["relabel=false"]["labels_right"]["mean"]
