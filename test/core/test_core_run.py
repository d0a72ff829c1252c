"""A plan run in slices, its monitor, several goals, and the portfolio of a learned matrix and its initial one."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aastar_ros.core import (AdaptiveMatrix, BudgetExceededError, InvalidGoalError, InvalidInputError, LearnedMatrix,
                             PlanCanceledError, PlanRun, Progress, SearchExhaustedError, SearchOptions, plan,
                             plan_learned)
from core_support import Graph, GridWorld, check_path
from test_core_oracle_property import build, problems

UNIT = AdaptiveMatrix.unit([1.0, 1.0])
PROPERTY = settings(derandomize=True, max_examples=40, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
OPTIONS = [SearchOptions(), SearchOptions(epsilon=3.0, anytime=True),
           SearchOptions(epsilon=2.0, bidirectional=True, bidirectional_slice=3, bidirectional_after=2),
           SearchOptions(epsilon=4.0, anytime=True, bidirectional=True, bidirectional_slice=2, guide_turns=2)]


def _same(a, b):
    assert np.array_equal(a.path, b.path) and a.rows == b.rows and a.cost == b.cost
    assert (a.expansions, a.state_checks, a.motion_checks, a.reference_points) == \
        (b.expansions, b.state_checks, b.motion_checks, b.reference_points)
    assert a.direction == b.direction and a.termination == b.termination and a.epsilon == b.epsilon


def _outcome(fn):
    try:
        return fn()
    except SearchExhaustedError as exc:
        return ("exhausted", exc.stats)


@PROPERTY
@given(problems(), st.integers(1, 7), st.sampled_from(range(len(OPTIONS))))
def test_a_run_advanced_in_slices_answers_exactly_as_one_run(p, step, which):
    """Pausing changes nothing: any slicing of advance() gives the same path, cost, counters and bound."""
    matrix, world = build(p)
    opts = SearchOptions(**{**OPTIONS[which].__dict__, "quantum": p["quantum"], "connect_steps": p["connect"]})
    args = (matrix, p["start"], p["goal"], world.is_state_valid, world.is_motion_valid, opts)
    guide = (lambda qs: np.abs(np.asarray(qs) - np.asarray(p["goal"])).sum(axis=1) * 0.7) if which == 3 else None
    whole = _outcome(lambda: plan(*args, guide=guide, reverse_guide=guide))
    run = PlanRun(*args, guide=guide, reverse_guide=guide)
    advances = 0
    while not run.advance(step):
        advances += 1
        assert advances < 100000
    sliced = _outcome(run.result)
    if isinstance(whole, tuple):
        assert sliced == whole
    else:
        _same(sliced, whole)


def test_advance_counts_expansions_and_result_waits_for_the_end():
    world = GridWorld((0, 0), (9, 9), blocked=[(5, y) for y in range(0, 9)])
    run = PlanRun(UNIT, (0, 0), (9, 0), world.is_state_valid, world.is_motion_valid)
    assert not run.advance(3) and run.expansions == 3 and not run.done and not run.has_solution
    with pytest.raises(InvalidInputError, match="has not ended"):
        run.result()
    assert run.advance(None) and run.done and run.has_solution
    assert run.result().expansions == run.expansions


def test_the_monitor_sees_progress_and_can_stop_the_plan():
    """An unbounded free world and a goal no motion may reach: only the monitor ends the search."""
    free = lambda q: True  # noqa: E731
    seen = []

    def monitor(progress):
        seen.append(progress)
        return len(seen) < 3

    never_there = lambda a, b: not np.allclose(b, (0.5, 0.5))  # noqa: E731
    with pytest.raises(PlanCanceledError) as info:
        plan(UNIT, (0, 0), (0.5, 0.5), free, never_there, monitor=monitor)
    assert len(seen) == 3 and all(isinstance(p, Progress) for p in seen)
    assert [p.expansions for p in seen] == sorted(p.expansions for p in seen) and seen[-1].expansions > 0
    assert seen[0].bound == math.inf and seen[0].matrix == "adaptive" and seen[0].phase == "search"
    assert seen[-1].elapsed >= 2 * 0.02 * 0.9
    assert info.value.stats["expansions"] >= seen[-1].expansions and info.value.partial is None


def test_a_cancel_after_the_first_solution_keeps_it_as_partial():
    world = GridWorld((0, 0), (30, 30), blocked=[(15, y) for y in range(0, 29)], sample=0.25)
    first = plan(UNIT, (0, 0), (30, 0), world.is_state_valid, world.is_motion_valid, SearchOptions(epsilon=5.0))
    calls = []

    def slow_after_first_pass(q):
        calls.append(1)
        return world.cell_free(q)

    def monitor(progress):
        return progress.bound == math.inf   # stop as soon as a solution is in hand

    run = PlanRun(UNIT, (0, 0), (30, 0), slow_after_first_pass, world.is_motion_valid,
                  SearchOptions(epsilon=5.0, anytime=True), monitor=monitor)
    run.clock.period = 0.0   # poll at every expansion
    with pytest.raises(PlanCanceledError) as info:
        run.finish()
    partial = info.value.partial
    assert partial is not None and partial.cost == first.cost and partial.termination == "canceled"


# -- several goals ----------------------------------------------------------------------------------------------


def test_the_search_ends_at_the_nearest_of_several_goals():
    """Goals (6, 0) behind a wall and (0, 4) in the open: the answer reaches the second, optimal among both."""
    world = GridWorld((0, 0), (6, 6), blocked=[(3, y) for y in range(0, 6)])
    goals = [(6, 0), (0, 4)]
    result = plan(UNIT, (0, 0), goals, world.is_state_valid, world.is_motion_valid)
    assert result.goal_index == 1 and result.cost == 4.0 and result.epsilon == 1.0
    np.testing.assert_array_equal(result.path[-1], goals[1])
    check_path(result, UNIT, (0, 0), goals[1], world.cell_free, world.is_motion_valid)


def test_invalid_goals_are_dropped_and_all_invalid_is_an_error():
    world = GridWorld((0, 0), (6, 6), blocked=[(2, 2)])
    result = plan(UNIT, (0, 0), [(2, 2), (5, 5)], world.is_state_valid, world.is_motion_valid)
    assert result.goal_index == 1 and result.extra["invalid_goals"] == [0] and result.cost == 10.0
    with pytest.raises(InvalidGoalError, match="none of the 2 goals"):
        plan(UNIT, (0, 0), [(2, 2), (7, 7)], world.is_state_valid, world.is_motion_valid)
    with pytest.raises(InvalidInputError, match="no goals"):
        plan(UNIT, (0, 0), np.zeros((0, 2)), world.is_state_valid, world.is_motion_valid)


def test_a_goal_from_which_the_reverse_search_finds_the_way_answers_with_its_index():
    """The start's lattice neighbours are closed; the search from goal 1 finds it (reversed path to that goal)."""
    world = GridWorld((-4, -4), (4, 4), blocked=[(2, 0), (-2, 0), (0, 2), (0, -2)], sample=0.1)
    unit2 = AdaptiveMatrix([[2, 0], [-2, 0], [0, 2], [0, -2]], [1.0, 1.0, 1.0, 1.0])
    result = plan(unit2, (0, 0), [(4, 4), (1, 3)], world.is_state_valid, world.is_motion_valid,
                  SearchOptions(bidirectional=True))
    assert result.direction == "reverse" and result.goal_index == 1
    np.testing.assert_array_equal(result.path[-1], (1, 3))


@PROPERTY
@given(problems(), st.sampled_from(range(len(OPTIONS))))
def test_several_goals_match_the_best_single_goal_oracle(p, which):
    """With two goals the exact search costs the smaller of the two oracles' optima, and a bounded one keeps its bound."""
    matrix, world = build(p)
    q, region = p["quantum"], p["connect"]
    other = tuple(float(v) for v in np.array(p["start"]) + (np.array(p["goal"]) - p["start"]) / 2.0)
    goals = [p["goal"], other]
    best = []
    for goal in goals:
        if not world.cell_free(goal):
            best.append(math.inf)
            continue
        best.append(Graph(matrix, p["start"], goal, world.cell_free, world.is_motion_valid, q, region).dijkstra())
    valid = [i for i, g in enumerate(goals) if world.cell_free(g)]
    opts = SearchOptions(**{**OPTIONS[which].__dict__, "quantum": q, "connect_steps": region})
    args = (matrix, p["start"], goals, world.is_state_valid, world.is_motion_valid)
    if not valid:
        with pytest.raises(InvalidGoalError):
            plan(*args, opts)
        return
    # The oracles are of the forward lattice; a search from a goal walks the lattice anchored at that goal, whose
    # points differ, so it may reach the start where the forward one cannot, at a cost of its own lattice.
    if math.isinf(min(best)) and not opts.bidirectional:
        with pytest.raises(SearchExhaustedError):
            plan(*args, opts)
        return
    try:
        result = plan(*args, opts)
    except SearchExhaustedError:
        assert opts.bidirectional or math.isinf(min(best)), "a search over every goal ran dry although one is reachable"
        return
    reached = result.goal_index
    check_path(result, matrix, p["start"], goals[reached], world.cell_free, world.is_motion_valid, q, None, region)
    if result.direction == "forward":
        assert result.cost <= result.epsilon * min(best) * (1 + 1e-9) + 1e-9
        if opts.epsilon == 1.0 or opts.anytime:
            assert math.isclose(result.cost, min(best), rel_tol=1e-9, abs_tol=1e-9)


# -- the portfolio ----------------------------------------------------------------------------------------------


@PROPERTY
@given(problems(), st.integers(1, 6), st.sampled_from([SearchOptions(), SearchOptions(epsilon=3.0)]))
def test_the_portfolio_spends_at_most_about_twice_the_faster_matrix(p, slice_expansions, base):
    """Both matrices alone and in turns: the answer is the first to finish, unchanged, within Portfolio's bound."""
    learned, world = build(p)
    initial = AdaptiveMatrix.unit([1.0] * p["k"])
    state = LearnedMatrix(initial=initial, matrix=learned, best=learned)
    opts = SearchOptions(**{**base.__dict__, "quantum": p["quantum"], "connect_steps": p["connect"]})
    args = (p["start"], p["goal"], world.is_state_valid, world.is_motion_valid, opts)
    alone = {"adaptive": _outcome(lambda: plan(learned, *args)), "initial": _outcome(lambda: plan(initial, *args))}
    both = _outcome(lambda: plan_learned(state, *args, slice_expansions=slice_expansions))
    solved = {k: v for k, v in alone.items() if not isinstance(v, tuple)}
    if not solved:
        assert isinstance(both, tuple)
        return
    assert not isinstance(both, tuple)
    if learned == initial:
        _same(both, alone["adaptive"])
        return
    winner = alone[both.matrix]
    assert np.array_equal(both.path, winner.path) and both.cost == winner.cost
    fastest = min(r.expansions for r in solved.values())
    growth = 0.25
    assert both.expansions <= max(2 * fastest + slice_expansions, fastest * (2 - growth) / (1 - growth))
