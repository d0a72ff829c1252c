"""The constrained benchmark (bench/constrained.py): the walk generator's tasks are feasible under the constraint
(their witness passes the same checks), the summary's ratios, and the planners named on the command line."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aastar_ros.bench import constrained as bench
from aastar_ros.robot.checker import SAFE_MARGIN, CollisionChecker
from aastar_ros.robot.constraints import ConstrainedChecker
from aastar_ros.robot.model import RobotModel


@pytest.fixture(scope="module")
def robot():
    return RobotModel.manutec_r2()


def test_a_walk_task_is_feasible_under_the_constraint_and_needs_a_plan(robot):
    name, scene, tasks = bench.workcell_tasks(robot, 1000, per_workcell=2, generator="walk")
    assert name == "boxes_1000" and len(tasks) == 2
    constrained = ConstrainedChecker(CollisionChecker(robot, scene, margin=SAFE_MARGIN, resolution=0.05),
                                     bench.constraints_of(robot))
    for task in tasks:
        assert np.array_equal(task.witness[0], task.start) and np.array_equal(task.witness[-1], task.goal)
        assert bench.path_keeps(constrained, task.witness)
        assert not constrained.is_motion_valid(task.start, task.goal)
        move = np.linalg.norm(robot.frame_position(task.start, bench.TOOL) - robot.frame_position(task.goal, bench.TOOL))
        assert move >= bench.MIN_TOOL_MOVE
    # The seed alone decides them.
    again = bench.workcell_tasks(robot, 1000, per_workcell=2, generator="walk")[2]
    assert [t.name for t in again] == [t.name for t in tasks]
    assert all(np.array_equal(a.goal, b.goal) for a, b in zip(again, tasks))
    with pytest.raises(ValueError, match="unknown task generator 'bins'"):
        bench.workcell_tasks(robot, 1000, generator="bins")


def test_path_keeps_refuses_a_path_whose_segment_leaves_the_constraint(robot):
    _, scene, tasks = bench.workcell_tasks(robot, 1000, per_workcell=1, generator="walk")
    constrained = ConstrainedChecker(CollisionChecker(robot, scene, margin=SAFE_MARGIN, resolution=0.05),
                                     bench.constraints_of(robot))
    task = tasks[0]
    assert bench.path_keeps(constrained, task.witness)
    assert not bench.path_keeps(constrained, np.array([task.start, task.goal]))


def _row(name, aastar, rejection):
    return {"task": name, "aastar": aastar, "ompl_rejection": rejection}


def test_the_summary_takes_median_and_p90_ratios_over_the_tasks_both_solved():
    rows = [_row("a", (True, 0.1, ""), (True, 1.0, "")),          # 0.1
            _row("b", (True, 0.4, ""), (True, 0.5, "")),          # 0.8
            _row("c", (True, 0.3, ""), (True, 0.1, "")),          # 3.0
            _row("d", (True, 0.2, ""), (False, 10.0, "timeout")),
            _row("e", (False, 10.0, "budget"), (True, 2.0, "")),
            _row("f", (False, 10.0, "budget"), (False, 10.0, "timeout"))]
    lines = []
    summary = bench.summarise(rows, lines.append, ("aastar", "ompl_rejection"))
    assert summary["tasks"] == 6 and summary["solved_by_any"] == 5
    assert summary["aastar"]["solved"] == 4 and summary["ompl_rejection"]["solved"] == 4
    assert summary["ratio_ompl_rejection"] == pytest.approx(0.8)
    assert summary["p90_ratio_ompl_rejection"] == pytest.approx(3.0)
    assert summary["missed_ompl_rejection"] == ["e"]
    assert "ratio_ompl_projection" not in summary
    assert any("median time ratio 0.800, p90 3.000 over 3 tasks" in line for line in lines)
    empty = bench.summarise([_row("f", (False, 1.0, ""), (False, 1.0, ""))], lines.append, ("aastar", "ompl_rejection"))
    assert math.isnan(empty["ratio_ompl_rejection"])


def test_an_unknown_planner_is_refused_by_name():
    with pytest.raises(SystemExit, match="unknown planner.*chomp"):
        bench.main(["--seeds", "1000", "--planners", "aastar,chomp"])
