"""The plan memory (pipeline/plan_memory.py): a pose-goal task asked again is answered from its remembered path
and trajectory only after both pass their checks in the request's own world; anything that fails there is planned
afresh, and a request that asks to learn is always searched."""

from __future__ import annotations

import numpy as np
import pytest

from aastar_ros.pipeline import codes
from aastar_ros.pipeline.plan_memory import PlanMemory
from aastar_ros.pipeline.requests import PlanRequest, PoseTarget
from aastar_ros.robot.scene import Obstacle, Scene
from aastar_ros.robot.trajectory import verify_trajectory

from pipeline_harness import make_pipeline

TOOL = "load_point"
START = np.array([-1.0, 0.2, 1.5, 0.5, 0.5, 0.5])
GOAL = np.array([0.6, 0.5, 1.0, 0.0, 0.8, 0.0])


def _pipeline(robot):
    return make_pipeline(robot)


def _request(r2, learn=False):
    return PlanRequest(start=START, pose_goals=(PoseTarget(r2.frame_placement(GOAL, TOOL), TOOL),), timeout=10.0,
                       learn=learn)


def test_a_pose_task_asked_again_is_answered_from_its_checked_path_and_trajectory(r2):
    pipeline = _pipeline(r2)
    request = _request(r2)
    first = pipeline.serve(lambda: request)
    assert first.code == codes.SUCCESS, first.message
    assert first.answered_by != "plan_memory" and "search" in first.timings
    again = pipeline.serve(lambda: request)
    assert again.code == codes.SUCCESS, again.message
    assert again.answered_by == "plan_memory" and "plan memory" in again.message
    assert "search" not in again.timings and "trajectory" not in again.timings   # no search, no new timing
    assert again.expansions == 0 and again.validity_checks > 0                   # but checked again
    assert pipeline.plan_answers.hits == 1 and pipeline.plan_answers.trajectory_hits == 1
    np.testing.assert_array_equal(again.trajectory.positions, first.trajectory.positions)
    np.testing.assert_array_equal(again.goal, first.goal)
    assert again.goal_index == first.goal_index and again.position_error == pytest.approx(first.position_error)


def test_a_remembered_path_that_collides_now_is_never_the_answer(r2):
    pipeline = _pipeline(r2)
    request = _request(r2)
    first = pipeline.serve(lambda: request)
    assert first.code == codes.SUCCESS, first.message
    # A sphere where the tool is halfway through the remembered trajectory: its start and goal stay valid.
    middle = first.trajectory.positions[len(first.trajectory.positions) // 2]
    at = r2.frame_placement(middle, TOOL).translation
    post = Obstacle("post", "sphere", (0.05,), tuple(float(v) for v in at), (0.0, 0.0, 0.0))
    pipeline.world.update(lambda scene: Scene(obstacles=scene.obstacles + (post,), attached=scene.attached))
    _, checker = pipeline.world.checker()
    assert checker.explain(START) is None and checker.explain(first.goal) is None
    assert checker.explain(middle) is not None
    limits = pipeline.limits(0.0, 0.0)
    assert not verify_trajectory(first.trajectory, limits, checker, pipeline.options.trajectory).ok
    again = pipeline.serve(lambda: request)
    assert again.answered_by != "plan_memory"
    assert pipeline.plan_answers.hits == 0 and pipeline.plan_answers.refused == 1
    if again.code == codes.SUCCESS:   # planned around the post: its trajectory passes the replay check with it
        assert verify_trajectory(again.trajectory, limits, checker, pipeline.options.trajectory).ok
        assert not np.array_equal(again.trajectory.positions, first.trajectory.positions)


def test_a_request_that_learns_is_always_searched(r2):
    pipeline = _pipeline(r2)
    first = pipeline.serve(lambda: _request(r2))
    assert first.code == codes.SUCCESS, first.message
    learning = pipeline.serve(lambda: _request(r2, learn=True))
    assert learning.code == codes.SUCCESS and learning.answered_by != "plan_memory"
    assert "search" in learning.timings and pipeline.plan_answers.hits == 0


def test_a_changed_start_or_goal_set_is_another_task_and_the_memory_is_bounded():
    from aastar_ros.robot.trajectory import JointLimits, Trajectory, TrajectoryOptions

    names = ("a", "b")
    limits = JointLimits(names, np.array([-3.0, -3.0]), np.array([3.0, 3.0]), np.ones(2), np.ones(2))
    options = TrajectoryOptions()
    traj = Trajectory(np.array([0.0, 1.0]), np.zeros((2, 2)), np.zeros((2, 2)))
    memory = PlanMemory(capacity=2)
    path = np.array([[0.0, 0.0], [1.0, 1.0]])
    memory.remember(("k",), path[0], [path[-1]], 0, path, 1.0, traj, limits, options)
    assert memory.lookup(("k",), path[0], [path[-1]], limits, options) is not None
    assert memory.lookup(("k",), path[0] + 1e-3, [path[-1]], limits, options) is None          # another start
    assert memory.lookup(("k",), path[0], [path[-1], path[-1]], limits, options) is None       # other goals
    assert memory.lookup(("other",), path[0], [path[-1]], limits, options) is None             # other constraints
    assert memory.lookup(("k",), path[0], [path[-1]], limits.scaled(0.5, 0.5), options) is None  # other limits
    for k in range(1, 3):
        memory.remember(("k",), path[0] + k, [path[-1]], 0, path, 1.0, traj, limits, options)
    assert len(memory) == 2 and memory.lookup(("k",), path[0], [path[-1]], limits, options) is None
