"""The node's own services for carried parts: ~/attach_object and ~/detach_object (aastar_interfaces).

A thin adapter: the request becomes an AttachedBody (robot/scene.py) and one change of the node's WorldModel, so
the search, the shortcut, the trajectory check, the IK and the roadmap see the part from the next request on.
MoveIt's AttachedCollisionObject does the same through node/moveit/scene.py.
"""

from __future__ import annotations

import traceback

import pinocchio as pin

from aastar_interfaces.srv import AttachObject, DetachObject

from ..pipeline.codes import Refused
from ..robot.errors import RobotError, SceneError
from ..robot.scene import AttachedBody, Scene, UnknownLinkError, check_attached_links
from . import conversions


def shape_names(name: str, count: int) -> list[str]:
    """Return the shape names of a body of `count` shapes: the name itself for one, '<name>/<k>' for several."""
    return [name] if count == 1 else [f"{name}/{k}" for k in range(count)]


def world_shapes(scene: Scene, name: str) -> tuple[str, ...]:
    """Return the world obstacles that make the object `name`: `name`, or `name/0`, `name/1`, ..."""
    if name in scene.names:
        return (name,)
    return tuple(n for n in scene.names if n.startswith(f"{name}/") and n[len(name) + 1:].isdigit())


class AttachServices:
    """Serve ~/attach_object and ~/detach_object for `node` (a PlannerNode)."""

    def __init__(self, node):
        self.node = node
        node.create_service(AttachObject, "~/attach_object", self._on_attach, callback_group=node.admin_group)
        node.create_service(DetachObject, "~/detach_object", self._on_detach, callback_group=node.admin_group)

    def _link_pose(self, link: str) -> pin.SE3:
        node = self.node
        q = node._current_state(node.params["joint_state_max_age"]).q
        return node.robot.frame_placement(q, link)

    def attached_scene(self, request, scene: Scene) -> Scene:
        """Return `scene` with the request's body attached; raise ValueError (or Refused) naming the fault."""
        node = self.node
        name, link = request.name, request.link
        if not name:
            raise ValueError("attach: name is empty")
        touch = tuple(dict.fromkeys(request.touch_links))
        body = AttachedBody(name, link, (), touch)
        try:
            check_attached_links(body, node.robot)
        except UnknownLinkError as exc:
            raise ValueError(f"attach {name!r}: {exc}") from None
        count = len(request.primitives) + len(request.meshes)
        if len(request.poses) != len(request.primitives) or len(request.mesh_poses) != len(request.meshes):
            raise ValueError(f"attach {name!r}: primitives and poses, meshes and mesh_poses must be parallel, got "
                             f"{len(request.primitives)}/{len(request.poses)} and {len(request.meshes)}/"
                             f"{len(request.mesh_poses)}")
        if count == 0:
            names = world_shapes(scene, name)
            if not names:
                raise ValueError(f"attach {name!r}: no shapes given, and the world has no object {name!r} to take "
                                 f"(obstacles: {', '.join(scene.names) or 'none'})")
            return scene.attached_from_world(names, body, self._link_pose(link))
        frame = request.frame_id.lstrip("/")
        if frame in ("", link):
            to_link = pin.SE3.Identity()
        else:
            frame_link = node.link_frame(request.frame_id)      # Refused for a frame that is not the robot's
            frame_pose = pin.SE3.Identity() if frame_link is None else self._link_pose(frame_link)
            to_link = self._link_pose(link).inverse() * frame_pose
        names = iter(shape_names(name, count))
        shapes = []
        try:
            for primitive, pose in zip(request.primitives, request.poses):
                shapes.append(conversions.obstacle_from_msg(next(names), primitive, pose))
            for mesh, pose in zip(request.meshes, request.mesh_poses):
                shapes.append(conversions.mesh_obstacle(next(names), mesh, pose, node.mesh_dir))
        except conversions.ConversionError as exc:
            raise ValueError(f"attach {name!r}: {exc}") from None
        from ..robot.scene import placed

        shapes = tuple(placed(o, to_link * o.placement()) for o in shapes)
        return scene.with_attached(AttachedBody(name, link, shapes, touch))

    def _on_attach(self, request, response):
        return self._serve("attach_object", lambda scene: self.attached_scene(request, scene), response)

    def _on_detach(self, request, response):
        def change(scene: Scene) -> Scene:
            if request.name and scene.attached_body(request.name) is None:
                raise ValueError(f"detach: no attached body {request.name!r} (attached: "
                                 f"{', '.join(scene.attached_names) or 'none'})")
            for name in [request.name] if request.name else list(scene.attached_names):
                if request.remove:
                    scene = scene.without_attached(name)
                else:
                    scene = scene.detached(name, self._link_pose(scene.attached_body(name).link))
            return scene

        return self._serve("detach_object", change, response)

    def _serve(self, what: str, change, response):
        node = self.node
        try:
            world = node.world_model.update(change)
            response.success = True
            response.scene_version = int(world.version)
            bodies = ", ".join(f"{b.name!r} on {b.link!r} ({len(b.shapes)} shape{'s' if len(b.shapes) != 1 else ''}"
                               + (f", touch links {', '.join(b.touch_links)}" if b.touch_links else "") + ")"
                               for b in world.scene.attached)
            response.message = (f"{what}: attached now: {bodies or 'none'}; {len(world.scene.obstacles)} "
                                f"obstacles; scene version {world.version}")
            node.get_logger().info(response.message)
        except (ValueError, SceneError, RobotError, Refused) as exc:
            response.success = False
            response.scene_version = int(node.world_model.current.version)
            response.message = f"{what} refused, the world is unchanged: {exc}"
            node.get_logger().warn(response.message)
        except Exception as exc:  # noqa: BLE001 - the service edge
            node.get_logger().error(f"{what} failed unexpectedly: {traceback.format_exc()}")
            response.success = False
            response.message = f"{what}: internal error: {type(exc).__name__}: {exc}"
        return response
