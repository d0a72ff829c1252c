"""6D planning with Adaptive AA* on the manutec r2 and on example-robot-data robots, densely re-checked."""

from dataclasses import replace

import numpy as np
import pytest

from aastar_ros.core import CONNECT, InvalidGoalError, InvalidStartError, path_length
from aastar_ros.robot.checker import CollisionChecker
from aastar_ros.robot.model import RobotModel
from aastar_ros.robot.planner import JointSpacePlanner, PlannerOptions
from aastar_ros.robot.scene import Scene, load_scene
from aastar_ros.robot.tasks import load_tasks
from aastar_ros.robot.verify import verify_path

# Margin > max_displacement / 2: valid samples imply a collision-free continuous motion (see CollisionChecker).
PLAN_MARGIN = 0.011


def _plan_and_verify(robot, scene, start, goal, **options):
    planner = JointSpacePlanner(robot, CollisionChecker(robot, scene, margin=PLAN_MARGIN),
                                options=PlannerOptions(timeout=20.0, **options))
    result = planner.plan(start, goal)
    np.testing.assert_array_equal(result.path[0], start)
    np.testing.assert_array_equal(result.path[-1], goal)
    report = verify_path(CollisionChecker(robot, scene), result.path)
    assert report.ok, report.reason
    assert 1.0 <= result.epsilon <= planner.options.epsilon
    if planner.options.shortcut:
        short = result.shortcut_path
        assert short is not None and result.final_path is short
        np.testing.assert_array_equal(short[[0, -1]], result.path[[0, -1]])
        assert len(short) <= len(result.path) and path_length(short) <= path_length(result.path) + 1e-9
        report = verify_path(CollisionChecker(robot, scene), short)
        assert report.ok, f"shortcut path: {report.reason}"
    else:
        assert result.shortcut_path is None and result.final_path is result.path
    return result


@pytest.mark.parametrize("task_file, names", [("free.yaml", ["swing_left", "reach_up"]),
                                              ("table.yaml", ["around_box_high", "over_the_box"])])
def test_manutec_plans_bundled_tasks_collision_free(r2, tasks_dir, task_file, names):
    ts = load_tasks(tasks_dir / task_file, r2)
    scene = ts.scene()
    for t in ts:
        if t.name in names:
            result = _plan_and_verify(r2, scene, np.array(t.start), np.array(t.goal))
            if task_file == "free.yaml":
                # Every expanded point tries the goal (connect_steps = inf): in free space the start's own
                # straight connection is the answer, found by the first expansion.
                assert result.rows == (CONNECT,) and result.expansions == 1
            else:
                assert result.path_points >= 3


def test_a_one_step_goal_region_plans_free_space_on_the_lattice(r2, tasks_dir):
    task = load_tasks(tasks_dir / "free.yaml", r2).tasks[0]
    scene = load_tasks(tasks_dir / "free.yaml", r2).scene()
    planner = JointSpacePlanner(r2, CollisionChecker(r2, scene), options=PlannerOptions(connect_steps=1.0))
    result = planner.plan(task.start, task.goal)
    assert result.path_points >= 3 and result.expansions > 1
    # The last step starts within one step of the goal in every joint.
    assert np.all(np.abs(result.path[-1] - result.path[-2]) <= planner.options.joint_step + 1e-9)


def test_invalid_start_or_goal_is_explained(r2, scenes_dir):
    planner = JointSpacePlanner(r2, CollisionChecker(r2, load_scene(scenes_dir / "table.yaml")))
    with pytest.raises(InvalidStartError, match="joint_2 = 2.300 rad is above its upper limit"):
        planner.plan([0, 2.3, 0, 0, 0, 0], [0] * 6)
    with pytest.raises(InvalidGoalError, match="link_4 collides with obstacle 'box_tall'"):
        planner.plan([0] * 6, [0, 1.0, 0.6, 0, 0, 0])


@pytest.mark.parametrize("name", ["ur5"])
def test_same_planner_on_an_example_robot(name):
    robot = RobotModel.example_robot(name)
    box = Scene.from_dict({"obstacles": [{"name": "pillar", "box": {"size": [0.2, 0.2, 2.0]},
                                          "pose": {"xyz": [0.5, 0.0, 1.0]}}]})
    checker = CollisionChecker(robot, box, margin=PLAN_MARGIN)
    # Pick start and goal on both sides of the pillar: joint 1 swings the arm across it.
    rng = np.random.default_rng(3)
    base = None
    for _ in range(2000):
        q = rng.uniform(robot.lower, robot.upper)
        q0, q1 = q.copy(), q.copy()
        q0[0], q1[0] = -1.0, 1.0
        if checker.is_state_valid(q0) and checker.is_state_valid(q1) and not checker.is_motion_valid(q0, q1):
            base = (q0, q1)
            break
    assert base is not None
    result = _plan_and_verify(robot, box, *base)
    assert result.path_points > 2


def test_shortcut_is_optional_and_deterministic(r2, tasks_dir):
    ts = load_tasks(tasks_dir / "table.yaml", r2)
    task = next(t for t in ts if t.name == "around_box_high")
    start, goal = np.array(task.start), np.array(task.goal)
    plain = _plan_and_verify(r2, ts.scene(), start, goal, shortcut=False)
    first = _plan_and_verify(r2, ts.scene(), start, goal)
    again = _plan_and_verify(r2, ts.scene(), start, goal)
    np.testing.assert_array_equal(first.path, plain.path)      # the search itself is untouched
    np.testing.assert_array_equal(first.shortcut_path, again.shortcut_path)
    assert path_length(first.final_path) < path_length(plain.final_path)
    assert first.extra["shortcut_checks"] > 0 and first.time >= first.extra["shortcut_time"]


def test_anytime_search_leaves_time_for_the_shortcut(r2, tasks_dir):
    ts = load_tasks(tasks_dir / "window.yaml", r2)
    task = next(t for t in ts if t.name == "through_from_right")
    checker = CollisionChecker(r2, ts.scene(), margin=PLAN_MARGIN)
    # The forward search alone: its last lattice path here is one that corner cutting shortens.
    opts = PlannerOptions(anytime=True, final_epsilon=1.0, timeout=0.5, bidirectional=False)
    result = JointSpacePlanner(r2, checker, options=opts).plan(task.start, task.goal)
    if result.termination == "timeout":   # the search used its share: 90 % of the budget
        assert max(s[0] for s in result.solutions) <= 0.45 + 0.05
    assert path_length(result.shortcut_path) < path_length(result.path)   # the shortcut ran on the last path
    report = verify_path(CollisionChecker(r2, ts.scene()), result.shortcut_path)
    assert report.ok, report.reason
    greedy_only = JointSpacePlanner(r2, checker, options=replace(opts, anytime_shortcut_rounds=0)).plan(
        task.start, task.goal)
    if np.array_equal(greedy_only.path, result.path):   # the same last lattice path: corner cutting shortens it
        assert path_length(result.shortcut_path) < path_length(greedy_only.shortcut_path)


def test_a_shortcut_within_the_budget_is_marked_complete(r2, tasks_dir):
    tasks = load_tasks(tasks_dir / "table.yaml", r2)
    task = next(t for t in tasks if t.name == "around_box_high")
    planner = JointSpacePlanner(r2, CollisionChecker(r2, tasks.scene()))
    result = planner.plan(task.start, task.goal)
    assert len(result.path) > 2   # there was something to shortcut
    assert result.extra["shortcut_cut"] is False and result.extra["shortcut_checks"] >= 1


def test_the_search_from_the_goal_answers_with_a_path_from_the_start(r2, tasks_dir):
    """Both directions from the first expansion on the fine lattice (0.1 rad, epsilon 3): on window
    through_from_right the search from the goal finds a path first; the answer runs from the start to the goal,
    passes the dense re-check and takes fewer expansions than forward alone. With a head start of the forward search
    of 1000 expansions the forward one answers, exactly as alone."""
    ts = load_tasks(tasks_dir / "window.yaml", r2)
    task = next(t for t in ts if t.name == "through_from_right")
    start, goal = np.array(task.start), np.array(task.goal)
    fine = dict(joint_step=0.1, epsilon=3.0)
    both = _plan_and_verify(r2, ts.scene(), start, goal, bidirectional_after=0, **fine)
    assert both.direction == "reverse" and both.rows[0] == CONNECT
    forward = _plan_and_verify(r2, ts.scene(), start, goal, bidirectional=False, **fine)
    assert forward.direction == "forward" and forward.rows[-1] == CONNECT
    assert both.expansions < forward.expansions
    assert sum(both.extra["expansions_by_direction"]) == both.expansions
    ahead = _plan_and_verify(r2, ts.scene(), start, goal, bidirectional_after=1000, **fine)
    np.testing.assert_array_equal(ahead.path, forward.path)
    assert ahead.direction == "forward" and ahead.extra["expansions_by_direction"] == [forward.expansions, 0]


def test_several_goals_drop_the_invalid_ones_and_end_at_one_reached(r2, tasks_dir):
    ts = load_tasks(tasks_dir / "table.yaml", r2)
    scene = ts.scene()
    checker = CollisionChecker(r2, scene, margin=PLAN_MARGIN)
    task = next(t for t in ts if t.name == "over_the_box")
    colliding = np.array(task.goal)
    colliding[1] = 1.6      # the shoulder pitched down through the table
    assert checker.explain(colliding) is not None
    planner = JointSpacePlanner(r2, checker, options=PlannerOptions(timeout=20.0))
    result = planner.plan(task.start, np.array([colliding, task.goal]))
    assert result.goal_index == 1 and list(result.extra["invalid_goals"]) == [0]
    assert "table" in result.extra["invalid_goals"][0] or "collides" in result.extra["invalid_goals"][0]
    np.testing.assert_array_equal(result.final_path[-1], task.goal)
    assert verify_path(CollisionChecker(r2, scene), result.final_path).ok
    with pytest.raises(InvalidGoalError, match="no goal is a valid state: goal 0: .* goal 1: "):
        planner.plan(task.start, np.array([colliding, colliding]))


def test_a_planner_run_in_slices_answers_as_one_plan_and_a_monitor_can_stop_it(r2, tasks_dir):
    from aastar_ros.core import PlanCanceledError

    ts = load_tasks(tasks_dir / "table.yaml", r2)
    scene = ts.scene()
    task = next(t for t in ts if t.name == "around_box_high")
    planner = JointSpacePlanner(r2, CollisionChecker(r2, scene, margin=PLAN_MARGIN),
                                options=PlannerOptions(timeout=20.0))
    whole = planner.plan(task.start, task.goal)
    run = planner.start(task.start, task.goal)
    while not run.advance(7):
        pass
    sliced = run.result()
    np.testing.assert_array_equal(sliced.final_path, whole.final_path)
    assert (sliced.expansions, sliced.state_checks) == (whole.expansions, whole.state_checks)
    phases = []

    def stop_at_once(progress):
        phases.append(progress.phase)
        return False

    slow = JointSpacePlanner(r2, CollisionChecker(r2, scene, margin=PLAN_MARGIN),
                             options=PlannerOptions(timeout=20.0, epsilon=1.0, guide=False, bidirectional=False,
                                                    joint_step=0.1))
    with pytest.raises(PlanCanceledError):
        slow.plan(task.start, task.goal, monitor=stop_at_once)
    assert phases == ["search"]
