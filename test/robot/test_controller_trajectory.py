"""The joint_trajectory_controller's interpolation and goal checks, on hand-built trajectories with exact values."""

import numpy as np
import pytest

from aastar_ros.robot.controller_trajectory import ControllerTrajectory, GoalError, check_goal
from aastar_ros.robot.trajectory import Trajectory, replay

J = ("a", "b")


def one_joint(times, positions, velocities=None, accelerations=None):
    col = lambda rows: None if rows is None else np.asarray(rows, dtype=float)[:, None]   # noqa: E731
    return ControllerTrajectory(np.asarray(times, dtype=float), col(positions), col(velocities), col(accelerations))


def test_positions_only_is_linear():
    traj = one_joint([0.0, 2.0, 3.0], [0.0, 2.0, 1.0])
    s = traj.sample(0.5)
    assert (s.positions[0], s.velocities[0], s.accelerations[0]) == (0.5, 1.0, 0.0)
    assert traj.sample(2.5).positions[0] == 1.5 and traj.sample(2.5).velocities[0] == -1.0


def test_positions_and_velocities_are_cubic_hermite():
    traj = one_joint([0.0, 1.0], [0.0, 1.0], [0.0, 0.0])       # p = 3 t^2 - 2 t^3
    for t, p, v, a in [(0.25, 0.15625, 1.125, 3.0), (0.5, 0.5, 1.5, 0.0), (0.75, 0.84375, 1.125, -3.0)]:
        s = traj.sample(t)
        assert s.positions[0] == pytest.approx(p, abs=1e-15)
        assert s.velocities[0] == pytest.approx(v, abs=1e-15)
        assert s.accelerations[0] == pytest.approx(a, abs=1e-14)
    # Velocities at the points are met: from 1 rad/s to rest over 2 s, 1 rad.
    traj = one_joint([0.0, 2.0], [0.0, 1.0], [1.0, 0.0])       # p = t - t^3 / 4 + ... checked at the ends
    assert traj.sample(1e-9).velocities[0] == pytest.approx(1.0, abs=1e-8)
    assert traj.sample(2.0 - 1e-9).velocities[0] == pytest.approx(0.0, abs=1e-8)
    assert traj.sample(1.0).positions[0] == pytest.approx(0.5 + 2.0 * 1.0 / 8.0)   # h00 p0 + h10 h v0 + h01 p1


def test_with_accelerations_it_is_quintic():
    traj = one_joint([0.0, 1.0], [0.0, 1.0], [0.0, 0.0], [0.0, 0.0])   # p = 10 t^3 - 15 t^4 + 6 t^5
    s = traj.sample(0.25)
    assert s.positions[0] == pytest.approx(0.103515625, abs=1e-15)
    assert s.velocities[0] == pytest.approx(30 * 0.25 ** 2 - 60 * 0.25 ** 3 + 30 * 0.25 ** 4, abs=1e-14)
    assert s.accelerations[0] == pytest.approx(60 * 0.25 - 180 * 0.25 ** 2 + 120 * 0.25 ** 3, abs=1e-13)
    s = traj.sample(0.5)
    assert (s.positions[0], s.velocities[0]) == pytest.approx((0.5, 1.875)) and abs(s.accelerations[0]) < 1e-12
    # End accelerations are met.
    traj = one_joint([0.0, 1.0], [0.0, 0.0], [0.0, 0.0], [2.0, -1.0])
    assert traj.sample(0.0 + 1e-9).accelerations[0] == pytest.approx(2.0, abs=1e-6)
    assert traj.sample(1.0 - 1e-9).accelerations[0] == pytest.approx(-1.0, abs=1e-6)


def test_before_the_start_and_after_the_end_the_points_are_held():
    traj = one_joint([0.0, 1.0], [0.0, 1.0], [0.0, 0.0])
    assert traj.sample(-1.0).positions[0] == 0.0 and traj.sample(5.0).positions[0] == 1.0
    assert traj.sample(5.0).velocities[0] == 0.0


def test_a_later_first_point_starts_from_the_current_state():
    traj = one_joint([1.0, 2.0], [1.0, 3.0]).starting_from([0.0])
    assert list(traj.times) == [0.0, 1.0, 2.0]
    assert traj.sample(0.5).positions[0] == 0.5 and traj.sample(1.5).positions[0] == 2.0
    # With velocities the current velocity is the inserted point's (default zero): a cubic from rest.
    traj = one_joint([1.0], [1.0], [0.0]).starting_from([0.0])
    assert traj.sample(0.5).positions[0] == pytest.approx(0.5) and traj.sample(0.25).positions[0] == 0.15625
    moving = one_joint([1.0], [1.0], [0.0]).starting_from([0.0], [2.0])
    assert moving.sample(1e-9).velocities[0] == pytest.approx(2.0, abs=1e-7)
    # A first point at 0 is not preceded by anything (the controller jumps there); an offset shifts the times.
    assert one_joint([0.0, 1.0], [5.0, 6.0]).starting_from([0.0]).sample(0.0).positions[0] == 5.0
    late = one_joint([0.0, 2.0], [0.0, 2.0]).starting_from([9.0], offset=-0.5)
    assert late.sample(0.0).positions[0] == 0.5 and late.duration == 1.5
    early = one_joint([0.0, 1.0], [1.0, 2.0]).starting_from([0.0], offset=1.0)
    assert early.sample(0.5).positions[0] == 0.5 and early.sample(1.5).positions[0] == 1.5


def test_the_cubic_is_the_one_the_trajectory_replay_checks():
    rng = np.random.default_rng(3)
    times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.05, 0.6, 6))])
    positions = rng.uniform(-1, 1, (7, 3))
    velocities = rng.uniform(-2, 2, (7, 3))
    velocities[-1] = 0.0
    rep = replay(Trajectory(times, positions, velocities), max_step=0.01)
    traj = ControllerTrajectory(times, positions, velocities)
    h = np.diff(times)
    for q, k, s in zip(rep.positions, rep.interval, rep.s):
        assert np.allclose(traj.sample(times[k] + s * h[k]).positions, q, atol=1e-12)


def good(**changes):
    goal = dict(controller_joints=J, joint_names=("b", "a"), times=(0.5, 1.0), positions=((1, 2), (3, 4)),
                velocities=((0, 0), (0, 0)), accelerations=((), ()))
    goal.update(changes)
    return goal


def test_a_goal_is_put_into_the_controllers_joint_order():
    traj = check_goal(**good())
    assert traj.positions.tolist() == [[2, 1], [4, 3]] and traj.accelerations is None
    assert traj.times.tolist() == [0.5, 1.0] and traj.velocities.tolist() == [[0, 0], [0, 0]]


@pytest.mark.parametrize("changes, kind, message", [
    (dict(joint_names=()), "joints", "names no joints"),
    (dict(joint_names=("a", "c")), "joints", r"joint 'c' is not a joint of the controller \(a, b\)"),
    (dict(joint_names=("a", "a")), "joints", "joint 'a' is named twice"),
    (dict(joint_names=("a",), positions=((1,), (2,)), velocities=((), ())), "joints", "lacks the controller joint b"),
    (dict(times=(), positions=(), velocities=(), accelerations=()), "goal", "no points"),
    (dict(positions=((1, 2), (3,))), "goal", "point 1 has 1 positions for 2 joints"),
    (dict(velocities=((0, 0), (0,))), "goal", "point 1 has 1 velocities for 2 joints"),
    (dict(velocities=((0, 0), ())), "goal", "some points have velocities and some have none"),
    (dict(times=(1.0, 1.0)), "goal", "not strictly increasing: point 0 at 1 s, point 1 at 1 s"),
    (dict(times=(1.0, 0.5)), "goal", "not strictly increasing"),
    (dict(times=(-1.0, 0.5)), "goal", "negative time"),
    (dict(times=(0.0, float("nan"))), "goal", "point 1 has a non-finite time"),
    (dict(positions=((1, 2), (float("inf"), 4))), "goal", "point 1: position of b is inf"),
    (dict(velocities=((0, 0), (0, 0.5))), "goal", "does not come to rest: velocity of a is 0.5"),
    (dict(efforts=((), (1, 2))), "goal", "point 1 has efforts"),
])
def test_a_bad_goal_is_refused_naming_the_fault(changes, kind, message):
    with pytest.raises(GoalError, match=message) as info:
        check_goal(**good(**changes))
    assert info.value.kind == kind
