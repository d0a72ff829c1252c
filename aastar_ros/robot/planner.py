"""Joint-space planning with Adaptive AA* for a robot in a scene."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..core import (AdaptiveMatrix, InvalidGoalError, InvalidStartError, LearnedMatrix, PlanResult, SearchOptions,
                    plan_with_fallback)
from .checker import CollisionChecker
from .model import RobotModel


@dataclass(frozen=True)
class PlannerOptions:
    """Options of JointSpacePlanner (defaults chosen by measurement on the bundled manutec r2 tasks).

    joint_step: step [rad] of the unit matrix rows (+- one step per joint).
    epsilon: starting heuristic inflation (f = g + epsilon * h).
    final_epsilon, epsilon_step, anytime: ARA*-style improvement after the first solution.
    timeout: wall-clock budget [s] per plan call (None = unlimited).
    max_expansions: expansion budget per plan call (None = unlimited).
    """

    joint_step: float = 0.1
    epsilon: float = 3.0
    final_epsilon: float = 1.0
    epsilon_step: float = 0.5
    anytime: bool = False
    timeout: float | None = 30.0
    max_expansions: int | None = None

    def search_options(self) -> SearchOptions:
        """Return the core search options."""
        return SearchOptions(epsilon=self.epsilon, final_epsilon=min(self.final_epsilon, self.epsilon),
                             epsilon_step=self.epsilon_step, anytime=self.anytime,
                             max_expansions=self.max_expansions, timeout=self.timeout)


class JointSpacePlanner:
    """Plan collision-free joint-space paths for `robot` with `checker`, using an adaptive (or learned) matrix."""

    def __init__(self, robot: RobotModel, checker: CollisionChecker,
                 matrix: AdaptiveMatrix | LearnedMatrix | None = None, options: PlannerOptions = PlannerOptions()):
        if checker.robot is not robot:
            raise ValueError("checker was built for a different robot model")
        self.robot = robot
        self.checker = checker
        self.options = options
        self.matrix = matrix if matrix is not None else self.unit_matrix(robot, options.joint_step)
        mat = self.matrix.matrix if isinstance(self.matrix, LearnedMatrix) else self.matrix
        if mat.k != robot.dof:
            raise ValueError(f"matrix has {mat.k} dimensions, robot {robot.name!r} has {robot.dof} joints")

    @staticmethod
    def unit_matrix(robot: RobotModel, joint_step: float) -> AdaptiveMatrix:
        """Return the 2*dof-row unit matrix: -step and +step for each joint."""
        return AdaptiveMatrix.unit([float(joint_step)] * robot.dof, names=list(robot.joint_names))

    def with_checker(self, checker: CollisionChecker) -> "JointSpacePlanner":
        """Return a planner with the same matrix and options and another checker (e.g. another scene)."""
        return JointSpacePlanner(self.robot, checker, self.matrix, self.options)

    def plan(self, start, goal, **overrides) -> PlanResult:
        """Plan from start to goal (joint vectors in robot.joint_names order); overrides replace PlannerOptions fields.

        Raises InvalidStartError / InvalidGoalError with the reason (joint limit or colliding bodies), and the core's
        SearchExhaustedError / BudgetExceededError.
        """
        opts = replace(self.options, **overrides) if overrides else self.options
        start = self.robot.as_vector(start, "start")
        goal = self.robot.as_vector(goal, "goal")
        why = self.checker.explain(start)
        if why:
            raise InvalidStartError(f"start is not a valid state: {why}")
        why = self.checker.explain(goal)
        if why:
            raise InvalidGoalError(f"goal is not a valid state: {why}")
        return plan_with_fallback(self.matrix, start, goal, self.checker.is_state_valid,
                                  self.checker.is_motion_valid, opts.search_options())
