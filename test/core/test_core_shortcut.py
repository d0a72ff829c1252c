"""Shortcutting found paths: exact answers on hand-built grids, and properties on random walks."""

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aastar_ros.core import AdaptiveMatrix, SearchOptions, path_length, plan, shortcut
from core_support import GridWorld

PROPERTY = settings(derandomize=True, max_examples=120, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow])


def test_staircase_in_free_space_becomes_one_segment():
    world = GridWorld((0, 0), (4, 4))
    stairs = np.array([[0, 0], [1, 0], [1, 1], [2, 1], [2, 2]], dtype=float)
    out, checks = shortcut(stairs, world.is_motion_valid)
    np.testing.assert_array_equal(out, [[0, 0], [2, 2]])
    assert checks == 1 and world.motion_calls == 1
    assert path_length(out) == np.sqrt(8) < path_length(stairs) == 4.0


def test_path_around_a_block_keeps_the_corner_it_needs():
    # Cells (1..2, 1..2) are blocked: from (0, 0) the goal (3, 3) is hidden, (0, 3) is not.
    world = GridWorld((0, 0), (4, 4), blocked=[(1, 1), (2, 1), (1, 2), (2, 2)])
    path = np.array([[0, 0], [0, 1], [0, 2], [0, 3], [1, 3], [2, 3], [3, 3]], dtype=float)
    out, checks = shortcut(path, world.is_motion_valid)
    np.testing.assert_array_equal(out, [[0, 0], [0, 3], [3, 3]])
    # From (0, 0): the goal (fails), then (0, 2), (0, 3), (1, 3) (fails); from (0, 3): the goal.
    assert checks == 5 == world.motion_calls


def test_short_paths_and_an_expired_deadline_are_returned_unchanged():
    world = GridWorld((0, 0), (4, 4))
    two = np.array([[0, 0], [3, 3]], dtype=float)
    out, checks = shortcut(two, world.is_motion_valid)
    np.testing.assert_array_equal(out, two)
    assert checks == 0
    stairs = np.array([[0, 0], [1, 0], [1, 1], [2, 1]], dtype=float)
    out, checks = shortcut(stairs, world.is_motion_valid, deadline=lambda: True)
    np.testing.assert_array_equal(out, stairs)
    assert checks == 0 and world.motion_calls == 0


def test_search_result_keeps_the_lattice_path_and_gains_a_final_path():
    world = GridWorld((0, 0), (6, 6))
    result = plan(AdaptiveMatrix.unit([1.0, 1.0]), [0, 0], [4, 3], world.is_state_valid, world.is_motion_valid,
                  SearchOptions(epsilon=1.0))
    assert result.shortcut_path is None and result.final_path is result.path
    out, _ = shortcut(result.path, world.is_motion_valid)
    np.testing.assert_array_equal(out, [[0, 0], [4, 3]])


@st.composite
def walks(draw):
    k = draw(st.sampled_from([2, 3]))
    size = 6 if k == 2 else 3
    cells = [tuple(c) for c in np.ndindex(*(size + 1,) * k)]
    blocked = set(draw(st.lists(st.sampled_from(cells), max_size=len(cells) // 3)))
    world = GridWorld((0,) * k, (size,) * k, blocked=blocked)
    free = [c for c in cells if c not in blocked]
    if not free:
        free = [cells[0]]
        world = GridWorld((0,) * k, (size,) * k)
    here = np.array(draw(st.sampled_from(free)), dtype=float)
    path = [here]
    for _ in range(draw(st.integers(0, 25))):
        axis = draw(st.integers(0, k - 1))
        step = np.zeros(k)
        step[axis] = draw(st.sampled_from([-1.0, 1.0]))
        nxt = path[-1] + step
        if world.cell_free(nxt):   # unit steps between free cells are valid motions
            path.append(nxt)
    return world, np.array(path)


@PROPERTY
@given(walks())
def test_shortcut_is_a_valid_subsequence_never_longer_and_deterministic(case):
    world, path = case
    out, checks = shortcut(path, world.is_motion_valid)
    np.testing.assert_array_equal(out[0], path[0])
    np.testing.assert_array_equal(out[-1], path[-1])
    # Only points of the input, in their order.
    index = 0
    for q in out:
        while not np.array_equal(path[index], q):
            index += 1
            assert index < len(path), "the shortcut path has a point the input has not, or out of order"
    for a, b in zip(out[:-1], out[1:]):
        assert world.is_motion_valid(a, b)
    assert path_length(out) <= path_length(path) + 1e-9
    assert checks <= 2 * (len(path) - 1)
    again, _ = shortcut(path, world.is_motion_valid)
    np.testing.assert_array_equal(again, out)
