"""Task sets: named start/goal joint vectors in one scene, loaded from YAML.

File shape::

    scene: table.yaml          # relative to this file
    tasks:
      - name: over_the_box
        start: [0.0, 0.3, 1.2, 0.0, 0.5, 0.0]   # rad, joint_1 ... joint_6
        goal: [1.4, 0.6, 0.9, 0.0, 0.8, 0.0]

A generated task set (``aastar tasks generate``) also holds a ``workcell`` mapping: at least its ``type`` (the
label per-type tables group by) and its ``seed``; further keys describe how it was generated.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .errors import TaskError
from .scene import Scene, load_scene, read_yaml


@dataclass(frozen=True)
class Task:
    """One planning query: start and goal joint vectors [rad]."""

    name: str
    start: tuple[float, ...]
    goal: tuple[float, ...]


@dataclass(frozen=True)
class TaskSet:
    """Tasks sharing one scene file."""

    scene_path: Path
    tasks: tuple[Task, ...]
    source: Path | None = None
    workcell: Mapping | None = None   # the file's workcell mapping (generated sets), else None

    @property
    def kind(self) -> str:
        """Return the workcell type of a generated set, else the scene's file stem (the bundled sets)."""
        return str(self.workcell["type"]) if self.workcell else self.scene_path.stem

    @property
    def seed(self) -> int | None:
        """Return the seed of a generated set, else None."""
        return int(self.workcell["seed"]) if self.workcell else None

    def scene(self) -> Scene:
        """Load the scene of this task set."""
        return load_scene(self.scene_path)

    def __len__(self) -> int:
        return len(self.tasks)

    def __iter__(self):
        return iter(self.tasks)

    def names(self) -> tuple[str, ...]:
        """Return the task names."""
        return tuple(t.name for t in self.tasks)


def _vector(value: Any, label: str, dof: int | None) -> tuple[float, ...]:
    if not isinstance(value, (list, tuple)):
        raise TaskError(f"{label} must be a list of joint values, got {value!r}")
    if dof is not None and len(value) != dof:
        raise TaskError(f"{label} has {len(value)} values, expected {dof}")
    out = []
    for i, v in enumerate(value):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise TaskError(f"{label}[{i}] must be a finite number, got {v!r}")
        out.append(float(v))
    return tuple(out)


def load_tasks(path: str | os.PathLike, robot=None, checker=None) -> TaskSet:
    """Load and validate a task file.

    With `robot` (RobotModel) the vectors are checked for length and joint limits; with `checker` (CollisionChecker
    in the task set's scene) start and goal must be valid states. Errors name the file, the task and the field.
    """
    path = Path(path)
    data = read_yaml(path, TaskError, "task")
    if not isinstance(data, Mapping):
        raise TaskError(f"{path}: the top level must be a mapping with 'scene' and 'tasks'")
    for key in ("scene", "tasks"):
        if key not in data:
            raise TaskError(f"{path}: missing field '{key}'")
    if not isinstance(data["scene"], str):
        raise TaskError(f"{path}: field 'scene' must be a path string")
    scene_path = (path.parent / data["scene"]).resolve()
    if not scene_path.is_file():
        raise TaskError(f"{path}: field 'scene': scene file not found: {scene_path}")
    workcell = _workcell(data.get("workcell"), path)
    items = data["tasks"]
    if not isinstance(items, list) or not items:
        raise TaskError(f"{path}: field 'tasks' must be a non-empty list")
    dof = robot.dof if robot is not None else None
    tasks, seen = [], set()
    for index, item in enumerate(items):
        if not isinstance(item, Mapping):
            raise TaskError(f"{path}: task #{index} must be a mapping")
        name = item.get("name")
        if not isinstance(name, str) or not name:
            raise TaskError(f"{path}: task #{index}: missing field 'name'")
        if name in seen:
            raise TaskError(f"{path}: task {name!r}: field 'name' is not unique")
        seen.add(name)
        label = f"{path}: task {name!r}"
        for key in ("start", "goal"):
            if key not in item:
                raise TaskError(f"{label}: missing field '{key}'")
        for key in item:
            if key not in ("name", "start", "goal"):
                raise TaskError(f"{label}: unknown field '{key}'")
        start = _vector(item["start"], f"{label}: start", dof)
        goal = _vector(item["goal"], f"{label}: goal", dof)
        if dof is None and len(start) != len(goal):
            raise TaskError(f"{label}: start has {len(start)} values but goal has {len(goal)}")
        if np.allclose(start, goal):
            raise TaskError(f"{label}: start and goal are the same")
        if robot is not None:
            for key, q in (("start", start), ("goal", goal)):
                why = robot.limit_violation(np.array(q))
                if why:
                    raise TaskError(f"{label}: {key}: {why}")
        if checker is not None:
            for key, q in (("start", start), ("goal", goal)):
                why = checker.explain(q)
                if why:
                    raise TaskError(f"{label}: {key} is not a valid state: {why}")
        tasks.append(Task(name, start, goal))
    return TaskSet(scene_path, tuple(tasks), path, workcell)


def _workcell(value: Any, path: Path) -> Mapping | None:
    """Return the optional workcell mapping of a task file, checked."""
    if value is None:
        return None
    if not isinstance(value, Mapping):
        raise TaskError(f"{path}: field 'workcell' must be a mapping with 'type' and 'seed', got {value!r}")
    kind, seed = value.get("type"), value.get("seed")
    if not isinstance(kind, str) or not kind:
        raise TaskError(f"{path}: field 'workcell.type' must be a non-empty string, got {kind!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 1:
        raise TaskError(f"{path}: field 'workcell.seed' must be an integer >= 1, got {seed!r}")
    return dict(value)


def format_task_set(scene: str, tasks, workcell: Mapping | None = None, header: str | None = None) -> str:
    """Return the YAML text of a task file: `scene` (path relative to the file), tasks, optional workcell mapping.

    Deterministic: the same arguments give the same text (joint values as Python prints the floats given).
    """
    import yaml

    lines = [f"# {line}" for line in (header or "").splitlines()]
    lines.append(f"scene: {scene}")
    if workcell is not None:
        body = yaml.safe_dump({"workcell": dict(workcell)}, sort_keys=False, default_flow_style=None, width=120)
        lines += body.rstrip("\n").splitlines()
    lines.append("tasks:")
    for task in tasks:
        lines += [f"  - name: {task.name}",
                  "    start: [" + ", ".join(repr(float(v)) for v in task.start) + "]",
                  "    goal: [" + ", ".join(repr(float(v)) for v in task.goal) + "]"]
    return "\n".join(lines) + "\n"


def load_tasks_checked(path: str | os.PathLike, robot, margin: float = 0.0):
    """Load a task file and check every start and goal in its scene; return (task set, checker)."""
    from .checker import CollisionChecker

    ts = load_tasks(path, robot)
    checker = CollisionChecker(robot, ts.scene(), margin=margin)
    return load_tasks(path, robot, checker), checker
