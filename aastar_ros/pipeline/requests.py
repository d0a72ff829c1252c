"""What a front end asks the pipeline for, and what the pipeline answers: plain data, no messages."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import pinocchio as pin

from ..robot.scene import Scene
from ..robot.trajectory import Trajectory


@dataclass(frozen=True)
class PoseTarget:
    """A pose of a robot link to reach: `placement` of link `tool` within the tolerances.

    placement: in the planning frame, or in robot link `frame` where that link is at the start (no TF).
    position_tolerance [m], orientation_tolerance [rad]: None = the node's ik defaults.
    """

    placement: pin.SE3
    tool: str
    frame: str | None = None
    position_tolerance: float | None = None
    orientation_tolerance: float | None = None


@dataclass(frozen=True)
class PlanRequest:
    """One plan: from `start` to any of the goals.

    start [rad, robot order]: None = the current joint state; `start_patch` (joint index -> position [rad]) is put
    on top of the current state then (MoveIt's is_diff start). joint_goals [rad, robot order] and pose_goals: any
    of them is a goal of one search (every valid IK solution of every pose). timeout [s]: 0 = the node's default.
    velocity_scaling, acceleration_scaling: factors (0, 1] on the robot's limits, 0 = the node's defaults.
    scene_change: `change(scene) -> scene` for this request only (MoveGroup's planning_scene_diff); the world
    itself stays as it is. It may raise ValueError to refuse. path_constraints: pipeline.constraints requirements
    (orientation and joint constraints) every state of the path keeps.
    """

    start: np.ndarray | None = None
    joint_goals: tuple[np.ndarray, ...] = ()
    pose_goals: tuple[PoseTarget, ...] = ()
    timeout: float = 0.0
    learn: bool = False
    velocity_scaling: float = 0.0
    acceleration_scaling: float = 0.0
    start_patch: tuple[tuple[int, float], ...] = ()
    scene_change: Callable[[Scene], Scene] | None = None
    path_constraints: tuple = ()


@dataclass
class PlanOutcome:
    """The answer of one plan: its code and message, and what the front ends put into their messages.

    code: one of pipeline.codes. start: the start planned from [rad] (None when refused before it was known);
    start_stamp: the joint state's stamp when the start was the current state (a front end's time object).
    trajectory: the timed, checked trajectory (SUCCESS, or a code from a failed roadmap or matrix write).
    timings [s]: time spent per phase of the request, in order: convert (the front end's request conversion), start
    (start state, world, limits), ik, plan_memory (a pose-goal task asked before: its remembered path and
    trajectory checked again, pipeline/plan_memory.py; when they answer, the phases below are left out, but for
    trajectory when the path had to be timed again), roadmap_wait (a path answered just before, near this task's
    ends, waited for into the roadmap), search (or roadmap_query when the roadmap answered; its shortcut excluded), shortcut,
    trajectory (timing and replay check), roadmap_write (its journal line, or the store's write), learning; a front end adds its own after the
    pipeline (the node: response, the response message's conversion; callback, the whole service callback).
    """

    code: int = 0
    message: str = ""
    start: np.ndarray | None = None
    start_source: str = ""
    start_stamp: object = None
    trajectory: Trajectory | None = None
    goal: np.ndarray | None = None
    goal_index: int = -1
    pose_goal: PoseTarget | None = None
    ik_solutions: int = 0
    position_error: float = 0.0
    orientation_error: float = 0.0
    expansions: int = 0
    reference_points: int = 0
    validity_checks: int = 0
    path_points: int = 0
    path_cost: float = 0.0
    epsilon: float = 0.0
    matrix_used: str = ""
    answered_by: str = ""
    learning_step: int = 0
    roadmap_nodes: int = 0
    roadmap_edges: int = 0
    planning_time: float = 0.0
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """True when there is a trajectory to execute (SUCCESS, or a file error after a good plan)."""
        return self.trajectory is not None

    def fill_stats(self, stats: dict) -> None:
        """Take the search counters of a failed search."""
        self.expansions = int(stats.get("expansions", 0))
        self.reference_points = int(stats.get("reference_points", 0))
        self.validity_checks = int(stats.get("state_checks", 0) + stats.get("motion_checks", 0))


def finite_tolerance(value: float, what: str) -> float | None:
    """Return a request's tolerance: None for 0 (the node's default), else the value; raise ValueError if bad."""
    value = float(value)
    if not math.isfinite(value) or value < 0:
        raise ValueError(f"{what} must be 0 (the node's default) or a finite tolerance > 0, got {value}")
    return value if value > 0 else None
