"""The LP heuristic: admissible and consistent for random positively spanning matrices, exact or not."""

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aastar_ros.core import AdaptiveMatrix, MatrixError, SearchOptions, plan
from aastar_ros.core import lattice as lattice_module
from aastar_ros.core.lattice import Lattice
from core_support import lp_cost, positively_spans


def random_spanning(rng, k, m, integer):
    while True:
        if integer:
            moves = rng.integers(-3, 4, size=(m, k)).astype(float)
        else:
            moves = np.round(rng.uniform(-2, 2, size=(m, k)), 3)
        if np.any(~np.any(moves != 0, axis=1)):
            continue
        costs = rng.uniform(0.2, 5.0, size=m)
        weights = rng.uniform(0.5, 2.0, size=(m, k + 1))
        matrix = AdaptiveMatrix(moves, costs, weights)
        if positively_spans(matrix.moves):  # weights turn rows, so test the effective ones
            return matrix


CASES = [(seed, k, m, integer) for seed, (k, m, integer) in enumerate(
    [(2, 3, True), (2, 5, False), (3, 4, True), (3, 7, False), (4, 6, True), (4, 9, False), (6, 12, True),
     (2, 8, True), (3, 10, False)])]


def check_bound(lat, rng, exact):
    q = lat.quantum
    goal = rng.integers(-40, 41, size=lat.k).astype(float)
    keys = rng.integers(-40, 41, size=(25, lat.k))
    h = lat.heuristic(goal, keys)
    for key, hk in zip(keys, h):
        lp = lp_cost(lat.moves, lat.costs, (goal - key) * q)
        assert hk <= lp + 1e-7 * (1 + lp), "inadmissible"
        if exact:
            assert math.isclose(hk, lp, rel_tol=1e-7, abs_tol=1e-7), "the exact bound is not the LP"
        # consistency along every row
        succ = key[None, :] + lat.steps
        h_succ = lat.heuristic(goal, succ)
        assert np.all(hk <= lat.costs + h_succ + 1e-7 * (1 + hk))
    # the connect cost is the LP value itself
    for offset in rng.uniform(-1, 1, size=(5, lat.k)) * np.abs(lat.moves).max(axis=0):
        assert math.isclose(lat.connect_cost(offset), lp_cost(lat.moves, lat.costs, offset),
                            rel_tol=1e-7, abs_tol=1e-7)


@pytest.mark.parametrize("seed,k,m,integer", CASES)
def test_heuristic_is_the_lp_bound_and_consistent(seed, k, m, integer):
    rng = np.random.default_rng(seed)
    matrix = random_spanning(rng, k, m, integer)
    lat = Lattice(matrix.moves, matrix.costs, 1e-3)
    assert lat.exact
    check_bound(lat, rng, exact=True)


@pytest.mark.parametrize("seed,k,m,integer", CASES)
def test_inexact_dual_subset_is_admissible_and_consistent(seed, k, m, integer, monkeypatch):
    monkeypatch.setattr(lattice_module, "MAX_DUAL_VERTICES", 0)
    rng = np.random.default_rng(100 + seed)
    matrix = random_spanning(rng, k, m, integer)
    lat = Lattice(matrix.moves, matrix.costs, 1e-3)
    assert not lat.exact
    check_bound(lat, rng, exact=False)


def test_heuristic_is_zero_at_the_goal_and_positive_away():
    lat = Lattice(AdaptiveMatrix.unit([1.0, 2.0], cost=[1.0, 3.0]).moves,
                  AdaptiveMatrix.unit([1.0, 2.0], cost=[1.0, 3.0]).costs, 1e-6)
    goal = np.array([3e6, -4e6])
    h = lat.heuristic(goal, np.array([[3e6, -4e6], [0.0, 0.0]]))
    assert h[0] == 0.0
    assert math.isclose(h[1], 3 * 1.0 + 4 / 2 * 3.0)  # 3 steps of +x, 2 steps of -2y


def test_non_spanning_rows_raise_matrix_error():
    """Rows that cannot move in -y: refused with the direction named."""
    matrix = AdaptiveMatrix([[1, 0], [-1, 0], [0, 1], [1, 1]], [1, 1, 1, 1])
    with pytest.raises(MatrixError, match=r"-1 \(dimension 1\)"):
        plan(matrix, (0, 0), (1, 1), lambda q: True, lambda a, b: True)
    with pytest.raises(MatrixError, match="positively span"):
        Lattice(matrix.moves, matrix.costs, 1e-6)


def test_row_shorter_than_the_quantum_raises_matrix_error():
    matrix = AdaptiveMatrix([[1, 0], [-1, 0], [0, 1], [0, -1], [0.1, 0.1]], [1, 1, 1, 1, 1])
    with pytest.raises(MatrixError, match="row 4 is shorter than the lattice quantum"):
        plan(matrix, (0, 0), (1, 1), lambda q: True, lambda a, b: True, SearchOptions(quantum=0.5))


def test_longer_copies_of_the_unit_rows_keep_the_bound_exact():
    """48 rows in 6D (the unit rows and copies 3, 5 and 10 times as long, costs alike): the copies are redundant,
    so the bound is the unit rows' exact one, vertex for vertex."""
    unit = AdaptiveMatrix.unit([0.1] * 6)
    scales = (1.0, 3.0, 5.0, 10.0)
    moves = np.vstack([unit.moves * f for f in scales])
    costs = np.concatenate([unit.costs * f for f in scales])
    lat = Lattice(moves, costs, 1e-3)
    assert lat.exact
    assert np.array_equal(lat.duals, Lattice(unit.moves, unit.costs, 1e-3).duals)
    check_bound(lat, np.random.default_rng(7), exact=True)


@pytest.mark.parametrize("seed,k,m,integer", CASES)
def test_parallel_rows_cheaper_or_dearer_per_length_keep_the_lp_bound(seed, k, m, integer):
    """Every row gets a parallel copy of random length whose cost per length is lower, equal or higher: the
    cheaper of each pair shapes the bound, which stays the LP of all rows."""
    rng = np.random.default_rng(200 + seed)
    matrix = random_spanning(rng, k, m, integer)
    factor = rng.choice([0.5, 2.0, 3.0], size=matrix.m)
    rate = rng.choice([0.7, 1.0, 1.3], size=matrix.m)
    moves = np.vstack([matrix.moves, matrix.moves * factor[:, None]])
    costs = np.concatenate([matrix.costs, matrix.costs * factor * rate])
    lat = Lattice(moves, costs, 1e-3)
    assert lat.exact
    check_bound(lat, rng, exact=True)


def test_unit_and_diagonal_rows_in_6d_give_the_exact_bound():
    """72 rows in 6D (the unit rows and the 60 two-joint diagonals at cost sqrt 2): 1.6e8 six-row subsets, whose
    polytope has 448 vertices; the bound is the LP at every sampled offset."""
    unit = AdaptiveMatrix.unit([0.1] * 6)
    diagonals = []
    for i, j in itertools.combinations(range(6), 2):
        for a, b in itertools.product((-0.1, 0.1), repeat=2):
            row = np.zeros(6)
            row[i], row[j] = a, b
            diagonals.append(row)
    moves = np.vstack([unit.moves, diagonals])
    costs = np.concatenate([unit.costs, np.full(len(diagonals), math.sqrt(2))])
    lat = Lattice(moves, costs, 1e-3)
    assert lat.exact and len(lat.duals) == 448
    check_bound(lat, np.random.default_rng(8), exact=True)


def test_one_dimension_is_the_interval_of_the_cheapest_rows():
    lat = Lattice(np.array([[2.0], [1.0], [-3.0], [-1.0]]), np.array([1.0, 1.0, 1.0, 2.0]), 1e-3)
    assert lat.exact
    assert np.allclose(lat.duals, [[-1.0 / 3.0], [0.5]], rtol=0, atol=1e-12)   # y <= 1/2 (row 0), >= -1/3 (row 2)
    assert math.isclose(lat.connect_cost(np.array([4.0])), 2.0)
    assert math.isclose(lat.connect_cost(np.array([-6.0])), 2.0)


@settings(derandomize=True, max_examples=150, deadline=None, database=None)
@given(st.integers(1, 4).flatmap(lambda k: st.tuples(
    st.just(k),
    st.lists(st.lists(st.integers(-2, 2), min_size=k, max_size=k), min_size=k, max_size=2 * k + 3),
    st.lists(st.sampled_from([0.5, 1.0, 1.5, 3.0]), min_size=4 * k + 6, max_size=4 * k + 6),
    st.booleans())))
def test_a_matrix_is_accepted_exactly_when_its_rows_span_positively(case):
    """Small integer matrices (many degenerate: parallel, repeated and opposite rows; half of them with every
    row's opposite added): the lattice is built exactly when the rows span positively by the definition (every
    axis direction a non-negative combination), and then its bound is the LP of all rows at every sampled
    offset."""
    k, rows, cost_pool, symmetric = case
    moves = np.array([r for r in rows if any(r)], dtype=float).reshape(-1, k)
    if len(moves) == 0:
        return
    if symmetric:
        moves = np.vstack([moves, -moves])
    costs = np.array(cost_pool[:len(moves)])
    if not positively_spans(moves):
        with pytest.raises(MatrixError, match="do not positively span"):
            Lattice(moves, costs, 1e-3)
        return
    lat = Lattice(moves, costs, 1e-3)
    assert lat.exact
    check_bound(lat, np.random.default_rng(len(moves)), exact=True)
