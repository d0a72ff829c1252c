"""Every exception type of the core, with a message that names the culprit."""

import math

import numpy as np
import pytest

from aastar_ros.core import (AAStarError, AdaptiveMatrix, BudgetExceededError, InvalidGoalError,
                             InvalidInputError, InvalidStartError, LearnedMatrix, LearningRule,
                             MatrixError, MatrixFileError, SearchExhaustedError, SearchOptions,
                             breadth_first_search, load_matrix, plan)

UNIT = AdaptiveMatrix.unit([1.0, 1.0])
FREE = (lambda q: True, lambda a, b: True)


@pytest.mark.parametrize("args,message", [
    (([1, 0, 0], [1]), "moves must be a 2-D array"),
    (([[1, 0], [0, 1]], [1]), "costs must have one entry per row"),
    (([[1, 0]], [[1]]), "costs must be a 1-D array"),
    (([[1, math.nan]], [1]), "moves row 0 holds a NaN"),
    (([[1, 0], [0, math.inf]], [1, 1]), "moves row 1 holds a NaN or infinite"),
    (([[1, 0]], [math.nan]), "costs row 0"),
    (([[1, 0], [0, 1]], [1, 0]), "row 1 has cost 0.0"),
    (([[1, 0], [0, 1]], [1, -2]), "row 1 has cost -2.0"),
    (([[1, 0], [0, 0]], [1, 1]), "row 1 does not move"),
    (([[1, 0]], [1], [[1, 1]]), r"weights must have shape \(1, 3\)"),
    (([[1, 0]], [1], [[1, 0, 1]]), r"weight \(0, 1\) is 0.0"),
    (([[1, 0]], [1], [[1, 1, -1]]), r"weight \(0, 2\) is -1.0"),
    (([[1, 0]], [1], [[1, 1, math.nan]]), "weights row 0"),
    (([["a", 0]], [1]), "moves must be numeric"),
    ((np.zeros((0, 2)), []), "at least one row"),
])
def test_matrix_errors(args, message):
    with pytest.raises(MatrixError, match=message):
        AdaptiveMatrix(*args)


def test_matrix_error_is_a_value_error_and_an_aastar_error():
    assert issubclass(MatrixError, ValueError) and issubclass(MatrixError, AAStarError)
    assert issubclass(InvalidInputError, ValueError) and issubclass(InvalidInputError, AAStarError)
    for cls in (InvalidStartError, InvalidGoalError, SearchExhaustedError, BudgetExceededError,
                MatrixFileError):
        assert issubclass(cls, AAStarError)


def test_names_errors():
    with pytest.raises(MatrixError, match="unique"):
        AdaptiveMatrix([[1, 0], [0, 1]], [1, 1], names=["j1", "j1"])
    with pytest.raises(MatrixError, match="expected 2 dimension names, got 3"):
        AdaptiveMatrix([[1, 0], [0, 1]], [1, 1], names=["a", "b", "c"])
    assert AdaptiveMatrix([[1, 0], [0, 1]], [1, 1], names=["a", "b"]).names == ("a", "b")


@pytest.mark.parametrize("steps", [[], [1.0, 0.0], [1.0, -1.0], [math.nan]])
def test_unit_matrix_errors(steps):
    with pytest.raises(MatrixError, match="unit steps"):
        AdaptiveMatrix.unit(steps)


def test_non_spanning_rows_are_refused_by_plan_and_bfs():
    matrix = AdaptiveMatrix([[1, 0], [0, 1], [0, -1]], [1, 1, 1])
    with pytest.raises(MatrixError, match="positively span"):
        plan(matrix, (0, 0), (1, 0), *FREE)
    with pytest.raises(MatrixError, match="positively span"):
        breadth_first_search(matrix, (0, 0), (1, 0), *FREE)


@pytest.mark.parametrize("start,goal,message", [
    ((0, 0, 0), (1, 1), "start has 3 values, the matrix has 2 dimensions"),
    ((0,), (1, 1), "start has 1 values"),
    ((0, 0), (1, math.nan), r"goal\[1\] is nan"),
    ((math.inf, 0), (1, 1), r"start\[0\] is inf"),
    (("a", 0), (1, 1), "start must be a sequence of 2 numbers"),
])
def test_invalid_input_start_goal(start, goal, message):
    with pytest.raises(InvalidInputError, match=message):
        plan(UNIT, start, goal, *FREE)
    with pytest.raises(InvalidInputError, match=message):
        breadth_first_search(UNIT, start, goal, *FREE)


def test_invalid_input_types():
    with pytest.raises(InvalidInputError, match="matrix must be an AdaptiveMatrix"):
        plan(np.eye(2), (0, 0), (1, 1), *FREE)
    with pytest.raises(InvalidInputError, match="options must be SearchOptions"):
        plan(UNIT, (0, 0), (1, 1), *FREE, {"epsilon": 2})


@pytest.mark.parametrize("fields,name", [
    (dict(epsilon=0.5), "epsilon"),
    (dict(epsilon=math.nan), "epsilon"),
    (dict(epsilon="2"), "epsilon"),
    (dict(epsilon=2.0, final_epsilon=3.0), "final_epsilon"),
    (dict(final_epsilon=0.9), "final_epsilon"),
    (dict(epsilon_step=0.0), "epsilon_step"),
    (dict(connect_steps=0.0), "connect_steps"),
    (dict(guide_turns=0), "guide_turns"),
    (dict(guide_turns=1.5), "guide_turns"),
    (dict(bidirectional=1), "bidirectional"),
    (dict(bidirectional_slice=0), "bidirectional_slice"),
    (dict(bidirectional_slice=True), "bidirectional_slice"),
    (dict(bidirectional_slice=2.5), "bidirectional_slice"),
    (dict(bidirectional_after=-1), "bidirectional_after"),
    (dict(bidirectional_after=1.5), "bidirectional_after"),
    (dict(connect_steps=-1.0), "connect_steps"),
    (dict(connect_steps=math.nan), "connect_steps"),
    (dict(epsilon_step=-1.0), "epsilon_step"),
    (dict(quantum=0.0), "quantum"),
    (dict(quantum=math.inf), "quantum"),
    (dict(max_expansions=0), "max_expansions"),
    (dict(max_expansions=2.5), "max_expansions"),
    (dict(timeout=-1.0), "timeout"),
    (dict(timeout=math.nan), "timeout"),
    (dict(timeout="1"), "timeout"),
])
def test_bad_search_options(fields, name):
    with pytest.raises(InvalidInputError, match=f"SearchOptions.{name} ="):
        SearchOptions(**fields)


@pytest.mark.parametrize("fields,name", [
    (dict(increment=0.0), "increment"),
    (dict(increment=math.inf), "increment"),
    (dict(top_k=0), "top_k"),
    (dict(top_k=1.5), "top_k"),
    (dict(min_share=1.5), "min_share"),
    (dict(min_share=-0.1), "min_share"),
    (dict(decay=-0.1), "decay"),
    (dict(decay=math.nan), "decay"),
    (dict(prune_threshold=0.0), "prune_threshold"),
    (dict(keep_best_by="speed"), "keep_best_by"),
    (dict(max_weight=0.5), "max_weight"),
])
def test_bad_learning_rule(fields, name):
    with pytest.raises(InvalidInputError, match=f"LearningRule.{name} ="):
        LearningRule(**fields)


@pytest.mark.parametrize("fields,name", [
    (dict(decay="0.1"), "decay"),
    (dict(min_share="0.5"), "min_share"),
    (dict(prune_threshold="0.5"), "prune_threshold"),
    (dict(max_weight="2"), "max_weight"),
    (dict(seed=-1), "seed"),
    (dict(seed="abc"), "seed"),
])
def test_badly_typed_learning_rule_fields_are_invalid_input(fields, name):
    """A wrong type or a seed numpy refuses is bad input too, named at construction, not a TypeError later."""
    with pytest.raises(InvalidInputError, match=f"LearningRule.{name} ="):
        LearningRule(**fields)


def test_update_without_results():
    with pytest.raises(InvalidInputError, match="at least one PlanResult"):
        LearnedMatrix.fresh(UNIT).update([])


def test_invalid_start_and_goal():
    blocked = lambda q: not np.array_equal(q, [0.0, 0.0])
    with pytest.raises(InvalidStartError, match=r"start \[0.0, 0.0\]"):
        plan(UNIT, (0, 0), (2, 2), blocked, FREE[1])
    with pytest.raises(InvalidStartError):
        breadth_first_search(UNIT, (0, 0), (2, 2), blocked, FREE[1])
    with pytest.raises(InvalidGoalError, match=r"goal \[0.0, 0.0\]"):
        plan(UNIT, (2, 2), (0, 0), blocked, FREE[1])
    with pytest.raises(InvalidGoalError):
        breadth_first_search(UNIT, (2, 2), (0, 0), blocked, FREE[1])


def test_search_exhausted_when_the_goal_is_walled_in():
    """G = (3, 0) sits in a closed box of cells: no path, every reachable point expanded."""
    def state_ok(q):
        inside = np.all(np.abs(q) <= 5)
        ring = max(abs(q[0] - 3), abs(q[1])) == 1
        return bool(inside and not ring)

    def motion_ok(a, b):
        return all(state_ok(np.round(a + (b - a) * t)) for t in np.linspace(0, 1, 11))

    with pytest.raises(SearchExhaustedError) as info:
        plan(UNIT, (0, 0), (3, 0), state_ok, motion_ok)
    assert info.value.stats["expansions"] == 11 * 11 - 9
    assert "no path" in str(info.value)
    with pytest.raises(SearchExhaustedError):
        breadth_first_search(UNIT, (0, 0), (3, 0), state_ok, motion_ok)
    with pytest.raises(SearchExhaustedError):
        plan(UNIT, (0, 0), (3, 0), state_ok, motion_ok, SearchOptions(epsilon=3, anytime=True))


def test_matrix_file_error_names_the_file(tmp_path):
    path = tmp_path / "missing.json"
    with pytest.raises(MatrixFileError) as info:
        load_matrix(path)
    assert info.value.path == str(path)
    assert str(path) in str(info.value) and "file not found" in str(info.value)
