"""Straight tool moves (robot/cartesian.py, pipeline/cartesian.py): fraction 1.0 on free lines, < 1.0 exactly where
a collision or a joint jump begins, the tool on the line within the stated bound, bad input named."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from aastar_ros.robot.cartesian import CartesianError, CartesianOptions, CartesianPlanner
from aastar_ros.robot.checker import CollisionChecker
from aastar_ros.robot.model import RobotModel
from aastar_ros.robot.scene import Obstacle, Scene

from pipeline_harness import make_pipeline

TOOL = "load_point"
START = np.array([0.0, 0.3, 1.2, 0.0, 0.5, 0.0])
#: Near the wrist singularity (joint_5 close to 0 on the way down): joints 4 and 6 turn fast there.
WRIST = np.array([0.0, 0.3, 1.2, 0.03, 0.25, 0.0])


@pytest.fixture(scope="module")
def robot():
    return RobotModel.manutec_r2()


def _line(planner, q, offset):
    here = planner.placement(q)
    return here, pin.SE3(here.rotation, here.translation + np.asarray(offset, dtype=float))


def test_a_free_line_is_followed_whole_with_each_step_on_it(robot):
    checker = CollisionChecker(robot, Scene(), margin=0.011)
    planner = CartesianPlanner(robot, TOOL)
    here, there = _line(planner, START, [0.0, 0.3, 0.0])
    path = planner.plan(START, [there], CartesianOptions(max_step=0.005), checker)
    assert path.fraction == 1.0 and path.reason == ""
    assert path.steps == 60 and len(path.states) == 61
    for k, q in enumerate(path.states):
        pose = planner.placement(q)
        expected = here.translation + (k / 60) * np.array([0.0, 0.3, 0.0])
        assert np.linalg.norm(pose.translation - expected) <= 1e-4      # the steps' IK tolerances
        assert np.linalg.norm(pin.log3(pose.rotation.T @ here.rotation)) <= 1e-3
    assert np.allclose(path.states[0], START)


def test_the_path_stops_exactly_where_the_collision_begins(robot):
    planner = CartesianPlanner(robot, TOOL)
    here, there = _line(planner, START, [0.0, 0.3, 0.0])
    # A wall across the line, its near face 0.12 m along it.
    wall = Obstacle("wall", "box", (0.5, 0.02, 0.5), tuple(here.translation + [0.0, 0.13, 0.0]), (0.0, 0.0, 0.0))
    checker = CollisionChecker(robot, Scene(obstacles=(wall,)), margin=0.011)
    path = planner.plan(START, [there], CartesianOptions(max_step=0.005), checker)
    # The same steps without collision checks, and the first of them the checker refuses (state or segment).
    free = planner.plan(START, [there], CartesianOptions(max_step=0.005, avoid_collisions=False), None)
    assert free.fraction == 1.0
    first_bad = next(k for k in range(1, len(free.states))
                     if not (checker.is_state_valid(free.states[k])
                             and checker.is_motion_valid(free.states[k - 1], free.states[k])))
    assert path.fraction == pytest.approx((first_bad - 1) / 60)
    assert np.allclose(path.states, free.states[:first_bad])
    assert f"step {first_bad} of 60" in path.reason and "obstacle 'wall'" in path.reason
    # Geometry: the tool stops short of the wall's face (by its own size and the margin).
    reached = planner.placement(path.states[-1]).translation
    assert reached[1] - here.translation[1] < 0.12
    assert 0.0 < path.fraction < 0.4


def test_without_collision_checks_the_wall_is_passed(robot):
    planner = CartesianPlanner(robot, TOOL)
    here, there = _line(planner, START, [0.0, 0.3, 0.0])
    wall = Obstacle("wall", "box", (0.5, 0.02, 0.5), tuple(here.translation + [0.0, 0.13, 0.0]), (0.0, 0.0, 0.0))
    checker = CollisionChecker(robot, Scene(obstacles=(wall,)), margin=0.011)
    path = planner.plan(START, [there], CartesianOptions(max_step=0.005, avoid_collisions=False), checker)
    assert path.fraction == 1.0


def test_the_path_stops_before_the_wrist_flip_with_an_absolute_threshold(robot):
    planner = CartesianPlanner(robot, TOOL)
    _, there = _line(planner, WRIST, [0.0, 0.0, -0.3])
    free = planner.plan(WRIST, [there], CartesianOptions(max_step=0.005), None)
    steps = np.abs(np.diff(free.states, axis=0))
    assert float(np.max(steps)) > 0.5, "the line must pass the wrist singularity"
    threshold = 0.2
    first_jump = int(np.flatnonzero(np.max(steps, axis=1) > threshold)[0]) + 1     # step number (1-based)
    path = planner.plan(WRIST, [there], CartesianOptions(max_step=0.005, revolute_jump_threshold=threshold), None)
    assert path.fraction == pytest.approx((first_jump - 1) / free.steps)
    assert np.allclose(path.states, free.states[:first_jump])
    assert float(np.max(np.abs(np.diff(path.states, axis=0)))) <= threshold
    assert "joint jump" in path.reason and f"step {first_jump} of" in path.reason
    # It is the wrist: joint_5 is near its singularity where the path stops.
    assert abs(free.states[first_jump, 4]) < 0.06


def test_moveits_relative_jump_test_cuts_before_the_jump(robot):
    states = np.zeros((21, 6))
    states[:, 0] = np.arange(21) * 0.01
    states[12:, 3] += 0.5                  # a jump of 0.5 rad between states 11 and 12 (step 12)
    assert CartesianPlanner.relative_jump(states, 5.0) == 11
    assert CartesianPlanner.relative_jump(states, 0.0) is None
    assert CartesianPlanner.relative_jump(states[:8], 5.0) is None     # under 10 steps: not tested, as MoveIt
    planner = CartesianPlanner(robot, TOOL)
    _, there = _line(planner, WRIST, [0.0, 0.0, -0.3])
    free = planner.plan(WRIST, [there], CartesianOptions(max_step=0.005), None)
    path = planner.plan(WRIST, [there], CartesianOptions(max_step=0.005, jump_threshold=4.0), None)
    distances = np.sum(np.abs(np.diff(free.states, axis=0)), axis=1)
    cut = int(np.flatnonzero(distances > 4.0 * np.mean(distances))[0])
    assert len(path.states) == cut + 1 and path.fraction == pytest.approx(cut / free.steps)


def test_a_joint_limit_ends_the_path_with_its_name(robot):
    planner = CartesianPlanner(robot, TOOL)
    _, there = _line(planner, WRIST, [0.0, 0.0, -0.3])
    path = planner.plan(WRIST, [there], CartesianOptions(max_step=0.005), None)
    assert path.fraction < 1.0 and "joint_4" in path.reason and "limit" in path.reason
    assert robot.limit_violation(path.states[-1]) is None


def test_waypoints_and_rotations_are_interpolated_in_steps(robot):
    planner = CartesianPlanner(robot, TOOL)
    here = planner.placement(START)
    turn = pin.SE3(here.rotation @ pin.exp3(np.array([0.0, 0.0, 0.3])), here.translation + [0.0, 0.0, 0.02])
    back = pin.SE3(here.rotation, here.translation + [0.0, 0.1, 0.02])
    path = planner.plan(START, [turn, back], CartesianOptions(max_step=0.005), None)
    assert path.steps == 6 + 20          # 0.3 rad at 0.05 rad per step, then 0.1 m at 5 mm
    assert path.fraction == 1.0
    end = planner.placement(path.states[-1])
    assert np.linalg.norm(end.translation - back.translation) <= 1e-4


@pytest.mark.parametrize("options, words", [
    (dict(max_step=0.0), "max_step"),
    (dict(max_step=math.nan), "max_step"),
    (dict(jump_threshold=-1.0), "jump_threshold"),
    (dict(revolute_jump_threshold=math.inf), "revolute_jump_threshold"),
])
def test_bad_options_are_refused_by_name(options, words):
    with pytest.raises(CartesianError, match=words):
        CartesianOptions(**options)


def test_an_empty_waypoint_list_and_an_unknown_link_are_refused(robot):
    with pytest.raises(CartesianError, match="no_such_link"):
        CartesianPlanner(robot, "no_such_link")
    with pytest.raises(CartesianError, match="empty"):
        CartesianPlanner(robot, TOOL).plan(START, [], CartesianOptions())


# -- the pipeline's straight move: the timed trajectory keeps the tool on the line -------------------------------


def _pipeline(robot, scene=Scene()):
    return make_pipeline(robot, scene)


@pytest.mark.parametrize("offset", [[0.0, 0.3, 0.0], [0.0, 0.0, -0.3], [0.2, 0.2, -0.1], [-0.3, 0.0, 0.0]])
def test_the_timed_straight_move_keeps_the_tool_within_its_bound(robot, offset):
    from aastar_ros.pipeline import codes
    from aastar_ros.pipeline.cartesian import CartesianRequest, serve_cartesian
    from aastar_ros.robot.cartesian import segment_distance
    from aastar_ros.robot.trajectory import replay

    pipeline = _pipeline(robot)
    here = robot.frame_placement(START, TOOL)
    there = pin.SE3(here.rotation, here.translation + np.asarray(offset))
    out = serve_cartesian(pipeline, lambda: CartesianRequest(waypoints=(there,), start=START, max_step=0.005))
    assert out.code == codes.SUCCESS, out.message
    assert out.fraction == 1.0
    # Measured here again, independently: the tool over a replay four times as dense as the node's check.
    dense = replay(out.trajectory, 0.003).positions
    tool = np.array([robot.frame_placement(q, TOOL).translation for q in dense])
    farthest = float(np.max(segment_distance(tool, np.array([here.translation, there.translation]))))
    assert farthest <= out.deviation_bound, f"{farthest * 1e3:.3f} mm > {out.deviation_bound * 1e3:.3f} mm"
    assert out.deviation_bound <= 0.0016
    assert np.allclose(out.trajectory.positions[0], START)


def test_the_pipeline_refuses_bad_straight_moves_naming_the_fault(robot):
    from aastar_ros.pipeline import codes
    from aastar_ros.pipeline.cartesian import CartesianRequest, serve_cartesian
    from aastar_ros.pipeline.constraints import OrientationRequirement

    pipeline = _pipeline(robot)
    here = robot.frame_placement(START, TOOL)
    cases = [
        (CartesianRequest(waypoints=(), start=START), codes.INVALID_REQUEST, "empty"),
        (CartesianRequest(waypoints=(here,), start=START, max_step=-0.01), codes.INVALID_REQUEST, "max_step"),
        (CartesianRequest(waypoints=(here,), start=START, link="nope"), codes.INVALID_LINK_NAME, "nope"),
        (CartesianRequest(waypoints=(here,), start=START, path_constraints=(
            OrientationRequirement(TOOL, here.rotation, (math.nan, 0.1, 0.1)),)), codes.INVALID_GOAL_CONSTRAINTS,
         "tolerances"),
        (CartesianRequest(waypoints=(here,), start=START, path_constraints=(
            OrientationRequirement("nope", here.rotation, (0.1, 0.1, 0.1)),)), codes.INVALID_LINK_NAME, "nope"),
        (CartesianRequest(waypoints=(here,), start=START, path_constraints=(
            OrientationRequirement(TOOL, np.eye(3), (0.1, 0.1, 0.1)),)),
         codes.START_STATE_VIOLATES_PATH_CONSTRAINTS, "orientation constraint"),
    ]
    for request, code, words in cases:
        out = serve_cartesian(pipeline, lambda: request)
        assert out.code == code and words in out.message, (request, out.code, out.message)
        assert out.trajectory is None


# -- the batched checks of plan against the step-by-step reference -------------------------------------------------


def _same_answer(a, b):
    assert a.reason == b.reason
    assert a.fraction == b.fraction and a.steps == b.steps
    assert np.array_equal(a.states, b.states)
    assert len(a.targets) == len(b.targets) and all(np.array_equal(x.homogeneous, y.homogeneous)
                                                     for x, y in zip(a.targets, b.targets))
    assert np.array_equal(a.line, b.line)


def _plan_cases(robot):
    from aastar_ros.robot.constraints import ConstrainedChecker, ConstraintsOnlyChecker, PathConstraints
    from aastar_ros.robot.constraints import joint_constraint

    free = CollisionChecker(robot, Scene(), margin=0.011)
    planner = CartesianPlanner(robot, TOOL)
    here = planner.placement(START)
    wall = Obstacle("wall", "box", (0.5, 0.02, 0.5), tuple(here.translation + [0.0, 0.13, 0.0]), (0.0, 0.0, 0.0))
    walled = CollisionChecker(robot, Scene(obstacles=(wall,)), margin=0.011)
    # Joint 1 kept within 0.15 rad of the start: a sideways line leaves it part-way.
    # A small post on the line between the second and third of 0.1 m steps: both states clear, the segment not.
    post = Obstacle("post", "box", (0.005, 0.005, 0.005), tuple(here.translation + [0.0, 0.16, 0.0]), (0.0, 0.0, 0.0))
    joint_1 = PathConstraints(robot, [], [joint_constraint(robot, "joint_1", float(START[0]), 0.15, 0.15)])
    step = CartesianOptions(max_step=0.005)
    cases = []
    for offset in ([0.0, 0.3, 0.0], [0.0, 0.0, -0.3], [0.2, 0.2, -0.1], [-0.3, 0.0, 0.0]):
        cases.append(("free " + str(offset), START, [_line(planner, START, offset)[1]], step, free))
    cases += [
        ("wall", START, [_line(planner, START, [0.0, 0.3, 0.0])[1]], step, walled),
        ("wall, no collision checks", START, [_line(planner, START, [0.0, 0.3, 0.0])[1]],
         CartesianOptions(max_step=0.005, avoid_collisions=False), walled),
        ("wrist: joint limit", WRIST, [_line(planner, WRIST, [0.0, 0.0, -0.3])[1]], step, free),
        ("wrist: absolute threshold", WRIST, [_line(planner, WRIST, [0.0, 0.0, -0.3])[1]],
         CartesianOptions(max_step=0.005, revolute_jump_threshold=0.2), free),
        ("wrist: relative test", WRIST, [_line(planner, WRIST, [0.0, 0.0, -0.3])[1]],
         CartesianOptions(max_step=0.005, jump_threshold=4.0), None),
        ("deviation", START, [_line(planner, START, [0.0, 0.0, -0.3])[1]],
         CartesianOptions(max_step=0.005, deviation=2e-6), free),
        ("out of reach", START, [_line(planner, START, [0.0, 0.0, 3.0])[1]], step, free),
        ("joint constraint with collisions", START, [_line(planner, START, [0.0, 0.3, 0.0])[1]], step,
         ConstrainedChecker(free, joint_1)),
        ("joint constraint alone", START, [_line(planner, START, [0.0, 0.3, 0.0])[1]],
         CartesianOptions(max_step=0.005, avoid_collisions=False), ConstraintsOnlyChecker(free, joint_1)),
        ("a post between two steps", START, [_line(planner, START, [0.0, 0.3, 0.0])[1]],
         CartesianOptions(max_step=0.1, deviation=0.05), CollisionChecker(robot, Scene(obstacles=(post,)))),
        ("two waypoints and a turn", START, [
            pin.SE3(here.rotation @ pin.exp3(np.array([0.0, 0.0, 0.3])), here.translation + [0.0, 0.0, 0.02]),
            pin.SE3(here.rotation, here.translation + [0.0, 0.1, 0.02])], step, walled),
    ]
    return planner, cases


def test_the_batched_plan_answers_as_the_step_by_step_reference(robot):
    _, cases = _plan_cases(robot)
    planner = CartesianPlanner(robot, TOOL, backend="python")     # the reference's own arithmetic: equal bit for bit
    reasons = []
    for name, start, waypoints, options, checker in cases:
        batched = planner.plan(start, waypoints, options, checker)
        reference = planner.plan_step_by_step(start, waypoints, options, checker)
        try:
            _same_answer(batched, reference)
        except AssertionError as exc:
            raise AssertionError(f"{name}: {batched.reason!r} / {reference.reason!r}") from exc
        reasons.append(reference.reason)
    # Every way a path ends is among the cases: complete, each check of a step, and MoveIt's relative test.
    assert "" in reasons
    for words in ("no joint solution", "joint_4", "revolute jump threshold", "leaves the line", "invalid state",
                  "obstacle 'wall'", "joint_1", "the segment from the previous step",
                  "jump_threshold 4"):
        assert any(words in r for r in reasons), (words, reasons)


def _native_planner(robot):
    try:
        return CartesianPlanner(robot, TOOL, backend="native")
    except CartesianError as exc:
        pytest.skip(str(exc))


def test_the_compiled_loops_answer_as_the_python_reference(robot):
    native = _native_planner(robot)
    python, cases = _plan_cases(robot)
    python = CartesianPlanner(robot, TOOL, backend="python")
    assert (native.backend, python.backend) == ("native", "python")
    for name, start, waypoints, options, checker in cases:
        a = python.plan(start, waypoints, options, checker)
        b = native.plan(start, waypoints, options, checker)
        # The same steps and the same stop, the solutions equal to rounding (the 6 x 6 solve is Eigen's).
        assert (b.reason, b.fraction, b.steps, b.states.shape) == (a.reason, a.fraction, a.steps, a.states.shape), name
        assert np.allclose(b.states, a.states, rtol=0.0, atol=1e-12), name
        chords = checker if options.avoid_collisions else None
        ta, tb = python.thin(a, options, chords), native.thin(b, options, chords)
        assert tb.shape == ta.shape and np.allclose(tb, ta, rtol=0.0, atol=1e-12), name
    qs = np.random.default_rng(5).uniform(robot.lower, robot.upper, size=(50, robot.dof))
    assert np.allclose(native.positions(qs), python.positions(qs), rtol=0.0, atol=1e-12)


def test_the_compiled_chord_test_refuses_what_the_python_one_refuses(robot):
    native = _native_planner(robot)
    python = CartesianPlanner(robot, TOOL, backend="python")
    path = python.plan(START, [_line(python, START, [0.0, 0.0, -0.3])[1]], CartesianOptions(max_step=0.005), None)
    a, b = path.line[0], path.line[1]
    verdicts = []
    for deviation in (1e-5, 1e-4, 3e-4, 1e-3):
        options = CartesianOptions(max_step=0.005, deviation=deviation)
        for j in range(2, 61, 3):
            ok = python._chord_ok(path.states, 0, j, a, b, options, None)
            assert native._chord_ok(path.states, 0, j, a, b, options, None) == ok, (deviation, j)
            verdicts.append(ok)
    assert any(verdicts) and not all(verdicts)      # both kinds of chord compared


def test_an_unknown_backend_is_refused(robot):
    with pytest.raises(CartesianError, match="backend"):
        CartesianPlanner(robot, TOOL, backend="fortran")
