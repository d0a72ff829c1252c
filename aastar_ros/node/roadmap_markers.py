"""RViz markers of the roadmap: the tool point of every node, and every edge as a line between tool points."""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Point
from visualization_msgs.msg import Marker, MarkerArray


def roadmap_markers(points: np.ndarray, segments: np.ndarray, frame_id: str, stamp) -> MarkerArray:
    """Return a DELETEALL, the nodes (SPHERE_LIST, ns "roadmap_nodes") and the edges (LINE_LIST, ns "roadmap_edges").

    points: (n, 3) tool-point positions [m]; segments: (m, 2, 3) start and end [m] of each edge's line.
    """
    clear = Marker()
    clear.header.frame_id = frame_id
    clear.header.stamp = stamp
    clear.ns = "roadmap_nodes"
    clear.action = Marker.DELETEALL
    markers = [clear]
    for ns, kind, xyz, scale, rgba in (
            ("roadmap_nodes", Marker.SPHERE_LIST, np.asarray(points).reshape(-1, 3), 0.02, (0.1, 0.5, 0.9, 0.9)),
            ("roadmap_edges", Marker.LINE_LIST, np.asarray(segments).reshape(-1, 3), 0.004, (0.2, 0.8, 0.4, 0.6))):
        if not len(xyz):
            continue
        m = Marker()
        m.header.frame_id = frame_id
        m.header.stamp = stamp
        m.ns = ns
        m.id = 0
        m.type = kind
        m.action = Marker.ADD
        m.pose.orientation.w = 1.0
        m.scale.x = m.scale.y = m.scale.z = scale
        m.color.r, m.color.g, m.color.b, m.color.a = rgba
        m.points = [Point(x=x, y=y, z=z) for x, y, z in xyz.tolist()]
        markers.append(m)
    return MarkerArray(markers=markers)
