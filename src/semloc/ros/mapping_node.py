"""mapping_node: build the map while the robot is driven (docs/mapping.md "Mapping live").

Subscribes

    detections        semloc/DetectionArray   recognition_node's (with 3-D positions from depth)
    odom              nav_msgs/Odometry       the pose (x, y, yaw) of each frame
    /semloc/room_mark semloc/RoomMark         room marks (semloc teleop's m key through zenoh_bridge,
                                              ``~mark_room``, rostopic pub)
    camera/depth/image_raw, camera/depth/camera_info   raw depth images and their intrinsics (with
                                              ``~mapping/walls``, the default: the walls' direction of each
                                              detections message's image, docs/model.md §16 "Wall headings")
    camera/rgb/image_raw                       colour images (with ``~mapping/wall_vanishing``, the default:
                                              where depth sees no wall, the image's vanishing points)

and feeds every detections message, with the odometry pose of its stamp, to
:class:`semloc.mapping.MapBuilder` (docs/model.md §16: views located from depth
and odometry, associated into nodes; edges, bearings and rooms). Every
``~publish_period`` seconds, when it changed, the map so far is published
latched on ``~map`` (std_msgs/String, the map file's YAML: what zenoh_bridge
serves to ``semloc monitor``) and ``~markers`` (RViz). ``save_map``
(semloc/SaveMap) writes it atomically (the view still open included);
``~mark_room`` (semloc/MarkRoom) marks the room. Nothing here computes the map:
that is :mod:`semloc.mapping`; the parameters of the builder (``~mapping/NAME``)
and of the view segmentation (``~pipeline/NAME``, all but ``min_view_frames`` and ``min_view_s``: map building
has its own, ``~mapping/min_view_frames``; and but ``scene_context``: map building reads no scene posterior) come
from their tables.
"""
from __future__ import annotations

import collections

import copy
import sys
import threading

from semloc.ros.common import (COMMON_INTERFACE, BadMessages, Diagnostics, Iface, OdomBuffer, Param, ParamError,
                               RateMeter, diagnostics_param, fatal, rate_status, read_params, table_params)
from semloc.ros.pipeline_setup import CONFIG_PARAMS, config_of
from semloc.ros.room_marks import RoomMarkPublisher

try:  # the builder's settings table (semloc.mapping, above the pipeline)
    from semloc.mapping.builder import OWN_VIEW_MINIMUM, SCENE_ONLY, MappingConfig
except ImportError:  # pragma: no cover - a checkout without semloc.mapping
    MappingConfig, OWN_VIEW_MINIMUM, SCENE_ONLY = None, (), ()

PARAMS = [
    Param("template", "", str, "a map file whose object classes and scene names the built map uses (required; "
                               "recognition_node reads the same file for its vocabulary)", path=True),
    Param("map_out", "", str, "where save_map writes when its request has no path", path=True),
    Param("name", "", str, "the built map's name (default: none)"),
    Param("models", "", str, "directory of trained recognizers whose co-occurrence gives each node's room "
                             "context (~mapping/context; default: the models shipped with semloc, as "
                             "recognition_node's ~models)", path=True),
    Param("door_class", "door", str, "the object class of doors (door nodes split rooms where no mark is given)"),
    Param("publish_period", 1.0, float, "seconds between two publications of the map so far (~map, ~markers), "
                                        "when it changed"),
    Param("odom_max_age", 0.5, float, "a frame takes the odometry nearest its stamp within this (s); "
                                      "none that near: the frame has no pose and locates nothing"),
    diagnostics_param(),
] + (table_params(MappingConfig, prefix="mapping/", inherit=False) if MappingConfig is not None else []) \
  + [q for q in CONFIG_PARAMS  # not the view minimum (map building's own: ~mapping/min_view_frames), nor scene_context
     if q.name.removeprefix("pipeline/") not in OWN_VIEW_MINIMUM + SCENE_ONLY]

INTERFACE = COMMON_INTERFACE + [
    Iface("sub", "detections", "semloc/DetectionArray", "the image's detections with their 3-D positions"),
    Iface("sub", "odom", "nav_msgs/Odometry", "the robot's pose for each frame (x, y, yaw)"),
    Iface("sub", "/semloc/room_mark", "semloc/RoomMark", "room marks: the room of the views from its stamp on"),
    Iface("sub", "camera/depth/image_raw", "sensor_msgs/Image",
          "raw depth images (16UC1 mm / 32FC1 m) with the detections' stamps: the walls' direction "
          "(docs/model.md §16 \"Wall headings\")", "~mapping/walls"),
    Iface("sub", "camera/depth/camera_info", "sensor_msgs/CameraInfo", "the depth images' intrinsics",
          "~mapping/walls"),
    Iface("sub", "camera/rgb/image_raw", "sensor_msgs/Image",
          "colour images (rgb8/bgr8/mono8) with the detections' stamps: where depth sees no wall, the walls' "
          "direction from the image's vanishing points (docs/model.md §16 \"Wall headings\")",
          "~mapping/wall_vanishing"),
    Iface("pub", "/semloc/room_mark", "semloc/RoomMark", "the marks of ~mark_room, stamped now (latched)"),
    Iface("pub", "~map", "std_msgs/String", "the map so far, as the map file's YAML (latched; zenoh_bridge "
          "serves it to semloc monitor)"),
    Iface("pub", "~markers", "visualization_msgs/MarkerArray", "the map so far for RViz (latched)"),
    Iface("srv", "save_map", "semloc/SaveMap", "write the map so far (atomically)"),
    Iface("srv", "~mark_room", "semloc/MarkRoom", "mark the room the robot is in now (published on "
          "/semloc/room_mark; a scene outside the template's is refused)"),
]


def mapping_config_of(p: dict):
    """The builder's settings from ``~mapping/NAME``."""
    return MappingConfig().updated({k: p["mapping/" + k] for k in MappingConfig.names()
                                    if p.get("mapping/" + k) is not None})


def room_context(models: str, objects, scenes):
    """The co-occurrence matrix of ``models`` (empty: the shipped models) over the template's vocabulary, for
    §16 "Room context" (a class or scene the models lack: no context for it); ParamError naming ``~models``
    when it cannot be read."""
    from semloc.perception import PerceptionError
    from semloc.perception.recognizer import load_cooccurrence

    try:
        return load_cooccurrence(models or None, objects, scenes)
    except PerceptionError as exc:
        raise ParamError(f"parameter ~models={models!r} (room context, ~mapping/context): {exc}") from None


class MappingNode:
    def __init__(self, p: dict, objects, scenes):
        import rospy
        from nav_msgs.msg import Odometry
        from std_msgs.msg import String
        from visualization_msgs.msg import MarkerArray

        from semloc.drivers.marks import MARK_TOPIC
        from semloc.mapping import MapBuilder
        from semloc.mapping.tour import default_mount
        from semloc.msg import DetectionArray, RoomMark
        from semloc.srv import SaveMap

        for name in ("publish_period", "odom_max_age"):
            if not p[name] > 0:
                raise ParamError(f"parameter ~{name}={p[name]!r} must be > 0")
        self.p = p
        self.objects, self.scenes = list(objects), list(scenes)
        cfg = mapping_config_of(p)
        cm = room_context(p["models"], self.objects, self.scenes) if cfg.context else None
        self.builder = MapBuilder(self.objects, self.scenes, cfg, pipeline=config_of(p),
                                  mount=default_mount(), door_class=p["door_class"], cooccurrence=cm)
        self.lock = threading.RLock()  # the builder: callbacks vs the publishing timer and the services
        self.bad = BadMessages()
        self.odom = OdomBuffer(2000)  # (x, y, yaw) by stamp
        self.frames = RateMeter()
        self.marks_seen = 0
        self.changed = False
        self.published_views = -1
        self.last_world = None
        self.last_error = None
        self.saved = None
        self.pub_map = rospy.Publisher("~map", String, queue_size=1, latch=True)
        self.pub_markers = rospy.Publisher("~markers", MarkerArray, queue_size=1, latch=True)
        self.marks = RoomMarkPublisher("~mark_room", check=self.check_mark)
        self.sub_det = rospy.Subscriber("detections", DetectionArray, self.on_detections, queue_size=100)
        self.sub_odom = rospy.Subscriber("odom", Odometry, self.on_odom, queue_size=200)
        self.sub_mark = rospy.Subscriber(MARK_TOPIC, RoomMark, self.on_mark, queue_size=50)
        # wall headings (§16): the depth image of each detections message, by stamp
        self.depths: "collections.OrderedDict[int, object]" = collections.OrderedDict()
        self.colors: "collections.OrderedDict[int, object]" = collections.OrderedDict()
        self.info = None
        self.sub_depth = self.sub_info = self.sub_color = None
        if self.builder.cfg.walls:
            from sensor_msgs.msg import CameraInfo, Image

            self.sub_depth = rospy.Subscriber("camera/depth/image_raw", Image, self.on_depth, queue_size=5,
                                              buff_size=2 ** 24)
            self.sub_info = rospy.Subscriber("camera/depth/camera_info", CameraInfo, self.on_info, queue_size=5)
            if self.builder.cfg.wall_vanishing:
                self.sub_color = rospy.Subscriber("camera/rgb/image_raw", Image, self.on_color, queue_size=5,
                                                  buff_size=2 ** 24)
        self.srv_save = rospy.Service("save_map", SaveMap, self.on_save)
        self.diag = Diagnostics(f"semloc mapping {p['name'] or ''}".strip())
        self.diag.add("mapping", self.diag_mapping)
        self.timer = rospy.Timer(rospy.Duration(p["publish_period"]), self.publish_map)

    # ------------------------------------------------------------ inputs
    def on_odom(self, msg):
        from semloc.ros import convert

        self.bad.watch(self.sub_odom.name, msg)
        try:
            pose = convert.odometry_pose(msg)
            stamp = convert.stamp_to_ns(msg.header.stamp)
        except convert.BadMessage as exc:
            self.bad.drop(self.sub_odom.name, exc)
            return
        self.odom.add(stamp, (pose.x, pose.y, pose.heading))  # time going back (a replay restarted) clears it

    def on_depth(self, msg):
        self._keep(msg, self.depths, self.sub_depth)

    def on_color(self, msg):
        self._keep(msg, self.colors, self.sub_color)

    def _keep(self, msg, cache, sub) -> None:
        """Keep an image message by stamp (the last 60), decoded only when its detections come."""
        from semloc.ros import convert

        try:
            stamp = convert.stamp_to_ns(msg.header.stamp)
        except convert.BadMessage as exc:
            self.bad.drop(sub.name, exc)
            return
        with self.lock:
            cache[stamp] = msg
            while len(cache) > 60:
                cache.popitem(last=False)

    def on_info(self, msg):
        self.info = msg

    def wall_at(self, stamp_ns: int, dets):
        """(angle, source): the walls' direction (camera frame, rad) in the depth image of ``stamp_ns``, the
        detections' boxes left out, or where it sees none the colour image's vanishing direction
        (semloc.perception.walls.frame_walls); (None, None) without those images, the intrinsics, or walls in
        view."""
        from semloc.drivers import ros_images
        from semloc.perception.walls import frame_walls
        from semloc.ros import convert

        with self.lock:
            msg = self.depths.pop(stamp_ns, None)
            cmsg = self.colors.pop(stamp_ns, None)
        if msg is None or self.info is None:
            return None, None
        try:
            depth = ros_images.decode_depth_image(msg)
            intr = convert.intrinsics_from_msg(self.info, depth.shape[1], depth.shape[0])
        except (ros_images.BadMessage, ValueError) as exc:
            self.bad.drop(self.sub_depth.name, exc)
            return None, None
        color = None
        if cmsg is not None:
            try:
                color = ros_images.decode_color_image(cmsg)
            except (ros_images.BadMessage, ValueError) as exc:
                self.bad.drop(self.sub_color.name, exc)
        return frame_walls(depth, intr, dets, color, self.builder.cfg.wall_vanishing)

    def pose_at(self, stamp_ns: int):
        """The odometry pose nearest ``stamp_ns`` within ~odom_max_age, else None."""
        return self.odom.nearest(stamp_ns, self.p["odom_max_age"])

    def on_detections(self, msg):
        from semloc.mapping import MappingError
        from semloc.ros import convert

        topic = self.sub_det.name
        self.bad.watch(topic, msg)
        try:
            dets = convert.detections_from_msg(msg, self.objects, "ignore")
            stamp = convert.stamp_to_ns(msg.header.stamp)
        except convert.BadMessage as exc:
            self.bad.drop(topic, exc)
            return
        pose = self.pose_at(stamp)
        with self.lock:  # ~mapping/max_rate_hz: a frame the builder will skip needs no wall measurement
            takes = self.builder.takes(stamp * 1e-9)
        measure = takes and self.sub_depth is not None and pose is not None
        wall, source = self.wall_at(stamp, dets) if measure else (None, None)
        try:
            with self.lock:
                views = self.builder.add_frame(stamp * 1e-9, dets, pose, int(msg.header.seq), wall=wall,
                                               wall_source=source or "depth")
                if views:
                    self.changed = True
        except MappingError as exc:
            self.last_error = str(exc)
            self.bad.drop(topic, exc)
            return
        self.frames.tick()

    def check_mark(self, room: str, scene) -> None:
        """~mark_room refuses a scene outside the template's vocabulary (ValueError, shown in the reply)."""
        if scene and scene not in self.scenes:
            raise ValueError(f"scene {scene!r} is not one of the map's scenes ({', '.join(self.scenes)})")

    def on_mark(self, msg):
        import rospy

        from semloc.drivers.marks import RoomMark
        from semloc.mapping import MappingError

        stamp = msg.header.stamp if (msg.header.stamp.secs or msg.header.stamp.nsecs) else rospy.Time.now()
        room, scene = str(msg.room).strip(), str(msg.scene).strip() or None
        mark = RoomMark(stamp.to_sec(), None, room, None if not room else scene, f"{self.sub_mark.name}")
        try:
            with self.lock:
                self.builder.add_mark(mark)
                self.changed = True
        except MappingError as exc:
            self.bad.drop(self.sub_mark.name, exc)
            return
        self.marks_seen += 1
        rospy.loginfo(f"mapping_node: room {room!r} from {mark.t_start:.3f} s" if room else
                      f"mapping_node: no room from {mark.t_start:.3f} s")

    # ------------------------------------------------------------ outputs
    def world(self, include_open: bool = False):
        """The map so far (None while nothing has been located); ``include_open``: with the view still open."""
        from semloc.mapping import MappingError

        with self.lock:
            b = self.builder
            if include_open:
                b = copy.deepcopy(b)
                b.flush()
            try:
                return b.world(self.p["name"] or None)
            except MappingError as exc:
                self.last_error = str(exc)
                return None

    def publish_map(self, _event=None) -> None:
        import rospy
        from std_msgs.msg import String

        from semloc.core.maps import dump_map
        from semloc.core.pose import room_outlines
        from semloc.ros.markers import graph_markers

        with self.lock:
            if not self.changed:
                return
            self.changed = False
        world = self.world()
        if world is None:
            return
        self.last_world = world
        try:
            self.pub_map.publish(String(data=dump_map(world)))
            outlines = room_outlines(world)
            if outlines is not None:
                import numpy as np

                self.pub_markers.publish(graph_markers(world, outlines, np.zeros(world.N), np.zeros(world.M),
                                                       [s.scene for s in world.supernodes], world.frame,
                                                       rospy.Time.now()))
        except Exception as exc:  # shutting down (publishers closed), never the builder's state
            rospy.logdebug(f"mapping_node: map not published: {exc}")

    def on_save(self, req):
        import rospy

        from semloc.core import save_map
        from semloc.ros.common import resolve_path
        from semloc.srv import SaveMapResponse

        path = resolve_path(req.path) if req.path else self.p["map_out"]
        if not path:
            return SaveMapResponse(success=False, message="no path: give one in the request or set ~map_out",
                                   path="")
        world = self.world(include_open=True)
        if world is None:
            return SaveMapResponse(success=False, message=f"no map yet: {self.last_error}", path=path)
        try:
            save_map(world, path)
        except (OSError, ValueError) as exc:
            return SaveMapResponse(success=False, message=f"cannot save the map to {path!r}: {exc}", path=path)
        rooms = {s.id: s.scene for s in world.supernodes}
        text = f"{world.N} nodes, {len(world.edges)} edges, rooms {rooms}"
        self.saved = (path, text)
        rospy.loginfo(f"mapping_node: saved the map to {path}: {text}")
        return SaveMapResponse(success=True, message=text, path=path)

    def diag_mapping(self, stat):
        with self.lock:
            s = dict(self.builder.counts)
            instances = len(self.builder.instances)
            beside = self.builder.nodes_seen_beside  # §16 "Seen beside": of the map last made
            scale = self.builder.scales().get(self.builder.tour)
        for k in ("frames", "frames_no_pose", "views", "views_unlocated", "detections_located"):
            stat.add(k.replace("_", " "), str(s.get(k, 0)))
        stat.add("instances", str(instances))
        stat.add("room marks", str(self.marks_seen))
        # docs/model.md §16 "Odometry scale": what the pose graph divides this tour's odometry by
        if scale is None:
            stat.add("odometry scale", "not measured yet (no object tracked while driving)")
        elif scale["applied"]:
            stat.add("odometry scale", f"{scale['scale']:.4f} (from depth, {scale['runs']} runs)")
        else:
            stat.add("odometry scale", f"1 (estimate {scale['estimate']:.4f} from {scale['runs']} runs not "
                                       f"trusted yet: too little motion or beyond scale_max)")
        # docs/model.md §16 "Wall headings": frames whose depth gave the walls' direction
        stat.add("wall headings", f"{s.get('frames_with_walls', 0)} frames" if self.builder.cfg.walls else "off")
        # ... of which the colour image's vanishing points gave (where depth saw no wall)
        stat.add("wall headings from vanishing points",
                 f"{s.get('frames_with_vanishing_walls', 0)} frames" if self.builder.cfg.walls
                 and self.builder.cfg.wall_vanishing else "off")
        # ... and the wall odometry's current estimate of the odometry's heading error (§16 "Wall odometry")
        cfg, wo = self.builder.cfg, self.builder.wall_odom.get(self.builder.tour)
        if not (cfg.walls and cfg.wall_odometry):
            stat.add("wall odometry", "off")
        elif wo is None or wo.axis is None:
            stat.add("wall odometry", "no walls seen yet")
        else:
            stat.add("wall odometry", f"heading error {wo.error:+.3f} rad ({wo.used} frames used, "
                                      f"{wo.relocks} relocks)")
        w = self.last_world
        stat.add("nodes", str(0 if w is None else w.N))
        # ... of which kept only by the frames that saw them beside another object (§16 "Seen beside")
        stat.add("nodes seen beside", str(beside) if cfg.beside else "off")
        # short views pooled into one (a detector flipping between two classes on one object: §16 "Flicker")
        stat.add("views pooled", str(s.get("views_pooled", 0)) if cfg.flicker else "off")
        # ... and short views joined to the stop they continue (§16 "Flicker")
        stat.add("views joined", str(s.get("views_short_joined", 0)) if cfg.flicker else "off")
        # ... and nodes whose class their room's other objects changed (§16 "Room context")
        stat.add("nodes relabelled by context", str(s.get("nodes_context_relabelled", 0)) if cfg.context else "off")
        # ... and nodes read as a door the robot never drove through, given another class (§16 "Doors are passages")
        stat.add("doors not driven through", str(s.get("doors_not_passed", 0)) if cfg.door_passage else "off")
        stat.add("doors relabelled", str(s.get("nodes_passage_relabelled", 0)) if cfg.door_passage else "off")
        stat.add("rooms", str(0 if w is None else w.M))
        stat.add("bad messages", str(self.bad.total))
        if self.saved:
            stat.add("saved", f"{self.saved[0]}: {self.saved[1]}")
        rate_status(stat, self.frames, "frames")
        if s.get("frames") and s.get("frames_no_pose") == s.get("frames"):
            stat.summary(Diagnostics.WARN, "no odometry for any frame: nothing can be located (is odom published?)")
        elif self.frames.total == 0:
            stat.summary(Diagnostics.OK, "waiting for detections")

    def close(self):
        self.timer.shutdown()
        self.bad.close()
        self.diag.close()


def main(argv=None) -> int:
    import rospy

    rospy.init_node("mapping_node", argv=argv)
    try:
        if MappingConfig is None:
            raise ParamError("semloc.mapping is not installed: this semloc cannot build maps")
        p = read_params(PARAMS)
        if not p["template"]:
            raise ParamError("parameter ~template is required (a map file giving the object classes and scenes, "
                             "e.g. worlds/<name>.yaml)")
        from semloc.core import MapError
        from semloc.mapping import MappingError
        from semloc.mapping.tour import vocabulary

        try:
            objects, scenes = vocabulary(template=p["template"])
        except FileNotFoundError:
            raise ParamError(f"parameter ~template={p['template']!r}: no such file") from None
        except (MapError, MappingError) as exc:
            raise ParamError(f"parameter ~template={p['template']!r}: {exc}") from None
        node = MappingNode(p, objects, scenes)
    except (ParamError, ValueError, OSError) as exc:
        return fatal(f"mapping_node: {exc}")
    rospy.loginfo(f"mapping_node: building a map of {len(objects)} classes and {len(scenes)} scenes from "
                  f"{rospy.resolve_name('detections')} and {rospy.resolve_name('odom')}")
    rospy.spin()
    node.close()
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
