# A room mark: "from this stamp on, the robot is in this room" (docs/mapping.md).
# room: the room's id in the map being built (any non-empty name, e.g. "kitchen").
# scene: its scene type (one of the map's scene vocabulary), or "" to leave the
#        label to be learned on first visit.
# A mark holds until the next mark; a mark with an empty room ends the previous one.
Header header
string room
string scene
