"""Budgets: an expansion or time budget before a first solution raises; after one, anytime ends gracefully.

World (21 x 21 unit cells): a wall at x = 10 from y = 0 to 17 and a shelf at y = 12 from x = 3 to 9;
S = (2, 10), G = (18, 10); costs -x 1.3, +x 1, -y 1.1, +y 0.9. Optimal cost 32.
"""

import math
import time

import pytest

from aastar_ros.core import (AdaptiveMatrix, BudgetExceededError, SearchOptions, breadth_first_search,
                             plan)
from core_support import GridWorld, check_path

BLOCKED = [(10, y) for y in range(0, 18)] + [(x, 12) for x in range(3, 10)]
MATRIX = AdaptiveMatrix(AdaptiveMatrix.unit([1.0, 1.0]).moves, [1.3, 1.0, 1.1, 0.9])
S, G = (2, 10), (18, 10)


def world():
    return GridWorld((0, 0), (20, 20), blocked=BLOCKED)


def test_max_expansions_before_a_solution():
    w = world()
    with pytest.raises(BudgetExceededError) as info:
        plan(MATRIX, S, G, w.is_state_valid, w.is_motion_valid, SearchOptions(max_expansions=5))
    assert info.value.reason == "max_expansions"
    assert info.value.stats["expansions"] == 5
    assert info.value.stats["reference_points"] > 5
    assert "max expansions" in str(info.value)


def test_timeout_zero_before_a_solution():
    w = world()
    with pytest.raises(BudgetExceededError) as info:
        plan(MATRIX, S, G, w.is_state_valid, w.is_motion_valid, SearchOptions(timeout=0))
    assert info.value.reason == "timeout"
    assert info.value.stats["expansions"] == 0
    assert set(info.value.stats) >= {"expansions", "state_checks", "motion_checks", "reference_points"}


def test_bfs_budgets():
    w = world()
    with pytest.raises(BudgetExceededError) as info:
        breadth_first_search(MATRIX, S, G, w.is_state_valid, w.is_motion_valid, max_expansions=3)
    assert info.value.reason == "max_expansions" and info.value.stats["expansions"] == 3
    with pytest.raises(BudgetExceededError) as info:
        breadth_first_search(MATRIX, S, G, w.is_state_valid, w.is_motion_valid, timeout=0)
    assert info.value.reason == "timeout"


def test_anytime_expansion_budget_after_a_first_solution_ends_gracefully():
    w = world()
    optimum = plan(MATRIX, S, G, w.is_state_valid, w.is_motion_valid).cost
    assert math.isclose(optimum, 32.0)
    first = plan(MATRIX, S, G, w.is_state_valid, w.is_motion_valid, SearchOptions(epsilon=5.0))
    full = plan(MATRIX, S, G, w.is_state_valid, w.is_motion_valid,
                SearchOptions(epsilon=5.0, anytime=True))
    assert full.expansions > first.expansions + 1 and full.epsilon == 1.0
    budget = first.expansions + 1
    result = plan(MATRIX, S, G, w.is_state_valid, w.is_motion_valid,
                  SearchOptions(epsilon=5.0, anytime=True, max_expansions=budget))
    assert result.termination == "max_expansions"
    assert result.expansions == budget
    assert 1.0 <= result.epsilon <= 5.0
    assert result.cost <= result.epsilon * optimum * (1 + 1e-9)
    assert len(result.solutions) >= 1
    check_path(result, MATRIX, S, G, w.cell_free, w.is_motion_valid)


def test_anytime_timeout_after_a_first_solution_ends_gracefully():
    """The state check stalls once the first pass is over, so the deadline passes in the second pass."""
    w = world()
    first = plan(MATRIX, S, G, w.is_state_valid, w.is_motion_valid, SearchOptions(epsilon=5.0))
    calls = []

    def slow_after_first_pass(q):
        calls.append(1)
        if len(calls) == first.state_checks + 1:
            time.sleep(0.6)
        return w.cell_free(q)

    result = plan(MATRIX, S, G, slow_after_first_pass, w.is_motion_valid,
                  SearchOptions(epsilon=5.0, anytime=True, timeout=0.5))
    assert len(calls) > first.state_checks  # the second pass did start
    assert result.termination == "timeout"
    assert 1.0 <= result.epsilon <= 5.0
    assert result.cost <= result.epsilon * 32.0 * (1 + 1e-9)
    check_path(result, MATRIX, S, G, w.cell_free, w.is_motion_valid)
