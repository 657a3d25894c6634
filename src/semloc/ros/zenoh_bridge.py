"""zenoh_bridge: the robot's ROS graph to :class:`semloc.bridge.Bridge` and back.

Subscribes localization_node's outputs (``semantic_pose``, the four
``*_distribution*`` topics, ``scene``), groups them by stamp and hands each
complete step to ``Bridge.publish_result``; teleop commands that the bridge
accepts (already clamped to the base profile, deadman included) go out on
``cmd_vel`` (geometry_msgs/Twist). A room mark of the driver (wire MARK, docs/mapping.md "Room
marks") is published as ``semloc/RoomMark`` on ``/semloc/room_mark``, stamped on arrival, and the
``~mark_room`` service (semloc/MarkRoom) publishes one the same way (for a tour recorded without
the mapping node, whose ``mark_room`` does the same). All the Zenoh logic lives in
:mod:`semloc.bridge`; this node only converts.
"""
from __future__ import annotations

import collections
import sys
import threading

from semloc.ros.common import (Diagnostics, Iface, Param, ParamError, RateMeter, diagnostics_param, fatal, rate_status,
                               read_params)
from semloc.ros.room_marks import RoomMarkPublisher

PARAMS = [
    Param("robot", "", str, "robot name, the Zenoh key chunk semloc/<robot>/... (default: the node's namespace)"),
    Param("config", "", str, "Zenoh configuration file (JSON5; default: a peer, multicast scouting off)"),
    Param("listen", "", str, 'Zenoh endpoints to listen on, comma-separated (e.g. "tcp/0.0.0.0:7447"); overrides ~config'),
    Param("connect", "", str, "Zenoh endpoints to connect to, comma-separated (e.g. a router); overrides ~config"),
    Param("map", "", str, "map file served on semloc/<robot>/map (default: none, ids learned from the topics)",
          path=True),
    Param("base_profile", "", str, "robot base profile YAML with the teleop limits (default: firmware_config/robot/mobe.yaml)",
          path=True),
    diagnostics_param(),
]

INTERFACE = [
    Iface("pub", "/diagnostics", "diagnostic_msgs/DiagnosticArray", "the node's statuses (diagnostic_updater)"),
    Iface("sub", "semantic_pose", "semloc/SemanticPose", "the pose, grouped with the distributions by stamp"),
    Iface("sub", "node_distribution", "semloc/Distribution", "P(s)"),
    Iface("sub", "node_distribution_semantic", "semloc/Distribution", "P(s^G)"),
    Iface("sub", "supernode_distribution", "semloc/Distribution", "P(S)"),
    Iface("sub", "supernode_distribution_semantic", "semloc/Distribution", "P(S^G)"),
    Iface("sub", "scene", "semloc/SceneEstimate", "the scene estimate of the step's image"),
    Iface("pub", "cmd_vel", "geometry_msgs/Twist", "teleop from Zenoh, clamped to the base profile"),
    Iface("pub", "/semloc/room_mark", "semloc/RoomMark", "room marks: the teleop driver's (MARK over Zenoh) and "
          "~mark_room's, stamped on arrival (latched: the mark in force; docs/mapping.md)"),
    Iface("srv", "~mark_room", "semloc/MarkRoom", "mark the room the robot is in now: published on /semloc/room_mark"),
    Iface("sub", "built_map", "std_msgs/String", "a map being built (mapping_node's ~map, YAML): served on "
          "semloc/<robot>/map from then on, a new map_version each time (mapping.launch remaps it)"),
]

_PARTS = {"node": ("node_distribution", False), "node_g": ("node_distribution_semantic", True),
          "supernode": ("supernode_distribution", False), "supernode_g": ("supernode_distribution_semantic", True)}


class ZenohBridgeNode:
    def __init__(self, p: dict, bridge_factory):
        import rospy
        from geometry_msgs.msg import Twist
        from std_msgs.msg import String

        from semloc.msg import Distribution, SceneEstimate, SemanticPose

        self.lock = threading.Lock()
        self.steps = collections.OrderedDict()  # stamp_ns -> {part: msg}
        self.scenes = collections.OrderedDict()
        self.pub_cmd = rospy.Publisher("cmd_vel", Twist, queue_size=5)
        self.marks = RoomMarkPublisher()
        self.bridge = bridge_factory(self.on_cmd_vel, self.marks.publish)
        self.meter = RateMeter()
        self.failures = 0
        self.maps_served = 0
        self.diag = Diagnostics(f"zenoh robot {p.get('robot') or ''}".strip())
        self.diag.add("zenoh bridge", self.diag_bridge)
        self.subs = [rospy.Subscriber("semantic_pose", SemanticPose, self.on_part, callback_args="pose", queue_size=20),
                     rospy.Subscriber("scene", SceneEstimate, self.on_scene, queue_size=20),
                     rospy.Subscriber("built_map", String, self.on_built_map, queue_size=2)]
        for part, (topic, _) in _PARTS.items():
            self.subs.append(rospy.Subscriber(topic, Distribution, self.on_part, callback_args=part, queue_size=20))

    def diag_bridge(self, stat):
        stat.add("publish failures", str(self.failures))
        stat.add("room marks", str(self.marks.count))
        stat.add("maps being built served", str(self.maps_served))
        rate_status(stat, self.meter, "steps to Zenoh")
        if self.failures:
            stat.summary(Diagnostics.WARN, f"{self.failures} Zenoh publications failed")
        elif self.meter.total == 0:
            stat.summary(Diagnostics.OK, "waiting for localization_node's steps")

    def on_built_map(self, msg):
        """The map being built: parsed like a map file (a bad one is logged, the old map kept) and served."""
        import rospy

        from semloc.core.maps import MapError, load_yaml_document, parse_map

        try:
            world = parse_map(load_yaml_document(msg.data, "built_map"), source="built_map")
        except MapError as exc:
            rospy.logwarn_throttle(5.0, f"zenoh_bridge: the map being built is not a map: {exc}")
            return
        version = self.bridge.set_map(world)
        self.maps_served += 1
        rospy.logdebug(f"zenoh_bridge: serving the map being built ({world.N} nodes), version {version}")

    def on_cmd_vel(self, v: float, w: float):
        from geometry_msgs.msg import Twist

        msg = Twist()
        msg.linear.x, msg.angular.z = float(v), float(w)
        self.pub_cmd.publish(msg)

    def on_scene(self, msg):
        from semloc.ros.convert import stamp_to_ns

        with self.lock:
            self.scenes[stamp_to_ns(msg.header.stamp)] = msg
            while len(self.scenes) > 30:
                self.scenes.popitem(last=False)

    def on_part(self, msg, part):
        from semloc.ros.convert import stamp_to_ns

        s = stamp_to_ns(msg.header.stamp)
        with self.lock:
            parts = self.steps.setdefault(s, {})
            parts[part] = msg
            if len(parts) < 1 + len(_PARTS):
                while len(self.steps) > 30:
                    self.steps.popitem(last=False)
                return
            del self.steps[s]
            for old in [o for o in self.steps if o < s]:  # never completed: superseded
                del self.steps[old]
            scene = self.scenes.pop(s, None)
        import rospy

        from semloc.ros.convert import BadMessage, pose_from_msg

        try:
            pose = pose_from_msg(parts["pose"])
        except BadMessage as exc:
            rospy.logwarn_throttle(5.0, f"zenoh_bridge: dropped a bad semantic_pose: {exc}")
            return
        p0 = posterior = None
        if scene is not None and len(scene.posterior):
            p0, posterior = list(scene.p0) or None, list(scene.posterior)
        probs = {k: list(parts[k].probabilities) for k in _PARTS}
        try:
            self.bridge.publish_step(s * 1e-9, pose, probs["node"], probs["node_g"], probs["supernode"],
                                     probs["supernode_g"], p0=p0, scene=posterior)
            self.meter.tick(max(0.0, (rospy.Time.now() - parts["pose"].header.stamp).to_sec()))
        except Exception as exc:  # a Zenoh fault must not take the robot's ROS graph down
            self.failures += 1
            rospy.logwarn_throttle(5.0, f"zenoh_bridge: publish failed: {exc}")


def main(argv=None) -> int:
    import rospy

    rospy.init_node("zenoh_bridge", argv=argv)
    try:
        p = read_params(PARAMS)
        robot = p["robot"] or rospy.get_namespace().strip("/").split("/")[-1] or "robot"
        world = None
        if p["map"]:
            from semloc.core import load_map

            world = load_map(p["map"])
    except (ParamError, ValueError, OSError) as exc:
        return fatal(f"zenoh_bridge: {exc}")

    def factory(on_cmd_vel, on_mark):
        from semloc.bridge import Bridge

        from semloc.bridge import make_config

        def endpoints(text):
            return [e.strip() for e in text.split(",") if e.strip()] or None

        config = make_config(p["config"] or None, listen=endpoints(p["listen"]), connect=endpoints(p["connect"]))
        return Bridge(robot, config=config, world=world, profile=p["base_profile"] or None, on_cmd_vel=on_cmd_vel,
                      on_mark=on_mark)

    try:
        node = ZenohBridgeNode(p, factory)
    except Exception as exc:  # zenoh's own errors carry no common base class
        return fatal(f"zenoh_bridge: cannot open the Zenoh bridge for robot {robot!r}: {exc}")
    rospy.on_shutdown(node.bridge.close)
    rospy.loginfo(f"zenoh_bridge: robot {robot!r} on Zenoh key semloc/{robot}/**")
    rospy.spin()
    node.bridge.close()
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
