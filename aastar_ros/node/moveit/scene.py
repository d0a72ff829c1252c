"""move_group's planning scene interfaces over the node's one world.

Topics collision_object and planning_scene, services get_planning_scene, apply_planning_scene and
check_state_validity, and the latched monitored_planning_scene, with MoveIt's names relative to the node's namespace.
Every change goes through the node's WorldModel, so the search, the trajectory check and the roadmap see it; the
node's own obstacles (scene file, ~/set_obstacles) are MoveIt objects of one shape each. How objects of several
shapes map to obstacles: scene_conversions.py.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import traceback

import numpy as np
import pinocchio as pin
from moveit_msgs.msg import (AttachedCollisionObject, CollisionObject, ConstraintEvalResult, ContactInformation,
                             PlanningScene, PlanningSceneComponents, RobotState)
from moveit_msgs.srv import ApplyPlanningScene, GetPlanningScene, GetStateValidity

from ...pipeline import codes
from ...pipeline.codes import Refused
from ...robot.errors import RobotError, SceneError
from ...robot.scene import AttachedBody, UnknownLinkError, check_attached_links
from ..joint_states import StaleStateError
from . import scene_conversions as sc
from .scene_conversions import ObjectError, WorldObject

#: The group check_state_validity accepts when the SRDF cannot be read (ROS-Industrial's name); "" is always accepted.
DEFAULT_GROUP = "manipulator"
_STATE, _CONSTRAINTS = codes.INVALID_ROBOT_STATE, codes.INVALID_GOAL_CONSTRAINTS


class SceneInterfaces:
    """Serve move_group's scene topics and services for `node` (a PlannerNode); `destroy()` on shutdown."""

    def __init__(self, node):
        self.node = node
        self.frame_id = node.params["frame_id"]
        # Object poses and groupings the obstacle names cannot carry (scene_conversions.objects_of): those of the
        # world, and while a change is being applied those of the changed world (its listeners see it first).
        self._records: dict[str, WorldObject] = {}
        self._pending: dict[str, WorldObject] = {}
        self._change_lock = threading.Lock()      # one object change at a time: records and world move together
        self._publish_lock = threading.Lock()
        self._published_version = -1
        self._warned: set[str] = set()
        self._groups: set[str] | None = None
        self._closed = False
        admin, reads = node.admin_group, node.plan_group
        node.create_subscription(CollisionObject, "collision_object", self._on_collision_object, 100,
                                 callback_group=admin)
        node.create_subscription(PlanningScene, "planning_scene", self._on_planning_scene, 100,
                                 callback_group=admin)
        node.create_subscription(AttachedCollisionObject, "attached_collision_object", self._on_attached_object,
                                 100, callback_group=admin)
        node.create_service(GetPlanningScene, "get_planning_scene", self._on_get_planning_scene,
                            callback_group=reads)
        node.create_service(ApplyPlanningScene, "apply_planning_scene", self._on_apply_planning_scene,
                            callback_group=admin)
        node.create_service(GetStateValidity, "check_state_validity", self._on_check_state_validity,
                            callback_group=reads)
        self._monitored = node.create_publisher(PlanningScene, "monitored_planning_scene", node.latched_qos)
        node.world_model.add_listener(self._on_world_change)
        self._on_world_change(node.world_model.current)

    def destroy(self) -> None:
        """Stop publishing (the node destroys the topics and services with itself)."""
        self._closed = True

    # -- the world as MoveIt objects ---------------------------------------------------------------------------------

    def objects(self) -> list[WorldObject]:
        """Return the current world's objects (every obstacle belongs to exactly one)."""
        return self._objects_of(self.node.world_model.current.scene)

    def _objects_of(self, scene) -> list[WorldObject]:
        return sc.objects_of(scene, [*self._pending.values(), *self._records.values()])

    def object_of_obstacle(self, scene, name: str) -> str:
        """Return the id of the object that obstacle `name` belongs to in `scene`."""
        for obj in self._objects_of(scene):
            if any(o.name == name for o in obj.obstacles):
                return obj.id
        return name

    def apply_collision_object(self, msg: CollisionObject) -> tuple[bool, str]:
        """Apply one collision object operation to the world; return (ok, what was done or why refused)."""
        return self._change(lambda objects, attached: self._operate(objects, msg), f"collision object {msg.id!r}")

    def apply_attached_object(self, msg: AttachedCollisionObject) -> tuple[bool, str]:
        """Attach or detach one object (MoveIt's AttachedCollisionObject); return (ok, what was done or why not)."""
        return self._change(lambda objects, attached: self._operate_attached(objects, attached, msg, self._current_q),
                            f"attached collision object {msg.object.id!r}")

    def apply_diff(self, msg: PlanningScene) -> tuple[bool, str]:
        """Apply a PlanningScene (a diff, or a full scene that replaces the world objects) to the world."""
        self._warn_unsupported(msg)

        def change(objects, attached):
            if not msg.is_diff:
                objects.clear()
                attached.clear()
            for co in msg.world.collision_objects:
                self._operate(objects, co)
            self._state_attached(objects, attached, msg.robot_state, self._current_q, "robot_state", world=True)
            return objects

        kind = "planning scene diff" if msg.is_diff else "planning scene"
        count = len(msg.robot_state.attached_collision_objects)
        extra = f" and {count} attached objects" if count else ""
        return self._change(change, f"{kind} of {len(msg.world.collision_objects)} collision objects{extra}")

    def scene_with_diff(self, msg: PlanningScene, scene):
        """Return `scene` with a PlanningScene applied, the world unchanged (a MoveGroup goal's diff, which
        move_group applies to that goal's planning only). Raise ValueError naming the fault."""
        self._warn_unsupported(msg)
        objects = {} if not msg.is_diff else {o.id: o for o in self._objects_of(scene)}
        attached = {} if not msg.is_diff else {b.name: b for b in scene.attached}
        try:
            for co in msg.world.collision_objects:
                self._operate(objects, co)
            self._state_attached(objects, attached, msg.robot_state, self._current_q, "robot_state", world=True)
            return dataclasses.replace(sc.scene_of(objects.values(), scene.source), attached=tuple(attached.values()))
        except (ObjectError, SceneError, RobotError) as exc:
            raise ValueError(f"planning_scene_diff: {exc}") from None

    def scene_with_start_state(self, state: RobotState, q_of, scene):
        """Return `scene` with a request's start_state.attached_collision_objects (for that request only).

        MoveIt's meaning for a start state: is_diff false with joint values replaces the attached bodies, ADD
        attaches (given shapes, or the world object of that id moved onto the link), REMOVE drops the body. q_of()
        returns the start [rad], where the links are for poses in their frames. Raise ValueError naming the fault.
        """
        objects = {o.id: o for o in self._objects_of(scene)}
        attached = {b.name: b for b in scene.attached}
        try:
            self._state_attached(objects, attached, state, q_of, "start_state", world=False)
            return dataclasses.replace(sc.scene_of(objects.values(), scene.source), attached=tuple(attached.values()))
        except (ObjectError, SceneError, RobotError) as exc:
            raise ValueError(str(exc)) from None

    def _change(self, edit, what: str) -> tuple[bool, str]:
        """Run `edit(objects, attached)` (ordered dicts id -> WorldObject, name -> AttachedBody, edited in place)
        as one world change."""
        result = {}

        def change(scene):
            objects = {o.id: o for o in self._objects_of(scene)}
            attached = {b.name: b for b in scene.attached}
            edit(objects, attached)
            new_scene = dataclasses.replace(sc.scene_of(objects.values(), scene.source),
                                            attached=tuple(attached.values()))
            if new_scene == scene:
                new_scene = scene
            result["objects"] = self._pending = dict(objects)
            return new_scene

        try:
            with self._change_lock:
                try:
                    world = self.node.world_model.update(change)
                    self._records = result["objects"]
                finally:
                    self._pending = {}
        except (ObjectError, SceneError, RobotError, ValueError) as exc:
            return False, f"{what} refused, the world is unchanged: {exc}"
        except Exception as exc:  # noqa: BLE001 - a subscription or service edge: nothing may escape
            self.node.get_logger().error(f"{what} failed unexpectedly: {traceback.format_exc()}")
            return False, f"{what} failed, the world is unchanged: internal error {type(exc).__name__}: {exc}"
        count, bodies = len(result["objects"]), len(world.scene.attached)
        return True, (f"{what} applied: {count} world object{'s' if count != 1 else ''}, {bodies} attached, scene "
                      f"version {world.version}")

    # -- attached objects --------------------------------------------------------------------------------------------

    def _current_q(self):
        node = self.node
        try:
            return node._current_state(node.params["joint_state_max_age"]).q
        except Refused as exc:
            raise ObjectError(f"needs the current joint state (where the links are): {exc}") from None

    def _state_attached(self, objects, attached, state: RobotState, q_of, what: str, world: bool) -> None:
        """Apply a RobotState's attached_collision_objects. world: a planning scene's robot state (REMOVE leaves
        the body in the world); else a request's start state (REMOVE drops it, as a MoveIt start state does)."""
        items = list(state.attached_collision_objects)
        if not items:
            return
        has_joints = bool(len(state.joint_state.name) or len(state.multi_dof_joint_state.joint_names))
        replace = not state.is_diff and (world or has_joints)
        if replace:
            attached.clear()     # a full robot state: its attached objects are all there are
        for k, aco in enumerate(items):
            label = f"{what}.attached_collision_objects[{k}]"
            if replace and aco.object.operation != CollisionObject.ADD:
                raise ObjectError(f"{label} ({aco.object.id!r}): {what}.is_diff is false, so only ADD is accepted "
                                  f"(got {sc.OPERATIONS.get(aco.object.operation, aco.object.operation)})")
            try:
                self._operate_attached(objects, attached, aco, q_of, to_world=world)
            except ObjectError as exc:
                raise ObjectError(f"{label}: {exc}") from None

    def _operate_attached(self, objects, attached, aco: AttachedCollisionObject, q_of, to_world: bool = True) -> None:
        """Apply one AttachedCollisionObject in place (MoveIt's meaning); raise ObjectError naming the fault."""
        msg, link = aco.object, aco.link_name
        oid, op = msg.id, msg.operation
        label = f"attached collision object {oid!r}"
        robot = self.node.robot
        links = robot.link_names()
        if op == CollisionObject.REMOVE:
            if not oid:
                if link and link not in links:
                    raise ObjectError(f"{label}: link_name {link!r} is not a link of robot {robot.name!r} "
                                      f"({', '.join(links)})")
                names = [n for n, b in attached.items() if not link or b.link == link]
            elif oid not in attached:
                raise ObjectError(f"{label}: REMOVE: no attached object of that id (attached: "
                                  f"{', '.join(attached) or 'none'})")
            elif link and attached[oid].link != link:
                raise ObjectError(f"{label}: REMOVE: it is attached to {attached[oid].link!r}, not {link!r}")
            else:
                names = [oid]
            q = q_of() if names and to_world else None
            for name in names:
                body = attached.pop(name)
                if not to_world:
                    continue
                if name in objects:
                    raise ObjectError(f"{label}: REMOVE: the world already has an object {name!r}, so the detached "
                                      "body cannot be left there (remove that object first)")
                objects[name] = sc.detached_object(body, robot.frame_placement(q, body.link))
            return
        if op not in (CollisionObject.ADD, CollisionObject.APPEND):
            raise ObjectError(f"{label}: operation {sc.OPERATIONS.get(op, op)}: only ADD, APPEND and REMOVE apply to "
                              "attached objects (as in MoveIt)")
        if not oid:
            raise ObjectError("an attached collision object has an empty object.id")
        try:
            check_attached_links(AttachedBody(oid, link, (), tuple(aco.touch_links)), robot)
        except UnknownLinkError as exc:
            where = "link_name" if exc.field == "link" else "touch_links:"
            raise ObjectError(f"{label}: {where} {exc.link!r} {exc.why}") from None
        link_pose = {}

        def link_placement():
            if "pose" not in link_pose:
                link_pose["pose"] = robot.frame_placement(q_of(), link)
            return link_pose["pose"]

        has_shapes = bool(len(msg.primitives) or len(msg.meshes) or len(msg.planes))
        if op == CollisionObject.ADD and not has_shapes:
            if oid not in objects:
                raise ObjectError(f"{label}: no shapes, and no world object of that id to attach (world objects: "
                                  f"{', '.join(objects) or 'none'})")
            obj = objects[oid].transformed(link_placement().inverse())
        else:
            def in_link(frame_id: str) -> pin.SE3:
                frame = frame_id.lstrip("/")
                if frame in ("", link):
                    return pin.SE3.Identity()
                return link_placement().inverse() * self._frame_pose(frame_id, q_of)

            obj = sc.object_from_msg(msg, in_link, self.node.mesh_dir)
        touch = tuple(dict.fromkeys(aco.touch_links))
        if op == CollisionObject.APPEND and oid in attached:
            existing = attached[oid]
            if existing.link != link:
                raise ObjectError(f"{label}: APPEND: it is attached to {existing.link!r}, not {link!r}")
            obj = sc.appended(sc.body_object(existing), obj)
            touch = tuple(dict.fromkeys(existing.touch_links + touch))
        objects.pop(oid, None)       # the object moves from the world onto the link
        attached[oid] = sc.attached_body(oid, link, obj, touch)

    def _operate(self, objects: dict[str, WorldObject], msg: CollisionObject) -> dict[str, WorldObject]:
        """Apply one operation to `objects` in place (MoveIt's meaning); raise ObjectError naming the fault."""
        oid, op = msg.id, msg.operation
        label = f"collision object {oid!r}"
        if op == CollisionObject.ADD or (op == CollisionObject.APPEND and oid not in objects):
            objects[oid] = sc.object_from_msg(msg, self._frame_pose, self.node.mesh_dir)
        elif op == CollisionObject.APPEND:
            objects[oid] = sc.appended(objects[oid], sc.object_from_msg(msg, self._frame_pose, self.node.mesh_dir))
        elif op == CollisionObject.REMOVE:
            if not oid:
                objects.clear()
            elif oid in objects:
                del objects[oid]
            else:
                raise ObjectError(f"{label}: REMOVE: no world object of that id (world objects: "
                                  f"{', '.join(objects) or 'none'})")
        elif op == CollisionObject.MOVE:
            if oid not in objects:
                raise ObjectError(f"{label}: MOVE: no world object of that id (world objects: "
                                  f"{', '.join(objects) or 'none'})")
            try:
                frame = self._frame_pose(msg.header.frame_id)
            except ObjectError as exc:
                raise ObjectError(f"{label}: header.frame_id: {exc}") from None
            objects[oid] = objects[oid].moved(frame * sc.pose_from_msg(msg.pose, f"{label}: pose"))
            if len(msg.primitives) or len(msg.meshes) or len(msg.planes):
                self._warn_once("move-shapes", f"{label}: MOVE ignores the shapes in the message (it moves the "
                                               "object's shapes with it; ADD replaces them)")
        else:
            raise ObjectError(f"{label}: operation: unknown value {op} (ADD 0, REMOVE 1, APPEND 2, MOVE 3)")
        if op in (CollisionObject.ADD, CollisionObject.APPEND) and len(msg.subframe_names):
            self._warn_once("subframes", f"{label}: subframe_names ignored (the node does not support subframes "
                                         "yet)")
        return objects

    def _frame_pose(self, frame_id: str, q_of=None) -> pin.SE3:
        """Return a header frame's pose in the planning frame: a robot link is taken at the current joint state
        (or at `q_of()`)."""
        node = self.node
        try:
            link = node.link_frame(frame_id)
        except Refused as exc:
            raise ObjectError(str(exc)) from None
        if link is None:
            return pin.SE3.Identity()
        if q_of is not None:
            return node.robot.frame_placement(q_of(), link)
        try:
            q = node._current_state(node.params["joint_state_max_age"]).q
        except Refused as exc:
            raise ObjectError(f"a pose in the frame of robot link {link!r} needs the current joint state: "
                              f"{exc}") from None
        return node.robot.frame_placement(q, link)

    # -- topics ------------------------------------------------------------------------------------------------------

    def _on_collision_object(self, msg: CollisionObject) -> None:
        ok, message = self.apply_collision_object(msg)
        self.node._log("info" if ok else "warn", f"collision_object: {message}")

    def _on_attached_object(self, msg: AttachedCollisionObject) -> None:
        ok, message = self.apply_attached_object(msg)
        self.node._log("info" if ok else "warn", f"attached_collision_object: {message}")

    def _on_planning_scene(self, msg: PlanningScene) -> None:
        ok, message = self.apply_diff(msg)
        self.node._log("info" if ok else "warn", f"planning_scene: {message}")

    def _warn_once(self, kind: str, text: str) -> None:
        if kind not in self._warned:
            self._warned.add(kind)
            self.node._log("warn", text + " (said once)")

    def _warn_unsupported(self, msg: PlanningScene) -> None:
        """Name what of a PlanningScene the node ignores, once per kind (nothing is dropped silently)."""
        state = msg.robot_state
        ignored = [
            ("joints", len(state.joint_state.name) or len(state.multi_dof_joint_state.joint_names),
             "robot_state's joint values (the node takes the robot's state from joint_states)"),
            ("acm", len(msg.allowed_collision_matrix.entry_names),
             "allowed_collision_matrix (the node checks the SRDF's pairs and every link against every object)"),
            ("padding", len(msg.link_padding) or len(msg.link_scale),
             "link_padding and link_scale (the node keeps its margin parameter)"),
            ("colors", len(msg.object_colors), "object_colors"),
            ("octomap", len(msg.world.octomap.octomap.data), "world.octomap (octomaps are not supported)"),
            ("transforms", len(msg.fixed_frame_transforms), "fixed_frame_transforms (the node has no TF)"),
        ]
        for kind, present, what in ignored:
            if present:
                self._warn_once(f"scene-{kind}", f"planning scene: {what} ignored")

    # -- monitored_planning_scene and get_planning_scene -------------------------------------------------------------

    def scene_msg(self, geometry: bool = True, names: bool = True, robot_state: bool = True,
                  scene=None) -> PlanningScene:
        """Return the world (or `scene`) as a full PlanningScene (is_diff false) in the planning frame.

        geometry: the objects with their shapes; names: the objects' ids and poses only (when not geometry);
        robot_state: the latest joint state of the planned joints (empty before one has arrived).
        """
        node = self.node
        scene = node.world_model.current.scene if scene is None else scene
        msg = PlanningScene(name=node.get_name(), robot_model_name=node.robot.name, is_diff=False)
        stamp = node.get_clock().now().to_msg()
        if robot_state:
            msg.robot_state = self._current_robot_state()
            msg.robot_state.attached_collision_objects = [sc.attached_object_msg(b, stamp)
                                                          for b in scene.attached]
        if geometry or names:
            msg.world.collision_objects = [sc.collision_object_msg(o, self.frame_id, stamp, geometry)
                                           for o in self._objects_of(scene)]
        return msg

    def _current_robot_state(self) -> RobotState:
        state = RobotState(is_diff=False)
        try:
            current = self.node.joint_states.current(math.inf)
        except StaleStateError:
            return state          # not known yet: an empty state
        state.joint_state.header.stamp = current.stamp_msg
        state.joint_state.header.frame_id = self.frame_id
        state.joint_state.name = list(self.node.names)
        state.joint_state.position = [float(v) for v in current.q]
        return state

    def _on_world_change(self, world) -> None:
        if self._closed:
            return
        try:
            with self._publish_lock:
                # Listeners run outside the world's lock: publish a world only when it is newer than the last one.
                if world.version <= self._published_version:
                    return
                self._published_version = world.version
                self._monitored.publish(self.scene_msg(scene=world.scene))
        except Exception:  # noqa: BLE001 - a listener of the world: the change itself has succeeded
            self.node.get_logger().error(f"monitored_planning_scene failed: {traceback.format_exc()}")

    def _on_get_planning_scene(self, request, response):
        try:
            bits = request.components.components
            response.scene = self.scene_msg(
                geometry=bool(bits & PlanningSceneComponents.WORLD_OBJECT_GEOMETRY),
                names=bool(bits & PlanningSceneComponents.WORLD_OBJECT_NAMES),
                robot_state=bool(bits & (PlanningSceneComponents.ROBOT_STATE
                                         | PlanningSceneComponents.ROBOT_STATE_ATTACHED_OBJECTS)))
        except Exception:  # noqa: BLE001 - the service edge
            self.node.get_logger().error(f"get_planning_scene failed: {traceback.format_exc()}")
            response.scene = PlanningScene(name=self.node.get_name(), robot_model_name=self.node.robot.name)
        return response

    def _on_apply_planning_scene(self, request, response):
        ok, message = self.apply_diff(request.scene)
        response.success = ok
        self.node._log("info" if ok else "warn", f"apply_planning_scene: {message}")
        return response

    # -- check_state_validity ----------------------------------------------------------------------------------------

    def _on_check_state_validity(self, request, response):
        response.valid = False
        try:
            self._check_state(request, response)
        except Refused as exc:
            response.contacts, response.constraint_result = [], []
            response.valid = False
            self.node._log("warn", f"check_state_validity: refused: {exc}")
        except Exception:  # noqa: BLE001 - the service edge
            self.node.get_logger().error(f"check_state_validity failed: {traceback.format_exc()}")
            response.valid = False
        return response

    def accepted_groups(self) -> set[str]:
        """Return the group names check_state_validity accepts: "" and the SRDF's groups of the planned joints."""
        if self._groups is None:
            groups = {"", DEFAULT_GROUP}
            try:
                from ...robot.srdf import parse_srdf

                text = self.node.get_parameter("robot_description_semantic").value
                if text:
                    planned = set(self.node.names)
                    groups |= {g.name for g in parse_srdf(text).groups if planned <= set(g.joints)}
            except Exception:  # noqa: BLE001 - an unreadable SRDF leaves the default group
                pass
            self._groups = groups
        return self._groups

    def state_from_msg(self, state: RobotState) -> np.ndarray:
        """Return the planned joints [rad] of a RobotState: given joints over the current state (MoveIt's reading)."""
        node = self.node
        names, positions = list(state.joint_state.name), list(state.joint_state.position)
        if len(names) != len(positions):
            raise Refused(_STATE, f"robot_state.joint_state: {len(names)} names but {len(positions)} positions")
        if not names and not state.is_diff:
            raise Refused(_STATE, "robot_state.joint_state names no joint and is_diff is false (MoveIt refuses an "
                                  "empty state; is_diff true checks the current state)")
        known = set(node.names) | set(getattr(node.robot, "locked", {}) or {})
        given = {}
        for name, value in zip(names, positions):
            if name not in known:
                raise Refused(_STATE, f"robot_state.joint_state: {name!r} is not a joint of robot "
                                      f"{node.robot.name!r} (joints: {', '.join(node.names)})")
            if name in given:
                raise Refused(_STATE, f"robot_state.joint_state: joint {name!r} is given twice")
            if not math.isfinite(float(value)):
                raise Refused(_STATE, f"robot_state.joint_state: joint {name!r} has the non-finite position {value}")
            given[name] = float(value)
        missing = [n for n in node.names if n not in given]
        current = None
        if missing:
            try:
                current = node._current_state(node.params["joint_state_max_age"]).q
            except Refused as exc:
                raise Refused(exc.code, f"robot_state lacks {', '.join(missing)}, and the current state is not "
                                        f"known: {exc}") from None
        return np.array([given[n] if n in given else current[i] for i, n in enumerate(node.names)], dtype=float)

    def _check_state(self, request, response) -> None:
        node = self.node
        group = request.group_name
        if group not in self.accepted_groups():
            known = ", ".join(sorted(g for g in self.accepted_groups() if g))
            raise Refused(codes.INVALID_GROUP_NAME, f"group_name {group!r} is not a group of the planned joints "
                                                    f"(groups: {known}; '' too)")
        q = self.state_from_msg(request.robot_state)
        c = request.constraints
        other = [kind for kind, items in (("position_constraints", c.position_constraints),
                                          ("orientation_constraints", c.orientation_constraints),
                                          ("visibility_constraints", c.visibility_constraints)) if len(items)]
        if other:
            raise Refused(_CONSTRAINTS, f"constraints: {', '.join(other)} not supported (only joint_constraints "
                                        "are checked)")
        results, constraints_ok = [], True
        for k, jc in enumerate(c.joint_constraints):
            if jc.joint_name not in node.names:
                raise Refused(_CONSTRAINTS, f"constraints.joint_constraints[{k}]: {jc.joint_name!r} is not a "
                                            f"planned joint ({', '.join(node.names)})")
            values = (jc.position, jc.tolerance_above, jc.tolerance_below)
            if not all(math.isfinite(v) for v in values) or jc.tolerance_above < 0 or jc.tolerance_below < 0:
                raise Refused(_CONSTRAINTS, f"constraints.joint_constraints[{k}] ({jc.joint_name}): position and "
                                            f"tolerances must be finite, tolerances >= 0, got {values}")
            value = q[node.names.index(jc.joint_name)]
            met = jc.position - jc.tolerance_below <= value <= jc.position + jc.tolerance_above
            constraints_ok &= met
            results.append(ConstraintEvalResult(result=bool(met), distance=float(abs(value - jc.position))))
        response.constraint_result = results
        world, checker = node.world_model.checker()
        if len(request.robot_state.attached_collision_objects):
            try:
                scene = self.scene_with_start_state(request.robot_state, lambda: q, world.scene)
                checker = checker.with_scene(scene)
            except (ValueError, SceneError) as exc:
                raise Refused(_STATE, f"robot_state.attached_collision_objects: {exc}") from None
            world = dataclasses.replace(world, scene=scene)
        why = node.robot.limit_violation(q)
        contacts = checker.contacts(q)
        stamp = node.get_clock().now().to_msg()
        response.contacts = [self._contact_msg(world.scene, contact, stamp) for contact in contacts]
        response.valid = bool(why is None and not contacts and constraints_ok)
        if why is not None:
            node._log("info", f"check_state_validity: invalid: {why}")

    def _contact_msg(self, scene, contact, stamp) -> ContactInformation:
        msg = ContactInformation(contact_body_1=contact.body_1, body_type_1=ContactInformation.ROBOT_LINK)
        if contact.attached_link is not None:
            msg.body_type_1 = ContactInformation.ROBOT_ATTACHED
        msg.header.frame_id = self.frame_id
        msg.header.stamp = stamp
        if contact.obstacle:
            msg.contact_body_2 = self.object_of_obstacle(scene, contact.body_2)
            msg.body_type_2 = ContactInformation.WORLD_OBJECT
        else:
            msg.contact_body_2, msg.body_type_2 = contact.body_2, ContactInformation.ROBOT_LINK
            if contact.attached_link_2 is not None:
                msg.body_type_2 = ContactInformation.ROBOT_ATTACHED
        if contact.point is not None:
            msg.position.x, msg.position.y, msg.position.z = contact.point
            msg.normal.x, msg.normal.y, msg.normal.z = contact.normal
            msg.depth = abs(contact.depth)
        return msg
