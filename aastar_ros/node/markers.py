"""RViz markers of a planned path: the tool point's path as a line strip and the robot's links at a few poses."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from geometry_msgs.msg import Point
from visualization_msgs.msg import Marker, MarkerArray

from ..robot.model import RobotModel

PATH_NS = "tool_path"
ROBOT_NS = "robot_at_pose"


def _set_pose(marker: Marker, placement: pin.SE3) -> None:
    x, y, z = (float(v) for v in placement.translation)
    marker.pose.position.x, marker.pose.position.y, marker.pose.position.z = x, y, z
    qx, qy, qz, qw = (float(v) for v in pin.Quaternion(placement.rotation).coeffs())
    marker.pose.orientation.x, marker.pose.orientation.y = qx, qy
    marker.pose.orientation.z, marker.pose.orientation.w = qz, qw


def _shape_marker(geometry, mesh_path: str, mesh_scale) -> Marker | None:
    """Return a marker of the right type and scale for a Coal shape (None for shapes RViz cannot draw)."""
    import coal

    m = Marker()
    if isinstance(geometry, coal.Box):
        m.type = Marker.CUBE
        m.scale.x, m.scale.y, m.scale.z = (float(2 * h) for h in geometry.halfSide)
    elif isinstance(geometry, coal.Cylinder):
        m.type = Marker.CYLINDER
        m.scale.x = m.scale.y = float(2 * geometry.radius)
        m.scale.z = float(2 * geometry.halfLength)
    elif isinstance(geometry, coal.Sphere):
        m.type = Marker.SPHERE
        m.scale.x = m.scale.y = m.scale.z = float(2 * geometry.radius)
    elif isinstance(geometry, coal.Capsule):
        m.type = Marker.CYLINDER   # drawn without its caps
        m.scale.x = m.scale.y = float(2 * geometry.radius)
        m.scale.z = float(2 * geometry.halfLength + 2 * geometry.radius)
    elif mesh_path:
        m.type = Marker.MESH_RESOURCE
        m.mesh_resource = mesh_path if "://" in mesh_path else "file://" + mesh_path
        m.scale.x, m.scale.y, m.scale.z = (float(s) for s in mesh_scale)
    else:
        return None
    return m


def path_markers(robot: RobotModel, positions: np.ndarray, tool_frame: str, frame_id: str, stamp,
                 robot_poses: int = 4) -> MarkerArray:
    """Return the markers of one plan, led by a DELETEALL so the previous plan's markers disappear.

    positions: (n, dof) configurations along the trajectory [rad]. The tool frame's origin is drawn through every
    one of them; the robot's collision shapes at `robot_poses` configurations evenly spaced along them (start and
    goal included), fading from the start to the goal.
    """
    model, data = robot.model, robot.model.createData()
    geom = robot.geometry
    gdata = pin.GeometryData(geom)
    fid = model.getFrameId(tool_frame)
    clear = Marker()
    clear.header.frame_id, clear.header.stamp = frame_id, stamp
    clear.action = Marker.DELETEALL
    markers = [clear]

    line = Marker()
    line.header.frame_id, line.header.stamp = frame_id, stamp
    line.ns, line.id, line.type, line.action = PATH_NS, 0, Marker.LINE_STRIP, Marker.ADD
    line.pose.orientation.w = 1.0
    line.scale.x = 0.01   # line width [m]
    line.color.r, line.color.g, line.color.b, line.color.a = 0.1, 0.8, 0.2, 1.0
    points = []
    for q in positions:
        pin.framesForwardKinematics(model, data, q)
        x, y, z = (float(v) for v in data.oMf[fid].translation)
        points.append(Point(x=x, y=y, z=z))
    line.points = points
    markers.append(line)

    count = min(max(robot_poses, 0), len(positions))
    picks = np.unique(np.linspace(0, len(positions) - 1, count).round().astype(int)) if count else []
    serial = 0
    for k, index in enumerate(picks):
        pin.forwardKinematics(model, data, positions[index])
        pin.updateGeometryPlacements(model, data, geom, gdata)
        share = k / max(1, len(picks) - 1)
        for g, go in enumerate(geom.geometryObjects):
            m = _shape_marker(go.geometry, go.meshPath, go.meshScale)
            if m is None:
                continue
            m.header.frame_id, m.header.stamp = frame_id, stamp
            m.ns, m.id, m.action = ROBOT_NS, serial, Marker.ADD
            m.text = f"{robot.link_of(g)} at point {int(index)}"
            serial += 1
            _set_pose(m, gdata.oMg[g])
            m.color.r, m.color.g, m.color.b = 0.9 * share + 0.1, 0.4, 0.9 * (1 - share) + 0.1
            m.color.a = 0.35
            markers.append(m)
    return MarkerArray(markers=markers)
