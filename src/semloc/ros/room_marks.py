"""Room marks on the robot (docs/mapping.md "Room marks"): the ``semloc/RoomMark`` publisher on
``/semloc/room_mark`` and the ``semloc/MarkRoom`` service that zenoh_bridge and mapping_node share.
Nothing is computed here: a mark is a name and a stamp."""
from __future__ import annotations

import threading


class RoomMarkPublisher:
    """Publishes room marks (``semloc/RoomMark``) on :data:`MARK_TOPIC`, stamped now, and serves
    ``semloc/MarkRoom`` at ``service`` (the mapping node shares it): a bad name is refused in the reply.
    ``check(room, scene)``: raises ValueError for a mark the node cannot use (the mapping node: a scene
    outside its vocabulary), refused in the reply too."""

    def __init__(self, service: str = "~mark_room", check=None):
        import rospy

        from semloc.drivers.marks import MARK_TOPIC
        from semloc.msg import RoomMark
        from semloc.srv import MarkRoom

        self.check = check
        self.count = 0
        self.last: "tuple | None" = None
        self._lock = threading.Lock()
        self.pub = rospy.Publisher(MARK_TOPIC, RoomMark, queue_size=20, latch=True)  # a late subscriber: the mark in force
        self.srv = rospy.Service(service, MarkRoom, self.on_service) if service else None

    def publish(self, room: str, scene=None) -> "object":
        """Publish one mark now; returns the message (ValueError for a bad name: see wire.check_mark_name)."""
        import rospy

        from semloc.bridge.wire import check_mark_name
        from semloc.msg import RoomMark

        room, scene = check_mark_name((room or "").strip()), check_mark_name((scene or "").strip(), "scene")
        if not room and scene:
            raise ValueError("a mark that ends the current room (empty room) has no scene")
        if self.check is not None:
            self.check(room, scene or None)
        msg = RoomMark(room=room, scene=scene)
        msg.header.stamp = rospy.Time.now()
        with self._lock:
            self.pub.publish(msg)
            self.count += 1
            self.last = (room, scene or None)
        rospy.loginfo(f"room mark: {room!r}" + (f" (scene {scene!r})" if scene else "") if room else
                      "room mark: the current room ends")
        return msg

    def on_service(self, req):
        from semloc.srv import MarkRoomResponse

        try:
            msg = self.publish(req.room, req.scene)
        except ValueError as exc:
            return MarkRoomResponse(success=False, message=str(exc))
        what = f"room {msg.room!r}" + (f", scene {msg.scene!r}" if msg.scene else "") if msg.room else "end of room"
        return MarkRoomResponse(success=True, message=f"{what} marked at {msg.header.stamp.to_sec():.3f} s")
