"""The trajectory step's distance queries: blends widened by the clearance at their corner, replay checks left out
where a distance query proves the robot far from everything, the compiled queries equal to the Python ones, and
jerk-limited trajectories (Ruckig) within their jerk limit."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aastar_ros import paths
from aastar_ros.robot.checker import SAFE_MARGIN, CollisionChecker
from aastar_ros.robot.clearance import Clearance, clearance_of
from aastar_ros.robot.planner import JointSpacePlanner, PlannerOptions
from aastar_ros.robot.scene import Obstacle, Scene, load_scene
from aastar_ros.robot.tasks import load_tasks
from aastar_ros.robot.trajectory import (LimitsFileError, TrajectoryOptions, blend_polyline, corner_deviations,
                                         corners, jerk_limits, load_joint_limits, replay, states_to_check,
                                         time_parameterize, verify_trajectory)
from aastar_ros.robot.verify import verify_path

try:
    from aastar_native import _clearance  # noqa: F401
    HAVE_NATIVE = True
except ImportError:
    HAVE_NATIVE = False

native_only = pytest.mark.skipif(not HAVE_NATIVE, reason="aastar_native._clearance is not built")


@pytest.fixture(scope="module")
def r2_limits(r2):
    return load_joint_limits(paths.config_dir() / "joint_limits.yaml", r2.joint_names, r2.lower, r2.upper,
                             r2.velocity).scaled(0.5, 0.5)


def _two_corners():
    """A path turning twice: joint_1 forward, joint_2 up, joint_1 forward again."""
    return np.array([[-0.8, 0.3, 1.2, 0.0, 0.5, 0.0], [0.0, 0.3, 1.2, 0.0, 0.5, 0.0],
                     [0.0, 0.9, 1.2, 0.0, 0.5, 0.0], [0.8, 0.9, 1.2, 0.0, 0.5, 0.0]])


def _near_second_corner(r2, gap: float) -> Obstacle:
    """A small sphere beyond the second corner, on the line the path leaves there (the blend cuts the corner on
    the other side), about `gap` from the tool."""
    path = _two_corners()
    beyond = path[2] + 0.06 * np.array([0, 1.0, 0, 0, 0, 0])
    tool, at_corner = r2.frame_position(beyond, "load_point"), r2.frame_position(path[2], "load_point")
    direction = (tool - at_corner) / np.linalg.norm(tool - at_corner)
    centre = at_corner + direction * (gap + 0.02)
    return Obstacle(name="sphere", shape="sphere", params=(0.02,), xyz=tuple(float(v) for v in centre),
                    rpy=(0.0, 0.0, 0.0))


def test_a_corner_far_from_obstacles_is_blended_wider_than_one_near_an_obstacle(r2, r2_limits):
    free = load_scene(paths.config_dir() / "scenes" / "free.yaml")
    checker = CollisionChecker(r2, Scene(free.obstacles + (_near_second_corner(r2, 0.08),)), margin=SAFE_MARGIN)
    path = _two_corners()
    assert verify_path(checker, path, 0.0125).ok
    clear = clearance_of(checker)(path[1:3])
    assert clear[0] > 0.15 and 0.0 < clear[1] < 0.05, clear   # the first corner is far, the second near

    polyline = corners(path)
    wide = corner_deviations(polyline, checker, TrajectoryOptions())
    fixed = corner_deviations(polyline, checker, TrajectoryOptions(clearance_blends=False))
    assert np.all(fixed == SAFE_MARGIN) and wide[0] > wide[1] >= SAFE_MARGIN
    reach = blend_polyline(polyline, r2_limits, checker.levers, wide).corner_reach[1:3]
    reach_fixed = blend_polyline(polyline, r2_limits, checker.levers, fixed).corner_reach[1:3]
    assert reach[0] > 1.5 * reach[1], reach          # far: wide; near: tight
    assert reach[0] > 1.5 * reach_fixed[0]           # wider than the margin allows

    traj = time_parameterize(path, r2_limits, checker)
    slow = time_parameterize(path, r2_limits, checker, TrajectoryOptions(clearance_blends=False))
    assert traj.attempts == 1 and traj.duration < slow.duration
    contact = CollisionChecker(r2, checker.scene)   # no margin: contact only, checked densely
    assert verify_trajectory(traj, r2_limits, contact, TrajectoryOptions(verify_step_rad=0.005,
                                                                         skip_far_checks=False)).ok
    # The blend near the sphere keeps the margin: every replayed state is valid for the planning checker.
    rep = replay(traj, 0.005, checker.levers, checker.max_displacement)
    assert np.all(checker.states_valid(rep.positions))


def test_clearance_bounds_every_nearby_state(r2):
    """The clearance's promise: every state within it (through the lever arms) keeps every margin."""
    scene = load_scene(paths.config_dir() / "scenes" / "shelf.yaml")
    checker = CollisionChecker(r2, scene, margin=SAFE_MARGIN, backend="python")
    clear = Clearance(checker)
    rng = np.random.default_rng(3)
    tried = 0
    for q in rng.uniform(r2.lower, r2.upper, (400, 6)):
        c = clear(q)[0]
        if not c > 0:
            continue
        tried += 1
        offsets = rng.normal(size=(20, 6))
        offsets *= (0.999 * c / (np.abs(offsets) @ checker.levers))[:, None]
        assert np.all(checker.states_valid(np.clip(q + offsets, r2.lower, r2.upper)))
    assert tried > 50


def assert_same_clearance(native, python, what):
    """The compiled and the Python clearances of the same states agree within Coal's tolerances.

    Coal warm-starts GJK and EPA from the pair's previous query, and the two sides query the pairs in different
    orders (the compiled one leaves out pairs whose boxes are far), so their answers are not bit-equal. Apart
    (GJK, tolerance 1e-6 m, which the replay check's 1e-6 m allowance covers) they agree within 1e-6 m; in contact
    (EPA's penetration depth) within 1e-5 m, measured up to 1.5e-6 m, and a contact is never apart on the other
    side. A state in contact is always checked, so its depth changes no decision.
    """
    native, python = np.asarray(native), np.asarray(python)
    np.testing.assert_array_equal(np.isinf(native), np.isinf(python), err_msg=what)
    finite = np.isfinite(native)
    apart = finite & (native > 0) & (python > 0)
    contact = finite & ~apart
    assert not np.any(contact & (np.maximum(native, python) > 1e-5)), f"{what}: apart on one side only"
    np.testing.assert_allclose(native[apart], python[apart], rtol=0, atol=1e-6, err_msg=what)
    np.testing.assert_allclose(native[contact], python[contact], rtol=0, atol=1e-5, err_msg=what)


def _replayed_states(checker, limits, path):
    traj = blend_polyline(corners(path), limits, checker.levers, SAFE_MARGIN).trajectory
    return replay(traj, TrajectoryOptions().verify_step_rad, checker.levers, checker.max_displacement).positions


@pytest.fixture(scope="module")
def bundled(r2):
    """(checker, planned path) of every bundled task, evaluation and training sets (the compiled checks)."""
    out = []
    for task_file in sorted((paths.config_dir() / "tasks").glob("*.yaml")):
        ts = load_tasks(task_file)
        checker = CollisionChecker(r2, ts.scene(), margin=SAFE_MARGIN)
        planner = JointSpacePlanner(r2, checker, options=PlannerOptions(timeout=10.0))
        for task in ts.tasks:
            out.append((task_file.stem, checker, planner.plan(task.start, task.goal).final_path))
    return out


@native_only
def test_compiled_queries_equal_python_on_every_bundled_task(r2_limits, bundled):
    """Compiled distance queries and the compiled states_to_check answer as the Python references, and the
    trajectory step with checks left out returns the very trajectory (and the same verdict) as with all checks."""
    assert len(bundled) >= 20
    fewer = 0
    for name, checker, path in bundled:
        states = _replayed_states(checker, r2_limits, path)
        native, python = clearance_of(checker, "native"), clearance_of(checker, "python")
        assert type(native).__name__ == "NativeClearance" and isinstance(python, Clearance)
        assert_same_clearance(native(states), python(states), name)
        forced = np.zeros(len(states), dtype=bool)
        forced[::17] = True
        travel = checker.max_displacement
        np.testing.assert_array_equal(native.states_to_check(states, travel, forced, 8),
                                      states_to_check(states, python, travel, forced), err_msg=name)
        skipped = time_parameterize(path, r2_limits, checker)
        full = time_parameterize(path, r2_limits, checker, TrajectoryOptions(skip_far_checks=False))
        assert skipped.checked_states == full.checked_states, name
        traj = blend_polyline(corners(path), r2_limits, checker.levers, SAFE_MARGIN).trajectory
        some, every = (verify_trajectory(traj, r2_limits, checker, TrajectoryOptions(skip_far_checks=skip))
                       for skip in (True, False))
        assert (some.ok, some.checked_states) == (every.ok, every.checked_states), name
        assert some.state_checks <= every.state_checks == every.checked_states, name
        fewer += some.state_checks < every.state_checks
        assert (skipped.attempts, skipped.stops, skipped.margin_segments) == \
            (full.attempts, full.stops, full.margin_segments), name
        for a, b in ((skipped.times, full.times), (skipped.positions, full.positions),
                     (skipped.velocities, full.velocities)):
            np.testing.assert_array_equal(a, b, err_msg=name)
    assert fewer > len(bundled) / 2


@native_only
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**31 - 1), scene=st.sampled_from(["shelf", "table", "window"]))
def test_compiled_queries_equal_python_on_generated_paths(r2, r2_limits, scene_checkers, seed, scene):
    """Random polylines (valid or not) in the bundled scenes: the same clearance, the same states to check, the
    same verdict of the replay check with and without the left-out states."""
    checker = scene_checkers[scene]
    rng = np.random.default_rng(seed)
    path = rng.uniform(0.8 * r2.lower, 0.8 * r2.upper, (int(rng.integers(2, 6)), 6))
    states = _replayed_states(checker, r2_limits, path)
    native, python = clearance_of(checker, "native"), clearance_of(checker, "python")
    assert_same_clearance(native(states), python(states), f"{scene}, seed {seed}")
    forced = rng.random(len(states)) < 0.05
    np.testing.assert_array_equal(native.states_to_check(states, 0.02, forced, 8),
                                  states_to_check(states, python, 0.02, forced))
    traj = blend_polyline(corners(path), r2_limits, checker.levers, SAFE_MARGIN).trajectory
    a = verify_trajectory(traj, r2_limits, checker)
    b = verify_trajectory(traj, r2_limits, checker, TrajectoryOptions(skip_far_checks=False))
    assert (a.ok, a.reason, a.kind) == (b.ok, b.reason, b.kind)
    if a.bad_states is not None:
        np.testing.assert_array_equal(a.bad_states, b.bad_states)
        np.testing.assert_array_equal(a.bad_intervals, b.bad_intervals)


@pytest.fixture(scope="module")
def scene_checkers(r2):
    return {name: CollisionChecker(r2, load_scene(paths.config_dir() / "scenes" / f"{name}.yaml"), margin=SAFE_MARGIN)
            for name in ("shelf", "table", "window")}


def test_the_states_left_out_are_proven_valid(r2, r2_limits, bundled):
    """Every state the replay check leaves out is valid (checked here), and most are left out in open cells."""
    left, total = 0, 0
    for name, checker, path in bundled[::3]:
        states = _replayed_states(checker, r2_limits, path)
        todo = states_to_check(states, clearance_of(checker, "python"), checker.max_displacement)
        out = np.setdiff1d(np.arange(len(states)), todo)
        assert np.all(checker.states_valid(states[out])), name
        left, total = left + len(out), total + len(states)
    assert left > total / 3


# -- jerk limits -------------------------------------------------------------------------------------------------


def _sample(traj, dt: float) -> np.ndarray:
    """Positions of the controller's cubic Hermite interpolation of `traj` every `dt` seconds."""
    t = np.arange(0.0, traj.duration, dt)
    k = np.clip(np.searchsorted(traj.times, t, side="right") - 1, 0, len(traj.times) - 2)
    h = (traj.times[k + 1] - traj.times[k])[:, None]
    s = ((t - traj.times[k]) / h[:, 0])[:, None]
    p0, p1 = traj.positions[k], traj.positions[k + 1]
    m0, m1 = traj.velocities[k] * h, traj.velocities[k + 1] * h
    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
    return h00 * p0 + h10 * m0 + h01 * p1 + h11 * m1


@pytest.mark.parametrize("max_jerk", [20.0, 80.0])
def test_a_jerk_limited_trajectory_keeps_every_joints_jerk_within_the_limit(r2, r2_limits, max_jerk):
    scene = load_scene(paths.config_dir() / "scenes" / "free.yaml")
    checker = CollisionChecker(r2, scene, margin=SAFE_MARGIN)
    path = _two_corners()
    options = TrajectoryOptions(max_jerk=max_jerk)
    traj = time_parameterize(path, r2_limits, checker, options)
    assert np.array_equal(traj.positions[0], path[0]) and np.array_equal(traj.positions[-1], path[-1])
    assert traj.stops == 2 and np.all(traj.velocities[-1] == 0)
    dt = 1e-3
    q = _sample(traj, dt)
    jerk = np.diff(q, n=3, axis=0) / dt**3
    assert np.max(np.abs(jerk)) <= max_jerk * 1.01, np.max(np.abs(jerk), axis=0)
    assert np.max(np.abs(jerk)) > 0.9 * max_jerk                   # the limit is used, not a far gentler motion
    acc = np.diff(q, n=2, axis=0) / dt**2
    assert np.all(np.max(np.abs(acc), axis=0) <= r2_limits.acceleration * 1.01)
    vel = np.diff(q, axis=0) / dt
    assert np.all(np.max(np.abs(vel), axis=0) <= r2_limits.velocity * 1.01)
    # It follows the checked polyline (every replayed state on one of its segments).
    unjerked = time_parameterize(path, r2_limits, checker, TrajectoryOptions(max_deviation_m=0.0))
    assert traj.duration > unjerked.duration   # a jerk limit costs time against the stops without one
    contact = CollisionChecker(r2, scene)
    assert verify_trajectory(traj, r2_limits, contact, TrajectoryOptions(verify_step_rad=0.005),
                             jerk=jerk_limits(r2_limits, options)).ok
    # The check refuses a trajectory above a tighter jerk limit.
    tighter = verify_trajectory(traj, r2_limits, checker, jerk=np.full(6, max_jerk / 2))
    assert not tighter.ok and tighter.kind == "rate" and "jerk" in tighter.reason


def test_the_default_has_no_jerk_limit_and_the_limits_file_may_give_one(r2, r2_limits, tmp_path):
    assert TrajectoryOptions().max_jerk == 0.0 and r2_limits.jerk is None
    assert jerk_limits(r2_limits, TrajectoryOptions()) is None
    text = (paths.config_dir() / "joint_limits.yaml").read_text()
    jerky = text.replace("has_acceleration_limits: true", "has_jerk_limits: true\n    max_jerk: 50.0\n"
                                                           "    has_acceleration_limits: true")
    assert jerky.count("max_jerk") == 6
    (tmp_path / "jerk.yaml").write_text(jerky)
    limits = load_joint_limits(tmp_path / "jerk.yaml", r2.joint_names, r2.lower, r2.upper, r2.velocity)
    assert np.all(limits.jerk == 50.0) and np.all(limits.scaled(0.5, 0.5).jerk == 50.0)
    assert np.all(jerk_limits(limits, TrajectoryOptions(max_jerk=30.0)) == 30.0)
    one = text.replace("has_acceleration_limits: true", "has_jerk_limits: true\n    max_jerk: 50.0\n"
                                                        "    has_acceleration_limits: true", 1)
    (tmp_path / "one.yaml").write_text(one)
    with pytest.raises(LimitsFileError, match="joint 'joint_2' has no max_jerk"):
        load_joint_limits(tmp_path / "one.yaml", r2.joint_names, r2.lower, r2.upper, r2.velocity)
    with pytest.raises(ValueError, match="max_jerk"):
        TrajectoryOptions(max_jerk=-1.0)
    with pytest.raises(ValueError, match="max_jerk"):
        TrajectoryOptions(max_jerk=math.inf)


# -- the compiled replay -----------------------------------------------------------------------------------------


def _same_replay(traj, levers, max_displacement, label=""):
    from aastar_ros.robot.trajectory import _compiled_replay

    for lv, md in ((levers, max_displacement), (None, None)):
        a = _compiled_replay(traj, TrajectoryOptions().verify_step_rad, lv, md)
        b = replay(traj, TrajectoryOptions().verify_step_rad, lv, md)
        np.testing.assert_array_equal(a.interval, b.interval, err_msg=label)
        for x, y in ((a.positions, b.positions), (a.s, b.s), (a.velocity_peak, b.velocity_peak),
                     (a.acceleration_peak, b.acceleration_peak), (a.jerk, b.jerk)):
            np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-12, err_msg=label)


try:
    from aastar_native import _trajectory  # noqa: F401
    HAVE_REPLAY = True
except ImportError:
    HAVE_REPLAY = False

replay_only = pytest.mark.skipif(not HAVE_REPLAY, reason="aastar_native._trajectory is not built")


@replay_only
def test_compiled_replay_equals_python_on_every_bundled_task(r2_limits, bundled):
    for name, checker, path in bundled:
        for options in (TrajectoryOptions(), TrajectoryOptions(max_jerk=40.0), TrajectoryOptions(max_deviation_m=0)):
            traj = time_parameterize(path, r2_limits, checker, options)
            _same_replay(traj, checker.levers, checker.max_displacement, name)
            python = time_parameterize(path, r2_limits, checker, replace(options, compiled=False))
            # The compiled timing rounds its sums in another order (a few ulps, test_compiled_timing_*).
            np.testing.assert_allclose(traj.times, python.times, rtol=1e-12, atol=1e-12, err_msg=name)
            np.testing.assert_allclose(traj.positions, python.positions, rtol=1e-12, atol=1e-12, err_msg=name)
            assert (traj.attempts, traj.checked_states, traj.stops) == \
                (python.attempts, python.checked_states, python.stops), name


@replay_only
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**31 - 1))
def test_compiled_replay_equals_python_on_generated_trajectories(r2, r2_limits, seed):
    """Generated polylines timed by the blends and by the jerk-limited profile, and raw points with random
    velocities and times (not a designed motion): the same replay."""
    rng = np.random.default_rng(seed)
    path = corners(rng.uniform(0.8 * r2.lower, 0.8 * r2.upper, (int(rng.integers(2, 7)), 6)))
    levers = np.array([1.9, 1.5, 1.0, 1.0, 0.3, 0.3])
    deviation = float(rng.choice([0.0, 0.011, 0.05]))
    _same_replay(blend_polyline(path, r2_limits, levers, deviation).trajectory, levers, 0.02)
    from aastar_ros.robot.trajectory import Trajectory, jerk_limited_polyline
    _same_replay(jerk_limited_polyline(path, r2_limits, np.full(6, 30.0)).trajectory, levers, 0.02)
    n = int(rng.integers(2, 9))
    times = np.concatenate([[0.0], np.cumsum(rng.uniform(1e-3, 0.5, n - 1))])
    _same_replay(Trajectory(times, rng.uniform(-2, 2, (n, 6)), rng.uniform(-1, 1, (n, 6))), levers, 0.02)


# -- smoothing ---------------------------------------------------------------------------------------------------


def test_smoothing_cuts_corners_keeps_the_ends_and_shortens_the_motion(r2, r2_limits, bundled):
    """Every bundled task with corners: the smoothed trajectory starts and ends exactly, passes a dense check
    without margin, and takes less time in all (each cut segment passed a motion check)."""
    from aastar_ros.robot.trajectory import smooth_path

    faster, total = 0, 0
    for name, checker, path in bundled:
        if len(corners(path)) < 3:
            continue
        smoothed = smooth_path(path, checker, 2)
        assert np.array_equal(smoothed[0], path[0]) and np.array_equal(smoothed[-1], path[-1]), name
        total += 1
        faster += _faster_and_sound(r2, r2_limits, name, checker, path, TrajectoryOptions(smooth_rounds=2))
    assert total >= 5 and faster >= 0.7 * total, (faster, total)


def _faster_and_sound(r2, r2_limits, name, checker, path, options, checked_segments=False) -> bool:
    """Time `path` with the default options and with `options`; assert the latter starts and ends exactly and passes
    a dense check without margin; return whether it is faster."""
    plain = time_parameterize(path, r2_limits, checker, TrajectoryOptions(), checked_segments=checked_segments)
    other = time_parameterize(path, r2_limits, checker, options, checked_segments=checked_segments)
    contact = CollisionChecker(r2, checker.scene)
    assert verify_trajectory(other, r2_limits, contact, TrajectoryOptions(verify_step_rad=0.005,
                                                                           skip_far_checks=False)).ok, name
    assert np.array_equal(other.positions[0], path[0]) and np.array_equal(other.positions[-1], path[-1]), name
    return other.duration < plain.duration - 1e-6


def _same_blend(path, limits, levers, deviation, label=""):
    from aastar_ros.robot.trajectory import _compiled_blend

    a, b = _compiled_blend(path, limits, levers, deviation), blend_polyline(path, limits, levers, deviation)
    for x, y in ((a.trajectory.times, b.trajectory.times), (a.trajectory.positions, b.trajectory.positions),
                 (a.trajectory.velocities, b.trajectory.velocities), (a.corner_speed, b.corner_speed),
                 (a.corner_reach, b.corner_reach)):
        np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-12, err_msg=label)
    np.testing.assert_array_equal(a.interval_corner, b.interval_corner, err_msg=label)
    np.testing.assert_array_equal(a.interval_segment, b.interval_segment, err_msg=label)
    assert a.trajectory.stops == b.trajectory.stops
    assert np.array_equal(a.trajectory.positions[0], path[0]) and np.array_equal(a.trajectory.positions[-1], path[-1])


@replay_only
def test_compiled_timing_equals_python_on_every_bundled_task(r2_limits, bundled):
    for name, checker, path in bundled:
        polyline = corners(path)
        for deviation in (corner_deviations(polyline, checker, TrajectoryOptions()), 0.0, SAFE_MARGIN, 1.0):
            _same_blend(polyline, r2_limits, checker.levers, deviation, name)


@replay_only
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**31 - 1))
def test_compiled_timing_equals_python_on_generated_polylines(r2, r2_limits, seed):
    """Random polylines (long and short segments, reversals, tiny steps) and deviations."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 9))
    steps = rng.normal(size=(n - 1, 6)) * rng.choice([1e-3, 0.05, 0.5], size=(n - 1, 1))
    path = corners(np.vstack([np.zeros(6), np.cumsum(steps, axis=0)]))
    levers = np.array([1.9, 1.5, 1.0, 1.0, 0.3, 0.3])
    deviation = rng.choice([0.0, 0.011, 0.05, 1.0], size=max(len(path) - 2, 0))
    _same_blend(path, r2_limits, levers, deviation)


def test_a_step_borrows_one_instance_of_the_queries_and_gives_it_back(r2):
    """Within borrowed(), every clearance_of of that checker (and of its copies) on this thread is one instance;
    two threads at once get two; after the block it is free for the next step, on any thread."""
    import threading

    from aastar_ros.robot.clearance import borrowed

    checker = CollisionChecker(r2, load_scene(paths.config_dir() / "scenes" / "table.yaml"), margin=SAFE_MARGIN)
    copy = checker.copy()
    with borrowed(checker):
        first = clearance_of(checker)
        assert clearance_of(copy) is first
        seen = {}

        def other():
            with borrowed(copy):
                seen["other"] = clearance_of(copy)

        t = threading.Thread(target=other)
        t.start()
        t.join()
        assert seen["other"] is not first
    with borrowed(copy):
        assert clearance_of(copy) in (first, seen["other"])
    q = np.array([0.0, 0.3, 1.2, 0.0, 0.5, 0.0])
    with borrowed(checker):
        assert clearance_of(checker)(q[None])[0] == pytest.approx(clearance_of(checker, "python")(q[None])[0],
                                                                   abs=1e-6)


# -- the straight parts of a planned path --------------------------------------------------------------------------


def _timed_with_checks(checker, limits, path, **kwargs):
    before = checker.state_checks
    traj = time_parameterize(path, limits, checker, **kwargs)
    return traj, checker.state_checks - before


def test_a_planned_path_s_straight_parts_are_not_checked_again_and_its_trajectory_is_the_same(r2_limits, bundled):
    """checked_segments (the pipeline's planned paths): the same trajectory as with every replayed state checked,
    for fewer state checks; only the blends' states (and none of a path without corners) go to the check."""
    fewer = 0
    for name, checker, path in bundled:
        full, full_checks = _timed_with_checks(checker, r2_limits, path)
        known, known_checks = _timed_with_checks(checker, r2_limits, path, checked_segments=True)
        for field_name in ("times", "positions", "velocities"):
            assert np.array_equal(getattr(full, field_name), getattr(known, field_name)), (name, field_name)
        assert (full.attempts, full.stops) == (known.attempts, known.stops), name
        assert known_checks <= full_checks, name
        fewer += known_checks < full_checks
    assert fewer >= len(bundled) // 2
    name, checker, path = bundled[0]
    line = np.vstack([path[0], path[0] + np.array([0.2, 0.0, 0.0, 0.0, 0.0, 0.0])])
    assert checker.is_motion_valid(line[0], line[1])
    traj, checks = _timed_with_checks(checker, r2_limits, line, checked_segments=True)
    assert checks == 0 and traj.attempts == 1   # a straight line: nothing but its own checked segment


def test_the_blends_of_a_planned_path_are_still_checked(r2_limits, sphere_in_a_corner):
    """A sphere just inside a corner (test_trajectory.py's case): with checked_segments the wide blend still
    meets it and is made smaller, then stopped, exactly as with every state checked."""
    checker, path = sphere_in_a_corner
    assert all(checker.is_motion_valid(a, b) for a, b in zip(path[:-1], path[1:]))
    for retries in (3, 0):
        options = TrajectoryOptions(max_deviation_m=1.0, blend_retries=retries)
        full = time_parameterize(path, r2_limits, checker, options)
        known = time_parameterize(path, r2_limits, checker, options, checked_segments=True)
        assert known.attempts == full.attempts > 1 and known.stops == full.stops
        assert all("sphere" in note for note in known.notes)
        assert np.array_equal(known.positions, full.positions) and np.array_equal(known.times, full.times)


def test_a_constrained_checker_has_every_replayed_state_checked(r2, r2_limits, bundled):
    """Path constraints are sampled by the motion check at its own step only: with a ConstrainedChecker,
    checked_segments changes nothing and every state goes to the check as before."""
    from aastar_ros.robot.constraints import ConstrainedChecker, PathConstraints, joint_constraint

    name, checker, path = bundled[0]
    band = PathConstraints(r2, [], [joint_constraint(r2, "joint_6", 0.0, math.pi, math.pi)])
    constrained = ConstrainedChecker(checker, band)
    full, full_checks = _timed_with_checks(constrained, r2_limits, path)
    known, known_checks = _timed_with_checks(constrained, r2_limits, path, checked_segments=True)
    assert known_checks == full_checks > 0 and np.array_equal(known.positions, full.positions)


def test_a_checker_whose_motion_check_proves_nothing_has_every_replayed_state_checked(r2, r2_limits, bundled):
    """With a margin of at most half the displacement between samples, a passed motion check does not show a
    segment contact-free (test_node_services.py builds a sphere it grazes between samples): checked_segments
    then changes nothing."""
    name, checker, path = bundled[0]
    bare = CollisionChecker(r2, checker.scene, margin=0.0)
    full, full_checks = _timed_with_checks(bare, r2_limits, path)
    known, known_checks = _timed_with_checks(bare, r2_limits, path, checked_segments=True)
    assert known_checks == full_checks > 0 and np.array_equal(known.positions, full.positions)


class _Plane:
    """Two joints, boxes in the plane (x0 <= q0 <= x1, y0 <= q1 <= y1 blocked), an exact motion check: a segment
    is valid when it meets no box (the slab test). The tests' oracle samples segments densely, which can only be
    less strict. No distance queries, so time_shortcut uses is_motion_valid alone."""

    levers = np.array([1.0, 1.0])

    def __init__(self, boxes):
        self.boxes = [np.asarray(b, dtype=float) for b in boxes]
        self.motion_checks = 0

    def free(self, q) -> bool:
        return not any(b[0] <= q[0] <= b[1] and b[2] <= q[1] <= b[3] for b in self.boxes)

    def is_motion_valid(self, a, b) -> bool:
        self.motion_checks += 1
        a, d = np.asarray(a, dtype=float), np.asarray(b, dtype=float) - np.asarray(a, dtype=float)
        for box in self.boxes:
            low, high = 0.0, 1.0
            for k, (lo, hi) in enumerate(((box[0], box[1]), (box[2], box[3]))):
                if d[k] == 0.0:
                    if not lo <= a[k] <= hi:
                        low, high = 1.0, 0.0
                        break
                    continue
                t1, t2 = sorted(((lo - a[k]) / d[k], (hi - a[k]) / d[k]))
                low, high = max(low, t1), min(high, t2)
            if low <= high:
                return False
        return True

    def sampled(self, a, b, samples: int = 2000) -> bool:
        """The oracle: `samples` equally spaced states of the segment all outside every box."""
        return all(self.free(a + t * (b - a)) for t in np.linspace(0.0, 1.0, samples))


def _pace(path, velocity):
    return float(np.sum(np.max(np.abs(np.diff(path, axis=0)) / velocity, axis=1)))


def test_time_shortcut_on_a_free_plane_goes_straight_and_counts_its_checks():
    """An L-shaped path (1 s along joint 0, then 1 s along joint 1 at 1 rad/s each) with nothing in the way: the
    first faster chord that is tried passes, and the tries end on the straight line, whose time is 1 s (both joints
    move at once), to within what the random points leave at the corner."""
    from aastar_ros.robot.trajectory import time_shortcut

    plane = _Plane([])
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    out, checks = time_shortcut(path, plane, np.array([1.0, 1.0]), 60, seed=3)
    assert np.array_equal(out[0], path[0]) and np.array_equal(out[-1], path[-1])
    assert _pace(out, np.array([1.0, 1.0])) < 1.05
    assert checks == plane.motion_checks > 0
    again, _ = time_shortcut(path, _Plane([]), np.array([1.0, 1.0]), 60, seed=3)
    assert np.array_equal(out, again)   # seeded: the same path gives the same result
    assert np.array_equal(time_shortcut(path, plane, np.array([1.0, 1.0]), 0)[0], path)


def test_time_shortcut_keeps_a_slow_joint_s_time_and_a_wall_s_side():
    """Joint 1 ten times slower than joint 0, a path over a wall (up joint 1, across joint 0, down joint 1): the
    result is never slower at the velocity limits, every segment of it passes a brute-force check of 2000 states,
    and it crosses the wall's line above the wall's top (q1 = 0.8)."""
    from aastar_ros.robot.trajectory import time_shortcut

    velocity = np.array([1.0, 0.1])
    wall = _Plane([(0.4, 0.6, -1.0, 0.8)])
    path = np.array([[0.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, 0.0]])
    out, _ = time_shortcut(path, wall, velocity, 200, seed=1)
    assert _pace(out, velocity) <= _pace(path, velocity) + 1e-12
    for a, b in zip(out[:-1], out[1:]):
        assert wall.sampled(a, b), (a, b)
    # The wall reaches up to q1 = 0.8: the crossing at q1 = 1 can come down to just above it and no lower.
    crossing = [a + t * (b - a) for a, b in zip(out[:-1], out[1:]) for t in np.linspace(0, 1, 400)
                if min(a[0], b[0]) <= 0.5 <= max(a[0], b[0])]
    assert crossing and min(q[1] for q in crossing) > 0.8


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.floats(-2, 2), st.floats(-2, 2)), min_size=1, max_size=5),
       st.integers(0, 2 ** 16), st.floats(0.2, 5.0))
def test_time_shortcut_never_slows_a_path_and_never_crosses_a_box(points, seed, slow):
    """Property: on random boxes and random free polylines, every segment of the result passes a brute-force
    check of 2000 states, the ends stay, and the time at the velocity limits never grows."""
    from aastar_ros.robot.trajectory import time_shortcut

    rng = np.random.default_rng(seed)
    boxes = [(x, x + w, y, y + h) for x, y, w, h in zip(rng.uniform(-2, 2, 3), rng.uniform(-2, 2, 3),
                                                          rng.uniform(0.05, 0.6, 3), rng.uniform(0.05, 0.6, 3))]
    plane = _Plane(boxes)
    path = np.array([[-2.5, -2.5], *points, [2.5, 2.5]])
    if not all(plane.is_motion_valid(a, b) for a, b in zip(path[:-1], path[1:])):
        return   # only paths that are free to begin with, as a planned path is
    velocity = np.array([1.0, slow])
    out, _ = time_shortcut(path, plane, velocity, 30, seed=seed)
    assert np.array_equal(out[0], path[0]) and np.array_equal(out[-1], path[-1])
    assert _pace(out, velocity) <= _pace(path, velocity) + 1e-9
    for a, b in zip(out[:-1], out[1:]):
        assert plane.sampled(a, b), (a, b)


def test_time_shortcuts_shorten_the_bundled_motions_and_pass_the_dense_check(r2, r2_limits, bundled):
    """Every bundled task with a corner: the trajectory with time shortcuts starts and ends exactly and passes a
    dense check without margin, and most are faster than without (planned paths, as the node times them)."""
    faster, total = 0, 0
    for name, checker, path in bundled:
        if len(corners(path)) < 3:
            continue
        total += 1
        faster += _faster_and_sound(r2, r2_limits, name, checker, path, TrajectoryOptions(time_shortcuts=50),
                                    checked_segments=True)
    assert total >= 5 and faster >= 0.7 * total, (faster, total)
