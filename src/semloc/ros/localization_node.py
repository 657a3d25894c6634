"""localization_node: detections, scene estimates and odometry to the semantic pose.

Subscribes

    detections   semloc/DetectionArray   from recognition_node or any detector
    scene        semloc/SceneEstimate    optional; paired with detections by stamp
    odom         nav_msgs/Odometry       optional; its heading feeds the GUC

and for each detections message runs one step of
``semloc.pipeline.Pipeline.localize``, publishing (stamped like the detections)

    node_distribution            semloc/Distribution  P(s)
    node_distribution_semantic   semloc/Distribution  P(s^G)
    supernode_distribution       semloc/Distribution  P(S)
    supernode_distribution_semantic semloc/Distribution P(S^G)
    semantic_pose                semloc/SemanticPose
    current_room                 std_msgs/String (latched) MAP supernode id, on change
    current_node                 std_msgs/String (latched) MAP node id, on change

Services: ``global_localization`` (std_srvs/Trigger: reset to uniform),
``set_initial_node`` (semloc/SetInitialNode), ``save_map`` (semloc/SaveMap:
the map with the scene labels learned so far).

A detections message waits at most ``~sync_timeout`` seconds for the scene
estimate of its stamp when some node publishes ``scene``; without a scene
publisher (bring your own detector) every step runs without scene evidence.
"""
from __future__ import annotations

import collections
import queue
import sys
import threading
import time

from semloc.ros.common import BadMessages, Param, ParamError, fatal, read_params
from semloc.ros.pipeline_setup import CONFIG_PARAMS, PIPELINE_PARAMS, make_pipeline

PARAMS = PIPELINE_PARAMS + CONFIG_PARAMS + [
    Param("initial_node", "", str, "start concentrated on this node id (default: uniform, global localization)"),
    Param("map_out", "", str, "where save_map writes when its request has no path (default: ~map itself)"),
    Param("frame_id", "map", str, "frame_id of the distributions and the semantic pose"),
    Param("sync_timeout", 0.25, float, "seconds a detections message waits for the scene estimate of its stamp"),
    Param("odom_max_age", 1.0, float, "odometry older than this (s) before a detection gives no heading"),
    Param("unknown_class", "drop", str, '"drop": a detection of a class not in the map makes the message bad; '
                                         '"ignore": skip that detection'),
]

_TOPICS = {("node", False): "node_distribution", ("node", True): "node_distribution_semantic",
           ("supernode", False): "supernode_distribution", ("supernode", True): "supernode_distribution_semantic"}


class LocalizationNode:
    def __init__(self, p: dict, pipeline):
        import rospy
        from nav_msgs.msg import Odometry
        from std_msgs.msg import String
        from std_srvs.srv import Trigger

        from semloc.msg import DetectionArray, Distribution, SceneEstimate, SemanticPose
        from semloc.srv import SaveMap, SetInitialNode

        if p["unknown_class"] not in ("drop", "ignore"):
            raise ParamError(f'parameter ~unknown_class={p["unknown_class"]!r} must be "drop" or "ignore"')
        self.p = p
        self.pipeline = pipeline
        self.lock = threading.RLock()  # the pipeline: worker steps vs service calls
        self.bad = BadMessages()
        self.events: queue.Queue = queue.Queue(maxsize=1000)
        self.scenes = collections.OrderedDict()  # stamp_ns -> SceneEstimate (worker only)
        self.pending = collections.OrderedDict()  # stamp_ns -> (DetectionArray, arrival time)
        self.odom = collections.deque(maxlen=200)  # (stamp_ns, heading)
        self.odom_lock = threading.Lock()
        self.frames = 0
        self.last_room = self.last_node = None
        self.pubs = {k: rospy.Publisher(t, Distribution, queue_size=10) for k, t in _TOPICS.items()}
        self.pub_pose = rospy.Publisher("semantic_pose", SemanticPose, queue_size=10)
        self.pub_room = rospy.Publisher("current_room", String, queue_size=1, latch=True)
        self.pub_node = rospy.Publisher("current_node", String, queue_size=1, latch=True)
        self.sub_scene = rospy.Subscriber("scene", SceneEstimate, lambda m: self._put("scene", m), queue_size=50)
        self.sub_det = rospy.Subscriber("detections", DetectionArray, lambda m: self._put("detections", m),
                                        queue_size=50)
        self.sub_odom = rospy.Subscriber("odom", Odometry, self.on_odom, queue_size=50)
        self.srvs = [
            rospy.Service("global_localization", Trigger, self.srv_reset),
            rospy.Service("set_initial_node", SetInitialNode, self.srv_initial),
            rospy.Service("save_map", SaveMap, self.srv_save),
        ]
        self.worker = threading.Thread(target=self.work, name="localization", daemon=True)
        self.worker.start()

    # ---------------------------------------------------------------- inputs
    def _put(self, kind, msg):
        try:
            self.events.put_nowait((kind, msg, time.monotonic()))
        except queue.Full:
            self.bad.drop(kind, "input queue full (the filter is behind)")

    def on_odom(self, msg):
        from semloc.ros import convert

        try:
            heading = convert.heading_from_odometry(msg)
        except convert.BadMessage as exc:
            self.bad.drop("odom", exc)
            return
        with self.odom_lock:
            self.odom.append((convert.stamp_to_ns(msg.header.stamp), heading))

    def heading_at(self, stamp_ns: int):
        """The newest odometry heading at or before stamp_ns (1 ms slack), if recent enough."""
        with self.odom_lock:
            best = None
            for s, h in self.odom:
                if s <= stamp_ns + 1_000_000:
                    best = (s, h)
        if best is None or stamp_ns - best[0] > self.p["odom_max_age"] * 1e9:
            return None
        return best[1]

    # ---------------------------------------------------------------- worker
    def work(self):
        import rospy

        from semloc.ros.convert import stamp_to_ns

        while not rospy.is_shutdown():
            try:
                kind, msg, arrived = self.events.get(timeout=0.05)
            except queue.Empty:
                kind = None
            if kind == "scene":
                s = stamp_to_ns(msg.header.stamp)
                self.scenes[s] = msg
                while len(self.scenes) > 50:
                    self.scenes.popitem(last=False)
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
                else:
                    self.step(msg, None)
            now = time.monotonic()
            for ps in [ps for ps, (_, t) in self.pending.items() if now - t > self.p["sync_timeout"]]:
                det, _ = self.pending.pop(ps)
                self.step(det, None)

    def step(self, det_msg, scene_msg):
        import rospy

        from semloc.ros import convert

        world = self.pipeline.world
        try:
            detections = convert.detections_from_msg(det_msg, world.objects, self.p["unknown_class"])
        except convert.BadMessage as exc:
            self.bad.drop("detections", exc)
            return
        scene = None
        if scene_msg is not None:
            try:
                scene = convert.scene_from_msg(scene_msg, world.scenes)
            except convert.BadMessage as exc:
                self.bad.drop("scene", exc)  # the step still runs, without scene evidence
        stamp = det_msg.header.stamp
        t_ns = convert.stamp_to_ns(stamp)
        try:
            with self.lock:
                result = self.pipeline.localize(detections, scene, self.heading_at(t_ns), t_ns * 1e-9)
        except (ValueError, KeyError, ArithmeticError) as exc:  # PipelineInputError is a ValueError
            self.bad.drop("detections", f"the pipeline refused the message: {exc}")
            return
        self.frames += 1
        if result.step is None:
            return  # no filter step yet (the first view of an object is still open)
        self.publish(result, stamp)
        if self.frames % 50 == 0:
            rospy.set_param("~stats/frames", self.frames)
            rospy.set_param("~stats/steps", self.pipeline.steps)

    def publish(self, result, stamp):
        from std_msgs.msg import String

        from semloc.ros import convert

        world = self.pipeline.world
        step = result.step
        fid = self.p["frame_id"]
        ids = {"node": world.node_ids, "supernode": world.supernode_ids}
        probs = {("node", False): step.node, ("node", True): step.node_g,
                 ("supernode", False): step.supernode, ("supernode", True): step.supernode_g}
        for key, pub in self.pubs.items():
            pub.publish(convert.distribution_msg(key[0], key[1], ids[key[0]], probs[key], stamp, fid))
        pose = result.pose
        self.pub_pose.publish(convert.pose_msg(pose, stamp, fid, result.step_index))
        room, node = str(pose.supernode_id), str(pose.node_id)
        if room != self.last_room:
            self.pub_room.publish(String(room))
            self.last_room = room
        if node != self.last_node:
            self.pub_node.publish(String(node))
            self.last_node = node

    # -------------------------------------------------------------- services
    def srv_reset(self, req):
        import rospy
        from std_srvs.srv import TriggerResponse

        with self.lock:
            self.pipeline.reset()
        rospy.loginfo("localization_node: reset to global localization (uniform)")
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
        rospy.loginfo(f"localization_node: restarted at node {node_id!r}")
        return SetInitialNodeResponse(success=True, message=f"restarted at node {node_id!r}")

    def srv_save(self, req):
        import rospy

        from semloc.core import save_map
        from semloc.srv import SaveMapResponse

        path = req.path or self.p["map_out"] or self.p["map"]
        try:
            with self.lock:
                world = self.pipeline.world_with_labels()
                save_map(world, path)
        except (OSError, ValueError) as exc:
            return SaveMapResponse(success=False, message=f"cannot save the map to {path!r}: {exc}", path=path)
        labels = {str(s.id): s.scene for s in world.supernodes}
        rospy.loginfo(f"localization_node: saved the map to {path} (labels {labels})")
        return SaveMapResponse(success=True, message=f"labels {labels}", path=path)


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
        node = LocalizationNode(p, pipeline)
    except (ParamError, ValueError, OSError) as exc:
        return fatal(f"localization_node: {exc}")
    w = pipeline.world
    rospy.loginfo(f"localization_node: map {p['map']} ({w.N} nodes, {w.M} supernodes), "
                  f"listening on {rospy.resolve_name('detections')}")
    rospy.spin()
    node.worker.join(timeout=2.0)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
