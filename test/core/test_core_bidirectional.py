"""The search from both ends: hand-built problems with exact answers, and a property test against two oracles.

With SearchOptions.bidirectional a search from the goal over the negated rows takes turns with the forward
search. Its answers are checked against a Dijkstra oracle of its own graph (core_support.Graph of the negated
rows from the goal, with the motion check reversed), the forward ones against the forward graph's oracle.
"""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aastar_ros.core import (CONNECT, AdaptiveMatrix, BudgetExceededError, SearchExhaustedError,
                             SearchOptions, plan)
from core_support import Graph, GridWorld, check_path
from test_core_oracle_property import build, problems

UNIT2 = AdaptiveMatrix([[2, 0], [-2, 0], [0, 2], [0, -2]], [1.0, 1.0, 1.0, 1.0])


def _closed_start_world():
    """Start (0, 0) with all four of its lattice neighbours (steps of 2) blocked; the goal (1, 3) off its lattice."""
    return GridWorld((-4, -4), (4, 4), blocked=[(2, 0), (-2, 0), (0, 2), (0, -2)], sample=0.1)


def test_the_search_from_the_goal_finds_what_the_forward_lattice_cannot_reach():
    world = _closed_start_world()
    args = (UNIT2, (0, 0), (1, 3), world.is_state_valid, world.is_motion_valid)
    with pytest.raises(SearchExhaustedError, match="all 1 reachable"):
        plan(*args, SearchOptions())
    result = plan(*args, SearchOptions(bidirectional=True))
    # Reversed: the connect step from the start to (1, 1) (LP 0.5 + 0.5), then the row +y to the goal.
    assert result.direction == "reverse"
    np.testing.assert_array_equal(result.path, [[0, 0], [1, 1], [1, 3]])
    assert result.rows == (CONNECT, 2)
    assert math.isclose(result.cost, 2.0) and result.epsilon == 1.0
    check_path(result, UNIT2, (0, 0), (1, 3), world.cell_free, world.is_motion_valid)
    assert sum(result.extra["expansions_by_direction"]) == result.expansions


def test_the_reverse_search_checks_the_forward_motion():
    """A motion check that refuses a segment in one orientation only: the reverse search asks start -> end."""
    world = _closed_start_world()
    asked = []

    def one_way(a, b):
        asked.append((tuple(a), tuple(b)))
        return world.is_motion_valid(a, b) and not (tuple(a) == (1.0, 1.0) and tuple(b) == (1.0, 3.0))

    result = plan(UNIT2, (0, 0), (1, 3), world.is_state_valid, one_way, SearchOptions(bidirectional=True))
    assert ((1.0, 1.0), (1.0, 3.0)) in asked and ((1.0, 3.0), (1.0, 1.0)) not in asked
    assert result.direction == "reverse" and result.cost > 2.0
    check_path(result, UNIT2, (0, 0), (1, 3), world.cell_free, one_way)


def test_no_path_in_either_direction_is_reported():
    world = GridWorld((-4, -4), (4, 4), blocked=[(2, 0), (-2, 0), (0, 2), (0, -2), (1, 1), (-1, 1), (1, -1), (-1, -1)],
                      sample=0.1)
    with pytest.raises(SearchExhaustedError, match="in either direction"):
        plan(UNIT2, (0, 0), (3, 3), world.is_state_valid, world.is_motion_valid, SearchOptions(bidirectional=True))


def test_the_two_searches_share_the_expansion_budget_in_turns():
    # The goal's cell is enclosed: the search from the goal runs dry at once, the forward one until the budget.
    enclosure = [(x, y) for x in range(6, 11) for y in range(6, 11) if max(abs(x - 8), abs(y - 8)) == 2]
    world = GridWorld((-20, -20), (20, 20), blocked=enclosure, sample=0.1)
    unit = AdaptiveMatrix.unit([1.0, 1.0])
    with pytest.raises(BudgetExceededError) as caught:
        plan(unit, (0, 0), (8, 8), world.is_state_valid, world.is_motion_valid,
             SearchOptions(bidirectional=True, bidirectional_slice=7, max_expansions=50))
    assert caught.value.stats["expansions"] == 50


def test_a_slice_longer_than_the_forward_search_changes_nothing():
    world = GridWorld((0, 0), (6, 6), blocked=[(2, 1), (2, 2), (2, 3), (4, 3), (4, 4), (4, 5)], sample=0.1)
    unit = AdaptiveMatrix.unit([1.0, 1.0])
    args = (unit, (0, 2), (6, 4), world.is_state_valid, world.is_motion_valid)
    forward = plan(*args, SearchOptions(epsilon=2.0))
    both = plan(*args, SearchOptions(epsilon=2.0, bidirectional=True, bidirectional_slice=10_000))
    np.testing.assert_array_equal(both.path, forward.path)
    assert (both.rows, both.cost, both.expansions, both.reference_points, both.state_checks, both.direction) == (
        forward.rows, forward.cost, forward.expansions, forward.reference_points, forward.state_checks, "forward")
    assert both.extra["expansions_by_direction"] == [forward.expansions, 0]
    # A head start one longer than the forward search's expansions: the turn ends only at the next entry after
    # them, which is the goal's.
    ahead = plan(*args, SearchOptions(epsilon=2.0, bidirectional=True, bidirectional_slice=1,
                                      bidirectional_after=forward.expansions + 1))
    np.testing.assert_array_equal(ahead.path, forward.path)
    assert ahead.extra["expansions_by_direction"] == [forward.expansions, 0]
    # Two short of it: the search from the goal gets turns of one expansion each time the forward one pauses.
    close = plan(*args, SearchOptions(epsilon=2.0, bidirectional=True, bidirectional_slice=1,
                                      bidirectional_after=forward.expansions - 2))
    assert close.extra["expansions_by_direction"][1] >= 1
    assert sum(close.extra["expansions_by_direction"]) == close.expansions


def reverse_graph(matrix, p, world):
    """The graph of the search from the goal: negated rows from the goal, motions checked end -> start."""
    negated = AdaptiveMatrix(-matrix.base_moves, matrix.base_costs, matrix.weights)
    return Graph(negated, p["goal"], p["start"], world.cell_free, lambda a, b: world.is_motion_valid(b, a),
                 p["quantum"], p.get("connect", 1.0))


@settings(derandomize=True, max_examples=60, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(problems(), st.sampled_from([1, 3, 100]), st.sampled_from([0, 0, 2, 50]))
def test_both_directions_match_their_oracles(p, turn, after):
    matrix, world = build(p)
    q, region = p["quantum"], p.get("connect", 1.0)
    best = {"forward": Graph(matrix, p["start"], p["goal"], world.cell_free, world.is_motion_valid, q,
                             region).dijkstra(),
            "reverse": reverse_graph(matrix, p, world).dijkstra()}
    args = (matrix, p["start"], p["goal"], world.is_state_valid, world.is_motion_valid)

    def options(**fields):
        return SearchOptions(quantum=q, connect_steps=region, bidirectional=True, bidirectional_slice=turn,
                             bidirectional_after=after, **fields)

    if all(math.isinf(v) for v in best.values()):
        with pytest.raises(SearchExhaustedError):
            plan(*args, options())
        return
    for fields in (dict(), dict(epsilon=1.5), dict(epsilon=4.0), dict(epsilon=4.0, anytime=True)):
        result = plan(*args, options(**fields))
        optimum = best[result.direction]
        assert math.isfinite(optimum), f"the {result.direction} graph has no path, yet it answered"
        check_path(result, matrix, p["start"], p["goal"], world.cell_free, world.is_motion_valid, q,
                   connect_steps=region)
        assert result.cost <= result.epsilon * optimum * (1 + 1e-9) + 1e-9
        if result.epsilon == 1.0 or fields.get("anytime"):
            assert math.isclose(result.cost, optimum, rel_tol=1e-9, abs_tol=1e-9)
        first, second = result.extra.get("expansions_by_direction", [result.expansions, 0])
        assert first + second == result.expansions


@pytest.mark.parametrize("inexact", [False, True])
def test_the_reversed_lattice_equals_the_lattice_of_the_negated_rows(inexact, monkeypatch):
    from aastar_ros.core import lattice as lattice_module

    if inexact:
        monkeypatch.setattr(lattice_module, "MAX_DUAL_VERTICES", 0)
    rng = np.random.default_rng(3)
    moves = np.vstack([np.eye(3), -np.eye(3), rng.uniform(-2, 2, size=(4, 3))])
    costs = rng.uniform(0.5, 3.0, size=len(moves))
    forward = lattice_module.Lattice(moves, costs, 0.01)
    built = lattice_module.Lattice(-moves, costs, 0.01)
    derived = forward.reversed()
    assert derived.exact == built.exact == (not inexact) and derived.reversed() is forward
    np.testing.assert_array_equal(derived.steps, built.steps)
    np.testing.assert_array_equal(derived.reach_lo, built.reach_lo)
    np.testing.assert_array_equal(derived.reach_hi, built.reach_hi)
    assert derived.step_tuples == built.step_tuples
    goal = rng.integers(-300, 300, size=3).astype(float)
    keys = rng.integers(-300, 300, size=(50, 3))
    if not inexact:   # the exact bound is the LP itself: the same whichever vertices represent it
        np.testing.assert_allclose(derived.heuristic(goal, keys), built.heuristic(goal, keys), atol=1e-9)
        np.testing.assert_allclose(derived.successor_heuristic(goal, keys[0]), built.successor_heuristic(goal, keys[0]),
                                   atol=1e-9)
    for d in rng.uniform(-1, 1, size=(10, 3)):
        assert math.isclose(derived.connect_cost(d), built.connect_cost(d), rel_tol=1e-7, abs_tol=1e-9)
        assert math.isclose(derived.connect_cost(d), forward.connect_cost(-d), rel_tol=1e-7, abs_tol=1e-9)
    # The subset of duals stays admissible for the negated rows: never above the LP.
    lp = np.array([built._lp((goal - k) * 0.01) for k in keys])
    assert np.all(derived.heuristic(goal, keys) <= lp + 1e-7)
