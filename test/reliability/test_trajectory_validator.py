"""The validator every outgoing trajectory passes (robot/trajectory.py) refuses deliberately bad trajectories."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from aastar_ros.robot.trajectory import (Trajectory, TrajectoryError, TrajectoryOptions, time_parameterize,
                                         verify_trajectory)
from aastar_ros.robot.planner import JointSpacePlanner
from aastar_ros.robot.scene import Obstacle, Scene
from rel_helpers import Oracle

START = (-1.2, 0.3, 1.2, 0.0, 0.5, 0.0)
GOAL = (1.2, 0.3, 1.2, 0.0, 0.5, 0.0)
FLOOR = Obstacle(name="floor", shape="box", params=(4.0, 4.0, 0.1), xyz=(0.0, 0.0, -0.05), rpy=(0.0, 0.0, 0.0))
OPTIONS = TrajectoryOptions()


@pytest.fixture(scope="module")
def setting():
    free = Oracle(Scene((FLOOR,)))
    path = JointSpacePlanner(free.robot, free.checker).plan(START, GOAL).path
    centre = free.robot.frame_position(path[len(path) // 2], "load_point")
    blocked = free.with_scene(Scene((FLOOR, Obstacle(name="blocker", shape="box", params=(0.3, 0.3, 0.3),
                                                     xyz=tuple(float(v) for v in centre), rpy=(0.0, 0.0, 0.0)))))
    good = time_parameterize(path, free.limits, free.checker, OPTIONS)
    return free, blocked, path, good


def _verify(oracle, traj):
    return verify_trajectory(traj, oracle.limits, oracle.checker, OPTIONS)


def test_a_good_trajectory_passes(setting):
    free, _, _, good = setting
    report = _verify(free, good)
    assert report.ok and report.checked_states > len(good.times)


def test_through_an_obstacle_is_refused_naming_the_bodies(setting):
    _, blocked, _, good = setting
    report = _verify(blocked, good)
    assert not report.ok and report.kind == "collision"
    assert "obstacle 'blocker'" in report.reason and "collides with" in report.reason


def test_the_node_pipeline_refuses_a_path_through_an_obstacle(setting):
    _, blocked, path, _ = setting
    with pytest.raises(TrajectoryError, match="obstacle 'blocker'"):
        time_parameterize(path, blocked.limits, blocked.checker, OPTIONS)


def test_over_a_velocity_limit_is_refused_naming_the_joint(setting):
    free, _, _, good = setting
    fast = Trajectory(good.times * 0.4, good.positions, good.velocities / 0.4)
    report = _verify(free, fast)
    assert not report.ok and report.kind == "rate"
    assert "exceeds its limit" in report.reason and "joint_1" in report.reason


def test_out_of_joint_limits_is_refused_naming_the_joint(setting):
    free, _, _, good = setting
    upper = free.robot.upper
    q = np.array(START)
    out = q.copy()
    out[2] = upper[2] + 0.05
    traj = Trajectory(np.array([0.0, 20.0, 40.0]), np.vstack([q, out, q]), np.zeros((3, 6)))
    report = _verify(free, traj)
    assert not report.ok and report.kind == "position"
    assert "joint_3" in report.reason and "outside its limits" in report.reason


def test_malformed_trajectories_are_refused(setting):
    free, _, _, good = setting
    nan = good.positions.copy()
    nan[len(nan) // 2, 4] = np.nan
    for bad, words in ((replace(good, positions=nan), "NaN"),
                       (replace(good, times=good.times[::-1].copy()), "increase"),
                       (replace(good, velocities=good.velocities + 0.1), "rest"),
                       (replace(good, positions=good.positions[:, :5]), "shape")):
        report = _verify(free, bad)
        assert not report.ok and words in report.reason, report.reason
