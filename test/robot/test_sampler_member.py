"""The planner's sampling member (PlannerOptions.sampler: core/rrt.py RRTConnect in turns with the search)."""

import numpy as np

from aastar_ros.robot.checker import CollisionChecker
from aastar_ros.robot.experience import matrix_answer
from aastar_ros.robot.model import RobotModel
from aastar_ros.robot.planner import JointSpacePlanner, PlannerOptions
from aastar_ros.robot.tasks import load_tasks
from aastar_ros.robot.verify import verify_path
from aastar_ros import paths

MARGIN = 0.011


def test_a_sampled_answer_is_a_checked_shortcut_path_between_start_and_goal_and_reproducible():
    robot = RobotModel.manutec_r2()
    tasks = load_tasks(paths.config_dir() / "tasks" / "window.yaml", robot)
    checker = CollisionChecker(robot, tasks.scene(), margin=MARGIN)
    # The sampler from the first turn, with many samples per expansion: it answers the harder tasks.
    opts = PlannerOptions(timeout=20.0, sampler=True, sampler_after=1, sampler_samples=50.0, bidirectional_slice=5)
    sampled = 0
    for task in tasks:
        planner = JointSpacePlanner(robot, checker, None, opts)
        result = planner.plan(task.start, task.goal)
        path = result.final_path
        np.testing.assert_array_equal(path[0], task.start)
        np.testing.assert_array_equal(path[-1], task.goal)
        report = verify_path(CollisionChecker(robot, tasks.scene()), path)
        assert report.ok, (task.name, report.reason)
        if result.matrix == "sampler":
            sampled += 1
            assert result.extra["answered_by"] == "rrtconnect" == matrix_answer(planner.matrix, result)
            assert result.shortcut_path is not None and len(result.shortcut_path) <= len(result.path)
            again = JointSpacePlanner(robot, checker, None, opts).plan(task.start, task.goal)
            np.testing.assert_array_equal(again.final_path, path)     # turns counted in samples: the same path
    assert sampled >= 1, "no task was answered by the sampling member: the test tests nothing"


def test_off_by_default_and_a_plan_without_it_never_samples():
    robot = RobotModel.manutec_r2()
    tasks = load_tasks(paths.config_dir() / "tasks" / "window.yaml", robot)
    checker = CollisionChecker(robot, tasks.scene(), margin=MARGIN)
    assert PlannerOptions().sampler is False
    for task in list(tasks)[:2]:
        result = JointSpacePlanner(robot, checker).plan(task.start, task.goal)
        assert result.matrix != "sampler" and "sampler_samples" not in result.extra
