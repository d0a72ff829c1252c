"""Property test: the search against a brute-force Dijkstra (and BFS) over the same graph.

Small random 2-D and 3-D problems: a box of unit cells (points outside are invalid), random obstacle
cells, random movement rows (integer rows on the fine lattice, or real rows on a 0.5 lattice), random
asymmetric costs and random weights. The oracle (core_support.Graph) rebuilds the graph on its own and
uses core.lattice.Lattice only for the rounding, the goal region and the connect cost.
"""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aastar_ros.core import (AdaptiveMatrix, MatrixError, SearchExhaustedError, SearchOptions,
                             breadth_first_search, plan)
from aastar_ros.core import lattice as lattice_module
from core_support import Graph, GridWorld, check_path, positively_spans

PROPERTY = settings(derandomize=True, max_examples=80, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@st.composite
def problems(draw):
    k = draw(st.sampled_from([2, 3]))
    real = draw(st.booleans())
    size = 4 if k == 2 else 2                                  # box of cells [0, size]^k
    quantum = 0.5 if real else 1e-6
    m = draw(st.integers(k + 1, 2 * k + 2))
    if real:
        comp = st.floats(-2.0, 2.0, allow_nan=False).map(lambda v: round(v, 3))
    else:
        comp = st.integers(-2, 2).map(float)
    moves = [draw(st.lists(comp, min_size=k, max_size=k).filter(lambda r: any(v != 0 for v in r)))
             for _ in range(m)]
    costs = [draw(st.floats(0.2, 5.0)) for _ in range(m)]
    if real:
        wmove = st.floats(0.5, 1.5)
    else:
        wmove = st.sampled_from([1.0, 2.0])                     # keeps effective rows integral
    weights = [[draw(wmove) for _ in range(k)] + [draw(st.floats(0.3, 3.0))] for _ in range(m)]
    cells = [c for c in np.ndindex(*(size + 1,) * k)]
    blocked = draw(st.sets(st.sampled_from(cells), max_size=len(cells) // 3))
    start = draw(st.sampled_from(cells))
    goal_cell = draw(st.sampled_from([c for c in cells if c != start]))
    off_lattice = draw(st.booleans())
    jitter = [draw(st.floats(-0.45, 0.45)) if off_lattice else 0.0 for _ in range(k)]
    blocked = set(blocked) - {start, goal_cell}
    goal = tuple(g + j for g, j in zip(goal_cell, jitter))
    connect = draw(st.sampled_from([1.0, 1.0, 2.0, math.inf]))   # goal region, in steps per dimension
    return dict(k=k, quantum=quantum, moves=moves, costs=costs, weights=weights, size=size,
                blocked=blocked, start=tuple(float(v) for v in start), goal=goal, connect=connect)


def build(p):
    """Return (matrix, world) of a drawn problem; rows that do not span get MatrixError checked first."""
    matrix = AdaptiveMatrix(p["moves"], p["costs"], p["weights"])
    world = GridWorld((0,) * p["k"], (p["size"],) * p["k"], blocked=p["blocked"], sample=0.1)
    q = p["quantum"]
    rounded = np.rint(matrix.moves / q) * q
    if np.any(~np.any(rounded != 0, axis=1)) or not positively_spans(rounded):
        with pytest.raises(MatrixError):
            plan(matrix, p["start"], p["goal"], world.is_state_valid, world.is_motion_valid,
                 SearchOptions(quantum=q))
        # Force a positive span: drop rows shorter than the quantum, append +-unit rows.
        k = p["k"]
        keep = np.any(rounded != 0, axis=1)
        extra = np.vstack([np.eye(k), -np.eye(k)])
        moves = np.vstack([matrix.base_moves[keep], extra])
        costs = np.concatenate([matrix.base_costs[keep], 1.0 + 0.37 * np.arange(2 * k)])
        weights = np.vstack([matrix.weights[keep], np.ones((2 * k, k + 1))])
        matrix = AdaptiveMatrix(moves, costs, weights)
    return matrix, world


def check_against_oracle(p):
    matrix, world = build(p)
    q = p["quantum"]
    start, goal = p["start"], p["goal"]
    region = p.get("connect", 1.0)
    graph = Graph(matrix, start, goal, world.cell_free, world.is_motion_valid, q, region)
    best = graph.dijkstra()
    args = (matrix, start, goal, world.is_state_valid, world.is_motion_valid)

    if math.isinf(best):
        with pytest.raises(SearchExhaustedError):
            plan(*args, SearchOptions(quantum=q, connect_steps=region))
        with pytest.raises(SearchExhaustedError):
            plan(*args, SearchOptions(quantum=q, connect_steps=region, epsilon=3.0, anytime=True))
        with pytest.raises(SearchExhaustedError):
            breadth_first_search(*args, quantum=q, connect_steps=region)
        return "no path"

    exact = plan(*args, SearchOptions(quantum=q, connect_steps=region))
    assert math.isclose(exact.cost, best, rel_tol=1e-9, abs_tol=1e-9), (exact.cost, best)
    assert exact.epsilon == 1.0
    check_path(exact, matrix, start, goal, world.cell_free, world.is_motion_valid, q, graph.lat, region)

    for eps in (1.5, 4.0):
        single = plan(*args, SearchOptions(quantum=q, connect_steps=region, epsilon=eps))
        check_path(single, matrix, start, goal, world.cell_free, world.is_motion_valid, q, graph.lat, region)
        assert 1.0 <= single.epsilon <= eps
        assert single.cost <= single.epsilon * best * (1 + 1e-9) + 1e-9

        anytime = plan(*args, SearchOptions(quantum=q, connect_steps=region, epsilon=eps, anytime=True, epsilon_step=0.5))
        check_path(anytime, matrix, start, goal, world.cell_free, world.is_motion_valid, q, graph.lat, region)
        assert math.isclose(anytime.epsilon, 1.0, abs_tol=1e-9)  # exactly 1: see the regression test
        assert anytime.termination in ("optimal", "final_epsilon")
        assert math.isclose(anytime.cost, best, rel_tol=1e-9, abs_tol=1e-9)
        costs = [c for _t, c, _e in anytime.solutions]
        assert costs == sorted(costs, reverse=True)
        for _t, c, e in anytime.solutions:
            assert 1.0 <= e <= eps and c <= e * best * (1 + 1e-9) + 1e-9

    bfs = breadth_first_search(*args, quantum=q, connect_steps=region)
    check_path(bfs, matrix, start, goal, world.cell_free, world.is_motion_valid, q, graph.lat, region)
    assert len(bfs.rows) == graph.fewest_steps()
    return "path"


@PROPERTY
@given(problems())
def test_search_matches_the_oracle(p):
    check_against_oracle(p)


@settings(derandomize=True, max_examples=25, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(problems())
def test_search_with_the_inexact_dual_bound_matches_the_oracle(p):
    """Forcing the subset-of-duals heuristic (no vertex enumeration) keeps the optimum."""
    cached = getattr(lattice_module.Lattice, "of", None)  # plan may reuse lattices built before the patch
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(lattice_module, "MAX_DUAL_VERTICES", 0)
        if cached is not None:
            cached.cache_clear()
        try:
            matrix, _world = build(p)
            assert not lattice_module.Lattice(matrix.moves, matrix.costs, p["quantum"]).exact
            if cached is not None:
                assert not cached(matrix, float(p["quantum"])).exact
            check_against_oracle(p)
        finally:
            if cached is not None:
                cached.cache_clear()


def test_the_generator_covers_both_outcomes():
    """The drawn problems include solvable and unsolvable ones (the property is not vacuous)."""
    outcomes = []

    @settings(derandomize=True, max_examples=200, deadline=None, database=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
    @given(problems())
    def collect(p):
        matrix, world = build(p)
        graph = Graph(matrix, p["start"], p["goal"], world.cell_free, world.is_motion_valid, p["quantum"])
        outcomes.append(math.isinf(graph.dijkstra()))

    collect()
    assert any(outcomes) and not all(outcomes)


def test_anytime_optimal_reports_epsilon_one():
    """An anytime search that ends "optimal" reports epsilon 1.0, not a ratio with rounding noise.

    Found by the property test: a -y step (2.48) then a connect over (0, -1, -2) (LP 2.48 + 2) ties with
    two -y steps and a -2z row; the ratio cost / lower bound came out as 1.0000000000000002.
    """
    moves = [[0, 0, 1]] * 5 + [[0, 0, -2], [1, 0, 0], [0, 1, 0], [0, 0, 1], [-1, 0, 0], [0, -1, 0],
                               [0, 0, -1]]
    costs = [1, 1, 1, 1, 1, 1, 1, 1.37, 1.74, 2.11, 2.48, 2.85]
    weights = np.ones((12, 4))
    weights[5, 3] = 2.0
    world = GridWorld((0, 0, 0), (2, 2, 2), sample=0.1)
    result = plan(AdaptiveMatrix(moves, costs, weights), (0, 2, 2), (0, 0, 0), world.is_state_valid,
                  world.is_motion_valid, SearchOptions(epsilon=1.5, anytime=True))
    assert math.isclose(result.cost, 6.96)
    assert result.termination == "optimal"
    assert result.epsilon == 1.0
    assert result.solutions[-1][2] == 1.0
