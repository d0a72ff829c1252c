"""Helpers of the reliability tests: the node as a child process, and an outside re-check of its trajectories."""

from __future__ import annotations

import numpy as np

from aastar_ros import paths
from aastar_ros.node.conversions import trajectory_arrays
from aastar_ros.node.planner_node import PARAMETERS
from aastar_ros.robot.trajectory import Trajectory, TrajectoryOptions, load_joint_limits, verify_trajectory
from aastar_ros.robot.checker import CollisionChecker
from aastar_ros.robot.model import RobotModel
from aastar_ros.robot.scene import load_scene

JOINTS = tuple(f"joint_{i}" for i in range(1, 7))
# Collision-free in the free and table cells.
EASY_START = (0.0, 0.3, 1.2, 0.0, 0.5, 0.0)
EASY_GOAL = (0.6, 0.5, 1.0, 0.0, 0.8, 0.0)


class Oracle:
    """The robot, a checker of one scene and the node's default limits, built here, apart from the node."""

    def __init__(self, scene: str = "table.yaml", velocity_scaling: float = 0.5, acceleration_scaling: float = 0.5):
        self.robot = RobotModel.manutec_r2()
        self.scene = load_scene(paths.config_dir() / "scenes" / scene) if isinstance(scene, str) else scene
        self.checker = CollisionChecker(self.robot, self.scene)
        # What the node refuses as a start or goal in collision: states inside its safety margin too.
        self.margin_checker = CollisionChecker(self.robot, self.scene, margin=PARAMETERS["margin"][0])
        self.limits = load_joint_limits(paths.config_dir() / "joint_limits.yaml", self.robot.joint_names,
                                        self.robot.lower, self.robot.upper,
                                        self.robot.velocity).scaled(velocity_scaling, acceleration_scaling)

    def with_scene(self, scene) -> "Oracle":
        other = object.__new__(Oracle)
        other.robot, other.scene, other.limits = self.robot, scene, self.limits
        other.checker = CollisionChecker(self.robot, scene)
        other.margin_checker = CollisionChecker(self.robot, scene, margin=PARAMETERS["margin"][0])
        return other

    def recheck(self, msg, start=None, goal=None):
        """Return the problem of a JointTrajectory message (None if it is fine): names, ends, limits, collisions."""
        if tuple(msg.joint_names) != JOINTS:
            return f"joint names {list(msg.joint_names)}"
        times, positions, velocities = trajectory_arrays(msg)
        if start is not None and not np.array_equal(positions[0], np.asarray(start, float)):
            return f"first point {positions[0]} is not the start {start}"
        if goal is not None and not np.array_equal(positions[-1], np.asarray(goal, float)):
            return f"last point {positions[-1]} is not the goal {goal}"
        report = verify_trajectory(Trajectory(times, positions, velocities), self.limits, self.checker,
                                   TrajectoryOptions())
        return None if report.ok else report.reason
