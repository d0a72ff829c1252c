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
"""

from __future__ import annotations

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


@dataclass(frozen=True)
class Scene:
    """A set of obstacles with unique names, in the robot base frame."""

    obstacles: tuple[Obstacle, ...] = ()
    source: Path | None = None

    @property
    def names(self) -> tuple[str, ...]:
        """Return the obstacle names."""
        return tuple(o.name for o in self.obstacles)

    @classmethod
    def from_dict(cls, data: Any, base_dir: str | os.PathLike = ".", source: Path | None = None) -> "Scene":
        """Build a scene from its YAML mapping; mesh paths are relative to `base_dir`."""
        where = str(source) if source else "scene"
        if not isinstance(data, Mapping):
            raise SceneError(f"{where}: the top level must be a mapping with an 'obstacles' list")
        if "obstacles" not in data:
            raise SceneError(f"{where}: missing field 'obstacles'")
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
        return cls(tuple(obstacles), source)

    def to_dict(self) -> dict:
        """Return the YAML mapping of the scene."""
        base = self.source.parent if self.source else None
        return {"obstacles": [o.to_dict(base) for o in self.obstacles]}


def read_yaml(path: Path, error: type[Exception], what: str) -> Any:
    """Return the YAML content of `path`; raise `error` naming the file when it is missing or not YAML."""
    if not path.is_file():
        raise error(f"{what} file not found: {path}")
    try:
        return yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise error(f"{path}: not valid YAML: {exc}") from exc


def load_scene(path: str | os.PathLike) -> Scene:
    """Load a scene file; raise SceneError naming the file, the obstacle and the field on bad input."""
    path = Path(path)
    return Scene.from_dict(read_yaml(path, SceneError, "scene"), base_dir=path.parent, source=path)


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


def _parse_obstacle(item: Any, index: int, base_dir: Path, where: str) -> Obstacle:
    if not isinstance(item, Mapping):
        raise SceneError(f"{where}: obstacle #{index} must be a mapping, got {item!r}")
    if "name" not in item:
        raise SceneError(f"{where}: obstacle #{index}: missing field 'name'")
    name = item["name"]
    if not isinstance(name, str) or not name:
        raise SceneError(f"{where}: obstacle #{index}: field 'name' must be a non-empty string")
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
