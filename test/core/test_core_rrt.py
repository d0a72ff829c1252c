"""RRTConnect (core/rrt.py), the planner's sampling member, on hand-built 2-D worlds: a wall with a gap."""

import numpy as np
import pytest

from aastar_ros.core import InvalidInputError
from aastar_ros.core.rrt import RRTConnect


def wall_world(gap=0.3):
    """Unit box [-2, 2]^2 with a wall at x in [-0.1, 0.1] except |y - 1| < gap / 2."""
    calls = {"state": 0, "motion": 0}

    def state(q):
        calls["state"] += 1
        x, y = q
        return not (-0.1 <= x <= 0.1 and abs(y - 1.0) >= gap / 2)

    def motion(a, b):
        calls["motion"] += 1
        n = int(np.ceil(np.linalg.norm(b - a) / 0.01)) + 1
        return all(state(a + (b - a) * t) for t in np.linspace(0.0, 1.0, n))

    return state, motion, calls


def test_it_finds_a_valid_path_through_the_gap_from_start_to_goal():
    state, motion, calls = wall_world()
    start, goal = np.array([-1.5, -1.0]), np.array([1.5, -1.0])
    rrt = RRTConnect(start, goal, state, motion, [-2.0, -2.0], [2.0, 2.0], step=0.5, seed=3)
    for _ in range(200):
        if rrt.run_samples(50):
            break
    path = rrt.path
    assert path is not None, "no path through a 0.3 wide gap in 10,000 samples"
    assert np.array_equal(path[0], start) and np.array_equal(path[-1], goal)
    assert all(motion(a, b) for a, b in zip(path[:-1], path[1:]))
    assert max(np.linalg.norm(b - a) for a, b in zip(path[:-1], path[1:])) <= 0.5 + 1e-12
    assert any(abs(p[1] - 1.0) < 0.15 for p in path if -0.1 <= p[0] <= 0.1) or \
        any(a[0] < 0 < b[0] or b[0] < 0 < a[0] for a, b in zip(path[:-1], path[1:]))
    assert rrt.states > 0 and rrt.motions > 0 and rrt.run_samples(1)   # done stays done


def test_the_same_seed_and_turns_give_the_same_path_and_another_seed_another():
    runs = []
    for seed in (5, 5, 6):
        state, motion, _ = wall_world()
        rrt = RRTConnect([-1.5, -1.0], [1.5, -1.0], state, motion, [-2.0, -2.0], [2.0, 2.0], 0.5, seed=seed)
        while not rrt.run_samples(7):
            pass
        runs.append(rrt.path)
    assert np.array_equal(runs[0], runs[1])
    assert not (runs[0].shape == runs[2].shape and np.array_equal(runs[0], runs[2]))


def test_a_closed_wall_gives_no_path_and_the_turns_stop():
    state, motion, _ = wall_world(gap=0.0)
    rrt = RRTConnect([-1.5, 0.0], [1.5, 0.0], state, motion, [-2.0, -2.0], [2.0, 2.0], 0.5, seed=1)
    assert not rrt.run_samples(500) and rrt.path is None and rrt.iterations == 500
    assert not rrt.run_for(0.01)


def test_bad_arguments_are_refused():
    state, motion, _ = wall_world()
    with pytest.raises(InvalidInputError, match="step"):
        RRTConnect([0.0, 0.0], [1.0, 1.0], state, motion, [-2, -2], [2, 2], step=0.0)
    with pytest.raises(InvalidInputError, match="one value per joint"):
        RRTConnect([0.0, 0.0, 0.0], [1.0, 1.0], state, motion, [-2, -2], [2, 2], step=0.5)
