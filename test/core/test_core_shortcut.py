"""Shortcutting found paths: exact answers on hand-built grids, and properties on random walks."""

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aastar_ros.core import AdaptiveMatrix, SearchOptions, path_length, plan, shortcut
from aastar_ros.core.shortcut import cut_corners, greedy_shortcut
from core_support import GridWorld

PROPERTY = settings(derandomize=True, max_examples=120, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow])


BLOCK = [(1, 1), (2, 1), (1, 2), (2, 2)]
AROUND_BLOCK = np.array([[0, 0], [0, 1], [0, 2], [0, 3], [1, 3], [2, 3], [3, 3]], dtype=float)


def test_staircase_in_free_space_becomes_one_segment():
    world = GridWorld((0, 0), (4, 4))
    stairs = np.array([[0, 0], [1, 0], [1, 1], [2, 1], [2, 2]], dtype=float)
    out, checks = shortcut(stairs, world.is_motion_valid)
    np.testing.assert_array_equal(out, [[0, 0], [2, 2]])
    assert checks == 1 and world.motion_calls == 1
    assert path_length(out) == np.sqrt(8) < path_length(stairs) == 4.0


def test_path_around_a_block_keeps_the_corner_it_needs():
    # Cells (1..2, 1..2) are blocked: from (0, 0) the goal (3, 3) is hidden, (0, 3) is not.
    world = GridWorld((0, 0), (4, 4), blocked=BLOCK)
    out, checks = greedy_shortcut(AROUND_BLOCK, world.is_motion_valid)
    np.testing.assert_array_equal(out, [[0, 0], [0, 3], [3, 3]])
    # From (0, 0): the goal (fails), then (0, 2), (0, 3), (1, 3) (fails); from (0, 3): the goal.
    assert checks == 5 == world.motion_calls


def test_a_long_chord_is_found_in_logarithmically_many_checks():
    # Up the free column x = 0 to the corner (0, 16), then along the free row y = 16; cells 1..15 x 0..15 are
    # blocked, so from (0, 0) the chords reach the corner (index 16) but no point after it.
    world = GridWorld((0, 0), (16, 16), blocked=[(x, y) for x in range(1, 16) for y in range(16)])
    path = np.array([[0, y] for y in range(17)] + [[x, 16] for x in range(1, 17)], dtype=float)
    out, checks = greedy_shortcut(path, world.is_motion_valid)
    np.testing.assert_array_equal(out, [[0, 0], [0, 16], [16, 16]])
    # From (0, 0): the goal (refused); gallop to indices 2, 4, 8, 16 (accepted); bisect 24, 20, 18, 17
    # (refused); from the corner: the goal. Extending point by point would take 18 checks.
    assert checks == 10 == world.motion_calls


def test_corner_cutting_takes_the_largest_cut_that_passes():
    world = GridWorld((0, 0), (4, 4), blocked=BLOCK)
    corner = np.array([[0, 0], [0, 3], [3, 3]], dtype=float)
    out, checks = cut_corners(corner, world.is_motion_valid)
    # f = 0.5: (0, 1.5) -> (1.5, 3) crosses cell (1, 2); f = 0.25: (0, 2.25) -> (0.75, 3) passes, as do
    # (0, 0) -> (0, 2.25) and (0.75, 3) -> (3, 3).
    np.testing.assert_array_equal(out, [[0, 0], [0, 2.25], [0.75, 3], [3, 3]])
    assert checks == 4 == world.motion_calls
    assert path_length(out) < path_length(corner)


def test_full_shortcut_around_a_block_is_shorter_than_the_greedy_pass():
    world = GridWorld((0, 0), (4, 4), blocked=BLOCK)
    greedy, _ = greedy_shortcut(AROUND_BLOCK, world.is_motion_valid)
    assert np.array_equal(shortcut(AROUND_BLOCK, world.is_motion_valid)[0], greedy)   # rounds=0: greedy only
    out, checks = shortcut(AROUND_BLOCK, world.is_motion_valid, rounds=3)
    np.testing.assert_array_equal(out[[0, -1]], AROUND_BLOCK[[0, -1]])
    assert all(world.is_motion_valid(a, b) for a, b in zip(out[:-1], out[1:]))
    assert path_length(out) < path_length(greedy) - 0.1
    assert checks > 5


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
def test_greedy_pass_keeps_a_valid_subsequence(case):
    world, path = case
    out, checks = greedy_shortcut(path, world.is_motion_valid)
    np.testing.assert_array_equal(out[[0, -1]], path[[0, -1]])
    index = 0
    for q in out:   # only points of the input, in their order
        while not np.array_equal(path[index], q):
            index += 1
            assert index < len(path), "the greedy pass made a point the input has not, or out of order"
    for a, b in zip(out[:-1], out[1:]):
        assert world.is_motion_valid(a, b)
    assert checks <= 2 * (len(path) - 1)
    # From each kept point the chord reaches at least as far as extending it point by point would, and
    # (the galloping search's bisection) the chord one point farther is refused. On the walk with its loops
    # erased, as a search path never passes a point twice (so each kept point has one index).
    simple = []
    for q in path.tolist():
        simple = simple[:simple.index(q)] if q in simple else simple
        simple.append(q)
    path = np.array(simple)
    out, _ = greedy_shortcut(path, world.is_motion_valid)
    kept = [simple.index(q) for q in out.tolist()]
    for i, j in zip(kept[:-1], kept[1:]):
        linear = i + 1
        while linear + 1 < len(path) and world.is_motion_valid(path[i], path[linear + 1]):
            linear += 1
        assert j >= linear
        assert j == len(path) - 1 or not world.is_motion_valid(path[i], path[j + 1])


@PROPERTY
@given(walks())
def test_shortcut_is_valid_never_longer_and_deterministic(case):
    world, path = case
    calls = world.motion_calls
    out, checks = shortcut(path, world.is_motion_valid, rounds=3)
    assert checks == world.motion_calls - calls
    np.testing.assert_array_equal(out[0], path[0])
    np.testing.assert_array_equal(out[-1], path[-1])
    for a, b in zip(out[:-1], out[1:]):
        assert world.cell_free(b) and world.is_motion_valid(a, b)
    greedy, _ = greedy_shortcut(path, world.is_motion_valid)
    assert path_length(out) <= path_length(greedy) + 1e-9 <= path_length(path) + 2e-9
    again, _ = shortcut(path, world.is_motion_valid, rounds=3)
    np.testing.assert_array_equal(again, out)


def test_corner_cutting_uses_its_own_motion_check():
    world = GridWorld((0, 0), (4, 4), blocked=BLOCK)
    calls = []

    def strict(a, b):
        calls.append((tuple(a), tuple(b)))
        return False   # refuses every cut: only the greedy pass's result is left

    greedy, _ = greedy_shortcut(AROUND_BLOCK, world.is_motion_valid)
    out, _ = shortcut(AROUND_BLOCK, world.is_motion_valid, rounds=2, cut_motion_valid=strict)
    np.testing.assert_array_equal(out, greedy)
    assert calls, "the corner cuts must go through cut_motion_valid"


def test_deadline_stops_the_forward_extension_too():
    world = GridWorld((0, 0), (4, 4), blocked=BLOCK)
    ticks = iter([False, False, True])
    out, checks = greedy_shortcut(AROUND_BLOCK, world.is_motion_valid, deadline=lambda: next(ticks, True))
    # First call: go on; goal check fails; one extension (0, 0) -> (0, 2); then the deadline: the rest is kept.
    np.testing.assert_array_equal(out, AROUND_BLOCK[[0, 2, 3, 4, 5, 6]])
    assert checks == 2
