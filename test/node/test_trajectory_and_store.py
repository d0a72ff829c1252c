"""Trajectory timing and verification, message conversions and the matrix store, without ROS communication."""

from __future__ import annotations

import math
import threading

import numpy as np
import pytest
from geometry_msgs.msg import Pose
from sensor_msgs.msg import JointState
from shape_msgs.msg import SolidPrimitive

from aastar_ros import paths
from aastar_ros.core import (AdaptiveMatrix, LearnedMatrix, LearningRule, PlanResult, load_matrix, save_matrix)
from aastar_ros.node import conversions
from aastar_ros.pipeline.matrix_store import MatrixStore
from aastar_ros.robot.checker import SAFE_MARGIN, CollisionChecker
from aastar_ros.robot.model import RobotModel
from aastar_ros.robot.planner import JointSpacePlanner
from aastar_ros.robot.scene import load_scene
from aastar_ros.robot.trajectory import (LimitsFileError, Trajectory, TrajectoryError, TrajectoryOptions,
                                         load_joint_limits, replay, time_parameterize, verify_trajectory)

JOINTS = tuple(f"joint_{i}" for i in range(1, 7))


@pytest.fixture(scope="module")
def robot():
    return RobotModel.manutec_r2()


@pytest.fixture(scope="module")
def limits(robot):
    return load_joint_limits(paths.config_dir() / "joint_limits.yaml", robot.joint_names, robot.lower, robot.upper,
                             robot.velocity).scaled(0.5, 0.5)


@pytest.fixture(scope="module")
def table(robot):
    return CollisionChecker(robot, load_scene(paths.config_dir() / "scenes" / "table.yaml"))


@pytest.fixture(scope="module")
def free(robot):
    return CollisionChecker(robot, load_scene(paths.config_dir() / "scenes" / "free.yaml"))


# -- trajectories ------------------------------------------------------------------------------------------------


def test_planned_path_becomes_a_verified_trajectory(robot, limits):
    table = CollisionChecker(robot, load_scene(paths.config_dir() / "scenes" / "table.yaml"), margin=SAFE_MARGIN)
    start, goal = (-0.37, 0.12, 1.77, 0.98, 0.71, 0.63), (0.38, -0.24, 2.3, 0.61, -0.15, 1.19)
    result = JointSpacePlanner(robot, table).plan(start, goal)
    traj = time_parameterize(result.final_path, limits, table)
    assert tuple(traj.positions[0]) == start and tuple(traj.positions[-1]) == goal
    assert np.all(traj.velocities[0] == 0) and np.all(traj.velocities[-1] == 0)
    rep = replay(traj, 0.005)
    assert np.all(rep.velocity_peak <= limits.velocity * 1.001)
    assert np.all(rep.acceleration_peak <= limits.acceleration * 1.001)
    assert all(table.explain(q) is None for q in rep.positions[::3])
    # No joint can cover its distance faster than at its velocity limit.
    bound = float(np.max(np.abs(np.array(goal) - np.array(start)) / limits.velocity))
    assert traj.duration >= bound


def test_verifier_refuses_a_trajectory_too_fast(limits, free):
    q0 = np.array([0.0, 0.3, 1.2, 0.0, 0.5, 0.0])
    q1 = q0 + np.array([1.0, 0, 0, 0, 0, 0])
    traj = Trajectory(np.array([0.0, 0.2]), np.vstack([q0, q1]), np.zeros((2, 6)))   # 5 rad/s average
    report = verify_trajectory(traj, limits, free)
    assert not report.ok and "joint_1" in report.reason and "exceeds its limit" in report.reason


def test_verifier_refuses_a_trajectory_through_an_obstacle(robot, limits):
    checker = CollisionChecker(robot, load_scene(paths.config_dir() / "scenes" / "free.yaml"))
    q0 = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    q1 = np.array([0.0, 1.95, 0.0, 0.0, 0.0, 0.0])
    mid = np.array([0.0, 2.0, 0.0, 0.0, 0.0, 0.0])   # beyond q1: the floor
    assert checker.explain(mid) and checker.explain(q0) is None
    # Ends valid and slow, but the middle point dips into the floor.
    traj = Trajectory(np.array([0.0, 10.0, 20.0]), np.vstack([q0, mid, q1]), np.zeros((3, 6)))
    report = verify_trajectory(traj, limits, checker)
    assert not report.ok and "floor" in report.reason and report.kind == "collision"
    assert set(report.bad_intervals.tolist()) == {0, 1} and not checker.states_valid(report.bad_states).any()


def test_verifier_refuses_a_moving_last_point(limits, free):
    q0 = np.array([0.0, 0.3, 1.2, 0.0, 0.5, 0.0])
    traj = Trajectory(np.array([0.0, 1.0]), np.vstack([q0, q0 + 0.01]), np.vstack([np.zeros(6), np.full(6, 0.01)]))
    report = verify_trajectory(traj, limits, free)
    assert not report.ok and "rest" in report.reason


def test_refusal_names_the_attempt_and_the_bodies(robot, limits, free):
    """A path whose corner is in the floor: no blend helps, the refusal says where and which bodies."""
    path = np.array([[0.0, 0.0, 0.0, 0.0, 0.0, 0.0], [0.0, 2.0, 0.0, 0.0, 0.0, 0.0], [0.0, 1.95, 0.0, 0.0, 0.0, 0.0]])
    with pytest.raises(TrajectoryError, match="attempt 1 \\(1 corners, 0 at rest\\): cubic interpolation passes an "
                                              "invalid state between points .*floor.*the planned path itself fails"):
        time_parameterize(path, limits, free)


def test_options_refuse_impossible_values():
    for bad in (dict(max_deviation_m=-0.001), dict(max_deviation_m=math.inf), dict(verify_step_rad=0.0),
                dict(limit_tolerance=0.5), dict(blend_retries=-1), dict(blend_retries=1.5)):
        with pytest.raises(ValueError, match=next(iter(bad))):
            TrajectoryOptions(**bad)


def test_joint_limits_file_errors_name_the_joint(robot, tmp_path):
    bad = tmp_path / "limits.yaml"
    bad.write_text("joint_limits:\n  joint_1: {has_acceleration_limits: true, max_acceleration: 1.0}\n")
    with pytest.raises(LimitsFileError, match="joint_2"):
        load_joint_limits(bad, robot.joint_names, robot.lower, robot.upper, robot.velocity)
    with pytest.raises(LimitsFileError, match="not found"):
        load_joint_limits(tmp_path / "none.yaml", robot.joint_names, robot.lower, robot.upper, robot.velocity)


# -- conversions -------------------------------------------------------------------------------------------------


def test_joint_vector_reorders_and_ignores_extra_joints():
    state = JointState(name=["finger", "joint_6", "joint_1", "joint_5", "joint_4", "joint_3", "joint_2"],
                       position=[math.nan, 6.0, 1.0, 5.0, 4.0, 3.0, 2.0])
    assert conversions.joint_vector(state, JOINTS, "start").tolist() == [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]


def test_quaternion_and_rpy_agree():
    for rpy in [(0.0, 0.0, 0.0), (0.3, -0.4, 1.2), (-1.0, 0.2, -2.5)]:
        q = conversions.rpy_to_quaternion(*rpy)
        assert conversions.quaternion_to_rpy(*q) == pytest.approx(rpy, abs=1e-12)
    with pytest.raises(ValueError, match="zero"):
        conversions.quaternion_to_rpy(0, 0, 0, 0)


def test_cylinder_dimensions_are_height_then_radius():
    pose = Pose()
    obs = conversions.obstacle_from_msg("post", SolidPrimitive(type=SolidPrimitive.CYLINDER, dimensions=[0.6, 0.05]),
                                        pose)
    assert obs.shape == "cylinder" and obs.params == (0.05, 0.6)   # (radius, length) in the scene format


# -- matrix store ------------------------------------------------------------------------------------------------


def _initial():
    return AdaptiveMatrix.unit([0.1] * 6, names=JOINTS)


def _result(row: int) -> PlanResult:
    path = np.zeros((3, 6))
    return PlanResult(path=path, rows=(row, row), cost=2.0, epsilon=1.0, path_points=3, reference_points=5,
                      expansions=2, state_checks=3, motion_checks=2, time=0.01)


def test_store_serialises_concurrent_updates(tmp_path):
    store = MatrixStore(tmp_path / "m.json", _initial(), LearningRule())
    steps = []
    lock = threading.Lock()

    def work(row):
        for _ in range(10):
            step = store.update(_result(row)).step
            with lock:
                steps.append(step)

    threads = [threading.Thread(target=work, args=(r,)) for r in (1, 3, 5, 7)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(steps) == list(range(1, 41))
    saved = load_matrix(tmp_path / "m.json")
    assert saved.step == 40
    # Each row was rewarded exactly ten times: increment 1.0 per update, weights start at 1.
    for row in (1, 3, 5, 7):
        assert saved.matrix.weights[row].tolist() == [11.0] * 7
    store.close()


def test_two_stores_on_one_file_lose_nothing(tmp_path):
    path = tmp_path / "m.json"
    a = MatrixStore(path, _initial(), LearningRule())
    messages = []
    b = MatrixStore(path, _initial(), LearningRule(), log=lambda level, msg: messages.append((level, msg)))
    assert not a.shared and b.shared
    assert any(level == "warn" and "shared" in msg for level, msg in messages)
    for store, row in [(a, 0), (b, 2), (a, 4), (b, 0)]:
        store.update(_result(row))
    saved = load_matrix(path)
    assert saved.step == 4
    assert saved.matrix.weights[0, 0] == 3.0 and saved.matrix.weights[2, 0] == 2.0 and saved.matrix.weights[4, 0] == 2.0
    a.close()
    b.close()
    # With the first owner gone, a new store owns the file again.
    c = MatrixStore(path, _initial(), LearningRule())
    assert not c.shared and c.learned.step == 4
    c.close()


def test_store_moves_a_file_of_another_resolution_aside(tmp_path):
    path = tmp_path / "m.json"
    save_matrix(path, LearnedMatrix.fresh(AdaptiveMatrix.unit([0.2] * 6, names=JOINTS)))
    messages = []
    store = MatrixStore(path, _initial(), LearningRule(), log=lambda level, msg: messages.append((level, msg)))
    assert store.learned.step == 0 and store.quarantined and store.quarantined[0].exists()
    assert not path.exists()
    assert any(level == "error" and "initial matrix differs" in msg for level, msg in messages)
    store.close()
