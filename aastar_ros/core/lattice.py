"""The lattice of reference points spanned by a matrix, and its cost-to-go lower bound.

Reference points are `start + key * quantum` with `key` an integer vector. Each effective row of the matrix
is rounded to a whole number of quanta once, so successor keys are exact integer sums: floating-point drift
can never make two copies of one point, whatever order the rows were applied in.

Heuristic. For an offset d to the goal, the cheapest *fractional* combination of rows,

    LP(d) = min c.n  subject to  V^T n = d,  n >= 0,

is a lower bound on the cost of every path (a path is an integer n), and it is consistent:
LP(d) <= c_i + LP(d - v_i) for every row i. By LP duality LP(d) = max_y y.d over the vertices y of the
polytope {y : V y <= c}, which is bounded exactly when the rows positively span the space. The vertices come
from Qhull's half-space intersection (the 12-row 6D unit matrix: 64; with its 60 two-joint diagonals: 448), so
LP(d) is exact for any matrix whose polytope has at most MAX_DUAL_VERTICES of them; beyond that a subset of
dual-feasible vectors is used, which is still an admissible, consistent bound (each y.d is), only less
informed.
"""

from __future__ import annotations

import copy
import functools
import math

import numpy as np
from scipy.optimize import linprog
from scipy.spatial import HalfspaceIntersection, QhullError

from .errors import MatrixError

#: Most dual vertices kept for the exact bound (each expansion evaluates all of them against every row).
MAX_DUAL_VERTICES = 4096


class Lattice:
    """Quantised rows, heuristic and goal-connection rule of one matrix.

    Args:
        moves: (m, k) effective movement vectors.
        costs: (m,) effective costs.
        quantum: lattice quantum, in the units of the dimensions (> 0).
    """

    @staticmethod
    @functools.lru_cache(maxsize=64)
    def of(matrix, quantum: float) -> "Lattice":
        """Return the lattice of an AdaptiveMatrix (immutable, so built once and kept)."""
        return Lattice(matrix.moves, matrix.costs, quantum)

    def __init__(self, moves: np.ndarray, costs: np.ndarray, quantum: float):
        if not (quantum > 0 and math.isfinite(quantum)):
            raise MatrixError(f"quantum must be finite and > 0, got {quantum!r}")
        self.quantum = float(quantum)
        self.steps = np.rint(np.asarray(moves, dtype=float) / quantum).astype(np.int64)
        zero = np.flatnonzero(~np.any(self.steps != 0, axis=1))
        if zero.size:
            raise MatrixError(f"row {zero[0]} is shorter than the lattice quantum {quantum}")
        self.moves = self.steps * self.quantum
        self.costs = np.asarray(costs, dtype=float).copy()
        self.m, self.k = self.steps.shape
        self.step_tuples = [tuple(row) for row in self.steps.tolist()]
        # Goal region of one step: an offset the matrix can cover within one step in every dimension (the search
        # scales it by SearchOptions.connect_steps).
        # (with a tolerance of 1e-6 quanta, the same as for a goal that lies on the lattice)
        self.reach_lo = np.minimum(0, self.steps.min(axis=0)) - 1e-6
        self.reach_hi = np.maximum(0, self.steps.max(axis=0)) + 1e-6
        self._check_positive_span()
        self.duals = self._dual_vertices()
        self.exact = self._exact
        # Per quantum of offset, so h(key) = max(duals_q @ (goal_key - key)); for the successors of a
        # point, h = max over duals of (duals_q @ (goal_key - key) - duals_q @ step_i).
        self.duals_q = self.duals * self.quantum
        self.dual_steps = self.duals_q @ self.steps.T             # (n_duals, m)
        self._reversed: Lattice | None = None

    def reversed(self) -> "Lattice":
        """Return the lattice of the negated rows, on which a search from the goal walks the rows backwards.

        Derived from this one, without solving anything again: the negated rows span the space as these do,
        and y is dual-feasible for them exactly when -y is for these (LP'(d) = LP(-d)).
        """
        if self._reversed is None:
            other = copy.copy(self)
            other.steps, other.moves, other.duals = -self.steps, -self.moves, -self.duals
            other.step_tuples = [tuple(row) for row in other.steps.tolist()]
            other.reach_lo = np.minimum(0, other.steps.min(axis=0)) - 1e-6
            other.reach_hi = np.maximum(0, other.steps.max(axis=0)) + 1e-6
            other.duals_q = -self.duals_q      # dual_steps = duals_q @ steps.T: both negated, so it is kept
            other._reversed = self
            self._reversed = other
        return self._reversed

    # -- positive span ---------------------------------------------------------------------------
    def _check_positive_span(self) -> None:
        """Raise MatrixError, naming a direction no combination of rows reaches, unless the rows span positively.

        Rows span positively exactly when they span linearly and some strictly positive combination of them is
        zero (then any linear combination turns positive by adding enough of it): one feasibility LP,
        V^T n = 0 with every n_i >= 1. Only a failure asks each axis direction, to name one.
        """
        if np.linalg.matrix_rank(self.moves) == self.k:
            res = linprog(np.zeros(self.m), A_eq=self.moves.T, b_eq=np.zeros(self.k), bounds=(1.0, None),
                          method="highs")
            if res.status == 0:
                return
        for j in range(self.k):
            for sign in (-1.0, 1.0):
                d = np.zeros(self.k)
                d[j] = sign
                if not math.isfinite(self._lp(d)):
                    direction = "+" if sign > 0 else "-"
                    raise MatrixError(
                        f"the rows do not positively span the space: no combination of rows moves in "
                        f"direction {direction}{j} (dimension {j}), so some goals could never be reached")

    def _lp(self, d: np.ndarray) -> float:
        res = linprog(self.costs, A_eq=self.moves.T, b_eq=d, bounds=(0, None), method="highs")
        return float(res.fun) if res.status == 0 else math.inf

    # -- dual vertices -----------------------------------------------------------------------------
    def _dual_vertices(self) -> np.ndarray:
        """Return the vertices of the dual polytope {y : V y <= c}, or dual-feasible vectors when inexact.

        Qhull intersects the m half-spaces around y = 0, which is strictly inside (every cost is > 0); the
        polytope is bounded because the rows span positively. Each vertex is then solved again from k of its
        tight rows, so the bound does not carry Qhull's rounding. More than MAX_DUAL_VERTICES vertices (each
        one costs every expansion m products), or a Qhull failure, give the LP duals of the axis directions.
        """
        V, c = self.moves, self.costs
        y = None
        if self.k == 1:
            # An interval (Qhull needs two dimensions): the tightest bound of the rows on each side (both
            # sides have rows: they span positively).
            ratio = c / V[:, 0]
            y = np.array([[ratio[V[:, 0] < 0].max()], [ratio[V[:, 0] > 0].min()]])
        else:
            try:
                found = HalfspaceIntersection(np.column_stack([V, -c]), np.zeros(self.k)).intersections
            except QhullError:
                found = None
            if found is not None and len(found) <= MAX_DUAL_VERTICES:
                y = self._polish(found)
        self._exact = y is not None
        if y is None:
            # A subset of dual-feasible vectors: the LP duals of the axis directions.
            ys = []
            for j in range(self.k):
                for sign in (-1.0, 1.0):
                    d = np.zeros(self.k)
                    d[j] = sign
                    res = linprog(-d, A_ub=V, b_ub=c, bounds=(None, None), method="highs")
                    if res.status == 0:
                        ys.append(res.x)
            y = np.array(ys)
            # Scale each into strict feasibility against solver tolerance.
            slack = np.max((V @ y.T) / c[:, None], axis=0)
            y = y / np.maximum(slack, 1.0)[:, None]
        if y.size == 0:
            return np.zeros((1, self.k))
        # Drop duplicates so the per-node product stays small.
        return np.unique(np.round(y, 12), axis=0)

    def _polish(self, found: np.ndarray) -> np.ndarray | None:
        """Return Qhull's vertices, each solved again from k independent rows tight at it, or None if one has
        fewer or its solution is infeasible (Qhull's answer is then not trusted)."""
        V, c, k = self.moves, self.costs, self.k
        near = np.abs(found @ V.T - c) <= 1e-7 * (1.0 + np.abs(c))      # (n, m): rows tight at each vertex
        subsets = []
        for tight in near:
            rows = np.flatnonzero(tight)
            if rows.size > k:   # a degenerate vertex (or parallel rows): the first k independent ones
                chosen: list[int] = []
                for i in rows.tolist():
                    if np.linalg.matrix_rank(V[chosen + [i]]) == len(chosen) + 1:
                        chosen.append(i)
                        if len(chosen) == k:
                            break
                rows = np.array(chosen, dtype=np.int64)
            if rows.size < k:
                return None
            subsets.append(rows)
        if not subsets:
            return None
        subsets = np.array(subsets)
        try:
            y = np.linalg.solve(V[subsets], c[subsets][..., None])[..., 0]
        except np.linalg.LinAlgError:
            return None
        if not np.all(V @ y.T <= (c + 1e-9 * (1.0 + np.abs(c)))[:, None]):
            return None
        return y

    # -- queries ------------------------------------------------------------------------------------
    # Dot products are summed dimension by dimension, in order, with separate multiplies and adds: the compiled
    # search does the same, so both compute bit-identical keys and break every tie of the open list alike.
    def heuristic(self, goal_key: np.ndarray, keys: np.ndarray) -> np.ndarray:
        """Return the lower bound of the cost from each key (rows of `keys`) to the goal key (float)."""
        d = goal_key - keys                      # (n, k) in quanta
        y = self.duals_q
        acc = d[:, :1] * y[:, 0]
        for j in range(1, self.k):
            acc = acc + d[:, j:j + 1] * y[:, j]
        return np.maximum(acc.max(axis=1), 0.0)

    def successor_heuristic(self, goal_key: np.ndarray, key: np.ndarray) -> np.ndarray:
        """Return the lower bound from each successor key + step_i of `key` (one per row) to the goal."""
        h = (ordered_dot(self.duals_q, goal_key - key)[:, None] - self.dual_steps).max(axis=0)
        return np.maximum(h, 0.0)

    def connect_cost(self, offset: np.ndarray) -> float:
        """Return the cost of the straight connection over an offset (dimension units): LP(offset)."""
        if self.exact:
            return max(float(ordered_dot(self.duals, np.asarray(offset, dtype=float)).max()), 0.0)
        return self._lp(offset)


def ordered_dot(rows: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Return rows @ d summed column by column in order (no BLAS: its summation order depends on the machine)."""
    acc = rows[:, 0] * d[0]
    for j in range(1, rows.shape[1]):
        acc = acc + rows[:, j] * d[j]
    return acc
