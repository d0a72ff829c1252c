"""The LP heuristic: admissible and consistent for random positively spanning matrices, exact or not."""

import math

import numpy as np
import pytest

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
    monkeypatch.setattr(lattice_module, "MAX_VERTEX_SUBSETS", 0)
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
    """48 rows in 6D (the unit rows and copies 3, 5 and 10 times as long, costs alike): too many 6-row subsets to
    enumerate, but the copies are redundant, so the bound is the unit rows' exact one, vertex for vertex."""
    unit = AdaptiveMatrix.unit([0.1] * 6)
    scales = (1.0, 3.0, 5.0, 10.0)
    moves = np.vstack([unit.moves * f for f in scales])
    costs = np.concatenate([unit.costs * f for f in scales])
    assert math.comb(len(moves), 6) > lattice_module.MAX_VERTEX_SUBSETS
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
