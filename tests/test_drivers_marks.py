"""Room marks (semloc.drivers.marks): the YAML of intervals (a total parser, one-line MarkErrors naming the
file and entry), marks recorded in real MCAP files (mcap_ros1 writer, semloc/RoomMark) and real ROS 1 bags
(Debian's rosbag API), mark_at and check_marks. The marks YAML's property tests are in tests/test_parsers_fuzz.py
(docs/reliability.md, "Room marks YAML")."""
from __future__ import annotations

import logging
import os

import genpy
import pytest
import yaml
import mcap_fixtures as mf
from semloc.drivers import DriverError
from semloc.drivers.marks import (MARK_TOPIC, MarkError, RoomMark, check_marks, load_marks_yaml, mark_at,
                                  mark_events, marks_from_messages, read_marks, recording_start)

SCENES = ["laboratory", "garage", "classroom"]


def write(tmp_path, text: str, name: str = "marks.yaml") -> str:
    p = tmp_path / name
    p.write_text(text)
    return str(p)


# ------------------------------------------------------------------ the YAML
EXAMPLE = """\
version: 1
marks:
  - {start: 0.0, end: 41.5, room: lab, scene: laboratory}
  - {start: 41.5, room: garage}        # end: until the next mark / the end; scene optional
"""


def test_the_documented_example_loads(tmp_path):
    p = write(tmp_path, EXAMPLE)
    marks = load_marks_yaml(p)
    assert [(m.t_start, m.t_end, m.room, m.scene) for m in marks] == [(0.0, 41.5, "lab", "laboratory"),
                                                                      (41.5, None, "garage", None)]
    assert marks[1].source == f"{p}, entry 2"
    shifted = load_marks_yaml(p, t0=1000.0)
    assert [(m.t_start, m.t_end) for m in shifted] == [(1000.0, 1041.5), (1041.5, None)]
    check_marks(marks, SCENES)


def test_the_example_in_docs_mapping_is_this_one():
    doc = open(os.path.join(os.path.dirname(os.path.dirname(__file__)), "docs", "mapping.md")).read()
    section = doc.split("## Room marks", 1)[1]
    block = section.split("```yaml\n", 1)[1].split("```", 1)[0]
    assert yaml.safe_load(block) == yaml.safe_load(EXAMPLE)


def test_the_python_example_in_docs_mapping_runs(capsys):
    import re

    doc = open(os.path.join(os.path.dirname(os.path.dirname(__file__)), "docs", "mapping.md")).read()
    (code,) = re.findall(r"```python\n(.*?)```", doc.split("## Room marks", 1)[1].split("\n## ", 1)[0], flags=re.S)
    exec(compile(code, "docs/mapping.md", "exec"), {})
    said = [ln[2:] for ln in code.splitlines() if ln.startswith("# ") and not ln.startswith("# marks")]
    assert capsys.readouterr().out.splitlines() == said == ["lab laboratory garage"]


def test_an_end_less_entry_ends_at_the_next_start_and_gaps_stay_gaps(tmp_path):
    p = write(tmp_path, "version: 1\nmarks:\n  - {start: 2, room: a}\n  - {start: 5, end: 7, room: b}\n"
                        "  - {start: 9, room: c, scene: garage}\n")
    marks = load_marks_yaml(p)
    assert [(m.t_start, m.t_end, m.room) for m in marks] == [(2, 5, "a"), (5, 7, "b"), (9, None, "c")]
    assert mark_at(marks, 1.9) is None
    assert mark_at(marks, 2.0).room == "a"
    assert mark_at(marks, 4.999).room == "a"
    assert mark_at(marks, 5.0).room == "b"
    assert mark_at(marks, 8.0) is None  # the gap between b's end and c
    assert mark_at(marks, 1e6).room == "c"


def test_empty_marks_list_is_no_marks(tmp_path):
    assert load_marks_yaml(write(tmp_path, "version: 1\nmarks: []\n")) == []
    assert load_marks_yaml(write(tmp_path, "version: 1\nmarks:\n")) == []


@pytest.mark.parametrize("text, message", [
    ("", r"marks\.yaml: must be a mapping .* got an empty file"),
    ("- 1\n- 2\n", r"must be a mapping with 'version: 1'"),
    ("marks: []\n", r"no 'version' \(write 'version: 1'\)"),
    ("version: 2\nmarks: []\n", r"version 2 is not supported"),
    ("version: true\nmarks: []\n", r"version True is not supported"),
    ("version: '1'\nmarks: []\n", r"version '1' is not supported"),
    ("version: 1\n", r"no 'marks' list"),
    ("version: 1\nmarks: []\nrooms: 3\n", r"unknown key 'rooms' \(known: version, marks\)"),
    ("version: 1\nmarks: {start: 0}\n", r"'marks' must be a list"),
    ("version: 1\nmarks: [3]\n", r"entry 1: must be a mapping"),
    ("version: 1\nmarks:\n  - {start: 0, room: a, colour: red}\n", r"entry 1 \(line 3\): unknown key 'colour'"),
    ("version: 1\nmarks:\n  - {room: a}\n", r"entry 1 \(line 3\): no 'start'"),
    ("version: 1\nmarks:\n  - {start: 0}\n", r"entry 1 \(line 3\): no 'room'"),
    ("version: 1\nmarks:\n  - {start: -1, room: a}\n", r"entry 1 \(line 3\): start must be >= 0"),
    ("version: 1\nmarks:\n  - {start: '0', room: a}\n", r"start must be a number of seconds, got '0'"),
    ("version: 1\nmarks:\n  - {start: true, room: a}\n", r"start must be a number of seconds, got True"),
    ("version: 1\nmarks:\n  - {start: .nan, room: a}\n", r"start must be finite"),
    ("version: 1\nmarks:\n  - {start: 0, end: .inf, room: a}\n", r"end must be finite"),
    ("version: 1\nmarks:\n  - {start: 5, end: 5, room: a}\n", r"end 5 is not after start 5"),
    ("version: 1\nmarks:\n  - {start: 5, end: 2, room: a}\n", r"end 2 is not after start 5"),
    ("version: 1\nmarks:\n  - {start: 0, room: 101}\n", r"room must be a name \(text; quote a number\), got 101"),
    ("version: 1\nmarks:\n  - {start: 0, room: ''}\n", r"room is empty"),
    ("version: 1\nmarks:\n  - {start: 0, room: a, scene: [x]}\n", r"scene must be a name"),
    ("version: 1\nmarks:\n  - {start: 0, room: \"a\\tb\"}\n", r"room 'a\\tb' holds a control character"),
    ("version: 1\nmarks:\n  - {start: 5, room: a}\n  - {start: 2, room: b}\n",
     r"entry 2 \(line 4\): starts at 2, not after the previous entry's start 5 \(entries must be in time order\)"),
    ("version: 1\nmarks:\n  - {start: 5, room: a}\n  - {start: 5, room: b}\n", r"entry 2 .*not after"),
    ("version: 1\nmarks:\n  - {start: 0, end: 10, room: a}\n  - {start: 4, room: b}\n",
     r"entry 2 \(line 4\): starts at 4, inside the previous entry \(which ends at 10\): intervals must not overlap"),
    ("version: 1\nversion: 1\nmarks: []\n", r"line 2: 'version' appears twice"),
    ("version: 1\nmarks: [\n", r"not valid YAML"),
])
def test_bad_marks_files_are_one_line_errors_naming_file_and_entry(tmp_path, text, message):
    p = write(tmp_path, text)
    with pytest.raises(MarkError, match=message) as exc:
        load_marks_yaml(p)
    msg = str(exc.value)
    assert msg.startswith(f"marks file {p}"), msg
    assert "\n" not in msg
    assert isinstance(exc.value, DriverError)


def test_unreadable_marks_files(tmp_path):
    with pytest.raises(MarkError, match=r"marks file .*nope\.yaml: cannot read marks file"):
        load_marks_yaml(tmp_path / "nope.yaml")
    with pytest.raises(MarkError, match=r"is a directory"):
        load_marks_yaml(tmp_path)
    p = tmp_path / "bin.yaml"
    p.write_bytes(b"version: 1\nmarks: [\xff]\n")
    with pytest.raises(MarkError, match=r"not UTF-8 text: byte 0xff"):
        load_marks_yaml(p)
    with pytest.raises(MarkError, match=r"t0 must be a finite number"):
        load_marks_yaml(write(tmp_path, EXAMPLE), t0=float("nan"))


# ------------------------------------------------------------------ mark_at / check_marks / message intervals
def test_mark_at_and_the_message_rules():
    ev = [(3.0, "lab", "laboratory"), (1.0, "hall", ""), (3.5, "lab", "laboratory"), (6.0, "", ""),
          (8.0, "garage", "garage"), (9.0, "garage", "")]
    marks = marks_from_messages(ev, "rec")
    assert [(m.t_start, m.t_end, m.room, m.scene) for m in marks] == [
        (1.0, 3.0, "hall", None), (3.0, 6.0, "lab", "laboratory"), (8.0, 9.0, "garage", "garage"),
        (9.0, None, "garage", None)]
    assert mark_at(marks, 0.5) is None
    assert mark_at(marks, 3.4).room == "lab"
    assert mark_at(marks, 7.0) is None  # the empty room ended lab
    assert mark_at(marks, 100.0).scene is None
    assert mark_at([], 1.0) is None
    assert marks_from_messages([(1.0, "", "")], "rec") == []
    # and back: the messages a replay publishes make the same intervals
    assert marks_from_messages(mark_events(marks), "rec") == marks
    assert mark_events(marks)[1:3] == [(3.0, "lab", "laboratory"), (6.0, "", "")]


def test_check_marks_names_the_unknown_scene_and_the_known_ones():
    good = [RoomMark(0.0, 5.0, "lab", "laboratory", "a.yaml, entry 1"), RoomMark(5.0, None, "g", None, "x")]
    check_marks(good, SCENES)
    bad = good + [RoomMark(9.0, None, "k", "kitchen", "a.yaml, entry 3")]
    with pytest.raises(MarkError, match=r"room mark 'k' \(a.yaml, entry 3\) names scene 'kitchen', which is not in "
                                        r"the scene vocabulary \(known: laboratory, garage, classroom\)"):
        check_marks(bad, SCENES)
    twice = good + [RoomMark(9.0, None, "lab", "garage", "a.yaml, entry 3")]
    with pytest.raises(MarkError, match=r"room 'lab' is marked as scene 'laboratory' \(a.yaml, entry 1\) and as "
                                        r"'garage' \(a.yaml, entry 3\)"):
        check_marks(twice, SCENES)


# ------------------------------------------------------------------ real recordings
def _mark_msg(t_ns: int, room: str, scene: str = ""):
    from semloc.msg import RoomMark as RoomMarkMsg
    from std_msgs.msg import Header

    return RoomMarkMsg(header=Header(stamp=genpy.Time(t_ns // 10**9, t_ns % 10**9), frame_id=""),
                       room=room, scene=scene)


MARK_EVENTS = [(2, "lab", "laboratory"), (5, "lab", "laboratory"), (6, "garage", ""), (8, "", "")]


def _events_ns():
    return [(mf.stamp_of(i), room, scene) for i, room, scene in MARK_EVENTS]


def _expected():
    s = [mf.stamp_of(i) * 1e-9 for i, _, _ in MARK_EVENTS]
    return [(s[0], s[2], "lab", "laboratory"), (s[2], s[3], "garage", None)]


def _rows(marks):
    return [(pytest.approx(m.t_start, abs=1e-9), pytest.approx(m.t_end, abs=1e-9), m.room, m.scene) for m in marks]


def test_marks_recorded_in_an_mcap_file(tmp_path, caplog):
    pytest.importorskip("semloc.msg", reason="catkin devel space not on PYTHONPATH (source scripts/semloc_env.sh)")
    from mcap_ros1.writer import Writer
    from std_msgs.msg import String

    path = str(tmp_path / "tour.mcap")
    with open(path, "wb") as f:
        w = Writer(f)
        for i in range(10):
            w.write_message("/odom", _odom(mf.stamp_of(i)), log_time=mf.stamp_of(i))
        for st_ns, room, scene in _events_ns():
            w.write_message(MARK_TOPIC, _mark_msg(st_ns, room, scene), log_time=st_ns + 1000)
        w.finish()
    assert _rows(read_marks(path)) == _expected()
    assert read_marks(path)[0].source == f"{path} {MARK_TOPIC}"
    assert recording_start(path) == pytest.approx(mf.stamp_of(0) * 1e-9)
    other = str(tmp_path / "strings.mcap")
    with open(other, "wb") as f:
        w = Writer(f)
        w.write_message(MARK_TOPIC, String(data="kitchen"), log_time=mf.stamp_of(9))  # not a mark: skipped
        w.finish()
    with caplog.at_level(logging.WARNING, logger="semloc.drivers"):
        assert read_marks(other) == []
    assert any("1 message(s) on /semloc/room_mark are not semloc/RoomMark" in r.getMessage() for r in caplog.records)


def _odom(t_ns):
    from nav_msgs.msg import Odometry
    from std_msgs.msg import Header

    od = Odometry(header=Header(stamp=genpy.Time(t_ns // 10**9, t_ns % 10**9), frame_id="odom"))
    od.pose.pose.orientation.w = 1.0
    return od


def test_marks_recorded_in_a_ros1_bag(tmp_path, caplog):
    pytest.importorskip("rosbag")
    pytest.importorskip("semloc.msg", reason="catkin devel space not on PYTHONPATH (source scripts/semloc_env.sh)")
    import rosbag

    path = str(tmp_path / "tour.bag")
    with rosbag.Bag(path, "w") as bag:
        for i in range(10):
            t = mf.stamp_of(i)
            bag.write("/odom", _odom(t), genpy.Time(t // 10**9, t % 10**9))
        for st_ns, room, scene in _events_ns():
            bag.write(MARK_TOPIC, _mark_msg(st_ns, room, scene), genpy.Time(st_ns // 10**9, st_ns % 10**9))
        # a mark published without a stamp (rostopic pub) counts at its record time
        t = mf.stamp_of(12)
        bag.write(MARK_TOPIC, _mark_msg(0, "classroom"), genpy.Time(t // 10**9, t % 10**9))
        t2 = mf.stamp_of(14)  # a room name with a control character: skipped, said once
        bag.write(MARK_TOPIC, _mark_msg(t2, "class\nroom"), genpy.Time(t2 // 10**9, t2 % 10**9))
    with caplog.at_level(logging.WARNING, logger="semloc.drivers"):
        marks = read_marks(path)
    assert _rows(marks) == _expected() + [(pytest.approx(t * 1e-9), None, "classroom", None)]
    assert sum("control character; skipped" in r.getMessage() for r in caplog.records) == 1
    assert recording_start(path) == pytest.approx(mf.stamp_of(0) * 1e-9)


def test_a_recording_without_marks_has_none_and_yaml_marks_go_on_its_clock(tmp_path):
    rec = mf.write_recording(tmp_path / "r.mcap", n=4)
    assert read_marks(rec) == []
    bag = mf.write_bag(tmp_path / "r.bag", n=4)
    assert read_marks(bag) == []
    t0 = recording_start(bag)
    marks = load_marks_yaml(write(tmp_path, EXAMPLE), t0=t0)
    assert mark_at(marks, mf.stamp_of(3) * 1e-9).room == "lab"


def test_not_a_recording_is_a_mark_error(tmp_path):
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"hello, not a recording at all")
    with pytest.raises(MarkError, match=r"junk\.mcap is not an MCAP file"):
        read_marks(junk)
    with pytest.raises(MarkError, match=r"nothing\.bag does not exist"):
        read_marks(tmp_path / "nothing.bag")
    other = tmp_path / "notes.txt"
    other.write_text("x")
    with pytest.raises(MarkError, match=r"neither an MCAP file nor a ROS 1 bag"):
        read_marks(other)
