"""Hand-built problems with the exact expected path, rows and cost.

Grids: '#' obstacle cell, '.' free cell, 'S' start, 'G' goal; a state is valid when its nearest cell is
free and inside the box; motions are checked by sampling the segment every 0.05.
Unit rows (AdaptiveMatrix.unit, the paper's A_0 order): 0 = -x, 1 = +x, 2 = -y, 3 = +y.
"""

import math

import numpy as np
import pytest

from aastar_ros.core import CONNECT, AdaptiveMatrix, SearchOptions, breadth_first_search, plan
from core_support import GridWorld, check_path

MX, PX, MY, PY = 0, 1, 2, 3


def test_unit_matrix_goes_around_a_wall():
    """The only way from S to G leads over the top of the wall; 6 unit steps, cost 6.

        y=2   . . .
        y=1   . # .
        y=0   S # G
              0 1 2   x

    The last step lands exactly on G with row -y (the equal-cost connect step is not taken).
    """
    world = GridWorld((0, 0), (2, 2), blocked=[(1, 0), (1, 1)])
    matrix = AdaptiveMatrix.unit([1.0, 1.0])
    result = plan(matrix, (0, 0), (2, 0), world.is_state_valid, world.is_motion_valid)
    assert result.path.tolist() == [[0, 0], [0, 1], [0, 2], [1, 2], [2, 2], [2, 1], [2, 0]]
    assert result.rows == (PY, PY, PX, PX, MY, MY)
    assert result.cost == 6.0
    assert result.epsilon == 1.0
    assert result.termination == "optimal"
    assert result.path_points == 7
    assert result.matrix == "adaptive"
    assert result.expansions >= 6 and result.reference_points >= 7
    assert result.state_checks >= 1 and result.motion_checks >= 6
    check_path(result, matrix, (0, 0), (2, 0), world.cell_free, world.is_motion_valid)


# Two corridors out of the pocket around S: left (one -x step) or down (two extra y steps).
#
#   y= 2   . . . G         left route:  S -x . +y . +y . +x . +x . +x G     6 steps
#   y= 1   . # # .         down route:  S -y . -y . +x . +x . +y x4   G     8 steps
#   y= 0   . S # .
#   y=-1   # . # .
#   y=-2   # . . .
#          0 1 2 3   x
POCKET = {(0, 0), (1, 0), (0, 1), (0, 2), (1, 2), (2, 2), (3, 2), (1, -1), (1, -2), (2, -2), (3, -2),
          (3, -1), (3, 0), (3, 1)}


def test_symmetric_costs_take_the_short_left_route():
    """All costs 1: the left route (6 steps, cost 6) beats the down route (cost 8)."""
    world = GridWorld((0, -2), (3, 2), free=POCKET)
    matrix = AdaptiveMatrix.unit([1.0, 1.0])
    result = plan(matrix, (1, 0), (3, 2), world.is_state_valid, world.is_motion_valid)
    assert result.path.tolist() == [[1, 0], [0, 0], [0, 1], [0, 2], [1, 2], [2, 2], [3, 2]]
    assert result.rows == (MX, PY, PY, PX, PX, PX)
    assert result.cost == 6.0


def test_asymmetric_costs_take_the_long_down_route():
    """-x costs 5, the rest 1: left route 5+1+1+1+1+1 = 10 loses to the down route 8 (no -x step)."""
    world = GridWorld((0, -2), (3, 2), free=POCKET)
    matrix = AdaptiveMatrix(AdaptiveMatrix.unit([1.0, 1.0]).moves, [5.0, 1.0, 1.0, 1.0])
    result = plan(matrix, (1, 0), (3, 2), world.is_state_valid, world.is_motion_valid)
    assert result.path.tolist() == [[1, 0], [1, -1], [1, -2], [2, -2], [3, -2], [3, -1], [3, 0], [3, 1],
                                    [3, 2]]
    assert result.rows == (MY, MY, PX, PX, PY, PY, PY, PY)
    assert result.cost == 8.0
    check_path(result, matrix, (1, 0), (3, 2), world.cell_free, world.is_motion_valid)


# Rows of the long-step matrix: 0 = (+3, 0) cost 2, 1 = (-1, 0) cost 1, 2 = (0, -1) cost 1, 3 = (0, +1) cost 1.
LONG = AdaptiveMatrix([[3, 0], [-1, 0], [0, -1], [0, 1]], [2.0, 1.0, 1.0, 1.0])


def test_long_row_then_connect_to_an_off_lattice_goal():
    """G = (4.5, 0.5) is off the integer lattice; it is reached from (3, 0) by the connect step.

        y=0.5  .  .  .  .  .  G
        y=0    S  .  .  x  .  .        S (0,0) --row 0--> x (3,0) --CONNECT--> G (4.5, 0.5)
               0  1  2  3  4  4.5

    Goal region: offsets within [-1, 3] x [-1, 1]. The connect over (1.5, 0.5) costs the cheapest
    fractional combination of rows, LP = 0.5 * 2 + 0.5 * 1 = 1.5; total 2 + 1.5 = 3.5 (= LP from S,
    so no path can be cheaper).
    """
    world = GridWorld((-10, -10), (10, 10))
    goal = np.array([4.5, 0.5])
    result = plan(LONG, (0, 0), goal, world.is_state_valid, world.is_motion_valid)
    assert result.rows == (0, CONNECT)
    assert CONNECT == -1
    assert result.path[1].tolist() == [3.0, 0.0]
    assert np.array_equal(result.path[-1], goal)  # exactly the goal, not a lattice point near it
    assert math.isclose(result.cost, 3.5, rel_tol=1e-9)
    assert result.epsilon == 1.0
    check_path(result, LONG, (0, 0), goal, world.cell_free, world.is_motion_valid)


def test_goal_reached_by_landing_exactly():
    """G = (3, 0) is one row-0 step from S: the path is that row, not a connect step.

        y=0    S  .  .  G
               0  1  2  3
    """
    world = GridWorld((-10, -10), (10, 10))
    result = plan(LONG, (0, 0), (3, 0), world.is_state_valid, world.is_motion_valid)
    assert result.rows == (0,)
    assert result.path.tolist() == [[0, 0], [3, 0]]
    assert result.cost == 2.0


def test_thin_obstacle_under_a_long_row_is_refused_by_the_motion_check():
    """A wall 0.2 thick at x = 1.5 lies between lattice points: every point is valid, the jump is not.

        y= 1   .  .  .  .
        y= 0   S  .  |  G          | : wall x in [1.4, 1.6], y in [-1.6, 0.6]
        y=-1   .  .  |  .
               0  1  2  3

    Row 0 from S would land on G (cost 2) but crosses the wall; the connect from (0, 1) crosses it too.
    Path: S -+y-> (0, 1) -row 0-> (3, 1) --y-> G, cost 1 + 2 + 1 = 4.
    """
    def wall(q):
        return 1.4 <= q[0] <= 1.6 and -1.6 <= q[1] <= 0.6

    points = []

    def state_ok(q):
        points.append(tuple(q))
        return not wall(q)

    def motion_ok(a, b):
        a, b = np.asarray(a), np.asarray(b)
        return not any(wall(a + (b - a) * t) for t in np.linspace(0, 1, 101))

    result = plan(LONG, (0, 0), (3, 0), state_ok, motion_ok)
    assert result.path.tolist() == [[0, 0], [0, 1], [3, 1], [3, 0]]
    assert result.rows == (3, 0, 2)
    assert result.cost == 4.0
    assert all(not wall(p) for p in points)  # the state check alone could not have refused the jump


def test_start_equals_goal():
    """S = G: the path is the single point, no step, cost 0, no motion check needed."""
    calls = []
    result = plan(LONG, (1.5, -2.0), (1.5, -2.0), lambda q: True,
                  lambda a, b: calls.append(1) or True)
    assert result.path.tolist() == [[1.5, -2.0]]
    assert result.rows == ()
    assert result.cost == 0.0
    assert result.path_points == 1
    assert result.reference_points == 1
    assert result.expansions == 0
    assert result.epsilon == 1.0


def test_start_and_goal_share_a_reference_point():
    """With quantum 0.5, G = (0.2, -0.1) rounds to S's point: the path is the direct segment.

    Unit rows of 0.5 (1 quantum) costing 0.5: the connect costs LP((0.2, -0.1)) = 0.2 + 0.1 = 0.3.
    """
    matrix = AdaptiveMatrix.unit([0.5, 0.5], cost=0.5)
    opts = SearchOptions(quantum=0.5)
    result = plan(matrix, (0, 0), (0.2, -0.1), lambda q: True, lambda a, b: True, opts)
    assert result.rows == (CONNECT,)
    assert result.path.tolist() == [[0.0, 0.0], [0.2, -0.1]]
    assert math.isclose(result.cost, 0.3)


def test_shared_reference_point_with_the_direct_segment_refused():
    """The direct S -> G segment is refused: the search goes out one step and connects back.

        S (0, 0) -+x (0.5)-> (0.5, 0) --CONNECT over (-0.3, -0.1), LP 0.4--> G (0.2, -0.1)   cost 0.9
    (via (0, -0.5): 0.5 + LP(0.2, 0.4) = 1.1; via (-0.5, 0) or (0, 0.5): 1.3)
    """
    matrix = AdaptiveMatrix.unit([0.5, 0.5], cost=0.5)
    goal = np.array([0.2, -0.1])

    def motion_ok(a, b):
        return not (np.array_equal(a, [0, 0]) and np.array_equal(b, goal))

    result = plan(matrix, (0, 0), goal, lambda q: True, motion_ok, SearchOptions(quantum=0.5))
    assert result.rows == (PX, CONNECT)
    assert result.path.tolist() == [[0.0, 0.0], [0.5, 0.0], [0.2, -0.1]]
    assert math.isclose(result.cost, 0.9)


def test_bfs_takes_fewest_steps_not_cheapest():
    """BFS over the pocket with -x costing 5: 6 steps by the left route (cost 10), where A* pays 8."""
    world = GridWorld((0, -2), (3, 2), free=POCKET)
    matrix = AdaptiveMatrix(AdaptiveMatrix.unit([1.0, 1.0]).moves, [5.0, 1.0, 1.0, 1.0])
    result = breadth_first_search(matrix, (1, 0), (3, 2), world.is_state_valid, world.is_motion_valid)
    assert result.path.tolist() == [[1, 0], [0, 0], [0, 1], [0, 2], [1, 2], [2, 2], [3, 2]]
    assert result.cost == 10.0
    assert math.isnan(result.epsilon)


def test_state_check_called_at_most_once_per_point():
    """Each reference point is checked once, however often the search reaches it."""
    seen = []
    world = GridWorld((0, 0), (5, 5), blocked=[(2, 1), (2, 2), (2, 3), (2, 4), (2, 5)])

    def state_ok(q):
        seen.append(tuple(np.round(q, 9)))
        return world.cell_free(q)

    result = plan(AdaptiveMatrix.unit([1.0, 1.0]), (0, 3), (4, 3), state_ok, world.is_motion_valid)
    assert result.cost == 10.0  # down to the gap at (2, 0) and back up
    start_goal = seen[:2]
    assert len(set(seen[2:])) == len(seen[2:])
    assert not set(seen[2:]) & set(start_goal)
    assert result.state_checks == len(seen)


@pytest.mark.parametrize("epsilon", [1.0, 2.0, 5.0])
def test_unique_optimum_found_under_inflation_too(epsilon):
    """In the one-corridor world every epsilon finds the single path (cost 6) and proves bound 1."""
    world = GridWorld((0, 0), (2, 2), blocked=[(1, 0), (1, 1)])
    result = plan(AdaptiveMatrix.unit([1.0, 1.0]), (0, 0), (2, 0), world.is_state_valid,
                  world.is_motion_valid, SearchOptions(epsilon=epsilon))
    assert result.cost == 6.0
    assert 1.0 <= result.epsilon <= epsilon


def test_every_point_tries_the_goal_with_an_unbounded_goal_region():
    """connect_steps = inf: the start connects straight to a goal 6 steps away; one expansion, the LP cost (L1)."""
    world = GridWorld((0, 0), (6, 3))
    matrix = AdaptiveMatrix.unit([1.0, 1.0])
    result = plan(matrix, (0, 0), (6, 3), world.is_state_valid, world.is_motion_valid,
                  SearchOptions(connect_steps=math.inf))
    assert result.path.tolist() == [[0, 0], [6, 3]]
    assert result.rows == (CONNECT,)
    assert result.cost == 9.0 and result.epsilon == 1.0 and result.expansions == 1
    one_step = plan(matrix, (0, 0), (6, 3), world.is_state_valid, world.is_motion_valid)
    assert one_step.cost == 9.0 and one_step.path_points == 10


def test_a_goal_region_of_two_steps_connects_from_two_steps_away():
    """The wall blocks every straight line from the start; the first point past it within two steps connects.

        y=2   . . . . .
        y=1   . # . . .
        y=0   S # . . G
              0 1 2 3 4   x

    Exact A* (eps 1): every monotone route costs 8 (2 up, 4 right, 2 down); with a two-step region the
    path ends with a connect step of at most 2 per dimension, and its cost is still the optimum 8.
    """
    world = GridWorld((0, 0), (4, 2), blocked=[(1, 0), (1, 1)])
    matrix = AdaptiveMatrix.unit([1.0, 1.0])
    result = plan(matrix, (0, 0), (4, 0), world.is_state_valid, world.is_motion_valid,
                  SearchOptions(connect_steps=2.0))
    check_path(result, matrix, (0, 0), (4, 0), world.cell_free, world.is_motion_valid, connect_steps=2.0)
    assert result.cost == 8.0 and result.epsilon == 1.0
    assert result.rows[-1] == CONNECT
    assert np.all(np.abs(result.path[-1] - result.path[-2]) <= 2.0)
    assert result.path_points < 9   # fewer points than the 9 of the one-step lattice path
