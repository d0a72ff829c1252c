"""Inverse kinematics (robot/ik.py) and the robot built from URDF text (RobotModel.from_urdf_string, check_urdf)."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from aastar_ros import paths
from aastar_ros.robot.checker import CollisionChecker
from aastar_ros.robot.errors import RobotError
from aastar_ros.robot.ik import IKOptions, IKSolver, pose_error
from aastar_ros.robot.model import EXAMPLE_ROBOTS, MANUTEC_SRDF, MANUTEC_URDF, RobotModel, example_robot_data_share
from aastar_ros.robot.scene import load_scene

GOALS = [(0.6, 0.5, 1.0, 0.0, 0.8, 0.0), (-1.0, 0.2, 1.5, 0.5, 0.5, 0.5), (0.3, -0.4, 0.8, 1.0, -1.0, 2.0)]


@pytest.fixture(scope="module")
def table(r2):
    return CollisionChecker(r2, load_scene(paths.config_dir() / "scenes" / "table.yaml"), margin=0.011)


@pytest.mark.parametrize("q", GOALS)
def test_every_solution_reaches_the_pose_within_tolerance_inside_the_limits(r2, table, q):
    solver = IKSolver(r2, "load_point")
    target = r2.frame_placement(q, "load_point")
    options = IKOptions()
    result = solver.solve(target, [("start", np.zeros(6))], options, explain=table.explain)
    assert result.solutions, result.describe_failure(options)
    for s in result.solutions:
        distance, angle = pose_error(r2.frame_placement(s.q, "load_point"), target)   # independent FK
        assert distance <= options.position_tolerance and angle <= options.orientation_tolerance
        assert (distance, angle) == pytest.approx((s.position_error, s.orientation_error))
        assert np.all(s.q >= r2.lower) and np.all(s.q <= r2.upper)
        assert table.explain(s.q) is None
    # Distinct: no two kept solutions closer than options.distinct.
    for i, a in enumerate(result.solutions):
        for b in result.solutions[i + 1:]:
            assert np.max(np.abs(a.q - b.q)) >= options.distinct


def test_several_branches_are_found_and_the_given_seed_comes_first(r2):
    """Elbow up and elbow down of one pose (joint 3 of opposite signs); the start seed converges to its own."""
    q = np.array(GOALS[0])
    target = r2.frame_placement(q, "load_point")
    result = IKSolver(r2, "load_point").solve(target, [("start", q + 0.05)], IKOptions())
    assert result.solutions[0].seed == "start"
    np.testing.assert_allclose(result.solutions[0].q, q, atol=0.02)
    elbows = {bool(s.q[2] > 0) for s in result.solutions}
    assert elbows == {True, False}, [s.q.round(2) for s in result.solutions]


def test_once_a_solution_is_found_enough_after_ends_the_search_for_more(r2):
    """A solve with enough_after stops after its first solution once that time has passed (a clock that jumps
    stands for a slow machine); without it, the same solve finds several; a solve with none yet keeps going."""
    import aastar_ros.robot.ik as ik

    q = np.array(GOALS[0])
    target = r2.frame_placement(q, "load_point")
    solver = IKSolver(r2, "load_point")
    assert len(solver.solve(target, [("start", q + 0.05)], IKOptions()).solutions) >= 2
    ticks = iter(np.arange(0.0, 1000.0, 0.01))   # every look at the clock 10 ms later
    real = ik.time.monotonic
    ik.time.monotonic = lambda: float(next(ticks))
    try:
        one = solver.solve(target, [("start", q + 0.05)], IKOptions(enough_after=0.015))
        far = solver.solve(target, [("far", -q)], IKOptions(enough_after=0.015, random_seeds=3))
    finally:
        ik.time.monotonic = real
    assert len(one.solutions) == 1 and one.solutions[0].seed == "start" and one.attempts == 1
    assert far.attempts >= 2   # no solution from its first seed: it went on to the random ones
    with pytest.raises(ValueError, match="enough_after must be a number > 0"):
        IKOptions(enough_after=0.0)


def test_a_position_goal_ignores_the_orientation(r2):
    q = np.array(GOALS[1])
    target = r2.frame_placement(q, "load_point")
    tilted = pin.SE3(pin.rpy.rpyToMatrix(1.0, -0.7, 0.3) @ target.rotation, target.translation)
    strict = IKSolver(r2, "load_point").solve(tilted, [("start", q)], IKOptions(random_seeds=4))
    loose = IKSolver(r2, "load_point").solve(tilted, [("start", q)],
                                             IKOptions(random_seeds=4, orientation_tolerance=math.pi))
    assert loose.solutions and loose.solutions[0].position_error <= 1e-3
    assert loose.solutions[0].seed == "start"
    assert not strict.solutions or all(s.orientation_error <= 0.01 for s in strict.solutions)


def test_an_unreachable_pose_reports_the_closest_residual(r2):
    # 3.0 m from the shoulder (0.40 m up), which reaches 0.50 + 0.73 + 0.25 = 1.48 m: at least 1.52 m short.
    target = pin.SE3(np.eye(3), np.array([3.0, 0.0, 0.4]))
    options = IKOptions(random_seeds=6)
    result = IKSolver(r2, "load_point").solve(target, [], options)
    assert result.solutions == () and result.attempts == 6
    text = result.describe_failure(options)
    assert "closest residual" in text and "no configuration within the joint limits" in text
    assert 1.52 - 1e-6 < result.closest.position_error < 2.0


def test_solutions_that_collide_are_refused_with_the_reason(r2):
    q = np.array(GOALS[0])
    target = r2.frame_placement(q, "load_point")
    options = IKOptions(random_seeds=3)
    result = IKSolver(r2, "load_point").solve(target, [("start", q)], options,
                                              explain=lambda q: "link_6 collides with obstacle 'wall'")
    assert result.solutions == () and result.converged >= 1 and result.invalid == result.converged
    assert "every one is invalid (link_6 collides with obstacle 'wall')" in result.describe_failure(options)


def test_stop_ends_the_solve_and_options_are_checked(r2):
    target = r2.frame_placement(GOALS[0], "load_point")
    assert IKSolver(r2, "load_point").solve(target, [("start", np.zeros(6))], stop=lambda: True).attempts == 0
    with pytest.raises(RobotError, match="no link 'tcp'"):
        IKSolver(r2, "tcp")
    with pytest.raises(ValueError, match="position_tolerance must be a finite number > 0"):
        IKOptions(position_tolerance=0.0)
    with pytest.raises(ValueError, match="max_solutions must be an integer >= 1"):
        IKOptions(max_solutions=0)


def test_the_model_from_urdf_text_equals_the_model_from_the_file(r2):
    text = RobotModel.from_urdf_string(MANUTEC_URDF.read_text(), MANUTEC_SRDF.read_text())
    assert text.joint_names == r2.joint_names and text.name == r2.name
    np.testing.assert_array_equal(text.lower, r2.lower)
    np.testing.assert_array_equal(text.upper, r2.upper)
    assert [(p.first, p.second) for p in text.geometry.collisionPairs] == \
        [(p.first, p.second) for p in r2.geometry.collisionPairs]
    assert text.tip_link == r2.tip_link == "load_point"
    share = example_robot_data_share()
    for name, tip in (("ur5", "tool0"), ("panda", "panda_hand_tcp")):
        urdf, srdf = (share / f for f in EXAMPLE_ROBOTS[name])
        model = RobotModel.from_urdf_string(urdf.read_text(), srdf.read_text())   # package:// meshes resolved
        reference = RobotModel.example_robot(name)
        assert model.joint_names == reference.joint_names and model.tip_link == tip
        assert len(model.geometry.collisionPairs) == len(reference.geometry.collisionPairs)


def test_check_urdf_names_the_element(tmp_path):
    text = MANUTEC_URDF.read_text()
    with pytest.raises(RobotError, match=r"cell: link 'link_3' <collision> #0: mesh 'meshes/elbow.stl' not found"):
        RobotModel.from_urdf_string(text.replace('<box size="0.15 0.15 0.15"/>',
                                                 '<mesh filename="meshes/elbow.stl"/>'), source="cell",
                                    base_dir=tmp_path)
    with pytest.raises(RobotError, match="joint 'joint_6' on the arm's chain is continuous"):
        RobotModel.from_urdf_string(text.replace('<joint name="joint_6" type="revolute">',
                                                 '<joint name="joint_6" type="continuous">'))
    with pytest.raises(RobotError, match="the URDF is empty"):
        RobotModel.from_urdf_string("  ")
