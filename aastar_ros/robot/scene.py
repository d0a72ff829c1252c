"""Scenes: static obstacles in the robot base frame, loaded from YAML.

File shape (keys other than these are refused inside an obstacle)::

    obstacles:
      - name: table
        box: {size: [1.2, 0.8, 0.04]}                 # metres
        pose: {xyz: [0.9, 0.0, 0.38], rpy: [0, 0, 0]}  # metres, radians (rpy optional)
      - name: post
        cylinder: {radius: 0.05, length: 1.0}        # axis along the obstacle's z
      - name: ball
        sphere: {radius: 0.1}
      - name: part
        mesh: {file: part.stl, scale: [1, 1, 1]}     # path relative to the scene file, scale optional

A scene also holds the bodies attached to robot links (carried parts, tools, `AttachedBody`): they move with their
link and are checked as parts of the robot. A scene file may declare some (optional section; shape poses in the
link frame; touch_links optional; a shape's name defaults to the body's when it is the body's only shape)::

    attached:
      - name: gripper
        link: load_point
        touch_links: [link_6]
        shapes:
          - name: jaws
            box: {size: [0.12, 0.04, 0.06]}
            pose: {xyz: [0.0, 0.0, 0.03]}

The front ends attach and detach bodies at run time.
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import coal
import numpy as np
import pinocchio as pin
import yaml

from .errors import SceneError

SHAPES = ("box", "cylinder", "sphere", "mesh")


@dataclass(frozen=True)
class Obstacle:
    """One static obstacle: a shape with its parameters [m] and its pose in the base frame."""

    name: str
    shape: str                       # one of SHAPES
    params: tuple                    # box: (sx, sy, sz); cylinder: (radius, length); sphere: (radius,); mesh: (path, sx, sy, sz)
    xyz: tuple[float, float, float]  # m
    rpy: tuple[float, float, float]  # rad, fixed-axis roll-pitch-yaw as in URDF

    def placement(self) -> pin.SE3:
        """Return the obstacle pose in the base frame."""
        return pin.SE3(pin.rpy.rpyToMatrix(*self.rpy), np.array(self.xyz, dtype=float))

    def geometry(self) -> coal.CollisionGeometry:
        """Build the Coal collision geometry of this obstacle."""
        if self.shape == "box":
            return coal.Box(*self.params)
        if self.shape == "cylinder":
            return coal.Cylinder(*self.params)
        if self.shape == "sphere":
            return coal.Sphere(*self.params)
        path, *scale = self.params
        try:
            return coal.MeshLoader().load(path, np.array(scale, dtype=float))
        except Exception as exc:  # Coal/assimp raise RuntimeError with little context
            raise SceneError(f"obstacle {self.name!r}: mesh.file {path!r} cannot be loaded: {exc}") from exc

    def to_dict(self, base_dir: Path | None = None) -> dict:
        """Return the YAML mapping of this obstacle (mesh paths relative to `base_dir` when given)."""
        if self.shape == "box":
            shape = {"size": list(self.params)}
        elif self.shape == "cylinder":
            shape = {"radius": self.params[0], "length": self.params[1]}
        elif self.shape == "sphere":
            shape = {"radius": self.params[0]}
        else:
            path = Path(self.params[0])
            shape = {"file": str(os.path.relpath(path, base_dir)) if base_dir else str(path),
                     "scale": list(self.params[1:])}
        return {"name": self.name, self.shape: shape, "pose": {"xyz": list(self.xyz), "rpy": list(self.rpy)}}


def placed(obstacle: Obstacle, pose: pin.SE3) -> Obstacle:
    """Return `obstacle` at `pose` (its shape and name kept)."""
    rpy = pin.rpy.matrixToRpy(pose.rotation)
    return dataclasses.replace(obstacle, xyz=tuple(float(v) for v in pose.translation),
                               rpy=tuple(float(v) for v in rpy))


@dataclass(frozen=True)
class AttachedBody:
    """A body carried by a robot link: it moves with the link and is checked as part of the robot.

    name: unique among the attached bodies. link: the robot link (frame) it is fixed to. shapes: obstacles whose
    poses (xyz, rpy) are relative to the link frame (their names are the shapes' names; an object of one shape
    is named as the body). touch_links: robot links that may touch it, and so may the bodies attached to them
    (their pairs with the body are not checked; nor are the pairs with `link` itself and the bodies on it; see
    attached_pair_checked). xyz, rpy: the body's own pose in the link frame (MoveIt's object pose;
    the shapes' poses already include it).
    """

    name: str
    link: str
    shapes: tuple[Obstacle, ...]
    touch_links: tuple[str, ...] = ()
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def placement(self) -> pin.SE3:
        """Return the body's own pose in the link frame."""
        return pin.SE3(pin.rpy.rpyToMatrix(*self.rpy), np.array(self.xyz, dtype=float))

    def in_world(self, link_pose: pin.SE3) -> tuple[Obstacle, ...]:
        """Return the shapes as world obstacles where the link at `link_pose` (base frame) puts them."""
        return tuple(placed(o, link_pose * o.placement()) for o in self.shapes)

    def to_dict(self, base_dir: Path | None = None) -> dict:
        """Return the YAML mapping of this body as a scene file's 'attached' entry (its shapes posed in the link
        frame, the body's own pose included)."""
        return {"name": self.name, "link": self.link, "touch_links": list(self.touch_links),
                "shapes": [o.to_dict(base_dir) for o in self.shapes]}


class UnknownLinkError(SceneError):
    """An attached body names a link its robot does not have.

    field: "link" (the link carrying the body) or "touch link"; link: the unknown name; why: the rest of the message
    ("is not a link of robot 'r2' (the robot's links)"), for front ends that name the field in their own words.
    """

    def __init__(self, field: str, link: str, robot_name: str, links: tuple[str, ...]):
        self.field, self.link, self.links = field, link, tuple(links)
        self.why = f"is not a link of robot {robot_name!r} ({', '.join(self.links)})"
        super().__init__(f"{field} {link!r} {self.why}")


def check_attached_links(body: AttachedBody, robot) -> None:
    """Raise UnknownLinkError when the link of `body` or one of its touch links (in their order) is not a link of
    `robot` (a RobotModel): the one check of every way a body is attached (the checker, both front ends)."""
    links = robot.link_names()
    if body.link not in links:
        raise UnknownLinkError("link", body.link, robot.name, links)
    for touch in body.touch_links:
        if touch not in links:
            raise UnknownLinkError("touch link", touch, robot.name, links)


def attached_pair_checked(a: AttachedBody, b: AttachedBody) -> bool:
    """Return True when the checks must keep attached bodies `a` and `b` apart.

    Not when both are on the same link (they never move relative to each other), nor when the touch links of one
    name the other's link: a touch link may touch that link and what is attached to it (a part held in the jaws
    of a tool on a link the part's touch links name). MoveIt's own checks let two bodies on two links touch only
    through the allowed collision matrix, which the node does not read (docs/manipulation.md#carried-objects).
    """
    return a.link != b.link and a.link not in b.touch_links and b.link not in a.touch_links


@dataclass(frozen=True)
class Scene:
    """A set of obstacles with unique names, in the robot base frame, and the bodies attached to robot links."""

    obstacles: tuple[Obstacle, ...] = ()
    source: Path | None = None
    attached: tuple[AttachedBody, ...] = ()

    @property
    def names(self) -> tuple[str, ...]:
        """Return the obstacle names."""
        return tuple(o.name for o in self.obstacles)

    @property
    def attached_names(self) -> tuple[str, ...]:
        """Return the names of the attached bodies."""
        return tuple(b.name for b in self.attached)

    def attached_body(self, name: str) -> AttachedBody | None:
        """Return the attached body of that name, or None."""
        return next((b for b in self.attached if b.name == name), None)

    def with_attached(self, body: AttachedBody) -> "Scene":
        """Return the scene with `body` attached (replacing an attached body of the same name)."""
        kept = tuple(b for b in self.attached if b.name != body.name)
        return dataclasses.replace(self, attached=kept + (body,))

    def without_attached(self, name: str) -> "Scene":
        """Return the scene without the attached body `name` (it vanishes; `detached` leaves it in the world)."""
        return dataclasses.replace(self, attached=tuple(b for b in self.attached if b.name != name))

    def detached(self, name: str, link_pose: pin.SE3) -> "Scene":
        """Return the scene with body `name` detached and left as obstacles where its link at `link_pose` puts it.

        Raise SceneError when no body of that name is attached or a shape's name is already an obstacle's.
        """
        body = self.attached_body(name)
        if body is None:
            raise SceneError(f"detach: no attached body {name!r} (attached: {', '.join(self.attached_names) or 'none'})")
        taken = set(self.names)
        for o in body.shapes:
            if o.name in taken:
                raise SceneError(f"detach {name!r}: its shape {o.name!r} would take the name of a world obstacle")
        return dataclasses.replace(self.without_attached(name), obstacles=self.obstacles + body.in_world(link_pose))

    def attached_from_world(self, names: tuple[str, ...], body: AttachedBody, link_pose: pin.SE3) -> "Scene":
        """Return the scene with world obstacles `names` moved onto `body.link` (at `link_pose`) as `body`.

        `body.shapes` is replaced by those obstacles, posed in the link frame; `body.xyz`, `body.rpy` are kept.
        """
        by_name = {o.name: o for o in self.obstacles}
        missing = [n for n in names if n not in by_name]
        if missing:
            raise SceneError(f"attach {body.name!r}: no world obstacle {missing[0]!r}")
        inverse = link_pose.inverse()
        shapes = tuple(placed(by_name[n], inverse * by_name[n].placement()) for n in names)
        obstacles = tuple(o for o in self.obstacles if o.name not in set(names))
        return dataclasses.replace(self, obstacles=obstacles).with_attached(dataclasses.replace(body, shapes=shapes))

    @classmethod
    def from_dict(cls, data: Any, base_dir: str | os.PathLike = ".", source: Path | None = None,
                  robot=None) -> "Scene":
        """Build a scene from its YAML mapping; mesh paths are relative to `base_dir`.

        robot: a RobotModel to check the attached bodies' links and touch links against (check_attached_links);
        without one they are checked when a CollisionChecker is built on the scene.
        """
        where = str(source) if source else "scene"
        if not isinstance(data, Mapping):
            raise SceneError(f"{where}: the top level must be a mapping with an 'obstacles' list")
        if "obstacles" not in data:
            raise SceneError(f"{where}: missing field 'obstacles'")
        unknown = [k for k in data if k not in ("obstacles", "attached")]
        if unknown:
            raise SceneError(f"{where}: unknown field {unknown[0]!r} (known: obstacles, attached)")
        items = data["obstacles"]
        if items is None:
            items = []
        if not isinstance(items, list):
            raise SceneError(f"{where}: field 'obstacles' must be a list")
        obstacles, seen = [], set()
        for index, item in enumerate(items):
            obs = _parse_obstacle(item, index, Path(base_dir), where)
            if obs.name in seen:
                raise SceneError(f"{where}: obstacle {obs.name!r}: field 'name' is not unique")
            seen.add(obs.name)
            obstacles.append(obs)
        bodies = data.get("attached")
        if bodies is None:
            bodies = []
        if not isinstance(bodies, list):
            raise SceneError(f"{where}: field 'attached' must be a list")
        attached, names = [], set()
        for index, item in enumerate(bodies):
            body = _parse_attached(item, index, Path(base_dir), where, robot)
            if body.name in names:
                raise SceneError(f"{where}: attached body {body.name!r}: field 'name' is not unique")
            names.add(body.name)
            attached.append(body)
        return cls(tuple(obstacles), source, tuple(attached))

    def to_dict(self) -> dict:
        """Return the YAML mapping of the scene (an 'attached' list when bodies are attached)."""
        base = self.source.parent if self.source else None
        out = {"obstacles": [o.to_dict(base) for o in self.obstacles]}
        if self.attached:
            out["attached"] = [b.to_dict(base) for b in self.attached]
        return out


def read_yaml(path: Path, error: type[Exception], what: str) -> Any:
    """Return the YAML content of `path`; raise `error` naming the file when it is missing or not YAML."""
    if not path.is_file():
        raise error(f"{what} file not found: {path}")
    try:
        return yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise error(f"{path}: not valid YAML: {exc}") from exc


def load_scene(path: str | os.PathLike, robot=None) -> Scene:
    """Load a scene file; raise SceneError naming the file, the obstacle or attached body and the field on bad input.

    robot: a RobotModel; when given, the attached bodies' links and touch links must be its links.
    """
    path = Path(path)
    return Scene.from_dict(read_yaml(path, SceneError, "scene"), base_dir=path.parent, source=path, robot=robot)


def _number(value: Any, label: str, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise SceneError(f"{label} must be a finite number, got {value!r}")
    if positive and value <= 0:
        raise SceneError(f"{label} must be positive, got {value!r}")
    return float(value)


def _vector(value: Any, label: str, positive: bool = False) -> tuple[float, float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise SceneError(f"{label} must be a list of 3 numbers, got {value!r}")
    return tuple(_number(v, f"{label}[{i}]", positive) for i, v in enumerate(value))


def _fields(spec: Any, label: str, required: tuple[str, ...], optional: tuple[str, ...] = ()) -> Mapping:
    if not isinstance(spec, Mapping):
        raise SceneError(f"{label} must be a mapping, got {spec!r}")
    for key in required:
        if key not in spec:
            raise SceneError(f"{label}: missing field '{key}'")
    for key in spec:
        if key not in required + optional:
            raise SceneError(f"{label}: unknown field '{key}'")
    return spec


def _entry_name(item: Any, index: int, where: str, kind: str) -> str:
    """Return the name of entry #index of a scene file's list (`kind`: what the list holds), or refuse it."""
    if not isinstance(item, Mapping):
        raise SceneError(f"{where}: {kind} #{index} must be a mapping, got {item!r}")
    if "name" not in item:
        raise SceneError(f"{where}: {kind} #{index}: missing field 'name'")
    name = item["name"]
    if not isinstance(name, str) or not name:
        raise SceneError(f"{where}: {kind} #{index}: field 'name' must be a non-empty string")
    return name


def _parse_obstacle(item: Any, index: int, base_dir: Path, where: str) -> Obstacle:
    name = _entry_name(item, index, where, "obstacle")
    label = f"{where}: obstacle {name!r}"
    shapes = [k for k in item if k not in ("name", "pose")]
    if not shapes:
        raise SceneError(f"{label}: missing shape field (one of {', '.join(SHAPES)})")
    unknown = [k for k in shapes if k not in SHAPES]
    if unknown:
        raise SceneError(f"{label}: unknown shape '{unknown[0]}' (known: {', '.join(SHAPES)})")
    if len(shapes) > 1:
        raise SceneError(f"{label}: more than one shape field ({', '.join(shapes)})")
    shape = shapes[0]
    spec = item[shape]
    slabel = f"{label}: {shape}"
    if shape == "box":
        spec = _fields(spec, slabel, ("size",))
        params = _vector(spec["size"], f"{slabel}.size", positive=True)
    elif shape == "cylinder":
        spec = _fields(spec, slabel, ("radius", "length"))
        params = (_number(spec["radius"], f"{slabel}.radius", True), _number(spec["length"], f"{slabel}.length", True))
    elif shape == "sphere":
        spec = _fields(spec, slabel, ("radius",))
        params = (_number(spec["radius"], f"{slabel}.radius", True),)
    else:
        spec = _fields(spec, slabel, ("file",), ("scale",))
        if not isinstance(spec["file"], str) or not spec["file"]:
            raise SceneError(f"{slabel}.file must be a path string, got {spec['file']!r}")
        path = (base_dir / spec["file"]).resolve()
        if not path.is_file():
            raise SceneError(f"{slabel}.file: mesh file not found: {path}")
        scale = _vector(spec.get("scale", [1.0, 1.0, 1.0]), f"{slabel}.scale", positive=True)
        params = (str(path), *scale)
    if "pose" not in item:
        raise SceneError(f"{label}: missing field 'pose'")
    pose = _fields(item["pose"], f"{label}: pose", ("xyz",), ("rpy",))
    xyz = _vector(pose["xyz"], f"{label}: pose.xyz")
    rpy = _vector(pose.get("rpy", [0.0, 0.0, 0.0]), f"{label}: pose.rpy")
    obs = Obstacle(name=name, shape=shape, params=params, xyz=xyz, rpy=rpy)
    if shape == "mesh":
        obs.geometry()  # fail at load time, naming the obstacle, rather than when a checker is built
    return obs


def _parse_attached(item: Any, index: int, base_dir: Path, where: str, robot) -> AttachedBody:
    """Parse one entry of a scene file's 'attached' list (see the module docstring)."""
    name = _entry_name(item, index, where, "attached body")
    label = f"{where}: attached body {name!r}"
    spec = _fields(item, label, ("name", "link", "shapes"), ("touch_links",))
    link = spec["link"]
    if not isinstance(link, str) or not link:
        raise SceneError(f"{label}: field 'link' must be a link name, got {link!r}")
    touch = spec.get("touch_links", [])
    if touch is None:
        touch = []
    if not isinstance(touch, list) or not all(isinstance(t, str) and t for t in touch):
        raise SceneError(f"{label}: field 'touch_links' must be a list of link names, got {touch!r}")
    items = spec["shapes"]
    if not isinstance(items, list) or not items:
        raise SceneError(f"{label}: field 'shapes' must be a non-empty list (an attached body needs a shape)")
    shapes, seen = [], set()
    for k, shape in enumerate(items):
        if isinstance(shape, Mapping) and "name" not in shape and len(items) == 1:
            shape = {"name": name, **shape}
        obs = _parse_obstacle(shape, k, base_dir, f"{label}: shapes")
        if obs.name in seen:
            raise SceneError(f"{label}: shape {obs.name!r}: field 'name' is not unique")
        seen.add(obs.name)
        shapes.append(obs)
    body = AttachedBody(name, link, tuple(shapes), tuple(touch))
    if robot is not None:
        try:
            check_attached_links(body, robot)
        except UnknownLinkError as exc:
            raise SceneError(f"{label}: {exc}") from None
    return body
