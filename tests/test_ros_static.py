"""ROS side without a running master: messages built by catkin, conversions,
launch files (roslaunch's own checker), node parameters vs docs, and the
edge-deployment files."""
from __future__ import annotations

import configparser
import glob
import math
import os
import re
import subprocess
import sys

import numpy as np
import pytest

pytestmark = pytest.mark.ros

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MSGS = ["Detection", "DetectionArray", "SceneEstimate", "Distribution", "SemanticPose"]
SRVS = ["SetInitialNode", "SaveMap"]

msg = pytest.importorskip("semloc.msg", reason="catkin devel space not on PYTHONPATH (source scripts/semloc_env.sh)")


def _env():
    return dict(os.environ)


# ------------------------------------------------------------------ messages
@pytest.mark.parametrize("name", MSGS)
def test_rosmsg_show(name):
    out = subprocess.run(["rosmsg", "show", f"semloc/{name}"], capture_output=True, text=True, timeout=30)
    assert out.returncode == 0, out.stderr
    fields = {line.split()[1] for line in out.stdout.splitlines() if line and not line.startswith(" ")}
    expected = {
        "Detection": {"class_name", "probability", "class_probs", "bbox", "position", "has_position"},
        "DetectionArray": {"header", "class_names", "detections"},
        "SceneEstimate": {"header", "scene_names", "p0", "posterior"},
        "Distribution": {"header", "level", "semantic", "ids", "probabilities"},
        "SemanticPose": {"header", "node", "supernode", "scene_label", "p_node", "p_supernode", "entropy", "tie",
                         "lost", "step"},
    }[name]
    assert fields == expected


@pytest.mark.parametrize("name", SRVS)
def test_rossrv_show(name):
    out = subprocess.run(["rossrv", "show", f"semloc/{name}"], capture_output=True, text=True, timeout=30)
    assert out.returncode == 0, out.stderr
    assert "---" in out.stdout and "bool success" in out.stdout


def test_msg_and_python_package_import_together():
    """The catkin devel semloc/__init__.py extends __path__ to src/semloc."""
    code = "import semloc.msg, semloc.srv, semloc.cli, semloc.core, semloc.ros.convert; print(semloc.msg.SemanticPose._type)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, env=_env())
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "semloc/SemanticPose"


def _roundtrip(m):
    from io import BytesIO

    buf = BytesIO()
    m.serialize(buf)
    back = type(m)()
    back.deserialize(buf.getvalue())
    return back


def test_messages_serialize_roundtrip():
    from semloc.msg import Detection, DetectionArray, Distribution, SemanticPose

    arr = DetectionArray(class_names=["door", "chair"])
    arr.detections.append(Detection(class_name="chair", probability=0.75, class_probs=[0.25, 0.75], has_position=True))
    arr.detections[0].position.z = 1.5
    back = _roundtrip(arr)
    assert back.detections[0].class_name == "chair" and back.detections[0].class_probs == pytest.approx([0.25, 0.75])
    assert back.detections[0].position.z == 1.5
    d = _roundtrip(Distribution(level="node", semantic=True, ids=["a", "b"], probabilities=[0.25, 0.75]))
    assert d.ids == ["a", "b"] and list(d.probabilities) == [0.25, 0.75] and d.semantic
    p = _roundtrip(SemanticPose(node="3", supernode="lab", scene_label="laboratory", p_node=0.5, tie=True, step=7))
    assert (p.node, p.supernode, p.scene_label, p.tie, p.lost, p.step) == ("3", "lab", "laboratory", True, False, 7)


# --------------------------------------------------------------- conversions
def _stamp():
    import rospy

    return rospy.Time(1700000000, 5)


def test_color_and_depth_images_roundtrip():
    from semloc.ros import convert

    rng = np.random.default_rng(0)
    color = rng.integers(0, 256, (48, 64, 3), dtype=np.uint8)
    depth = rng.integers(0, 5000, (48, 64), dtype=np.uint16)
    m = convert.image_to_msg(color, _stamp(), "cam")
    assert (m.encoding, m.width, m.height, m.step) == ("rgb8", 64, 48, 192)
    assert np.array_equal(convert.color_from_msg(_roundtrip(m)), color)
    md = convert.image_to_msg(depth, _stamp(), "cam")
    assert md.encoding == "16UC1"
    assert np.array_equal(convert.depth_from_msg(_roundtrip(md)), depth)
    # bgr8 is swapped to RGB; a padded step is honoured
    bgr = convert.image_to_msg(np.ascontiguousarray(color[:, :, ::-1]), _stamp(), "cam", "bgr8")
    assert np.array_equal(convert.color_from_msg(bgr), color)
    padded = convert.image_to_msg(color, _stamp(), "cam")
    rows = np.frombuffer(padded.data, np.uint8).reshape(48, 192)
    padded.data = np.hstack([rows, np.zeros((48, 8), np.uint8)]).tobytes()
    padded.step = 200
    assert np.array_equal(convert.color_from_msg(padded), color)
    # 32FC1 metres -> mm, NaN -> 0 (no reading)
    m32 = convert.image_to_msg(np.array([[1.5, np.nan], [0.0, 0.25]], np.float32), _stamp(), "cam", "32FC1")
    assert convert.depth_from_msg(m32).tolist() == [[1500, 0], [0, 250]]
    # big-endian 16-bit data is swapped
    be = convert.image_to_msg(depth.byteswap(), _stamp(), "cam")
    be.is_bigendian = 1
    assert np.array_equal(convert.depth_from_msg(be), depth)


@pytest.mark.parametrize("mutate,needle", [
    (lambda m: setattr(m, "encoding", "yuv422"), "encoding"),
    (lambda m: setattr(m, "data", m.data[:100]), "bytes"),
    (lambda m: setattr(m, "step", 10), "step"),
    (lambda m: setattr(m, "width", 0), "empty"),
])
def test_bad_images_raise_bad_message(mutate, needle):
    from semloc.ros import convert

    m = convert.image_to_msg(np.zeros((8, 8, 3), np.uint8), _stamp(), "cam")
    mutate(m)
    with pytest.raises(convert.BadMessage, match=needle):
        convert.color_from_msg(m)


def test_camera_info_and_odometry():
    from semloc.drivers import CameraIntrinsics
    from semloc.ros import convert

    k = CameraIntrinsics.xtion(640, 480)
    info = convert.camera_info_msg(k, _stamp(), "cam")
    assert convert.intrinsics_from_msg(_roundtrip(info)) == pytest.approx(k)
    info.K = [0.0] * 9  # ROS's "uncalibrated": the nominal intrinsics, not a bad message
    assert convert.intrinsics_from_msg(info) == CameraIntrinsics.xtion(640, 480)
    info.K = [math.nan] + [0.0] * 8
    with pytest.raises(convert.BadMessage, match="K="):
        convert.intrinsics_from_msg(info)
    for yaw in (-3.0, -0.5, 0.0, 1.2, 3.1):
        assert convert.heading_from_odometry(convert.odometry_msg(yaw, _stamp())) == pytest.approx(yaw)
    o = convert.odometry_msg(0.3, _stamp())
    o.pose.pose.orientation.w = math.nan
    with pytest.raises(convert.BadMessage, match="quaternion"):
        convert.heading_from_odometry(o)


def _det_array(dets, names=()):
    from semloc.msg import Detection, DetectionArray

    out = DetectionArray(class_names=list(names))
    for d in dets:
        out.detections.append(Detection(**d))
    return out


def test_detections_roundtrip_through_messages():
    from semloc.core import Detection as ObjectDetection
    from semloc.ros import convert

    vocab = ["door", "chair", "table"]
    dets = [ObjectDetection("chair", 0.8, {"door": 0.1, "chair": 0.8, "table": 0.1}, (4, 5, 20, 30), (0.1, -0.2, 1.9)),
            ObjectDetection("door", 0.6)]
    m = _roundtrip(convert.detections_to_msg(dets, _stamp(), "cam", vocab))
    back = convert.detections_from_msg(m, vocab)
    assert [d.cls for d in back] == ["chair", "door"]
    assert back[0].p == pytest.approx(0.8) and back[0].probs == pytest.approx({"door": 0.1, "chair": 0.8, "table": 0.1})
    assert back[0].bbox == (4, 5, 20, 30) and back[0].position == pytest.approx((0.1, -0.2, 1.9))
    assert back[1].probs is None and back[1].bbox is None and back[1].position is None
    assert convert.detections_from_msg(_det_array([]), vocab) == []  # no detection: a prediction step


@pytest.mark.parametrize("dets,names,needle", [
    ([{"class_name": "chair", "probability": math.nan}], (), "probability"),
    ([{"class_name": "chair", "probability": 1.5}], (), "probability"),
    ([{"class_name": "unicorn", "probability": 0.9}], (), "unicorn"),
    ([{"class_name": "chair", "probability": 0.9, "class_probs": [0.9]}], (), "class_probs"),
    ([{"class_name": "chair", "probability": 0.9, "class_probs": [0.1, math.inf]}], ("door", "chair"), r"probs\[chair\].*not finite"),
    ([{"class_name": "chair", "probability": 0.9}], ("door", "door"), "duplicates"),
])
def test_bad_detections_are_named(dets, names, needle):
    from semloc.ros import convert

    with pytest.raises(convert.BadMessage, match=needle):
        convert.detections_from_msg(_det_array(dets, names), ["door", "chair", "table"])


def test_unknown_class_can_be_ignored():
    from semloc.ros import convert

    m = _det_array([{"class_name": "person", "probability": 0.9}, {"class_name": "door", "probability": 0.7}])
    assert [d.cls for d in convert.detections_from_msg(m, ["door"], unknown_class="ignore")] == ["door"]


def test_scene_estimate_reordered_to_the_map():
    from semloc.ros import convert

    m = _roundtrip(convert.scene_to_msg(["garage", "laboratory"], [0.4, 0.6], [0.3, 0.7], _stamp(), "cam"))
    assert convert.scene_from_msg(m, ["laboratory", "garage"]) == pytest.approx([0.7, 0.3])
    m.scene_names = ["garage", "kitchen"]
    with pytest.raises(convert.BadMessage, match="map's scenes"):
        convert.scene_from_msg(m, ["laboratory", "garage"])
    m.scene_names, m.posterior = ["garage", "laboratory"], [0.3, math.nan]
    with pytest.raises(convert.BadMessage, match="posterior"):
        convert.scene_from_msg(m, ["laboratory", "garage"])


# ------------------------------------------------------------- launch files
LAUNCH_FILES = sorted(glob.glob(os.path.join(ROOT, "launch", "*.launch")))


def test_launch_files_present():
    assert {os.path.basename(f) for f in LAUNCH_FILES} >= {"robot.launch", "replay.launch", "localization.launch"}


@pytest.mark.parametrize("path", LAUNCH_FILES, ids=os.path.basename)
def test_check_roslaunch(path, monkeypatch):
    import roslaunch.rlutil

    # replay.launch's recording:= and bag.launch's bag:= have no default (roslaunch itself asks for them)
    required = {"replay.launch": "recording:=/tmp/any.mcap", "bag.launch": "bag:=/tmp/any.bag"}
    monkeypatch.setattr(sys, "argv", ["check", required.get(os.path.basename(path), "recording:=/tmp/any.mcap")])
    assert roslaunch.rlutil.check_roslaunch(path) is None


def _launch_config(path, *args):
    import roslaunch.config

    old = sys.argv
    sys.argv = ["check", *args]
    try:
        return roslaunch.config.load_config_default([path], 11311, verbose=False)
    finally:
        sys.argv = old


def test_replay_launch_graph_and_arguments():
    cfg = _launch_config(os.path.join(ROOT, "launch", "replay.launch"), "recording:=/data/rec.mcap", "rate:=2",
                         "loop:=true", "robot:=r1")
    nodes = {(n.namespace, n.type) for n in cfg.nodes}
    assert nodes == {("/r1/camera/", "camera_node"), ("/r1/", "recognition_node"), ("/r1/", "localization_node")}
    p = cfg.params
    assert p["/r1/camera/camera_node/driver"].value == "mcap"
    assert p["/r1/camera/camera_node/recording"].value == "/data/rec.mcap"
    assert p["/r1/camera/camera_node/rate"].value == 2 and p["/r1/camera/camera_node/loop"].value is True
    assert p["/r1/localization_node/map"].value.endswith("worlds/uc3m.yaml")
    cam = next(n for n in cfg.nodes if n.type == "camera_node")
    assert ["odom", "/r1/odom"] in cam.remap_args


def test_bag_launch_plays_the_inputs_with_the_clock(monkeypatch, tmp_path):
    path = os.path.join(ROOT, "launch", "bag.launch")
    monkeypatch.setenv("PWD", str(tmp_path))
    cfg = _launch_config(path, "bag:=run.bag", "robot:=r2", "rate:=0.5", "loop:=true", "image_transport:=compressed")
    assert {(n.namespace, n.type) for n in cfg.nodes} == {("/", "play"), ("/r2/", "recognition_node"),
                                                          ("/r2/", "localization_node")}  # no camera_node
    assert cfg.params["/use_sim_time"].value is True
    play = next(n for n in cfg.nodes if n.type == "play")
    args = play.args.split()
    assert args[:1] == ["--clock"] and "-l" in args and args[args.index("-r") + 1] == "0.5"
    assert str(tmp_path / "run.bag") in args  # a relative bag is taken from the caller's directory
    topics = args[args.index("--topics") + 1:]
    assert "/r2/camera/rgb/image_raw/compressed" in topics and "/r2/camera/depth/image_raw/compressedDepth" in topics
    assert "/r2/odom" in topics and "/r2/semantic_pose" not in topics  # only the inputs are played
    rec = next(n for n in cfg.nodes if n.type == "recognition_node")
    assert cfg.params["/r2/recognition_node/image_transport"].value == "compressed"
    assert ["camera/rgb/image_raw", "/r2/camera/rgb/image_raw"] in rec.remap_args
    cfg = _launch_config(path, "bag:=/abs/rec.bag", "camera:=/camera", "odom:=/odom")
    play = next(n for n in cfg.nodes if n.type == "play")
    assert "/abs/rec.bag" in play.args.split() and "/camera/rgb/image_raw" in play.args.split()


def test_robot_launch_waits_between_camera_restarts():
    cfg = _launch_config(os.path.join(ROOT, "launch", "robot.launch"), "camera_respawn_delay:=7")
    cam = next(n for n in cfg.nodes if n.type == "camera_node")
    assert cam.respawn and cam.respawn_delay == 7.0
    assert cfg.params["/mobe/camera/camera_node/stats/start_attempts"].value == 0  # a new launch counts afresh


def test_robot_launch_arguments_and_bridge():
    path = os.path.join(ROOT, "launch", "robot.launch")
    cfg = _launch_config(path, "robot:=mobe2", "device_id:=#2", "models:=/m")
    assert {n.type for n in cfg.nodes} == {"camera_node", "recognition_node", "localization_node"}
    assert all(n.namespace.startswith("/mobe2/") for n in cfg.nodes)
    assert cfg.params["/mobe2/camera/camera_node/driver"].value == "openni2"
    assert cfg.params["/mobe2/camera/camera_node/device_id"].value == "#2"
    assert cfg.params["/mobe2/recognition_node/models"].value == "/m"
    assert all(n.respawn for n in cfg.nodes)
    cfg = _launch_config(path, "bridge:=true")
    bridge = next(n for n in cfg.nodes if n.type == "zenoh_bridge")
    profile = cfg.params["/mobe/zenoh_bridge/base_profile"].value
    assert bridge.namespace == "/mobe/" and os.path.isfile(profile)
    assert not any(n.type == "record" for n in cfg.nodes)


def test_robot_launch_records_a_tour_with_its_room_marks(monkeypatch, tmp_path):
    monkeypatch.setenv("PWD", str(tmp_path))
    cfg = _launch_config(os.path.join(ROOT, "launch", "robot.launch"), "record:=tour", "robot:=r3")
    rec = next(n for n in cfg.nodes if n.type == "record")
    args = rec.args.split()
    assert rec.package == "rosbag" and rec.namespace == "/r3/"
    assert args[args.index("-o") + 1] == str(tmp_path / "tour")  # relative: from the caller's directory
    # relative topics resolve in the robot's namespace; the marks are global (docs/mapping.md)
    assert {"camera/rgb/image_raw", "camera/depth/image_raw", "camera/rgb/camera_info", "odom",
            "/semloc/room_mark"} <= set(args)


def test_mapping_launch_graph_and_the_map_so_far_to_the_bridge(monkeypatch, tmp_path):
    path = os.path.join(ROOT, "launch", "mapping.launch")
    cfg = _launch_config(path, "robot:=m1")
    assert {(n.namespace, n.type) for n in cfg.nodes} == {("/m1/camera/", "camera_node"), ("/m1/", "recognition_node"),
                                                          ("/m1/", "mapping_node")}  # no localization_node
    p = cfg.params
    assert p["/m1/camera/camera_node/driver"].value == "openni2"
    assert p["/m1/mapping_node/template"].value == p["/m1/recognition_node/map"].value
    assert p["/m1/mapping_node/template"].value.endswith("worlds/uc3m.yaml")
    cfg = _launch_config(path, "recording:=/data/tour.mcap", "bridge:=true", "out:=/tmp/b.yaml")
    assert cfg.params["/mobe/camera/camera_node/driver"].value == "mcap"
    assert cfg.params["/mobe/mapping_node/map_out"].value == "/tmp/b.yaml"
    bridge = next(n for n in cfg.nodes if n.type == "zenoh_bridge")
    assert ["built_map", "mapping_node/map"] in bridge.remap_args


def test_mapping_parameters_are_derived_from_the_tables():
    from semloc.mapping import MappingConfig
    from semloc.ros.mapping_node import PARAMS

    by_name = {p.name: p for p in PARAMS}
    for row in MappingConfig.spec():
        p = by_name["mapping/" + row.name]
        assert p.type is row.type and p.table is MappingConfig and p.default == row.default


def test_localization_launch_remaps_your_detector():
    cfg = _launch_config(os.path.join(ROOT, "launch", "localization.launch"), "detections:=/yolo/dets")
    (node,) = cfg.nodes
    assert node.type == "localization_node" and ["detections", "/yolo/dets"] in node.remap_args


def test_node_executables_call_their_module():
    for name in ("camera_node", "recognition_node", "localization_node", "zenoh_bridge", "mapping_node"):
        path = os.path.join(ROOT, "nodes", name)
        text = open(path).read()
        assert os.access(path, os.X_OK) and text.startswith("#!/usr/bin/env python3")
        assert f"from semloc.ros.{name} import main" in text
        assert len(text.splitlines()) < 15  # thin: no algorithm in a node script


def test_bootstrap_reexecutes_with_the_venv(tmp_path):
    """Run under Debian's python (as catkin relays and systemd do): the node ends up in the venv."""
    venv_py = os.path.join(ROOT, ".venv", "bin", "python")
    if not os.path.exists(venv_py) or not os.path.exists("/usr/bin/python3"):
        pytest.skip("needs the project venv and /usr/bin/python3")
    script = tmp_path / "probe"
    script.write_text("import sys\nfrom semloc.ros._bootstrap import ensure_venv\nensure_venv()\n"
                      "print(sys.prefix, sys.argv[1:])\n")
    env = {k: v for k, v in os.environ.items() if k not in ("SEMLOC_PYTHON", "VIRTUAL_ENV")}
    env["PYTHONPATH"] = os.path.join(ROOT, "src")
    out = subprocess.run(["/usr/bin/python3", str(script), "a:=b"], capture_output=True, text=True, env=env, timeout=60)
    assert out.returncode == 0, out.stderr
    prefix, rest = out.stdout.strip().split(" ", 1)
    assert os.path.realpath(prefix) == os.path.realpath(os.path.join(ROOT, ".venv")) and rest == "['a:=b']"


# ------------------------------------------------------- parameters and docs
def _node_params():
    from semloc.ros import camera_node, localization_node, mapping_node, recognition_node, zenoh_bridge

    return {"camera_node": camera_node.PARAMS, "recognition_node": recognition_node.PARAMS,
            "localization_node": localization_node.PARAMS, "zenoh_bridge": zenoh_bridge.PARAMS,
            "mapping_node": mapping_node.PARAMS}


def test_every_model_parameter_is_a_node_parameter():
    from semloc.core import Params

    names = {p.name for p in _node_params()["localization_node"]}
    assert set(Params.names()) <= names and {"map", "models"} <= names


def test_docs_parameter_tables_are_generated_from_the_code():
    """docs/ros.md's tables are the code's (python -m semloc.ros.paramdoc rewrites them)."""
    from semloc.ros import paramdoc

    assert paramdoc.main(["--check", "--root", ROOT]) == 0, "run: python -m semloc.ros.paramdoc"
    text = open(os.path.join(ROOT, "docs", "ros.md")).read()
    for node in paramdoc.NODES:
        assert f"<!-- params:{node} -->" in text


def test_node_parameters_are_derived_from_the_tables():
    """Names, types and ranges of the model and pipeline parameters come from the one table."""
    from semloc.core import Params
    from semloc.pipeline import PipelineConfig
    from semloc.ros.localization_node import PARAMS

    by_name = {p.name: p for p in PARAMS}
    for row in Params.spec():
        p = by_name[row.name]
        assert p.type is row.type and p.table is Params and p.default is None and row.help in p.help
    for row in PipelineConfig.spec():
        p = by_name["pipeline/" + row.name]
        assert p.type is row.type and p.table is PipelineConfig


def test_read_params_rejects_wrong_types():
    from semloc.core import Params
    from semloc.ros.common import Param, ParamError, coerce, table_params

    assert coerce(Param("rate", 1.0, float, ""), 2) == 2.0
    rows = {p.name: p for p in table_params(Params)}
    assert coerce(rows["kappa"], 3) == 3.0
    for name, bad in (("n_assign", True), ("n_assign", 2.5), ("feedback", "false"), ("kappa", float("inf")),
                      ("p_stay", 1.5), ("multi_object", "sum")):
        with pytest.raises(ParamError, match=f"~{name}"):
            coerce(rows[name], bad)
    with pytest.raises(ParamError, match="~loop"):
        coerce(Param("loop", False, bool, ""), 3)
    with pytest.raises(ParamError, match="~loop"):
        coerce(Param("loop", False, bool, ""), "true")  # booleans are strict


def test_unknown_parameter_names_the_closest_valid_one():
    from semloc.ros.common import unknown_params
    from semloc.ros.localization_node import PARAMS

    errs = unknown_params(PARAMS, ["map", "step_policy", "kapa", "stats/frames", "pipeline/min_view_frames"])
    assert len(errs) == 2
    assert "~step_policy" in errs[0] and "did you mean ~pipeline/step_policy" in errs[0]
    assert "did you mean ~kappa" in errs[1]


def test_mapping_node_takes_min_view_frames_from_mapping_not_pipeline():
    """Map building has its own min_view_frames (docs/model.md §16): the mapping node's ~pipeline/ table leaves
    it out, so setting it there stops the node naming the one to use."""
    from semloc.ros.common import unknown_params
    from semloc.ros.mapping_node import PARAMS

    assert unknown_params(PARAMS, ["mapping/min_view_frames", "pipeline/view_gap_s"]) == []
    errs = unknown_params(PARAMS, ["pipeline/min_view_frames"])
    assert len(errs) == 1 and "did you mean ~mapping/min_view_frames" in errs[0]


# ------------------------------------------------------------ edge deployment
FW = os.path.join(ROOT, "firmware_config")


def test_udev_rule_for_the_xtion():
    rules = [line for line in open(os.path.join(FW, "xtion", "55-semloc-xtion.rules")) if line.strip() and not line.startswith("#")]
    assert len(rules) == 1
    assert 'ATTR{idVendor}=="1d27"' in rules[0] and 'SUBSYSTEM=="usb"' in rules[0] and "MODE=" in rules[0]


def test_xtion_profile_matches_the_camera_node_defaults():
    import yaml

    from semloc.ros.camera_node import PARAMS

    prof = yaml.safe_load(open(os.path.join(FW, "xtion", "xtion.yaml")))
    d = {p.name: p.default for p in PARAMS}
    mode = prof["streams"]["color"]["mode"]
    assert (mode["width"], mode["height"], mode["fps"]) == (d["width"], d["height"], d["fps"])
    assert prof["streams"]["depth"]["mode"]["pixel_format"] == "depth_1_mm"
    assert prof["registration"] == "depth_to_color" and prof["device"]["usb_vendor"] == "1d27"


def test_base_profile_loads_in_the_bridge():
    from semloc.bridge.motion import load_profile

    prof = load_profile(os.path.join(FW, "robot", "mobe.yaml"))
    assert prof.name == "MOB-E" and prof.drive == "differential"
    assert 0 < prof.max_linear <= 1.0 and prof.max_angular > 0 and prof.max_linear_accel > 0


def test_systemd_unit_starts_robot_launch_and_restarts():
    unit = configparser.ConfigParser(strict=False, interpolation=None)
    unit.optionxform = str
    unit.read(os.path.join(FW, "systemd", "semloc.service"))
    svc = unit["Service"]
    assert "roslaunch semloc robot.launch" in svc["ExecStart"] and "semloc_env.sh" in svc["ExecStart"]
    assert svc["Restart"] == "on-failure" and svc["KillSignal"] == "SIGINT"
    assert svc["EnvironmentFile"] == "/etc/default/semloc"
    assert unit["Install"]["WantedBy"] == "multi-user.target"


def test_environment_file_limits_threads():
    env = {}
    for line in open(os.path.join(FW, "env", "semloc.env")):
        line = line.strip()
        if line and not line.startswith("#"):
            k, v = line.split("=", 1)
            assert re.fullmatch(r"[A-Z_][A-Z0-9_]*", k), line
            env[k] = v
    for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        assert env[k] == "1"
    assert "SEMLOC_ROOT" in env and "ROS_MASTER_URI" in env


def test_firmware_readme_covers_every_file():
    text = open(os.path.join(FW, "README.md")).read()
    for f in glob.glob(os.path.join(FW, "*", "*")):
        rel = os.path.relpath(f, FW)
        if rel.startswith("zenoh" + os.sep):
            continue  # the Zenoh configs are documented by docs/bridge.md
        assert os.path.basename(f) in text, f"firmware_config/README.md does not mention {rel}"


def test_odom_buffer_lookups_by_bisection_match_a_linear_scan():
    """semloc.ros.common.OdomBuffer, the one odometry buffer of the localization and mapping nodes: its two
    lookups against a plain scan of what it holds, a replay restart (time going back) forgetting the old run,
    and the size bound."""
    from semloc.ros.common import OdomBuffer

    rng = np.random.default_rng(3)
    buf = OdomBuffer(50)
    kept = []
    t = 0
    for k in range(400):
        t += int(rng.integers(1, 40_000_000))
        buf.add(t, k)
        kept.append((t, k))
    kept = kept[-50:]
    assert len(buf) == 50
    for _ in range(300):
        q = int(rng.integers(kept[0][0] - 10**8, t + 10**8))
        before = [k for s, k in kept if s <= q + 1_000_000 and q - s <= 0.05e9]
        assert buf.at_or_before(q, 0.05) == (before[-1] if before else None)
        d = min(abs(s - q) for s, _ in kept)
        near = [k for s, k in kept if abs(s - q) == d]
        assert buf.nearest(q, 0.05) == (near[0] if d <= 0.05e9 else None)
    buf.add(5, "restart")  # time went back: the old run's poses are gone
    assert len(buf) == 1 and buf.nearest(t, 1e9) == "restart" and buf.at_or_before(4, 1.0, slack_ns=0) is None
