"""The map and the posterior as a visualization_msgs/MarkerArray for RViz.

Namespaces (``marker.ns``), ids stable across messages:

    nodes        one marker per node at its position (id = node index), coloured by
                 P(s^G) relative to the most likely node; doors are cubes, objects spheres
    labels       one text per node: "<id> <class>" over "<room>" (id = node index)
    edges        one LINE_LIST of every edge (grey in a room, orange through a door)
    rooms        one closed LINE_STRIP per supernode (its extent, or the hull of its
                 nodes, semloc.core.room_outlines), coloured by P(S^G)
    room_labels  one text per supernode at its outline's centre: "<room> (<scene>) <P(S^G)>"

Nothing here computes the model: the positions, outlines and probabilities
come from the map and the pipeline.
"""
from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

NODE_Z, LABEL_Z, ROOM_LABEL_Z = 0.25, 0.75, 1.2


def heat(v: float) -> tuple:
    """A colour (r, g, b) for v in [0, 1]: dark blue (0) → cyan → yellow → red (1)."""
    v = float(min(max(v, 0.0), 1.0))
    stops = [(0.0, (0.15, 0.2, 0.55)), (0.35, (0.1, 0.7, 0.8)), (0.7, (0.95, 0.85, 0.1)), (1.0, (0.9, 0.1, 0.1))]
    for (a, ca), (b, cb) in zip(stops, stops[1:]):
        if v <= b:
            t = (v - a) / (b - a)
            return tuple(x + t * (y - x) for x, y in zip(ca, cb))
    return stops[-1][1]


def graph_markers(world, outlines: Sequence[np.ndarray], p_nodes: np.ndarray, p_rooms: np.ndarray,
                  labels: Sequence[Optional[str]], frame: str, stamp):
    """The MarkerArray of the map with the posterior (P(s^G), P(S^G), the rooms' scene labels)."""
    from geometry_msgs.msg import Point
    from std_msgs.msg import ColorRGBA
    from visualization_msgs.msg import Marker, MarkerArray

    pos = world.positions()
    out = MarkerArray()

    def marker(ns, mid, mtype):
        m = Marker(ns=ns, id=int(mid), type=mtype, action=Marker.ADD)
        m.header.frame_id, m.header.stamp = frame, stamp
        m.pose.orientation.w = 1.0
        m.frame_locked = True
        return m

    top = float(np.max(p_nodes)) if len(p_nodes) else 0.0
    for i, n in enumerate(world.nodes):
        m = marker("nodes", i, Marker.CUBE if n.kind == "door" else Marker.SPHERE)
        m.pose.position.x, m.pose.position.y, m.pose.position.z = float(pos[i, 0]), float(pos[i, 1]), NODE_Z
        m.scale.x = m.scale.y = m.scale.z = 0.35
        r, g, b = heat(p_nodes[i] / top if top > 0 else 0.0)
        m.color = ColorRGBA(r, g, b, 0.95)
        out.markers.append(m)
        t = marker("labels", i, Marker.TEXT_VIEW_FACING)
        t.pose.position.x, t.pose.position.y, t.pose.position.z = float(pos[i, 0]), float(pos[i, 1]), LABEL_Z
        t.scale.z = 0.3
        t.color = ColorRGBA(0.1, 0.1, 0.1, 1.0)
        t.text = f"{n.id} {n.object}\n{n.supernode}"
        out.markers.append(t)

    e = marker("edges", 0, Marker.LINE_LIST)
    e.scale.x = 0.04
    e.color = ColorRGBA(0.55, 0.55, 0.55, 1.0)  # RViz warns about a transparent marker even with per-point colours
    sup = world.node_supernode
    for edge in world.edges:
        a, b = world.node_index[edge.a], world.node_index[edge.b]
        colour = ColorRGBA(0.55, 0.55, 0.55, 0.9) if sup[a] == sup[b] else ColorRGBA(1.0, 0.55, 0.0, 1.0)
        for k in (a, b):
            e.points.append(Point(float(pos[k, 0]), float(pos[k, 1]), NODE_Z))
            e.colors.append(colour)
    out.markers.append(e)

    top_r = float(np.max(p_rooms)) if len(p_rooms) else 0.0
    for m_i, (s, poly) in enumerate(zip(world.supernodes, outlines)):
        r = marker("rooms", m_i, Marker.LINE_STRIP)
        r.scale.x = 0.06
        cr, cg, cb = heat(p_rooms[m_i] / top_r if top_r > 0 else 0.0)
        r.color = ColorRGBA(cr, cg, cb, 1.0)
        for x, y in list(poly) + [poly[0]]:
            r.points.append(Point(float(x), float(y), 0.02))
        out.markers.append(r)
        c = np.asarray(poly).mean(axis=0)
        t = marker("room_labels", m_i, Marker.TEXT_VIEW_FACING)
        t.pose.position.x, t.pose.position.y, t.pose.position.z = float(c[0]), float(c[1]), ROOM_LABEL_Z
        t.scale.z = 0.4
        t.color = ColorRGBA(0.0, 0.0, 0.0, 1.0)
        scene = labels[m_i] if labels[m_i] else "?"
        t.text = f"{s.id} ({scene}) {float(p_rooms[m_i]):.2f}"
        out.markers.append(t)
    return out
