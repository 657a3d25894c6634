"""The findings of the held-out evaluation (make evaluate) say what the rows say."""
import pytest

from semloc.experiments.heldout import summarize


def _row(seed, p0, post, node=(0.5, 0.5), room=(0.9, 0.9)):
    return {"world": "w", "seed": seed, "steps": 10, "p0": p0, "post": post, "node_pp": 0.0, "room_pp": 0.0,
            "acc_node": node[0], "acc_node_g": node[1], "acc_room": room[0], "acc_room_g": room[1],
            "classes": ["chair"], "object_confusion": [[3, 0], [0, 0]]}


def test_findings_name_seeds_below_target_and_where_reclassification_did_not_help():
    f = summarize([_row(1, 1.0, 1.0), _row(2, 0.861, 0.861, room=(0.917, 0.889)), _row(3, 0.9, 0.95)])["findings"]
    assert "w: P0 at least 85 % on every seed." in f
    assert any("above it on 1 of 3; equal but below 100 % on seed(s) [2]" in x for x in f), f
    assert any("HURT MAP accuracy on seed(s) [2]" in x for x in f), f
    f = summarize([_row(1, 1.0, 1.0), _row(2, 0.8, 0.7)])["findings"]
    assert "w: P0 below 85 % on seed(s) [2]." in f and "w: P(ξ|O) BELOW P0 on seed(s) [2]." in f
    f = summarize([_row(1, 1.0, 1.0)])["findings"]
    assert any("equal only where both are right on every step" in x for x in f), f


def test_an_unwritable_out_is_refused_before_any_simulation(tmp_path, capsys):
    """One line naming --out and exit 2, before minutes of simulation; nothing is written."""
    from semloc.experiments.heldout import main

    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(SystemExit) as e:
        main(["--out", str(blocker), "--seeds", "1", "--worlds", "uc3m"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.endswith(f"error: --out {blocker}: exists and is not a directory")
    assert blocker.read_text() == "x"


@pytest.mark.parametrize("item, says", [("unlabelled_weight=mean", "unlabelled_weight"),
                                        ("unlabeled_weight=max", "unlabelled_weight"), ("relabel", "NAME=VALUE")])
def test_a_bad_param_is_refused_before_any_simulation(tmp_path, capsys, item, says):
    from semloc.experiments.heldout import main

    with pytest.raises(SystemExit) as e:
        main(["--out", str(tmp_path / "out"), "--seeds", "1", "--worlds", "uc3m", "--param", item])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) >= 1 and "error:" in err[-1] and says in err[-1]
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("item, says", [("min_view_frames=0", "min_view_frames"), ("view_gap=1", "view_gap"),
                                        ("max_view_s=x", "max_view_s")])
def test_a_bad_setting_is_refused_before_any_simulation(tmp_path, capsys, item, says):
    from semloc.experiments.heldout import main

    with pytest.raises(SystemExit) as e:
        main(["--out", str(tmp_path / "out"), "--seeds", "1", "--worlds", "uc3m", "--setting", item])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert "error: --setting" in err[-1] and says in err[-1]
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("args, says", [
    (["--models", "{tmp}/no-such-models"], "--models {tmp}/no-such-models: models directory"),
    (["--models", "{tmp}/empty"], "--models {tmp}/empty: "),
    (["--jobs", "0"], "--jobs 0: must be at least 1"),
    (["--fps", "0"], "--fps 0: must be a positive number"),
    (["--duration", "nan"], "--duration nan: must be a positive number"),
    (["--worlds", "house"], "invalid choice: 'house'"),
])
def test_bad_arguments_are_one_line_before_any_simulation(tmp_path, capsys, args, says):
    """A missing or empty models directory (a traceback before), no jobs, a zero frame rate, a NaN duration and
    an unknown world: one line, exit 2, nothing simulated or written."""
    from semloc.experiments.heldout import main

    (tmp_path / "empty").mkdir()
    with pytest.raises(SystemExit) as e:
        main(["--out", str(tmp_path / "out"), "--seeds", "1", "--worlds", "uc3m"]
             + [a.format(tmp=tmp_path) for a in args])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert "Traceback" not in "\n".join(err)
    assert "error: " in err[-1] and says.format(tmp=tmp_path) in err[-1], err
    assert not (tmp_path / "out").exists()


def test_the_figures_over_time_are_summarized_and_printed_when_the_rows_have_them():
    from semloc.experiments.heldout import format_markdown

    rows = [dict(_row(1, 1.0, 1.0), time_node=0.5, time_node_g=0.6, time_supernode=0.8, time_supernode_g=0.9),
            dict(_row(2, 1.0, 1.0), time_node=0.7, time_node_g=0.8, time_supernode=0.6, time_supernode_g=0.7)]
    s = summarize(rows)
    assert s["worlds"]["w"]["time_node_g"]["min"] == 0.6 and s["worlds"]["w"]["time_supernode_g"]["mean"] == 0.8
    md = format_markdown(s)
    assert "| node MAP over time, semantic | 60.0 % | 70.0 % | 80.0 % |" in md
    old = summarize([_row(1, 1.0, 1.0)])  # rows made before the figures over time: no such line, no error
    assert "MAP over time" not in format_markdown(old)


def test_params_reach_every_worlds_map():
    from semloc.experiments.heldout import _world

    assert _world("uc3m").params.unlabelled_weight == "uniform"
    assert _world("uc3m", {"unlabelled_weight": "max", "relabel": True}).params.unlabelled_weight == "max"
