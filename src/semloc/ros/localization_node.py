"""localization_node: detections, scene estimates and odometry to the semantic pose.

Subscribes

    detections   semloc/DetectionArray   from recognition_node or any detector
    scene        semloc/SceneEstimate    optional; paired with detections by stamp
    odom         nav_msgs/Odometry       optional; its heading feeds the GUC
    initialpose  geometry_msgs/PoseWithCovarianceStamped  RViz's "2D Pose Estimate" (maps with positions)
    evidence     semloc/Evidence         a likelihood over nodes or rooms from another system
    ground_truth std_msgs/String         optional (recordings): scene accuracy in /diagnostics

and for each detections message runs one step of
``semloc.pipeline.Pipeline.localize``, publishing (stamped like the detections)
the four distributions, ``semantic_pose``, ``current_room``/``current_node``
and, on a map with node positions (docs/model.md §15), ``metric_pose``
(geometry_msgs/PoseWithCovarianceStamped), the ``map → odom`` transform like
AMCL, and ``~markers`` (visualization_msgs/MarkerArray) for RViz. The full
list with types is :data:`INTERFACE` (docs/ros.md's table is generated from it).

Services: ``global_localization`` (std_srvs/Empty, as AMCL's) and
``global_localization_trigger`` (std_srvs/Trigger) reset to uniform;
``set_initial_node`` (semloc/SetInitialNode); ``save_map`` (semloc/SaveMap).
Model parameters and pipeline settings marked dynamic can be changed with
dynamic_reconfigure (``~`` and ``~pipeline``); at start every parameter in
force is written back to rosparam.

A detections message waits at most ``~sync_timeout`` seconds for the scene
estimate of its stamp when some node publishes ``scene``; without a scene
publisher (bring your own detector) every step runs without scene evidence.

Under load the inputs stay bounded and newest wins: the callbacks only put
messages into one input queue of ``~queue_size`` entries, and when it is full
the oldest waiting message is dropped to make room, so the latency of a good
message after a flood is at most a queue's worth of steps. Every dropped
message is counted in ``~bad_messages`` by reason (``~stats/dropped/<reason>``):
``queue_overflow`` (gaps in header.seq: lost before the node saw it),
``queue_full``, ``unpaired`` (a scene estimate whose detections never came),
``bad_content``; ``~stats/received`` and ``~stats/processed`` count the
detections messages that arrived and that the filter handled.

Nothing here computes the model: the pose, the prior of an initial pose and
the evidence fusion are the pipeline's (docs/model.md §13, §15).
"""
from __future__ import annotations

import collections
import json
import sys
import threading
import time

from semloc.errors import SemlocError
from semloc.ros.common import (COMMON_INTERFACE, BadMessages, Diagnostics, Iface, OdomBuffer, Param, ParamError,
                               RateMeter, diagnostics_param, fatal, rate_status, read_params)
from semloc.ros.pipeline_setup import CONFIG_PARAMS, PIPELINE_PARAMS, make_pipeline

PARAMS = PIPELINE_PARAMS + CONFIG_PARAMS + [
    Param("initial_node", "", str, "start concentrated on this node id (default: uniform, global localization)"),
    Param("map_out", "", str, "where save_map writes when its request has no path (default: ~map itself)", path=True),
    Param("global_frame_id", "", str, "frame of the distributions, the poses and the markers "
                                      "(default: the map's frame, map)"),
    Param("frame_id", "", str, "old name of ~global_frame_id (used when ~global_frame_id is not set)"),
    Param("odom_frame_id", "odom", str, "the odometry frame of map → odom"),
    Param("base_frame_id", "base_link", str, "the robot's frame: map → odom is odom → base_link's complement"),
    Param("publish_tf", True, bool, "broadcast map → odom (like AMCL) on a map with node positions"),
    Param("transform_tolerance", 0.1, float, "map → odom is stamped this far in the future (s), as AMCL's"),
    Param("tf_rate", 10.0, float, "how often map → odom is sent again between steps (Hz)"),
    Param("markers_rate", 2.0, float, "the most ~markers messages a second (a changed posterior waits)"),
    Param("sync_timeout", 0.25, float, "seconds a detections message waits for the scene estimate of its stamp"),
    Param("odom_max_age", 1.0, float, "odometry older than this (s) before a detection gives no heading"),
    Param("unknown_class", "drop", str, '"drop": a detection of a class not in the map makes the message bad; '
                                         '"ignore": skip that detection'),
    Param("queue_size", 100, int, "input messages (detections, scene) waiting for the filter at most; when full "
                                  "the oldest is dropped (newest wins) and counted"),
    Param("scene_window", 100, int, "scene estimates over which /diagnostics judges scene recognition"),
    Param("scene_warn_accuracy", 0.5, float, "/diagnostics warns when P0's accuracy against the ground truth "
                                             "falls below this over the window"),
    Param("scene_warn_confidence", 0.4, float, "/diagnostics warns when the mean max P0 falls below this over "
                                               "the window (without ground truth)"),
    diagnostics_param(),
]

INTERFACE = COMMON_INTERFACE + [
    Iface("sub", "detections", "semloc/DetectionArray", "the image's detections (recognition_node or your detector)"),
    Iface("sub", "scene", "semloc/SceneEstimate", "P0(ξ), P(ξ|O) of the image, paired with detections by stamp"),
    Iface("sub", "odom", "nav_msgs/Odometry", "the heading for the GUC (docs/model.md §3)"),
    Iface("sub", "initialpose", "geometry_msgs/PoseWithCovarianceStamped",
          "restart from a metric pose (RViz 2D Pose Estimate; docs/model.md §15)"),
    Iface("sub", "evidence", "semloc/Evidence", "a likelihood over one level from another system (docs/model.md §13)"),
    Iface("sub", "ground_truth", "std_msgs/String", "a recording's truth (JSON): scene accuracy in /diagnostics"),
    Iface("pub", "node_distribution", "semloc/Distribution", "P(s)"),
    Iface("pub", "node_distribution_semantic", "semloc/Distribution", "P(s^G)"),
    Iface("pub", "supernode_distribution", "semloc/Distribution", "P(S)"),
    Iface("pub", "supernode_distribution_semantic", "semloc/Distribution", "P(S^G)"),
    Iface("pub", "semantic_pose", "semloc/SemanticPose", "MAP node and supernode with semantics"),
    Iface("pub", "current_room", "std_msgs/String", "MAP supernode id, on change (latched)"),
    Iface("pub", "current_node", "std_msgs/String", "MAP node id, on change (latched)"),
    Iface("pub", "metric_pose", "geometry_msgs/PoseWithCovarianceStamped",
          "the metric pose of P(s^G) in the global frame (docs/model.md §15)", "map with positions"),
    Iface("pub", "~markers", "visualization_msgs/MarkerArray", "the graph coloured by the posterior (latched)",
          "map with positions"),
    Iface("pub", "/tf", "tf2_msgs/TFMessage", "map → odom", "map with positions, ~publish_tf"),
    Iface("sub", "/tf", "tf2_msgs/TFMessage", "odom → base_link (tf2 listener)", "map with positions, ~publish_tf"),
    Iface("sub", "/tf_static", "tf2_msgs/TFMessage", "static transforms (tf2 listener)",
          "map with positions, ~publish_tf"),
    Iface("pub", "~parameter_descriptions", "dynamic_reconfigure/ConfigDescription", "model parameters"),
    Iface("pub", "~parameter_updates", "dynamic_reconfigure/Config", "model parameters in force"),
    Iface("pub", "~pipeline/parameter_descriptions", "dynamic_reconfigure/ConfigDescription", "pipeline settings"),
    Iface("pub", "~pipeline/parameter_updates", "dynamic_reconfigure/Config", "pipeline settings in force"),
    Iface("srv", "global_localization", "std_srvs/Empty", "reset to uniform (AMCL's)"),
    Iface("srv", "global_localization_trigger", "std_srvs/Trigger", "reset to uniform, with a message"),
    Iface("srv", "set_initial_node", "semloc/SetInitialNode", "restart concentrated on one node"),
    Iface("srv", "save_map", "semloc/SaveMap", "the map with the labels learned so far"),
    Iface("srv", "~tf2_frames", "tf2_msgs/FrameGraph", "the tf2 listener's frame graph (tf2_ros)",
          "map with positions, ~publish_tf"),
    Iface("srv", "~set_parameters", "dynamic_reconfigure/Reconfigure", "change model parameters"),
    Iface("srv", "~pipeline/set_parameters", "dynamic_reconfigure/Reconfigure", "change pipeline settings"),
    Iface("tf", "map → odom", "~global_frame_id → ~odom_frame_id", "the semantic pose carried by odometry",
          "map with positions, ~publish_tf"),
]

_TOPICS = {("node", False): "node_distribution", ("node", True): "node_distribution_semantic",
           ("supernode", False): "supernode_distribution", ("supernode", True): "supernode_distribution_semantic"}


class LocalizationNode:
    def __init__(self, p: dict, pipeline):
        import rospy
        from geometry_msgs.msg import PoseWithCovarianceStamped
        from nav_msgs.msg import Odometry
        from std_msgs.msg import String
        from std_srvs.srv import Empty, Trigger

        from semloc.msg import DetectionArray, Distribution, Evidence, SceneEstimate, SemanticPose
        from semloc.srv import SaveMap, SetInitialNode

        if p["unknown_class"] not in ("drop", "ignore"):
            raise ParamError(f'parameter ~unknown_class={p["unknown_class"]!r} must be "drop" or "ignore"')
        for name in ("transform_tolerance", "tf_rate", "markers_rate"):
            if p[name] < 0 or (name != "transform_tolerance" and p[name] == 0):
                raise ParamError(f"parameter ~{name}={p[name]!r} must be > 0")
        self.p = p
        self.pipeline = pipeline
        world = pipeline.world
        self.frame = p["global_frame_id"] or p["frame_id"] or world.frame
        self.metric = world.positions() is not None
        self.lock = threading.RLock()  # the pipeline: worker steps vs service calls
        if p["queue_size"] < 1:
            raise ParamError(f'parameter ~queue_size={p["queue_size"]} must be >= 1')
        self.bad = BadMessages()
        self.events: collections.deque = collections.deque()  # (kind, msg, arrival), at most ~queue_size
        self.events_cv = threading.Condition()
        self.scenes = collections.OrderedDict()  # stamp_ns -> SceneEstimate (worker only)
        self.pending = collections.OrderedDict()  # stamp_ns -> (DetectionArray, arrival time)
        self.odom = OdomBuffer(200)  # OdomPose by stamp
        self.truth_lock = threading.Lock()  # self.truth: the ground truth's scenes
        self.truth = collections.OrderedDict()  # stamp_ns -> scene name
        self.frames = 0
        self.received = 0  # detections messages that reached the callback
        self.processed = 0  # detections messages the worker handled (stepped or found bad)
        self.lost = 0
        self.last_room = self.last_node = None
        self.last_lost = False
        self.inputs = RateMeter()
        self.poses = RateMeter()  # values: latency (s) image stamp -> publication
        self.scene_p0 = collections.deque(maxlen=max(p["scene_window"], 1))  # max P0 of each estimate
        self.scene_ok = collections.deque(maxlen=max(p["scene_window"], 1))  # argmax P0 == truth
        self.tf_state = ("disabled" if not p["publish_tf"] else "waiting for the first step") if self.metric \
            else "the map has no node positions"
        self.tf_last = None  # the latest map -> odom matrix
        self.markers_due = True
        self.markers_sent = 0.0
        self.pubs = {k: rospy.Publisher(t, Distribution, queue_size=10) for k, t in _TOPICS.items()}
        self.pub_pose = rospy.Publisher("semantic_pose", SemanticPose, queue_size=10)
        self.pub_room = rospy.Publisher("current_room", String, queue_size=1, latch=True)
        self.pub_node = rospy.Publisher("current_node", String, queue_size=1, latch=True)
        self.pub_metric = self.pub_markers = None
        if self.metric:
            from semloc.core.pose import room_outlines
            from visualization_msgs.msg import MarkerArray

            self.outlines = room_outlines(world)
            self.pub_metric = rospy.Publisher("metric_pose", PoseWithCovarianceStamped, queue_size=10)
            self.pub_markers = rospy.Publisher("~markers", MarkerArray, queue_size=1, latch=True)
        self.tf_buffer = self.tf_pub = None
        if self.metric and p["publish_tf"]:
            import tf2_ros

            self.tf_buffer = tf2_ros.Buffer(cache_time=rospy.Duration(30.0))
            self.tf_listener = tf2_ros.TransformListener(self.tf_buffer)
            self.tf_pub = tf2_ros.TransformBroadcaster()
        q = p["queue_size"]
        self.sub_scene = rospy.Subscriber("scene", SceneEstimate, self._put, callback_args="scene", queue_size=q)
        self.sub_det = rospy.Subscriber("detections", DetectionArray, self._put, callback_args="detections",
                                        queue_size=q)
        self.sub_odom = rospy.Subscriber("odom", Odometry, self.on_odom, queue_size=50)
        self.sub_init = rospy.Subscriber("initialpose", PoseWithCovarianceStamped, self.on_initialpose, queue_size=2)
        self.sub_evidence = rospy.Subscriber("evidence", Evidence, self.on_evidence, queue_size=20)
        self.sub_truth = rospy.Subscriber("ground_truth", String, self.on_truth, queue_size=50)
        self.topics = {"scene": self.sub_scene.name, "detections": self.sub_det.name, "odom": self.sub_odom.name}
        self.srvs = [
            rospy.Service("global_localization", Empty, self.srv_reset_empty),
            rospy.Service("global_localization_trigger", Trigger, self.srv_reset),
            rospy.Service("set_initial_node", SetInitialNode, self.srv_initial),
            rospy.Service("save_map", SaveMap, self.srv_save),
        ]
        self.diag = Diagnostics(f"semloc map {world.name or world.path}")
        self.diag.add("filter", self.diag_filter)
        self.diag.add("scene recognition", self.diag_scene)
        self.diag.add("tf", self.diag_tf)
        self.reconfigure = self._start_reconfigure()
        self.timers = []
        if self.tf_pub is not None:
            self.timers.append(rospy.Timer(rospy.Duration(1.0 / p["tf_rate"]), self._republish_tf))
        if self.pub_markers is not None:
            self.timers.append(rospy.Timer(rospy.Duration(1.0 / p["markers_rate"]), self._markers_tick))
        self.worker = threading.Thread(target=self.work, name="localization", daemon=True)
        self.worker.start()
        self.stats = threading.Thread(target=self._stats, name="localization-stats", daemon=True)
        self.stats.start()

    # ------------------------------------------------------ dynamic_reconfigure
    def _start_reconfigure(self):
        import rospkg.manifest

        if rospkg.manifest._static_rosdep_view is None:  # dynamic_reconfigure's load_manifest would ask rosdep,
            rospkg.manifest._static_rosdep_view = False  # and print "the rosdep view is empty" on every start
        from dynamic_reconfigure.server import Server

        from semloc.cfg import ModelParamsConfig, PipelineSettingsConfig

        return [Server(ModelParamsConfig, self.on_model_reconfigure),
                Server(PipelineSettingsConfig, self.on_pipeline_reconfigure, namespace="~pipeline")]

    def _reconfigure(self, config, what):
        import rospy

        from semloc.ros.dynparams import apply

        with self.lock:
            current = self.pipeline.params if what == "model" else self.pipeline.config
            try:
                new = apply(current, config)
            except ParamError as exc:  # dynamic_reconfigure clamps ranges; a bad choice still lands here
                rospy.logwarn(f"localization_node: dynamic_reconfigure refused: {exc}")
                new = current
            if what == "model":
                self.pipeline.update(params=new)
            else:
                try:
                    self.pipeline.update(config=new)
                except SemlocError as exc:  # scene_context room without a readable co-occurrence file
                    rospy.logwarn(f"localization_node: dynamic_reconfigure refused: {exc}")
                    new = current
        changed = {k: v for k, v in new.as_dict().items() if current.as_dict().get(k) != v}
        if changed:
            rospy.loginfo(f"localization_node: {what} parameters now {changed} (from the next step)")
        for k, v in new.as_dict().items():
            if k in config:
                config[k] = v
        return config

    def on_model_reconfigure(self, config, level):
        return self._reconfigure(config, "model")

    def on_pipeline_reconfigure(self, config, level):
        return self._reconfigure(config, "pipeline")

    # ---------------------------------------------------------------- inputs
    def _put(self, msg, kind):
        """Subscriber callback: count, enqueue (newest wins), never block."""
        topic = self.topics[kind]
        self.bad.watch(topic, msg)
        dropped = None
        with self.events_cv:
            if kind == "detections":
                self.received += 1
            if len(self.events) >= self.p["queue_size"]:
                dropped = self.events.popleft()
            self.events.append((kind, msg, time.monotonic()))
            self.events_cv.notify()
        if dropped is not None:
            self.bad.drop(self.topics[dropped[0]], f"the filter is {self.p['queue_size']} messages behind; the "
                          f"oldest waiting message made room for the newest", "queue_full")

    def _next_event(self, timeout: float):
        with self.events_cv:
            if not self.events:
                self.events_cv.wait(timeout)
            return self.events.popleft() if self.events else (None, None, None)

    def on_odom(self, msg):
        from semloc.ros import convert

        self.bad.watch(self.topics["odom"], msg)
        try:
            pose = convert.odometry_pose(msg)
            stamp = convert.stamp_to_ns(msg.header.stamp)
        except convert.BadMessage as exc:
            self.bad.drop(self.topics["odom"], exc)
            return
        self.odom.add(stamp, pose)

    def on_truth(self, msg):
        try:
            doc = json.loads(msg.data)
            stamp, scene = int(doc["stamp_ns"]), doc.get("scene")
        except (ValueError, KeyError, TypeError) as exc:
            self.bad.drop("ground_truth", f"not a ground-truth JSON with stamp_ns: {exc}")
            return
        with self.truth_lock:
            self.truth[stamp] = scene
            while len(self.truth) > 300:
                self.truth.popitem(last=False)

    def on_initialpose(self, msg):
        import rospy

        from semloc.pipeline import PipelineInputError
        from semloc.ros import convert

        if msg.header.frame_id.lstrip("/") not in ("", self.frame):
            self.bad.drop("initialpose", f"frame_id {msg.header.frame_id!r} is not the global frame {self.frame!r}")
            return
        try:
            xy, cov, _ = convert.initialpose_from_msg(msg)
            with self.lock:
                prior = self.pipeline.reset_at_position(xy, cov)
                self._publish_belief()
        except (convert.BadMessage, PipelineInputError) as exc:
            self.bad.drop("initialpose", exc)
            return
        world = self.pipeline.world
        k = int(prior.argmax())
        rospy.loginfo(f"localization_node: initial pose ({xy[0]:.2f}, {xy[1]:.2f}): restarted around node "
                      f"{world.node_ids[k]!r} (P = {prior[k]:.2f})")

    def on_evidence(self, msg):
        from semloc.pipeline import PipelineInputError
        from semloc.ros import convert

        try:
            level, ids, lik, default = convert.evidence_from_msg(msg)
            with self.lock:
                self.pipeline.add_evidence(level, lik, ids=ids, default=default)
        except (convert.BadMessage, PipelineInputError) as exc:
            self.bad.drop("evidence", exc)

    def odom_at(self, stamp_ns: int):
        """The newest odometry pose (x, y, heading) at or before stamp_ns (1 ms slack), if recent enough."""
        return self.odom.at_or_before(stamp_ns, self.p["odom_max_age"])

    def heading_at(self, stamp_ns: int):
        """The newest odometry heading at or before stamp_ns (1 ms slack), if recent enough."""
        pose = self.odom_at(stamp_ns)
        return None if pose is None else pose.heading

    def _stats(self):
        """~stats/... parameters once a second (wall clock; master calls stay off the worker's path)."""
        import rospy

        last = None
        while not rospy.is_shutdown():
            time.sleep(1.0)
            now = (self.frames, self.received, self.processed, self.pipeline.steps)
            if now == last:
                continue
            last = now
            try:
                for name, v in zip(("frames", "received", "processed", "steps"), now):
                    rospy.set_param(f"~stats/{name}", v)
            except Exception:  # shutting down
                return

    # ---------------------------------------------------------------- worker
    def work(self):
        import rospy

        from semloc.ros.convert import stamp_to_ns

        while not rospy.is_shutdown():
            kind, msg, arrived = self._next_event(0.05)
            if kind == "scene":
                s = stamp_to_ns(msg.header.stamp)
                self.scenes[s] = msg
                self._count_scene(s, msg)
                while len(self.scenes) > 50:
                    st, _ = self.scenes.popitem(last=False)
                    self.bad.drop(self.topics["scene"], f"no detections message of stamp {st} came", "unpaired")
                if s in self.pending:  # release everything up to this stamp, in order
                    for ps in [ps for ps in self.pending if ps <= s]:
                        det, _ = self.pending.pop(ps)
                        self.step(det, self.scenes.pop(ps, None))
            elif kind == "detections":
                s = stamp_to_ns(msg.header.stamp)
                if s in self.scenes:
                    self.step(msg, self.scenes.pop(s))
                elif self.sub_scene.get_num_connections() > 0 and self.p["sync_timeout"] > 0:
                    self.pending[s] = (msg, arrived)
                    while len(self.pending) > self.p["queue_size"]:  # bounded: the oldest goes on without scene
                        _, (det, _) = self.pending.popitem(last=False)
                        self.step(det, None)
                else:
                    self.step(msg, None)
            now = time.monotonic()
            for ps in [ps for ps, (_, t) in self.pending.items() if now - t > self.p["sync_timeout"]]:
                det, _ = self.pending.pop(ps)
                self.step(det, None)

    def _count_scene(self, stamp_ns, msg):
        p0 = list(msg.p0)
        if not p0:
            return
        self.scene_p0.append(max(p0))
        with self.truth_lock:
            truth = self.truth.get(stamp_ns)
        if truth is not None and len(msg.scene_names) == len(p0):
            self.scene_ok.append(msg.scene_names[max(range(len(p0)), key=p0.__getitem__)] == truth)

    def step(self, det_msg, scene_msg):
        import rospy

        from semloc.ros import convert

        world = self.pipeline.world
        self.processed += 1
        self.inputs.tick()
        try:
            detections = convert.detections_from_msg(det_msg, world.objects, self.p["unknown_class"])
        except convert.BadMessage as exc:
            self.bad.drop(self.topics["detections"], exc)
            return
        scene = None
        if scene_msg is not None:
            try:
                scene = convert.scene_from_msg(scene_msg, world.scenes)
            except convert.BadMessage as exc:
                self.bad.drop(self.topics["scene"], exc)  # the step still runs, without scene evidence
        stamp = det_msg.header.stamp
        t_ns = convert.stamp_to_ns(stamp)
        try:
            with self.lock:
                steps_before = self.pipeline.steps
                result = self.pipeline.localize(detections, scene, self.heading_at(t_ns), t_ns * 1e-9)
                stepped = self.pipeline.steps > steps_before
        except (ValueError, KeyError, ArithmeticError) as exc:  # PipelineInputError is a ValueError
            self.bad.drop(self.topics["detections"], f"the pipeline refused the message: {exc}")
            return
        self.frames += 1
        if result.step is None:
            return  # no filter step yet (the first view of an object is still open)
        if stepped:
            self.last_lost = bool(result.pose.lost)
            self.lost += int(self.last_lost)
        self.publish(result.step, result.pose, stamp, result.step_index, moved=stepped)
        self.poses.tick(max(0.0, (rospy.Time.now() - stamp).to_sec()))

    # ------------------------------------------------------------- outputs
    def publish(self, step, pose, stamp, step_index: int, moved: bool = True):
        from std_msgs.msg import String

        from semloc.ros import convert

        world = self.pipeline.world
        fid = self.frame
        ids = {"node": world.node_ids, "supernode": world.supernode_ids}
        probs = {("node", False): step.node, ("node", True): step.node_g,
                 ("supernode", False): step.supernode, ("supernode", True): step.supernode_g}
        for key, pub in self.pubs.items():
            pub.publish(convert.distribution_msg(key[0], key[1], ids[key[0]], probs[key], stamp, fid))
        self.pub_pose.publish(convert.pose_msg(pose, stamp, fid, step_index))
        room, node = str(pose.supernode_id), str(pose.node_id)
        if room != self.last_room:
            self.pub_room.publish(String(room))
            self.last_room = room
        if node != self.last_node:
            self.pub_node.publish(String(node))
            self.last_node = node
        if self.pub_metric is not None and pose.position is not None:
            self.pub_metric.publish(convert.pose_cov_msg(pose, stamp, fid))
            if moved:
                self.markers_state = (step.node_g, step.supernode_g, [world.scenes[k] if k >= 0 else None
                                                                      for k in step.label_index])
                self.markers_due = True
                self._update_tf(pose, stamp)

    def _publish_belief(self):
        """After a reset: the prior as distributions, pose and markers (step -1), stamped now."""
        import rospy

        step, pose = self.pipeline.belief()
        self.publish(step, pose, rospy.Time.now(), -1)  # map -> odom follows the new belief, as AMCL's

    # tf: map -> odom = T(map -> base at the step) · T(odom -> base at the step's stamp)^-1
    def _update_tf(self, pose, stamp):
        import rospy
        import tf2_ros

        from semloc.ros import convert
        from semloc.ros.frames import map_to_odom

        if self.tf_pub is None:
            return
        odom, base = self.p["odom_frame_id"], self.p["base_frame_id"]
        try:
            try:
                tr = self.tf_buffer.lookup_transform(odom, base, stamp, rospy.Duration(self.p["transform_tolerance"]))
            except tf2_ros.ExtrapolationException:  # odometry not (yet) at this stamp: its latest
                tr = self.tf_buffer.lookup_transform(odom, base, rospy.Time(0))
                if abs((tr.header.stamp - stamp).to_sec()) > self.p["odom_max_age"]:
                    raise tf2_ros.ExtrapolationException(
                        f"{odom} → {base} is {abs((tr.header.stamp - stamp).to_sec()):.2f} s from the step")
        except (tf2_ros.LookupException, tf2_ros.ConnectivityException, tf2_ros.ExtrapolationException) as exc:
            self.tf_state = f"no {odom} → {base} at the step: {str(exc).splitlines()[0][:200]}"
            rospy.logwarn_throttle(10.0, f"localization_node: no map → odom: {self.tf_state}")
            return
        self.tf_last = map_to_odom(pose.position[0], pose.position[1], pose.yaw, convert.matrix_from_transform(tr))
        self.tf_state = "ok"
        self._send_tf()

    def _send_tf(self):
        import rospy

        from semloc.ros import convert

        T = self.tf_last
        if T is None:
            return
        stamp = rospy.Time.now() + rospy.Duration(self.p["transform_tolerance"])
        self.tf_pub.sendTransform(convert.transform_msg(T, self.frame, self.p["odom_frame_id"], stamp))

    def _republish_tf(self, _event):
        try:
            self._send_tf()
        except Exception:  # shutting down
            pass

    def _markers_tick(self, _event):
        import rospy

        from semloc.ros.markers import graph_markers

        if not self.markers_due:
            return
        self.markers_due = False
        state = getattr(self, "markers_state", None)
        if state is None:
            with self.lock:
                step, _ = self.pipeline.belief()
            state = (step.node_g, step.supernode_g, [None] * self.pipeline.world.M)
        try:
            self.pub_markers.publish(graph_markers(self.pipeline.world, self.outlines, state[0], state[1], state[2],
                                                   self.frame, rospy.Time.now()))
        except Exception:  # shutting down
            pass

    # ------------------------------------------------------------ diagnostics
    def diag_filter(self, stat):
        stat.add("frames", str(self.frames))
        stat.add("steps", str(self.pipeline.steps))
        stat.add("lost steps", str(self.lost))
        stat.add("bad messages", str(self.bad.count))
        for reason, n in self.bad.counts().items():
            if n:
                stat.add(f"dropped: {reason}", str(n))
        stat.add("input rate (Hz)", f"{self.inputs.rate():.2f}")
        rate_status(stat, self.poses, "pose")
        if self.last_lost:
            stat.summary(Diagnostics.WARN, "lost: the last step was refused and the filter reset to uniform")
        elif self.poses.total == 0:
            stat.summary(Diagnostics.OK, f"waiting for detections on {self.sub_det.resolved_name}")
        elif self.poses.idle() > 5.0:
            stat.summary(Diagnostics.WARN, f"no pose for {self.poses.idle():.0f} s")

    def diag_scene(self, stat):
        n, ok = len(self.scene_ok), sum(self.scene_ok)
        conf = list(self.scene_p0)
        stat.add("scene estimates in the window", str(len(conf)))
        if conf:
            stat.add("mean max P0", f"{sum(conf) / len(conf):.3f}")
        if n:
            stat.add("P0 accuracy against ground truth", f"{ok / n:.3f} ({ok}/{n})")
        if not conf:
            stat.summary(Diagnostics.OK, "no scene estimates (steps run without scene evidence)")
        elif n >= min(20, self.scene_ok.maxlen) and ok / n < self.p["scene_warn_accuracy"]:
            stat.summary(Diagnostics.WARN, f"scene accuracy {ok / n:.2f} against the ground truth, below "
                                           f"{self.p['scene_warn_accuracy']:.2f}")
        elif not n and sum(conf) / len(conf) < self.p["scene_warn_confidence"]:
            stat.summary(Diagnostics.WARN, f"scene confidence {sum(conf) / len(conf):.2f} (mean max P0), below "
                                           f"{self.p['scene_warn_confidence']:.2f}")
        else:
            stat.summary(Diagnostics.OK, f"accuracy {ok / n:.2f}" if n else f"confidence {sum(conf) / len(conf):.2f}")

    def diag_tf(self, stat):
        stat.add("frames", f"{self.frame} → {self.p['odom_frame_id']} → {self.p['base_frame_id']}")
        stat.add("state", self.tf_state)
        level = Diagnostics.OK if self.tf_state in ("ok", "disabled", "the map has no node positions") or \
            self.tf_state.startswith(("waiting", "reset")) else Diagnostics.WARN
        stat.summary(level, f"map → odom: {self.tf_state}")

    # -------------------------------------------------------------- services
    def _reset(self):
        import rospy

        with self.lock:
            self.pipeline.reset()
            self._publish_belief()
        rospy.loginfo("localization_node: reset to global localization (uniform)")

    def srv_reset_empty(self, req):
        from std_srvs.srv import EmptyResponse

        self._reset()
        return EmptyResponse()

    def srv_reset(self, req):
        from std_srvs.srv import TriggerResponse

        self._reset()
        return TriggerResponse(success=True, message=f"uniform over {self.pipeline.world.N} nodes")

    def srv_initial(self, req):
        import rospy

        from semloc.srv import SetInitialNodeResponse

        world = self.pipeline.world
        try:
            node_id = world.node_ids[world.find_node(req.node)]
        except (KeyError, ValueError, IndexError):
            return SetInitialNodeResponse(success=False, message=f"no node {req.node!r} in the map")
        with self.lock:
            self.pipeline.reset(initial_node=node_id)
            self._publish_belief()
        rospy.loginfo(f"localization_node: restarted at node {node_id!r}")
        return SetInitialNodeResponse(success=True, message=f"restarted at node {node_id!r}")

    def srv_save(self, req):
        import rospy

        from semloc.core import save_map
        from semloc.ros.common import resolve_path
        from semloc.srv import SaveMapResponse

        path = resolve_path(req.path) if req.path else (self.p["map_out"] or self.p["map"])
        try:
            with self.lock:
                world = self.pipeline.world_with_labels()
                save_map(world, path)
        except (OSError, ValueError) as exc:
            return SaveMapResponse(success=False, message=f"cannot save the map to {path!r}: {exc}", path=path)
        labels = {str(s.id): s.scene for s in world.supernodes}
        rospy.loginfo(f"localization_node: saved the map to {path} (labels {labels})")
        return SaveMapResponse(success=True, message=f"labels {labels}", path=path)

    def close(self):
        for t in self.timers:
            t.shutdown()
        self.diag.close()


def effective_params(p: dict, pipeline) -> dict:
    """Every parameter as in force: the model's from the pipeline (rosparam, else the map, else
    the table's default), the pipeline's settings, the node's own (resolved paths)."""
    out = dict(p)
    out["global_frame_id"] = p["global_frame_id"] or p["frame_id"] or pipeline.world.frame
    for k, v in pipeline.params.as_dict().items():
        out[k] = v
    for k, v in pipeline.config.as_dict().items():
        out["pipeline/" + k] = v
    return out


def main(argv=None) -> int:
    import rospy

    rospy.init_node("localization_node", argv=argv)
    try:
        p = read_params(PARAMS)
        pipeline = make_pipeline(p)
        if p["initial_node"]:
            world = pipeline.world
            try:
                pipeline.reset(initial_node=world.node_ids[world.find_node(p["initial_node"])])
            except (KeyError, ValueError):
                raise ParamError(f"parameter ~initial_node={p['initial_node']!r}: no such node in {p['map']}") from None
        for k, v in effective_params(p, pipeline).items():  # rosparam get shows what is in force
            rospy.set_param("~" + k, v)
        node = LocalizationNode(p, pipeline)
    except (ParamError, ValueError, OSError) as exc:
        return fatal(f"localization_node: {exc}")
    w = pipeline.world
    rospy.loginfo(f"localization_node: map {p['map']} ({w.N} nodes, {w.M} supernodes"
                  f"{', positions in ' + node.frame if node.metric else ', no positions: no metric pose, tf or markers'}"
                  f"), listening on {rospy.resolve_name('detections')}")
    rospy.spin()
    node.close()
    node.worker.join(timeout=2.0)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
