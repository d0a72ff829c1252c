"""Quantisation: rows applied in any order reach one reference point, never a drifted copy."""

import numpy as np
import pytest

from aastar_ros.core import AdaptiveMatrix, SearchExhaustedError, plan


def expected_generated(steps_tenths, k, size_tenths):
    """Count the keys the search generates when it expands every valid point (exact integer BFS)."""
    start = (0,) * k
    inside = lambda key: all(0 <= v <= size_tenths for v in key)
    valid, generated, frontier = {start}, {start}, [start]
    while frontier:
        key = frontier.pop()
        for step in steps_tenths:
            succ = tuple(a + b for a, b in zip(key, step))
            generated.add(succ)
            if inside(succ) and succ not in valid:
                valid.add(succ)
                frontier.append(succ)
    return len(valid), len(generated)


@pytest.mark.parametrize("k", [1, 2])
def test_tenths_in_any_order_give_one_point(k):
    """Rows +0.1, +0.2, -0.3 per dimension on the box [0, 1]^k: 0.1 + 0.2 and 0.3 are one point.

    In floating point 0.1 + 0.2 != 0.3 and 0.3 - 0.1 - 0.2 != 0; without quantisation the box
    would hold many near-duplicates. The goal is never connected (refused), so the search expands the
    whole box: 11^k valid points, plus the invalid ones just outside.
    """
    tenths = []
    for j in range(k):
        for v in (1, 2, -3):
            row = [0] * k
            row[j] = v
            tenths.append(row)
    matrix = AdaptiveMatrix(np.array(tenths) * 0.1, np.ones(len(tenths)))
    goal = np.full(k, 0.55)
    states = []

    def state_ok(q):
        states.append(tuple(q))
        return bool(np.all(q >= -1e-9) and np.all(q <= 1 + 1e-9))

    def motion_ok(a, b):
        return not np.array_equal(b, goal)

    with pytest.raises(SearchExhaustedError) as info:
        plan(matrix, np.zeros(k), goal, state_ok, motion_ok)
    n_valid, n_generated = expected_generated(tenths, k, 10)
    assert n_valid == 11 ** k
    assert info.value.stats["reference_points"] == n_generated
    assert info.value.stats["expansions"] == n_valid
    # Each point was checked once: start and goal by plan itself, then every other point once.
    checked = [np.round(s, 9).tobytes() for s in map(np.array, states[2:])]
    assert len(checked) == len(set(checked))
