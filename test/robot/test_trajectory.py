"""The trajectory step: exact profiles on hand-built paths, properties on random polylines, real checks on the
planner's paths of every bundled task set."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aastar_ros import paths
from aastar_ros.robot.checker import SAFE_MARGIN, CollisionChecker
from aastar_ros.robot.planner import JointSpacePlanner, PlannerOptions
from aastar_ros.robot.scene import Obstacle, Scene, load_scene
from aastar_ros.robot.tasks import load_tasks
from aastar_ros.robot.trajectory import (MIN_PIECE_S, MIN_SEGMENT_RAD, JointLimits, Trajectory, TrajectoryError,
                                         TrajectoryOptions, blend_polyline, corner_deviation_factors, corners,
                                         load_joint_limits, replay, time_parameterize, verify_trajectory)
from aastar_ros.robot.verify import verify_path

NAMES = tuple(f"joint_{i}" for i in range(1, 7))
LEVERS = np.array([1.9, 1.5, 1.0, 1.0, 0.3, 0.3])    # about the manutec r2's (CollisionChecker.levers)


def _limits(velocity, acceleration, bound=3.0):
    return JointLimits(NAMES, np.full(6, -bound), np.full(6, bound), np.asarray(velocity, float),
                       np.asarray(acceleration, float))


def _point(**joints):
    q = np.zeros(6)
    for name, value in joints.items():
        q[int(name[1:]) - 1] = value
    return q


def _distance_to_polyline(states: np.ndarray, polyline: np.ndarray, levers: np.ndarray) -> np.ndarray:
    """Return per state the exact lever-weighted L1 distance [m] to the nearest point of the polyline.

    Along a segment a + t d the distance sum(levers * |x - a - t d|) is convex and piecewise linear in t, so its
    minimum is at t = 0, t = 1 or a kink t = (x_j - a_j) / d_j.
    """
    best = np.full(len(states), np.inf)
    for a, b in zip(polyline[:-1], polyline[1:]):
        d = b - a
        rel = states - a
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            kinks = np.where(d != 0, rel / np.where(d != 0, d, 1.0), 0.0)
        ts = np.clip(np.concatenate([kinks, np.zeros((len(states), 1)), np.ones((len(states), 1))], axis=1), 0, 1)
        offsets = rel[:, None, :] - ts[:, :, None] * d
        best = np.minimum(best, np.min(np.abs(offsets) @ levers, axis=1))
    return best


# -- hand-built paths with exact expectations --------------------------------------------------------------------


def test_a_straight_line_is_a_rest_to_rest_trapezoid_at_the_limiting_joint():
    # joint_1 limits the motion: 2 rad at 1 rad/s and 2 rad/s^2 -> 0.5 s ramps, 1.5 s cruise; joint_2 follows.
    limits = _limits([1.0, 0.5, 1, 1, 1, 1], [2.0, 4.0, 1, 1, 1, 1])
    q0, q1 = _point(j1=0.0, j2=0.2), _point(j1=2.0, j2=0.7)
    traj = blend_polyline(np.vstack([q0, q1]), limits, LEVERS, 0.01).trajectory
    assert traj.times == pytest.approx([0.0, 0.5, 2.0, 2.5], abs=1e-12)
    assert traj.positions[:, 0] == pytest.approx([0.0, 0.25, 1.75, 2.0], abs=1e-12)
    assert traj.positions[:, 1] == pytest.approx([0.2, 0.2625, 0.6375, 0.7], abs=1e-12)
    assert traj.velocities[:, 0] == pytest.approx([0.0, 1.0, 1.0, 0.0], abs=1e-12)
    assert np.array_equal(traj.positions[0], q0) and np.array_equal(traj.positions[-1], q1)


def test_a_short_straight_line_never_reaches_the_velocity_limit():
    # 0.32 rad at 2 rad/s^2: 0.4 s up to 0.8 rad/s (below the 1 rad/s limit), 0.4 s down.
    limits = _limits([1.0] * 6, [2.0] * 6)
    traj = blend_polyline(np.vstack([_point(j1=0.0), _point(j1=0.32)]), limits, LEVERS, 0.01).trajectory
    assert traj.times == pytest.approx([0.0, 0.4, 0.8], abs=1e-12)
    assert traj.velocities[1, 0] == pytest.approx(0.8, abs=1e-12)


def test_the_cubic_interpolation_of_the_points_is_the_profile_itself():
    # The controller's cubic through points placed at the acceleration switches reproduces the trapezoid.
    limits = _limits([1.0, 0.5, 1, 1, 1, 1], [2.0, 4.0, 1, 1, 1, 1])
    traj = blend_polyline(np.vstack([_point(j1=0.0), _point(j1=2.0)]), limits, LEVERS, 0.01).trajectory
    rep = replay(traj, 0.001)
    assert rep.velocity_peak[:, 0] == pytest.approx([1.0, 1.0, 1.0], abs=1e-9)
    assert rep.acceleration_peak[:, 0] == pytest.approx([2.0, 0.0, 2.0], abs=1e-9)
    assert np.all(np.diff(rep.positions[:, 0]) >= 0) and np.all(rep.positions[:, 1:] == 0.0)


def test_a_right_angle_corner_blends_within_the_bound():
    limits = _limits([3.0] * 6, [2.0] * 6)
    polyline = np.vstack([_point(j1=0.0), _point(j1=1.0), _point(j1=1.0, j2=1.0)])
    bound = 0.01
    # G of this corner: u_in = e1, u_out = e2; min((1.9 + 1.5) / 4, 1.9 * 1.5 / (sqrt 1.9 + sqrt 1.5)^2).
    g = min((1.9 + 1.5) / 4, 1.9 * 1.5 / (math.sqrt(1.9) + math.sqrt(1.5)) ** 2)
    assert corner_deviation_factors(polyline, LEVERS) == pytest.approx([g])
    profile = blend_polyline(polyline, limits, LEVERS, bound)
    # The deviation bound decides: the blend reaches bound / G along both segments, at the speed whose blend
    # at the acceleration limit (k = 1 / 2 s^2/rad) reaches exactly that far.
    reach = bound / g
    assert profile.corner_reach[1] == pytest.approx(reach)
    assert profile.corner_speed[1] == pytest.approx(math.sqrt(2 * reach / 0.5))
    rep = replay(profile.trajectory, 0.00002)
    deviation = _distance_to_polyline(rep.positions, polyline, LEVERS)
    assert deviation.max() <= bound + 1e-12
    # The bound is tight here: at (1 - a (1 - t)^2, a t^2) the blend is 1.5 a t^2 from the first segment and
    # 1.9 a (1 - t)^2 from the second, equal at t = sqrt 1.9 / (sqrt 1.9 + sqrt 1.5), where both are G a.
    assert deviation.max() == pytest.approx(bound, rel=1e-3)
    assert np.all(rep.acceleration_peak <= limits.acceleration * (1 + 1e-9))


def test_no_deviation_stops_at_every_corner():
    limits = _limits([3.0] * 6, [2.0] * 6)
    polyline = np.vstack([_point(j1=0.0), _point(j1=1.0), _point(j1=1.0, j2=1.0), _point(j1=0.5, j2=1.2)])
    traj = blend_polyline(polyline, limits, LEVERS, 0.0).trajectory
    assert traj.stops == 2
    for corner in polyline[1:-1]:
        at = np.flatnonzero(np.all(traj.positions == corner, axis=1))
        assert len(at) == 1 and np.all(traj.velocities[at[0]] == 0)
    assert _distance_to_polyline(replay(traj, 0.001).positions, polyline, LEVERS).max() <= 1e-12


def test_no_motion_is_two_points_at_rest(r2_limits, r2):
    checker = CollisionChecker(r2, load_scene(paths.config_dir() / "scenes" / "free.yaml"))
    q = np.array([0.0, 0.3, 1.2, 0.0, 0.5, 0.0])
    for path in (np.vstack([q]), np.vstack([q, q]), np.vstack([q, q + 1e-9, q + 2e-9])):
        traj = time_parameterize(path, r2_limits, checker)
        assert traj.times.tolist() == [0.0, 0.01] and np.all(traj.velocities == 0)
        assert np.array_equal(traj.positions[0], path[0]) and np.array_equal(traj.positions[-1], path[-1])
        assert verify_trajectory(traj, r2_limits, checker).ok


def test_corners_drops_repeats_straight_points_and_keeps_the_ends():
    path = np.vstack([_point(j1=0.0), _point(j1=0.0), _point(j1=0.5), _point(j1=1.0), _point(j1=1.0, j2=1.0),
                      _point(j1=1.0, j2=1.0 - MIN_SEGMENT_RAD / 2)])
    out = corners(path)
    assert np.array_equal(out, np.vstack([path[0], path[3], path[5]]))


# -- properties on random polylines ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def r2_limits(r2):
    return load_joint_limits(paths.config_dir() / "joint_limits.yaml", r2.joint_names, r2.lower, r2.upper,
                             r2.velocity).scaled(0.5, 0.5)


def _polylines():
    """Random polylines inside the r2's joint ranges, with nearly straight corners, reversals and short steps."""
    unit = st.floats(-0.95, 0.95)
    point = st.lists(unit, min_size=6, max_size=6)
    kind = st.sampled_from(["free", "free", "free", "nearly_straight", "reverse", "short"])
    return st.tuples(point, st.lists(st.tuples(kind, point, st.floats(1e-6, 1e-2)), min_size=1, max_size=6))


@settings(derandomize=True, max_examples=150, deadline=None, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(_polylines(), st.sampled_from([0.0, 0.001, 0.011, 0.05, 1.0]))
def test_replayed_trajectories_keep_limits_ends_and_the_deviation_bound(r2, r2_limits, drawn, bound):
    first, steps = drawn
    half = (r2.upper - r2.lower) / 2
    mid = (r2.upper + r2.lower) / 2
    pts = [mid + half * np.array(first)]
    for kind, p, size in steps:
        q = mid + half * np.array(p)
        if kind == "nearly_straight" and len(pts) >= 2:
            q = pts[-1] + (pts[-1] - pts[-2]) + size * (q - mid)
        elif kind == "reverse" and len(pts) >= 2:
            q = pts[-1] - 0.5 * (pts[-1] - pts[-2])
        elif kind == "short":
            q = pts[-1] + size * (q - mid)
        pts.append(np.clip(q, r2.lower, r2.upper))
    path = np.vstack(pts)
    polyline = corners(path)
    if np.sum(np.linalg.norm(np.diff(polyline, axis=0), axis=1)) < MIN_SEGMENT_RAD:
        return   # time_parameterize answers with two points at rest (test_no_motion_is_two_points_at_rest)
    traj = blend_polyline(polyline, r2_limits, LEVERS, bound).trajectory
    assert np.all(np.diff(traj.times) >= MIN_PIECE_S * (1 - 1e-9)), (np.diff(traj.times), polyline.tolist())
    assert np.array_equal(traj.positions[0], path[0]) and np.array_equal(traj.positions[-1], path[-1])
    assert traj.times[0] == 0.0 and np.all(np.diff(traj.times) >= MIN_PIECE_S * (1 - 1e-9))
    assert np.all(traj.velocities[0] == 0.0) and np.all(traj.velocities[-1] == 0.0)
    rep = replay(traj, 0.005, LEVERS, 0.01)
    step = np.abs(np.diff(rep.positions, axis=0))
    assert step.max() <= 0.005 * (1 + 1e-9) and (step @ LEVERS).max() <= 0.01 * (1 + 1e-9)
    tol = TrajectoryOptions().limit_tolerance
    assert np.all(rep.velocity_peak <= r2_limits.velocity * (1 + tol))
    assert np.all(rep.acceleration_peak <= r2_limits.acceleration * (1 + tol))
    assert np.all(rep.positions >= r2_limits.lower - 1e-9) and np.all(rep.positions <= r2_limits.upper + 1e-9)
    assert _distance_to_polyline(rep.positions, polyline, LEVERS).max() <= bound + 1e-9
    # Against the path as given: corners() dropped only points on the line or within MIN_SEGMENT_RAD of another.
    assert _distance_to_polyline(rep.positions, path, LEVERS).max() <= bound + LEVERS.sum() * MIN_SEGMENT_RAD


def _hermite(traj, s_global):
    """Return positions, velocities, accelerations of the cubic Hermite interpolation at interval + s."""
    i = np.minimum(np.floor(s_global).astype(int), len(traj.times) - 2)
    s = (s_global - i)[:, None]
    h = np.diff(traj.times)[i][:, None]
    p0, p1 = traj.positions[i], traj.positions[i + 1]
    m0, m1 = traj.velocities[i] * h, traj.velocities[i + 1] * h
    pos = (2 * s**3 - 3 * s**2 + 1) * p0 + (s**3 - 2 * s**2 + s) * m0 + (-2 * s**3 + 3 * s**2) * p1 + (s**3 - s**2) * m1
    vel = ((6 * s**2 - 6 * s) * p0 + (3 * s**2 - 4 * s + 1) * m0 + (-6 * s**2 + 6 * s) * p1 + (3 * s**2 - 2 * s) * m1) / h
    acc = ((12 * s - 6) * p0 + (6 * s - 4) * m0 + (-12 * s + 6) * p1 + (6 * s - 2) * m1) / h**2
    return pos, vel, acc


@settings(derandomize=True, max_examples=40, deadline=None, database=None)
@given(st.integers(2, 5), st.integers(0, 2**32 - 1))
def test_replay_of_any_trajectory_against_a_brute_force_oracle(n, seed):
    """Any points, velocities and times (a message from elsewhere): exact peaks, spacing bounded along the way."""
    rng = np.random.default_rng(seed)
    times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.01, 1.0, n - 1))])
    traj = Trajectory(times, rng.uniform(-2, 2, (n, 6)), rng.uniform(-3, 3, (n, 6)) * (rng.random((n, 1)) < 0.8))
    rep = replay(traj, 0.01, LEVERS, 0.02)
    for k in range(n - 1):   # each interval on its own closed grid: the derivatives jump at points
        _, vel, acc = _hermite(traj, k + np.linspace(0.0, 1.0 - 1e-15, 5001))
        assert rep.velocity_peak[k] == pytest.approx(np.abs(vel).max(axis=0), rel=1e-6, abs=1e-9)
        assert rep.acceleration_peak[k] == pytest.approx(np.abs(acc).max(axis=0), rel=1e-9, abs=1e-9)
    fine = np.linspace(0, n - 1, 5000 * (n - 1) + 1)
    pos = _hermite(traj, fine)[0]
    # Travel along the curve between consecutive replayed states, per joint and weighted by the lever arms.
    travel = np.concatenate([np.zeros((1, 6)), np.cumsum(np.abs(np.diff(pos, axis=0)), axis=0)])
    where = rep.interval + rep.s
    assert np.all(np.diff(where) > 0)
    gaps = np.diff(np.stack([np.interp(where, fine, travel[:, j]) for j in range(6)], axis=1), axis=0)
    assert gaps.max() <= 0.01 * (1 + 1e-3) and (gaps @ LEVERS).max() <= 0.02 * (1 + 1e-3)
    assert np.allclose(rep.positions, _hermite(traj, where)[0], atol=1e-12)
    assert np.array_equal(rep.positions[0], traj.positions[0]) and np.array_equal(rep.positions[-1],
                                                                                  traj.positions[-1])


# -- real checks -------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def bundled_paths(r2):
    """Plan every bundled task with the node's defaults; return (set, task, checker, path) per task."""
    out = []
    for f in sorted((paths.config_dir() / "tasks").glob("*.yaml")):
        tasks = load_tasks(f)
        checker = CollisionChecker(r2, tasks.scene(), margin=SAFE_MARGIN, resolution=0.05)
        planner = JointSpacePlanner(r2, checker, options=PlannerOptions(timeout=10.0))
        for task in tasks:
            out.append((f.stem, task.name, checker, planner.plan(task.start, task.goal).final_path))
    return out


def test_every_bundled_plan_passes_first_time_and_the_dense_recheck(r2, r2_limits, bundled_paths):
    contact = {}
    for name, task, checker, path in bundled_paths:
        traj = time_parameterize(path, r2_limits, checker)
        label = f"{name}/{task}"
        assert traj.attempts == 1, (label, traj.notes)
        assert np.array_equal(traj.positions[0], path[0]) and np.array_equal(traj.positions[-1], path[-1]), label
        assert len(traj.times) <= 4 * (len(corners(path)) - 1), label   # a few points per straight part
        # Independent re-check: the controller's interpolation as a polyline of states 0.01 rad apart, through
        # the dense path check of robot/verify.py at 0.005 rad, against the scene without margin (contact).
        if name not in contact:
            contact[name] = CollisionChecker(r2, checker.scene)
        states = replay(traj, 0.01).positions
        report = verify_path(contact[name], states, 0.005)
        assert report.ok, (label, report.reason)


def test_a_blend_into_an_obstacle_is_made_smaller_then_stops(r2, r2_limits, sphere_in_a_corner):
    """A sphere just inside a corner of a checked path: a blend with a 1 m bound cuts into it."""
    checker, path = sphere_in_a_corner
    assert verify_path(checker, path, 0.0125).ok
    assert time_parameterize(path, r2_limits, checker).attempts == 1   # the default bound passes first time
    wide = time_parameterize(path, r2_limits, checker, TrajectoryOptions(max_deviation_m=1.0, blend_retries=3))
    assert wide.attempts > 1 and wide.stops == 0 and all("sphere" in note for note in wide.notes)
    stop = time_parameterize(path, r2_limits, checker, TrajectoryOptions(max_deviation_m=1.0, blend_retries=0))
    assert stop.attempts == 2 and stop.stops == 1
    contact = CollisionChecker(r2, checker.scene)
    for traj in (wide, stop):
        assert verify_trajectory(traj, r2_limits, contact, TrajectoryOptions(verify_step_rad=0.005)).ok
    with pytest.raises(TrajectoryError, match="attempt 1 .*sphere"):
        time_parameterize(path, r2_limits, checker, TrajectoryOptions(max_deviation_m=1.0, blend_retries=0,
                                                                      stop_at_corners=False))


def test_a_path_inside_the_margin_between_planner_samples_is_sent_only_if_its_motion_check_passes(r2, r2_limits):
    """A straight segment passes a small sphere, closest midway between two of the motion check's samples."""
    scene = load_scene(paths.config_dir() / "scenes" / "free.yaml")
    q0, q1 = np.array([-0.6, 0.3, 1.2, 0.0, 0.5, 0.0]), np.array([0.6, 0.3, 1.2, 0.0, 0.5, 0.0])
    samples = np.sort(CollisionChecker(r2, scene, margin=SAFE_MARGIN).interior_samples(q0, q1), axis=0)
    between = (samples[len(samples) // 2] + samples[len(samples) // 2 + 1]) / 2
    tool = r2.frame_position(between, "load_point")

    def with_sphere(below: float) -> CollisionChecker:
        sphere = Obstacle(name="sphere", shape="sphere", params=(0.01,),
                          xyz=(float(tool[0]), float(tool[1]), float(tool[2]) - below), rpy=(0.0, 0.0, 0.0))
        return CollisionChecker(r2, Scene(scene.obstacles + (sphere,)), margin=SAFE_MARGIN)

    # The closest sphere the motion check still accepts: found by bisection of its depth below the tool point.
    near, far = 0.0, 0.2
    assert not with_sphere(near).is_motion_valid(q0, q1) and with_sphere(far).is_motion_valid(q0, q1)
    for _ in range(25):
        mid = (near + far) / 2
        near, far = (near, mid) if with_sphere(mid).is_motion_valid(q0, q1) else (mid, far)
    accepted, refused = with_sphere(far), with_sphere(near)
    assert not accepted.is_state_valid(between) and accepted.without_margin().is_state_valid(between)
    traj = time_parameterize(np.vstack([q0, q1]), r2_limits, accepted)
    assert traj.margin_segments == (0,) and "inside the 0.011 m safety margin" in traj.notes[-1]
    assert verify_trajectory(traj, r2_limits, accepted.without_margin(), TrajectoryOptions(verify_step_rad=0.001)).ok
    with pytest.raises(TrajectoryError, match="the planned path itself fails the check"):
        time_parameterize(np.vstack([q0, q1]), r2_limits, refused)
