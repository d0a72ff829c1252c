"""Costs in time: on a hand-built problem the search returns the path with the shortest motion time, where the
radian costs return the shortest path in radians; the robot's time-cost matrix."""

from __future__ import annotations

import numpy as np
import pytest

from aastar_ros.core import AdaptiveMatrix
from aastar_ros.core.run import plan
from aastar_ros.core.search import SearchOptions
from aastar_ros.robot.time_costs import time_cost_matrix, time_costs

# A 2-joint grid (steps of 1) with a block in the way: around it low (y = 0, then up at x = 6: 8 moves of the fast
# joint, 4 of the slow one) or high (up to y = 5 first: 4 moves of the fast joint, 6 of the slow one).
FAST, SLOW = 4.0, 1.0   # joint velocities [rad/s]


def _valid(q) -> bool:
    x, y = float(q[0]), float(q[1])
    if not (-1 <= x <= 7 and -1 <= y <= 6):
        return False
    xi, yi = round(x), round(y)
    return not (1 <= xi <= 5 and 1 <= yi <= 4 and (xi, yi) not in ((4, 4), (5, 4)))


def _motion(a, b) -> bool:
    return _valid(a) and _valid(b) and _valid((np.asarray(a) + np.asarray(b)) / 2)


def _plan(costs):
    result = plan(AdaptiveMatrix.unit([1.0, 1.0], cost=costs), [0.0, 0.0], [4.0, 4.0], _valid, _motion,
                  SearchOptions(epsilon=1.0))
    return [tuple(int(round(v)) for v in p) for p in result.path], result.cost


def _motion_time(points) -> float:
    d = np.abs(np.diff(np.array(points, dtype=float), axis=0))
    return float(np.sum(np.max(d / np.array([FAST, SLOW]), axis=1)))


def test_time_costs_return_the_path_with_the_shortest_motion_time():
    radians, _ = _plan([1.0, 1.0])
    assert radians == [(0, 0), (0, 1), (0, 2), (0, 3), (0, 4), (0, 5), (1, 5), (2, 5), (3, 5), (4, 4)]
    timed, cost = _plan(time_costs(1.0, [FAST, SLOW]))
    assert timed == [(0, 0), (1, 0), (2, 0), (3, 0), (4, 0), (5, 0), (6, 0), (6, 1), (6, 2), (6, 3), (6, 4),
                     (5, 4), (4, 4)]
    # Its motion time (every move at the slowest joint's limit) is the shorter, and the search's cost is it,
    # scaled so that the fast joint's step costs one step.
    assert _motion_time(timed) < _motion_time(radians)
    assert cost == pytest.approx(_motion_time(timed) * FAST)


def test_the_robot_time_cost_matrix(r2):
    m = time_cost_matrix(r2, 0.3)
    v = r2.velocity
    assert m.k == r2.dof and m.m == 2 * r2.dof
    np.testing.assert_allclose(m.costs, np.repeat(0.3 * v.max() / v, 2))
    assert np.min(m.costs) == pytest.approx(0.3)   # the fastest joint's move costs its radians
    with pytest.raises(ValueError, match="velocity"):
        time_costs(0.3, [1.0, 0.0])
