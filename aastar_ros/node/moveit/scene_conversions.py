"""MoveIt's collision objects and the node's Scene, both ways: objects of several shapes, their poses, meshes.

The world holds obstacles (robot/scene.py); MoveIt speaks of objects, each an id, a pose and shapes posed relative
to it. Here an object is a WorldObject: its id, its pose in the planning frame and its obstacles, named

    the id itself                for an object of one shape,
    "<id>/<k>", k = 0, 1, ...    for an object of several, in the order they came: an ADD's primitives, then its
                                 meshes, in message order; an APPEND's shapes after those (all renamed then).

What the names cannot carry (the object's own pose, which shapes belong together) is kept beside the world as
records. A record counts only while the scene holds every one of its obstacles unchanged, so a scene changed
elsewhere (~/set_obstacles, a scene file) never shows a stale object: an obstacle no valid record claims is an
object of one shape, named and posed as the obstacle.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable

import numpy as np
import pinocchio as pin
from geometry_msgs.msg import Point, Pose
from moveit_msgs.msg import CollisionObject
from shape_msgs.msg import Mesh, MeshTriangle, SolidPrimitive

from ...robot.scene import AttachedBody, Obstacle, Scene
from ..conversions import ConversionError, mesh_obstacle, obstacle_from_msg, pose_to_se3

#: Largest mesh a collision object may carry (triangles, vertices): bigger ones are refused with a message.
MAX_MESH_TRIANGLES = 200_000
MAX_MESH_VERTICES = 200_000

OPERATIONS = {CollisionObject.ADD: "ADD", CollisionObject.REMOVE: "REMOVE", CollisionObject.APPEND: "APPEND",
              CollisionObject.MOVE: "MOVE"}


class ObjectError(ValueError):
    """A collision object is refused: the text names the object, the field and the fault."""


@dataclass(frozen=True, eq=False)
class WorldObject:
    """One MoveIt collision object in the world: its id, its pose [m] in the planning frame, its obstacles."""

    id: str
    pose: pin.SE3
    obstacles: tuple[Obstacle, ...]

    def relative(self, obstacle: Obstacle) -> pin.SE3:
        """Return the pose of one of its obstacles relative to the object."""
        return self.pose.inverse() * obstacle.placement()

    def transformed(self, transform: pin.SE3) -> "WorldObject":
        """Return the object with its pose and its shapes' poses premultiplied by `transform` (a change of frame)."""
        return WorldObject(self.id, transform * self.pose,
                           tuple(_placed(o, transform * o.placement()) for o in self.obstacles))

    def moved(self, pose: pin.SE3) -> "WorldObject":
        """Return the object at `pose`, its shapes keeping their poses relative to it."""
        return WorldObject(self.id, pose, tuple(_placed(o, pose * self.relative(o)) for o in self.obstacles))


def shape_names(object_id: str, count: int) -> list[str]:
    """Return the obstacle names of an object of `count` shapes (the naming scheme of this module)."""
    return [object_id] if count == 1 else [f"{object_id}/{k}" for k in range(count)]


def _placed(obstacle: Obstacle, pose: pin.SE3) -> Obstacle:
    rpy = pin.rpy.matrixToRpy(pose.rotation)
    return dataclasses.replace(obstacle, xyz=tuple(float(v) for v in pose.translation),
                               rpy=tuple(float(v) for v in rpy))


def _renamed(obstacle: Obstacle, name: str) -> Obstacle:
    return dataclasses.replace(obstacle, name=name)


def objects_of(scene: Scene, records: Iterable[WorldObject]) -> list[WorldObject]:
    """Return the world's objects in scene order: the valid records, and one object per obstacle left over.

    Of several records of one id, the first valid one counts.
    """
    by_name = {o.name: o for o in scene.obstacles}
    valid = {}
    for record in records:
        if record.id not in valid and all(by_name.get(o.name) == o for o in record.obstacles):
            valid[record.id] = record
    # A record whose id is also the name of an obstacle it does not own, or that shares an obstacle with another
    # record, would make two objects of one id: drop it (its obstacles become objects of their own), until none is.
    while True:
        owner = {}
        shared = set()
        for record in valid.values():
            for o in record.obstacles:
                if o.name in owner:
                    shared.update((owner[o.name], record.id))
                owner[o.name] = record.id
        clash = {rid for rid in valid if rid in by_name and owner.get(rid) != rid} | shared
        if not clash:
            break
        for rid in clash:
            valid.pop(rid, None)
    out, emitted = [], set()
    for o in scene.obstacles:
        rid = owner.get(o.name)
        if rid is None:
            out.append(WorldObject(o.name, o.placement(), (o,)))
        elif rid not in emitted:
            emitted.add(rid)
            out.append(valid[rid])
    return out


def scene_of(objects: Iterable[WorldObject], source: Path | None = None) -> Scene:
    """Return the Scene of these objects' obstacles; refuse two obstacles of one name, naming both objects."""
    obstacles, owner = [], {}
    for obj in objects:
        for o in obj.obstacles:
            if o.name in owner:
                raise ObjectError(f"collision object {obj.id!r}: its shape name {o.name!r} is already used by world "
                                  f"object {owner[o.name]!r} (an object of several shapes names them '<id>/<k>')")
            owner[o.name] = obj.id
            obstacles.append(o)
    return Scene(tuple(obstacles), source)


# -- messages in -----------------------------------------------------------------------------------------------------


def pose_from_msg(pose: Pose, label: str) -> pin.SE3:
    """Return a Pose as SE3; an all-zero quaternion is the identity (as MoveIt reads it), NaN or inf refused."""
    o = pose.orientation
    if (o.x, o.y, o.z, o.w) == (0.0, 0.0, 0.0, 0.0):
        p = pose.position
        xyz = np.array([p.x, p.y, p.z], dtype=float)
        if not np.all(np.isfinite(xyz)):
            raise ObjectError(f"{label}: position {xyz.tolist()} is not finite")
        return pin.SE3(np.eye(3), xyz)
    try:
        return pose_to_se3(pose)
    except ConversionError as exc:
        raise ObjectError(f"{label}: {exc}") from None


def _shape_poses(msg: CollisionObject, shapes: str, poses: str) -> list[pin.SE3]:
    """Return the poses of the shapes relative to the object; a shape without a pose sits at the object's pose."""
    count, given = len(getattr(msg, shapes)), list(getattr(msg, poses))
    if len(given) > count:
        raise ObjectError(f"collision object {msg.id!r}: {poses} has {len(given)} poses for {count} {shapes}")
    out = [pose_from_msg(p, f"collision object {msg.id!r}: {poses}[{k}]") for k, p in enumerate(given)]
    return out + [pin.SE3.Identity()] * (count - len(given))


def check_mesh_size(mesh: Mesh, label: str) -> None:
    """Refuse a mesh above MAX_MESH_TRIANGLES or MAX_MESH_VERTICES before converting any of it."""
    if len(mesh.triangles) > MAX_MESH_TRIANGLES:
        raise ObjectError(f"{label}: {len(mesh.triangles)} triangles, more than the {MAX_MESH_TRIANGLES} the node "
                          "accepts (simplify the mesh, or use primitives)")
    if len(mesh.vertices) > MAX_MESH_VERTICES:
        raise ObjectError(f"{label}: {len(mesh.vertices)} vertices, more than the {MAX_MESH_VERTICES} the node "
                          "accepts (simplify the mesh, or use primitives)")


def object_from_msg(msg: CollisionObject, frame_pose: Callable[[str], pin.SE3], mesh_dir: Path) -> WorldObject:
    """Convert the shapes of an ADD or APPEND object: its pose in its header's frame, each shape's pose on it.

    frame_pose(frame_id) returns the frame's pose in the planning frame or raises ObjectError naming the frame.
    Planes are refused (unbounded: the checker needs bounded shapes); so are CONE and PRISM primitives.
    """
    oid = msg.id
    label = f"collision object {oid!r}"
    if not oid:
        raise ObjectError(f"a collision object ({OPERATIONS.get(msg.operation, msg.operation)}) has an empty id")
    if len(msg.planes):
        raise ObjectError(f"{label}: planes: {len(msg.planes)} planes, which the node does not support (an "
                          "unbounded plane cannot be checked; use a thin BOX)")
    if not (len(msg.primitives) or len(msg.meshes)):
        raise ObjectError(f"{label}: no primitives and no meshes (an object needs a shape)")
    try:
        frame = frame_pose(msg.header.frame_id)
    except ObjectError as exc:
        raise ObjectError(f"{label}: header.frame_id: {exc}") from None
    pose = frame * pose_from_msg(msg.pose, f"{label}: pose")
    count = len(msg.primitives) + len(msg.meshes)
    names = iter(shape_names(oid, count))
    obstacles = []
    for k, (primitive, rel) in enumerate(zip(msg.primitives, _shape_poses(msg, "primitives", "primitive_poses"))):
        try:
            obstacle = obstacle_from_msg(next(names), primitive, Pose())
        except ConversionError as exc:
            raise ObjectError(f"{label}: primitives[{k}]: {exc}") from None
        obstacles.append(_placed(obstacle, pose * rel))
    for k, (mesh, rel) in enumerate(zip(msg.meshes, _shape_poses(msg, "meshes", "mesh_poses"))):
        check_mesh_size(mesh, f"{label}: meshes[{k}]")
        try:
            obstacle = mesh_obstacle(next(names), mesh, Pose(), mesh_dir)
        except ConversionError as exc:
            raise ObjectError(f"{label}: meshes[{k}]: {exc}") from None
        obstacles.append(_placed(obstacle, pose * rel))
    return WorldObject(oid, pose, tuple(obstacles))


def appended(existing: WorldObject, extra: WorldObject) -> WorldObject:
    """Return `existing` with the shapes of `extra` added (APPEND), every shape renamed by the naming scheme."""
    obstacles = existing.obstacles + extra.obstacles
    names = shape_names(existing.id, len(obstacles))
    return WorldObject(existing.id, existing.pose, tuple(_renamed(o, n) for o, n in zip(obstacles, names)))


# -- messages out ----------------------------------------------------------------------------------------------------


def pose_msg(pose: pin.SE3) -> Pose:
    """Return an SE3 as a geometry_msgs/Pose."""
    msg = Pose()
    msg.position.x, msg.position.y, msg.position.z = (float(v) for v in pose.translation)
    q = pin.Quaternion(pose.rotation)
    q.normalize()
    msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w = (float(q.x), float(q.y),
                                                                                  float(q.z), float(q.w))
    return msg


def primitive_msg(obstacle: Obstacle) -> SolidPrimitive:
    """Return the SolidPrimitive of a box, sphere or cylinder obstacle (dimensions [m] in MoveIt's order)."""
    if obstacle.shape == "box":
        return SolidPrimitive(type=SolidPrimitive.BOX, dimensions=[float(v) for v in obstacle.params])
    if obstacle.shape == "sphere":
        return SolidPrimitive(type=SolidPrimitive.SPHERE, dimensions=[float(obstacle.params[0])])
    radius, length = obstacle.params
    dims = [0.0, 0.0]
    dims[SolidPrimitive.CYLINDER_HEIGHT], dims[SolidPrimitive.CYLINDER_RADIUS] = float(length), float(radius)
    return SolidPrimitive(type=SolidPrimitive.CYLINDER, dimensions=dims)


@functools.lru_cache(maxsize=32)
def _mesh_arrays(path: str, scale: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    mesh = trimesh.load(path, force="mesh", process=False)
    return np.asarray(mesh.vertices, dtype=float) * np.array(scale), np.asarray(mesh.faces, dtype=np.int64)


def mesh_msg(obstacle: Obstacle) -> Mesh:
    """Return the shape_msgs/Mesh of a mesh obstacle, read from its file and scaled [m]."""
    path, *scale = obstacle.params
    vertices, faces = _mesh_arrays(str(path), tuple(float(s) for s in scale))
    return Mesh(triangles=[MeshTriangle(vertex_indices=[int(i) for i in f]) for f in faces],
                vertices=[Point(x=float(x), y=float(y), z=float(z)) for x, y, z in vertices])


def collision_object_msg(obj: WorldObject, frame_id: str, stamp, geometry: bool = True) -> CollisionObject:
    """Return a world object as an ADD CollisionObject in `frame_id`: with its shapes, or its id and pose only."""
    msg = CollisionObject(id=obj.id, operation=CollisionObject.ADD, pose=pose_msg(obj.pose))
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    if not geometry:
        return msg
    for o in obj.obstacles:
        if o.shape == "mesh":
            msg.meshes.append(mesh_msg(o))
            msg.mesh_poses.append(pose_msg(obj.relative(o)))
        else:
            msg.primitives.append(primitive_msg(o))
            msg.primitive_poses.append(pose_msg(obj.relative(o)))
    return msg


# -- attached objects ------------------------------------------------------------------------------------------------


def attached_body(oid: str, link: str, obj: WorldObject, touch_links) -> AttachedBody:
    """Return the AttachedBody of an object whose pose and shapes are in the link frame."""
    rpy = pin.rpy.matrixToRpy(obj.pose.rotation)
    return AttachedBody(oid, link, obj.obstacles, tuple(touch_links), tuple(float(v) for v in obj.pose.translation),
                        tuple(float(v) for v in rpy))


def body_object(body: AttachedBody) -> WorldObject:
    """Return an attached body as an object in its link's frame (its own pose, its shapes posed relative to it)."""
    return WorldObject(body.name, body.placement(), body.shapes)


def detached_object(body: AttachedBody, link_pose: pin.SE3) -> WorldObject:
    """Return the world object an attached body leaves where its link at `link_pose` puts it."""
    return WorldObject(body.name, link_pose * body.placement(), body.in_world(link_pose))


def attached_object_msg(body: AttachedBody, stamp, geometry: bool = True):
    """Return an attached body as MoveIt's AttachedCollisionObject (an ADD in its link's frame)."""
    from moveit_msgs.msg import AttachedCollisionObject

    msg = AttachedCollisionObject(link_name=body.link, touch_links=list(body.touch_links))
    msg.object = collision_object_msg(body_object(body), body.link, stamp, geometry)
    return msg
