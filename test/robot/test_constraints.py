"""Path constraints (robot/constraints.py, pipeline/constraints.py): MoveIt's axis tolerances in both
parameterisations, joint constraints, the constrained validity of the search, the shortcut, the trajectory's
replay and the roadmap, and bad constraints named."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from aastar_ros.robot.checker import CollisionChecker
from aastar_ros.robot.constraints import (ROTATION_VECTOR, XYZ_EULER_ANGLES, ConstrainedChecker, ConstraintError,
                                          PathConstraints, joint_constraint, orientation_constraint, xyz_euler,
                                          xyz_euler_many)
from aastar_ros.robot.model import RobotModel
from aastar_ros.robot.scene import Scene

TOOL = "load_point"
START = np.array([0.0, 0.3, 1.2, 0.0, 0.5, 0.0])
#: Keeps the tool within 0.2 rad of START's orientation about x and y; the straight joint line between leaves it.
GOAL = np.array([1.01, 0.57, 1.3, -1.14, 0.86, 1.07])
TOLERANCES = (0.2, 0.2, math.pi)


@pytest.fixture(scope="module")
def robot():
    return RobotModel.manutec_r2()


def _rx(a):
    return pin.exp3(np.array([a, 0.0, 0.0]))


def _ry(a):
    return pin.exp3(np.array([0.0, a, 0.0]))


def _rz(a):
    return pin.exp3(np.array([0.0, 0.0, a]))


def test_xyz_euler_angles_are_the_intrinsic_x_y_z_rotations():
    rng = np.random.default_rng(0)
    for _ in range(200):
        a, c = rng.uniform(-math.pi, math.pi, 2)
        b = rng.uniform(-math.pi / 2 + 1e-3, math.pi / 2 - 1e-3)
        rotation = _rx(a) @ _ry(b) @ _rz(c)
        assert np.allclose(xyz_euler(rotation), [a, b, c], atol=1e-9)
        assert np.allclose(xyz_euler_many(rotation[None])[0], xyz_euler(rotation), atol=1e-12)


def test_the_two_parameterisations_measure_as_moveit(robot):
    base = robot.frame_placement(START, TOOL).rotation
    tilted = base @ _rx(0.15) @ _ry(0.1)      # diff = Rx(0.15) Ry(0.1): Euler (0.15, 0.1, 0)
    euler = orientation_constraint(robot, TOOL, base, (0.16, 0.11, 0.01), XYZ_EULER_ANGLES)
    vector = orientation_constraint(robot, TOOL, base, (0.16, 0.11, 0.01), ROTATION_VECTOR)
    diff = base.T @ tilted
    assert np.allclose(np.abs(xyz_euler(diff)), [0.15, 0.1, 0.0], atol=1e-12)
    # The rotation vector of the same rotation has a z component (the two rotations do not commute).
    assert abs(pin.log3(diff)[2]) > 0.005
    # A configuration whose tool has that orientation: the first joint turns the tool about the world's z, so
    # take the constraint's orientation from a state and compare it with another one.
    q = START + np.array([0.0, 0.0, 0.0, 0.0, 0.1, 0.0])
    pc = PathConstraints(robot, [euler])
    angles = pc.angles(q)
    assert angles[1] == pytest.approx(0.1, abs=1e-9) and angles[0] < 1e-9 and angles[2] < 1e-9
    assert pc.satisfied(q)
    assert not PathConstraints(robot, [orientation_constraint(robot, TOOL, base, (0.1, 0.09, 0.1))]).satisfied(q)
    assert PathConstraints(robot, [vector]).satisfied(q)


@pytest.mark.parametrize("parameterization", [XYZ_EULER_ANGLES, ROTATION_VECTOR])
def test_one_state_and_a_batch_give_the_same_answers(robot, parameterization):
    rotation = robot.frame_placement(START, TOOL).rotation
    pc = PathConstraints(robot, [orientation_constraint(robot, TOOL, rotation, (0.4, 0.3, 0.5), parameterization)],
                         [joint_constraint(robot, "joint_1", 0.0, 0.8, 0.6)])
    rng = np.random.default_rng(1)
    qs = START + rng.normal(scale=0.4, size=(500, 6))
    one = np.array([pc.satisfied(q) for q in qs])
    assert 50 < one.sum() < 450
    assert np.array_equal(one, pc.satisfied_many(qs))
    assert all((pc.violation(q) is None) == ok for q, ok in zip(qs, one))


def test_a_joint_constraint_keeps_its_joint_in_its_band(robot):
    pc = PathConstraints(robot, [], [joint_constraint(robot, "joint_2", 0.3, 0.1, 0.2)])
    assert pc.satisfied(START)
    assert pc.satisfied(START + [0, 0.1, 0, 0, 0, 0]) and pc.satisfied(START - [0, 0.2, 0, 0, 0, 0])
    assert not pc.satisfied(START + [0, 0.1001, 0, 0, 0, 0])
    assert "joint_2" in pc.violation(START - [0, 0.21, 0, 0, 0, 0])


def test_a_motion_whose_ends_keep_the_constraint_but_not_its_middle_is_invalid(robot):
    checker = CollisionChecker(robot, Scene(), margin=0.011)
    rotation = robot.frame_placement(START, TOOL).rotation
    pc = PathConstraints(robot, [orientation_constraint(robot, TOOL, rotation, TOLERANCES)])
    constrained = ConstrainedChecker(checker, pc)
    assert constrained.is_state_valid(START) and constrained.is_state_valid(GOAL)
    assert checker.is_motion_valid(START, GOAL)
    assert not constrained.is_motion_valid(START, GOAL)
    assert not constrained.is_segment_valid(START, GOAL, 0.01)
    line = np.linspace(START, GOAL, 50)
    assert np.array_equal(constrained.states_valid(line), [pc.satisfied(q) for q in line])
    assert "orientation constraint" in constrained.explain(line[25])
    # A motion that keeps the constraint: the first joint alone turns the tool about the world's z... which is
    # not the constraint's free axis here; a small wrist motion is.
    near = START + np.array([0.0, 0.0, 0.0, 0.0, 0.15, 0.0])
    assert constrained.is_motion_valid(START, near)


@pytest.mark.parametrize("make, words", [
    (lambda r: orientation_constraint(r, "nope", np.eye(3), (0.1, 0.1, 0.1)), "'nope' is not a link"),
    (lambda r: orientation_constraint(r, TOOL, np.eye(3), (math.nan, 0.1, 0.1)), "tolerances"),
    (lambda r: orientation_constraint(r, TOOL, np.eye(3), (0.0, 0.1, 0.1)), "tolerances"),
    (lambda r: orientation_constraint(r, TOOL, np.eye(3), (0.1, 0.1, 0.1), 7), "parameterization"),
    (lambda r: orientation_constraint(r, TOOL, 2 * np.eye(3), (0.1, 0.1, 0.1)), "not a rotation"),
    (lambda r: joint_constraint(r, "joint_9", 0.0, 0.1, 0.1), "joint_9"),
    (lambda r: joint_constraint(r, "joint_1", 0.0, 0.0, 0.1), "tolerance_above"),
    (lambda r: joint_constraint(r, "joint_1", math.nan, 0.1, 0.1), "finite"),
])
def test_bad_constraints_are_refused_naming_the_fault(robot, make, words):
    with pytest.raises(ConstraintError, match=words):
        make(robot)


# -- plans with path constraints ------------------------------------------------------------------------------


def _pipeline(robot, roadmap_dir=None):
    from pipeline_harness import make_pipeline

    pipeline = make_pipeline(robot)
    if roadmap_dir is not None:
        from aastar_ros.experience.store import RoadmapStore
        from aastar_ros.robot.experience import Experience

        pipeline.experience = Experience(RoadmapStore(roadmap_dir / "roadmap.sqlite", robot.name, robot.joint_names))
    return pipeline


def _upright():
    from aastar_ros.pipeline.constraints import OrientationRequirement

    return OrientationRequirement(TOOL, RobotModel.manutec_r2().frame_placement(START, TOOL).rotation, TOLERANCES)


@pytest.mark.parametrize("parameterization", [XYZ_EULER_ANGLES, ROTATION_VECTOR])
def test_a_constrained_plan_keeps_the_constraint_at_every_replayed_state(robot, parameterization):
    from dataclasses import replace

    from aastar_ros.pipeline import codes
    from aastar_ros.pipeline.requests import PlanRequest
    from aastar_ros.robot.trajectory import replay

    pipeline = _pipeline(robot)
    requirement = replace(_upright(), parameterization=parameterization)
    out = pipeline.serve(lambda: PlanRequest(start=START, joint_goals=(GOAL,), timeout=20.0,
                                             path_constraints=(requirement,)))
    assert out.code == codes.SUCCESS, out.message
    pc = PathConstraints(robot, [orientation_constraint(robot, TOOL, requirement.rotation, TOLERANCES,
                                                        parameterization)])
    dense = replay(out.trajectory, 0.002).positions
    worst = max(float(np.max(pc.angles(q)[:2])) for q in dense)
    assert worst <= 0.2, f"a replayed state tilts {worst:.4f} rad"
    # Without the constraint the answer is the straight line, which leaves it.
    free = pipeline.serve(lambda: PlanRequest(start=START, joint_goals=(GOAL,), timeout=20.0))
    assert free.code == codes.SUCCESS
    assert not all(pc.satisfied(q) for q in replay(free.trajectory, 0.01).positions)


def test_a_constrained_pose_goal_plan_keeps_the_constraint(robot):
    from aastar_ros.pipeline import codes
    from aastar_ros.pipeline.requests import PlanRequest, PoseTarget
    from aastar_ros.robot.trajectory import replay

    pipeline = _pipeline(robot)
    target = robot.frame_placement(GOAL, TOOL)
    out = pipeline.serve(lambda: PlanRequest(start=START, pose_goals=(PoseTarget(target, TOOL),), timeout=20.0,
                                             path_constraints=(_upright(),)))
    assert out.code == codes.SUCCESS, out.message
    pc = PathConstraints(robot, [orientation_constraint(robot, TOOL, _upright().rotation, TOLERANCES)])
    assert all(pc.satisfied(q) for q in replay(out.trajectory, 0.005).positions)


def test_starts_and_goals_outside_the_constraints_get_moveits_codes(robot):
    from aastar_ros.pipeline import codes
    from aastar_ros.pipeline.constraints import JointRequirement, OrientationRequirement
    from aastar_ros.pipeline.requests import PlanRequest

    pipeline = _pipeline(robot)
    tilted = START + np.array([0.0, 0.0, 0.0, 0.0, 0.5, 0.0])
    out = pipeline.serve(lambda: PlanRequest(start=tilted, joint_goals=(GOAL,), path_constraints=(_upright(),)))
    assert out.code == codes.START_STATE_VIOLATES_PATH_CONSTRAINTS
    assert "orientation constraint of 'load_point'" in out.message and "y 0.5000 > 0.2" in out.message
    out = pipeline.serve(lambda: PlanRequest(start=START, joint_goals=(tilted,), path_constraints=(_upright(),)))
    assert out.code == codes.GOAL_VIOLATES_PATH_CONSTRAINTS, out.message
    out = pipeline.serve(lambda: PlanRequest(start=START, joint_goals=(GOAL,), path_constraints=(
        JointRequirement("joint_1", 0.0, 0.5, 0.5),)))
    assert out.code == codes.GOAL_VIOLATES_PATH_CONSTRAINTS and "joint_1" in out.message
    out = pipeline.serve(lambda: PlanRequest(start=START, joint_goals=(GOAL,), path_constraints=(
        OrientationRequirement(TOOL, np.eye(3), (0.1, math.nan, 0.1)),)))
    assert out.code == codes.INVALID_GOAL_CONSTRAINTS and "tolerances" in out.message


def test_the_roadmap_reuses_only_edges_that_keep_the_requests_constraints(robot, tmp_path):
    from aastar_ros.pipeline import codes
    from aastar_ros.pipeline.requests import PlanRequest
    from aastar_ros.robot.experience import scene_key
    from aastar_ros.robot.trajectory import replay

    pipeline = _pipeline(robot, tmp_path)
    pc = PathConstraints(robot, [orientation_constraint(robot, TOOL, _upright().rotation, TOLERANCES)])
    checker = CollisionChecker(robot, Scene(), margin=0.011)
    assert scene_key(checker) != scene_key(ConstrainedChecker(checker, pc))
    # An unconstrained path into the roadmap, then the same task constrained: the answer keeps the constraint.
    free = pipeline.serve(lambda: PlanRequest(start=START, joint_goals=(GOAL,), timeout=20.0))
    assert free.code == codes.SUCCESS and free.roadmap_edges > 0
    out = pipeline.serve(lambda: PlanRequest(start=START, joint_goals=(GOAL,), timeout=20.0,
                                             path_constraints=(_upright(),)))
    assert out.code == codes.SUCCESS, out.message
    assert all(pc.satisfied(q) for q in replay(out.trajectory, 0.005).positions)
    # Asked again, constrained: the roadmap (now holding the constrained path) may answer; the answer still keeps it.
    again = pipeline.serve(lambda: PlanRequest(start=START, joint_goals=(GOAL,), timeout=20.0,
                                               path_constraints=(_upright(),)))
    assert again.code == codes.SUCCESS
    assert all(pc.satisfied(q) for q in replay(again.trajectory, 0.005).positions)


@pytest.mark.parametrize("parameterization", [XYZ_EULER_ANGLES, ROTATION_VECTOR])
def test_the_compiled_constrained_checks_answer_as_the_python_reference(robot, parameterization):
    from aastar_ros.robot.model import data_path
    from aastar_ros.robot.scene import load_scene

    checker = CollisionChecker(robot, load_scene(data_path("config", "scenes", "table.yaml")), margin=0.011)
    if checker.compiled_checks() is None:
        pytest.fail("the compiled checks are not installed (scripts/setup_env.sh builds them)")
    rotation = robot.frame_placement(START, TOOL).rotation
    pc = PathConstraints(robot, [orientation_constraint(robot, TOOL, rotation, (0.4, 0.3, 0.5), parameterization)],
                         [joint_constraint(robot, "joint_1", 0.0, 0.8, 0.6)])
    python = ConstrainedChecker(checker.copy(), pc, backend="python")
    native = ConstrainedChecker(checker.copy(), pc.copy(), backend="native")
    assert native.compiled and not python.compiled and native.validity_capsule() is not None
    rng = np.random.default_rng(parameterization)
    qs = START + rng.normal(scale=0.4, size=(2000, 6))
    states = np.array([python.is_state_valid(q) for q in qs])
    assert 50 < states.sum() < 1950
    assert np.array_equal(states, [native.is_state_valid(q) for q in qs])
    valid = qs[states]
    motions = [(q, q + rng.normal(scale=0.1, size=6)) for q in valid for _ in range(8)]
    expected = [python.is_motion_valid(a, b) for a, b in motions]
    assert 20 < sum(expected) < len(motions) - 20
    assert expected == [native.is_motion_valid(a, b) for a, b in motions]
    assert np.array_equal(python.states_valid(qs), native.states_valid(qs))


def test_every_state_of_a_checked_motion_keeps_the_tolerance_itself(robot):
    """The search keeps a slack inside the tolerance: a motion it accepts keeps the tolerance between its samples."""
    checker = CollisionChecker(robot, Scene(), margin=0.011)
    rotation = robot.frame_placement(START, TOOL).rotation
    pc = PathConstraints(robot, [orientation_constraint(robot, TOOL, rotation, TOLERANCES)])
    constrained = ConstrainedChecker(checker, pc)
    assert constrained.slack == pytest.approx(0.025) and constrained.rotation_step == pytest.approx(0.02)
    rng = np.random.default_rng(3)
    accepted = 0
    for _ in range(400):
        q0 = START + rng.normal(scale=0.05, size=6)
        q1 = q0 + rng.normal(scale=0.2, size=6)
        if constrained.is_state_valid(q0) and constrained.is_state_valid(q1) and constrained.is_motion_valid(q0, q1):
            accepted += 1
            dense = np.linspace(q0, q1, 400)
            assert all(pc.satisfied(q) for q in dense)
    assert accepted > 20


# -- the constrained lattice: moves that keep the constrained axes ----------------------------------------------------

#: The tool pointing straight down: joints 2, 3 and 5 are parallel (joint 4 at 0) and turn it by their sum, pi.
DOWN = np.array([0.0, 0.3, 1.2, 0.0, math.pi - 1.5, 0.0])


def _signed(*pairs):
    """The moves +-(sum of sign * e_joint) of (joint index, sign) pairs, as a set of tuples."""
    rows = set()
    for pair in pairs:
        d = np.zeros(6)
        for j, sign in pair:
            d[j] = sign
        rows |= {tuple(d + 0.0), tuple(-d + 0.0)}
    return rows


def _tangent_checker(robot, rotation, tolerances=(0.3, 0.3, math.pi)):
    pc = PathConstraints(robot, [orientation_constraint(robot, TOOL, rotation, tolerances)])
    return ConstrainedChecker(CollisionChecker(robot, Scene(), margin=0.011), pc)


def test_the_tangent_moves_of_an_upright_tool_are_its_vertical_turns_and_parallel_joints_against_each_other(robot):
    assert np.allclose(robot.frame_placement(DOWN, TOOL).rotation[:, 2], [0.0, 0.0, -1.0], atol=1e-12)
    upright = _tangent_checker(robot, np.diag([1.0, -1.0, -1.0]))
    moves = {tuple(m) for m in upright.tangent_moves([DOWN])}
    # Joint 1 (vertical) and joint 6 (the tool's axis) turn the tool about its free axis (so 1 with 6 is no new
    # move); 2, 3 and 5 are parallel.
    assert moves == _signed([(0, 1)], [(5, 1)], [(1, 1), (2, -1)], [(1, 1), (4, -1)], [(2, 1), (4, -1)])
    # With joint 4 turned, joint 5 is no longer parallel to 2 and 3; with the constraint's own rotation at a
    # state whose tool is not vertical, joint 1 tilts the tool: only joint 6 and 2 against 3 are left.
    q = DOWN + np.array([0.0, 0.0, 0.0, 0.6, -0.5, 0.0])
    own = _tangent_checker(robot, robot.frame_placement(q, TOOL).rotation)
    assert {tuple(m) for m in own.tangent_moves([q])} == _signed([(5, 1)], [(1, 1), (2, -1)])
    # A move must be tangent at every state given: joint 4 turned tilts the tool off the vertical, where joint 6
    # and 5 against 2 or 3 tilt it further; joint 1 still turns about the constraint's free (vertical) axis.
    assert {tuple(m) for m in upright.tangent_moves([DOWN, DOWN + np.array([0.0, 0.0, 0.0, 0.6, 0.0, 0.0])])} \
        == _signed([(0, 1)], [(1, 1), (2, -1)])
    # No tight axis: no tangent moves.
    assert _tangent_checker(robot, np.eye(3), (math.pi,) * 3).tangent_moves([DOWN]).shape == (0, 6)


def test_two_parallel_joints_turned_against_each_other_keep_the_orientation_exactly(robot):
    pc = PathConstraints(robot, [orientation_constraint(robot, TOOL, np.diag([1.0, -1.0, -1.0]),
                                                        (0.3, 0.3, math.pi))])
    q = DOWN + np.array([0.4, 0.0, 0.0, 0.7, 0.0, -0.2])
    for a in (0.3, -0.9):
        moved = q + a * np.array([0.0, 1.0, -1.0, 0.0, 0.0, 0.0])
        assert np.allclose(pc.angles(moved), pc.angles(q), atol=1e-12)
    assert not np.allclose(pc.angles(q + np.array([0.0, 0.3, 0.0, 0.0, 0.0, 0.0])), pc.angles(q), atol=1e-3)


def test_the_search_matrix_is_the_unit_rows_at_the_lattice_step_and_the_tangent_moves_at_the_matrix_step(robot):
    upright = _tangent_checker(robot, np.diag([1.0, -1.0, -1.0]))
    step = upright.lattice_step(0.3)
    assert step == pytest.approx((0.3 - upright.slack) * 0.5)
    matrix = upright.search_matrix(0.3, (DOWN,), rows="tangent")
    moves, costs = np.asarray(matrix.moves), np.asarray(matrix.costs)
    unit = np.zeros((12, 6))
    for j in range(6):
        unit[2 * j, j], unit[2 * j + 1, j] = -step, step
    assert np.array_equal(moves[:12], unit)
    assert np.array_equal(moves[12:], upright.tangent_moves([DOWN]) * 0.3)
    assert np.allclose(costs[:12], 1.0)                                 # "l1": the unit rows cost 1
    assert np.allclose(costs[12:], 1.01 * np.abs(moves[12:]).sum(axis=1) / step)
    euclidean = np.asarray(upright.search_matrix(0.3, (DOWN,), cost="euclidean", rows="tangent").costs)
    assert np.allclose(euclidean, np.linalg.norm(moves, axis=1) / step)
    with pytest.raises(ValueError, match="'l1' or 'euclidean'"):
        upright.search_matrix(0.3, (DOWN,), cost="manhattan")
    with pytest.raises(ValueError, match="'unit', 'tangent' or 'portfolio'"):
        upright.search_matrix(0.3, (DOWN,), rows="all")
    # The unit rows alone; both in turns (the default): the unit rows are the portfolio's initial matrix.
    units = upright.search_matrix(0.3, (DOWN,), rows="unit")
    assert np.array_equal(np.asarray(units.moves), unit) and np.allclose(np.asarray(units.costs), 1.0)
    both = upright.search_matrix(0.3, (DOWN,))
    assert both.initial == units and both.matrix == matrix
    # No state given, or none with a tangent move: the unit rows alone.
    assert upright.search_matrix(0.3, ()) == units
    # Tolerances the matrix's own rows keep: the caller's matrix.
    assert _tangent_checker(robot, np.eye(3), (1.0, 1.0, math.pi)).search_matrix(0.3, (DOWN,)) is None


def test_a_constrained_request_searches_the_tangent_matrix(robot):
    from aastar_ros.pipeline.constraints import constrained, path_constraints

    pipeline = _pipeline(robot)
    down = np.diag([1.0, -1.0, -1.0])
    from aastar_ros.pipeline.constraints import OrientationRequirement

    pc = path_constraints(robot, [OrientationRequirement(TOOL, down, (0.3, 0.3, math.pi))], DOWN)
    checker = constrained(CollisionChecker(robot, Scene(), margin=0.011), pc)
    matrix = pipeline._lattice(checker, pipeline.store.learned, (DOWN,))
    assert matrix == checker.search_matrix(pipeline.options.planner.joint_step, (DOWN,))
    assert matrix.initial.m == 12 and matrix.matrix.m == 12 + 10
    # Without constraints the learned matrix.
    assert pipeline._lattice(CollisionChecker(robot, Scene()), pipeline.store.learned, (DOWN,)) is \
        pipeline.store.learned
