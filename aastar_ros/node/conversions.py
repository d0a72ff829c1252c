"""Messages to numpy and back, at the node's edge. Errors name the joint, the field or the obstacle."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import numpy as np
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Pose
from sensor_msgs.msg import JointState
from shape_msgs.msg import SolidPrimitive
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

from ..robot.errors import SceneError
from ..robot.scene import Obstacle, Scene


class ConversionError(ValueError):
    """A message cannot be converted: the text says which joint, field or obstacle is at fault."""


# -- joint states ------------------------------------------------------------------------------------------------


def joint_vector(state: JointState, names: Sequence[str], what: str) -> np.ndarray:
    """Return the positions of the planned joints `names` from `state`, in `names` order.

    Joints may come in any order; joints not in `names` are ignored. Missing or duplicate planned joints,
    a position array whose length differs from the names, and NaN or infinite values are refused.
    """
    given = list(state.name)
    positions = list(state.position)
    if len(positions) != len(given):
        raise ConversionError(f"{what}: {len(given)} joint names but {len(positions)} positions "
                              "(one position per name is needed)")
    index: dict[str, int] = {}
    for i, name in enumerate(given):
        if name in names:
            if name in index:
                raise ConversionError(f"{what}: joint {name!r} is given twice (positions {index[name]} and {i})")
            index[name] = i
    missing = [n for n in names if n not in index]
    if missing:
        raise ConversionError(f"{what}: planned joint{'s' if len(missing) > 1 else ''} "
                              f"{', '.join(repr(n) for n in missing)} missing (planned joints: {', '.join(names)})")
    q = np.array([float(positions[index[n]]) for n in names], dtype=float)
    for name, value in zip(names, q):
        if not math.isfinite(value):
            raise ConversionError(f"{what}: joint {name!r} has the non-finite position {value}")
    return q


def joint_state(names: Sequence[str], q: Sequence[float]) -> JointState:
    """Build a JointState of positions q [rad] for `names`."""
    msg = JointState()
    msg.name = list(names)
    msg.position = [float(v) for v in q]
    return msg


# -- trajectories ------------------------------------------------------------------------------------------------


def duration(seconds: float) -> Duration:
    """Return a builtin_interfaces Duration of `seconds` >= 0."""
    nanos = int(round(seconds * 1e9))
    return Duration(sec=nanos // 1_000_000_000, nanosec=nanos % 1_000_000_000)


def trajectory_msg(names: Sequence[str], times, positions, velocities, stamp, frame_id: str) -> JointTrajectory:
    """Build a JointTrajectory from sampled times [s], positions [rad] and velocities [rad/s]."""
    msg = JointTrajectory()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.joint_names = list(names)
    points = []
    for t, p, v in zip(times, positions, velocities):
        point = JointTrajectoryPoint()
        point.positions = [float(x) for x in p]
        point.velocities = [float(x) for x in v]
        point.time_from_start = duration(float(t))
        points.append(point)
    msg.points = points
    return msg


def trajectory_arrays(msg: JointTrajectory):
    """Return (times [s], positions, velocities) of a JointTrajectory as arrays."""
    times = np.array([p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in msg.points])
    positions = np.array([list(p.positions) for p in msg.points], dtype=float)
    velocities = np.array([list(p.velocities) for p in msg.points], dtype=float)
    return times, positions, velocities


# -- poses -------------------------------------------------------------------------------------------------------


def rpy_to_quaternion(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """Return (x, y, z, w) of fixed-axis roll-pitch-yaw [rad] (R = Rz(yaw) Ry(pitch) Rx(roll), as in URDF)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy)


def quaternion_to_rpy(x: float, y: float, z: float, w: float) -> tuple[float, float, float]:
    """Return fixed-axis roll-pitch-yaw [rad] of a quaternion (normalised here; must not be zero)."""
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not (math.isfinite(norm) and norm > 1e-9):
        raise ValueError(f"orientation quaternion ({x}, {y}, {z}, {w}) is zero or not finite")
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def pose_to_se3(pose: Pose):
    """Return a geometry_msgs/Pose as a pinocchio SE3 (metres; the quaternion is normalised, never zero)."""
    import pinocchio as pin

    xyz = np.array([pose.position.x, pose.position.y, pose.position.z], dtype=float)
    if not np.all(np.isfinite(xyz)):
        raise ConversionError(f"position {xyz.tolist()} is not finite")
    o = pose.orientation
    values = (float(o.x), float(o.y), float(o.z), float(o.w))
    norm = math.hypot(*values) if all(math.isfinite(v) for v in values) else math.nan   # hypot: no overflow
    if not (math.isfinite(norm) and norm > 1e-9):
        raise ConversionError(f"orientation quaternion ({o.x}, {o.y}, {o.z}, {o.w}) is zero or not finite")
    x, y, z, w = (v / norm for v in values)
    return pin.SE3(pin.Quaternion(w, x, y, z).toRotationMatrix(), xyz)


# -- obstacles ---------------------------------------------------------------------------------------------------

_PRIMITIVES = {SolidPrimitive.BOX: "BOX", SolidPrimitive.SPHERE: "SPHERE", SolidPrimitive.CYLINDER: "CYLINDER",
               SolidPrimitive.CONE: "CONE", SolidPrimitive.PRISM: "PRISM"}


def obstacle_from_msg(name: str, primitive: SolidPrimitive, pose: Pose) -> Obstacle:
    """Convert one SetObstacles entry (dimensions [m], pose in the base frame) to an Obstacle."""
    label = f"obstacle {name!r}"
    if not name:
        raise ConversionError("an obstacle has an empty name")
    dims = [float(d) for d in primitive.dimensions]
    kind = _PRIMITIVES.get(primitive.type, f"type {primitive.type}")

    def need(count: int, meaning: str):
        if len(dims) != count:
            raise ConversionError(f"{label}: a {kind} needs {count} dimensions ({meaning}), got {len(dims)}")
        for value in dims:
            if not (math.isfinite(value) and value > 0):
                raise ConversionError(f"{label}: {kind} dimensions must be finite and > 0 m, got {dims}")

    if primitive.type == SolidPrimitive.BOX:
        need(3, "x, y, z sizes")
        shape, params = "box", tuple(dims)
    elif primitive.type == SolidPrimitive.SPHERE:
        need(1, "radius")
        shape, params = "sphere", (dims[0],)
    elif primitive.type == SolidPrimitive.CYLINDER:
        need(2, "height, radius")
        shape = "cylinder"
        params = (dims[SolidPrimitive.CYLINDER_RADIUS], dims[SolidPrimitive.CYLINDER_HEIGHT])
    else:
        raise ConversionError(f"{label}: primitive {kind} is not supported (use BOX, SPHERE or CYLINDER)")
    xyz, rpy = _pose_parts(label, pose)
    return Obstacle(name=name, shape=shape, params=params, xyz=xyz, rpy=rpy)


def _pose_parts(label: str, pose: Pose) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    xyz = (float(pose.position.x), float(pose.position.y), float(pose.position.z))
    if not all(math.isfinite(v) for v in xyz):
        raise ConversionError(f"{label}: position {xyz} is not finite")
    o = pose.orientation
    try:
        rpy = quaternion_to_rpy(o.x, o.y, o.z, o.w)
    except ValueError as exc:
        raise ConversionError(f"{label}: {exc}") from None
    return xyz, rpy


def mesh_obstacle(name: str, mesh, pose: Pose, folder: Path) -> Obstacle:
    """Convert one shape_msgs/Mesh entry (vertices [m], triangles) to a mesh Obstacle, as a scene file gives it.

    The mesh is written as an STL file into `folder` (named by its content), which the checker loads the way it
    loads a scene file's mesh and RViz shows through the markers.
    """
    import hashlib

    import trimesh

    label = f"obstacle {name!r}"
    if not name:
        raise ConversionError("a mesh obstacle has an empty name")
    vertices = np.array([[p.x, p.y, p.z] for p in mesh.vertices], dtype=float).reshape(-1, 3)
    triangles = np.array([list(t.vertex_indices) for t in mesh.triangles], dtype=np.int64).reshape(-1, 3)
    if len(triangles) == 0:
        raise ConversionError(f"{label}: the mesh has no triangles")
    if not np.all(np.isfinite(vertices)):
        raise ConversionError(f"{label}: a mesh vertex is not finite")
    if triangles.min() < 0 or triangles.max() >= len(vertices):
        bad = int(np.flatnonzero((triangles < 0).any(axis=1) | (triangles >= len(vertices)).any(axis=1))[0])
        raise ConversionError(f"{label}: triangle {bad} indexes vertex {triangles[bad].tolist()}, but the mesh has "
                              f"{len(vertices)} vertices")
    areas = np.linalg.norm(np.cross(vertices[triangles[:, 1]] - vertices[triangles[:, 0]],
                                    vertices[triangles[:, 2]] - vertices[triangles[:, 0]]), axis=1)
    if not np.any(areas > 1e-12):
        raise ConversionError(f"{label}: every triangle of the mesh has zero area")
    xyz, rpy = _pose_parts(label, pose)
    digest = hashlib.sha256(vertices.tobytes() + triangles.tobytes()).hexdigest()[:16]
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"mesh_{digest}.stl"
    if not path.is_file():
        tmp = path.with_suffix(".stl.tmp")
        trimesh.Trimesh(vertices=vertices, faces=triangles, process=False).export(str(tmp), file_type="stl")
        tmp.replace(path)
    obstacle = Obstacle(name=name, shape="mesh", params=(str(path), 1.0, 1.0, 1.0), xyz=xyz, rpy=rpy)
    try:
        obstacle.geometry()
    except SceneError as exc:
        raise ConversionError(str(exc)) from None
    return obstacle


def scene_from_request(names, primitives, poses, current: Scene | None = None, mesh_names=(), meshes=(),
                       mesh_poses=(), mesh_folder: Path | None = None) -> Scene:
    """Build the scene of a SetObstacles request; with `current`, append to its obstacles."""
    if not (len(names) == len(primitives) == len(poses)):
        raise ConversionError(f"names, primitives and poses must have one entry per obstacle, got "
                              f"{len(names)}, {len(primitives)} and {len(poses)}")
    if not (len(mesh_names) == len(meshes) == len(mesh_poses)):
        raise ConversionError(f"mesh_names, meshes and mesh_poses must have one entry per mesh obstacle, got "
                              f"{len(mesh_names)}, {len(meshes)} and {len(mesh_poses)}")
    if meshes and mesh_folder is None:
        raise ConversionError("mesh obstacles need a folder for their mesh files")
    obstacles = list(current.obstacles) if current is not None else []
    seen = {o.name for o in obstacles}
    entries = [(n, lambda p=p, q=q, n=n: obstacle_from_msg(n, p, q)) for n, p, q in zip(names, primitives, poses)]
    entries += [(n, lambda m=m, q=q, n=n: mesh_obstacle(n, m, q, mesh_folder))
                for n, m, q in zip(mesh_names, meshes, mesh_poses)]
    for name, build in entries:
        if name in seen:
            raise ConversionError(f"obstacle {name!r}: the name is already used")
        seen.add(name)
        obstacles.append(build())
    return Scene(tuple(obstacles))


def scene_markers(scene: Scene, frame_id: str, stamp) -> MarkerArray:
    """Return markers for every obstacle, led by a DELETEALL so removed obstacles disappear in RViz.

    Attached bodies (carried parts) follow in namespace "attached", each shape in its link's frame (RViz places
    them with the robot's TF).
    """
    clear = Marker()
    clear.header.frame_id = frame_id
    clear.header.stamp = stamp
    clear.action = Marker.DELETEALL
    markers = [clear]
    shapes = [(frame_id, "obstacles", obs.name, obs) for obs in scene.obstacles]
    shapes += [(body.link, "attached", f"{body.name}: {obs.name}", obs) for body in scene.attached
               for obs in body.shapes]
    counts: dict[str, int] = {}
    for frame, ns, text, obs in shapes:
        i = counts[ns] = counts.get(ns, -1) + 1
        m = Marker()
        m.header.frame_id = frame
        m.header.stamp = stamp
        m.ns = ns
        m.id = i
        m.text = text
        m.action = Marker.ADD
        m.pose.position.x, m.pose.position.y, m.pose.position.z = obs.xyz
        qx, qy, qz, qw = rpy_to_quaternion(*obs.rpy)
        m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z, m.pose.orientation.w = qx, qy, qz, qw
        if obs.shape == "box":
            m.type = Marker.CUBE
            m.scale.x, m.scale.y, m.scale.z = obs.params
        elif obs.shape == "sphere":
            m.type = Marker.SPHERE
            m.scale.x = m.scale.y = m.scale.z = 2 * obs.params[0]
        elif obs.shape == "cylinder":
            m.type = Marker.CYLINDER
            m.scale.x = m.scale.y = 2 * obs.params[0]
            m.scale.z = obs.params[1]
        else:
            m.type = Marker.MESH_RESOURCE
            m.mesh_resource = "file://" + str(obs.params[0])
            m.scale.x, m.scale.y, m.scale.z = obs.params[1:]
        m.color.r, m.color.g, m.color.b, m.color.a = (0.6, 0.6, 0.65, 0.7) if ns == "obstacles" else \
            (0.9, 0.55, 0.1, 0.9)
        markers.append(m)
    return MarkerArray(markers=markers)
