"""Expansion matrices and adaptive (weighted) expansion matrices.

An expansion matrix E has m rows; row i is a movement vector (k differences, one per dimension of the
configuration space) followed by its cost c_i > 0. The row order is the expansion sequence. An adaptive
matrix A multiplies every entry of E by a weight w_ij > 0 (all 1.0 at the start):

    A[i, j] = w_ij * E[i, j]        (j < k: movement; j = k: cost)

The search uses the effective rows of A. Learning changes only the weights (and, when pruning, replaces
whole rows of E).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from .errors import MatrixError


def _as_float_array(value, name: str, ndim: int) -> np.ndarray:
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        if isinstance(value, (list, tuple)) and ndim == 2:
            lengths = {len(row) if isinstance(row, (list, tuple, np.ndarray)) else 1 for row in value}
            if len(lengths) > 1:
                raise MatrixError(f"{name} rows have different lengths {sorted(lengths)}") from None
        raise MatrixError(f"{name} must be numeric: {exc}") from None
    if array.ndim != ndim:
        raise MatrixError(f"{name} must be a {ndim}-D array, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        row, *_ = np.argwhere(~np.isfinite(array))[0]
        raise MatrixError(f"{name} row {row} holds a NaN or infinite value")
    array.setflags(write=False)
    return array


class AdaptiveMatrix:
    """An expansion matrix with one weight per entry; immutable.

    Args:
        moves: (m, k) base movement vectors, in the units of each dimension.
        costs: (m,) base costs, each > 0.
        weights: (m, k + 1) weights > 0, the last column weighs the cost; default all 1.0.
        names: k dimension names (for example joint names); default x0 ... x{k-1}.
    """

    __slots__ = ("_moves", "_costs", "_weights", "_names")

    def __init__(self, moves, costs, weights=None, names: Sequence[str] | None = None):
        moves = _as_float_array(moves, "moves", 2)
        costs = _as_float_array(costs, "costs", 1)
        m, k = moves.shape
        if m == 0 or k == 0:
            raise MatrixError(f"an expansion matrix needs at least one row and one dimension, got {m}x{k}")
        if costs.shape != (m,):
            raise MatrixError(f"costs must have one entry per row ({m}), got shape {costs.shape}")
        bad = np.flatnonzero(costs <= 0.0)
        if bad.size:
            raise MatrixError(f"row {bad[0]} has cost {float(costs[bad[0]])}; every cost must be > 0")
        zero = np.flatnonzero(~np.any(moves != 0.0, axis=1))
        if zero.size:
            raise MatrixError(f"row {zero[0]} does not move (all differences are 0)")
        if weights is None:
            weights = np.ones((m, k + 1))
        weights = _as_float_array(weights, "weights", 2)
        if weights.shape != (m, k + 1):
            raise MatrixError(f"weights must have shape {(m, k + 1)}, got {weights.shape}")
        bad_w = np.argwhere(weights <= 0.0)
        if bad_w.size:
            i, j = bad_w[0]
            raise MatrixError(f"weight ({i}, {j}) is {float(weights[i, j])}; every weight must be > 0")
        if names is None:
            names = tuple(f"x{j}" for j in range(k))
        names = tuple(str(n) for n in names)
        if len(names) != k:
            raise MatrixError(f"expected {k} dimension names, got {len(names)}")
        if len(set(names)) != k:
            raise MatrixError(f"dimension names must be unique, got {list(names)}")
        self._moves, self._costs, self._weights, self._names = moves, costs, weights, names

    @classmethod
    def unit(cls, steps: Sequence[float], cost: float | Sequence[float] = 1.0,
             names: Sequence[str] | None = None) -> "AdaptiveMatrix":
        """Build the 2k-row unit matrix: -s0, +s0, -s1, +s1, ... (the paper's A_0 order).

        Args:
            steps: step length per dimension (> 0).
            cost: cost of a step, one value or one per dimension.
        """
        steps = np.asarray(steps, dtype=float).reshape(-1)
        if steps.size == 0 or np.any(~np.isfinite(steps)) or np.any(steps <= 0):
            raise MatrixError(f"unit steps must be finite and > 0, got {steps.tolist()}")
        k = steps.size
        per_dim = np.broadcast_to(np.asarray(cost, dtype=float), (k,))
        moves = np.zeros((2 * k, k))
        costs = np.empty(2 * k)
        for j in range(k):
            moves[2 * j, j], moves[2 * j + 1, j] = -steps[j], steps[j]
            costs[2 * j] = costs[2 * j + 1] = per_dim[j]
        return cls(moves, costs, names=names)

    # Read-only views -------------------------------------------------------------------------------
    @property
    def m(self) -> int:
        return self._moves.shape[0]

    @property
    def k(self) -> int:
        return self._moves.shape[1]

    @property
    def names(self) -> tuple[str, ...]:
        return self._names

    @property
    def base_moves(self) -> np.ndarray:
        return self._moves

    @property
    def base_costs(self) -> np.ndarray:
        return self._costs

    @property
    def weights(self) -> np.ndarray:
        return self._weights

    @property
    def moves(self) -> np.ndarray:
        """Effective movement vectors, (m, k)."""
        return self._weights[:, :-1] * self._moves

    @property
    def costs(self) -> np.ndarray:
        """Effective costs, (m,)."""
        return self._weights[:, -1] * self._costs

    def table(self) -> np.ndarray:
        """Return the effective matrix A as an (m, k + 1) array: moves then cost."""
        return np.column_stack([self.moves, self.costs])

    def with_weights(self, weights) -> "AdaptiveMatrix":
        return AdaptiveMatrix(self._moves, self._costs, weights, self._names)

    def with_rows(self, moves, costs, weights) -> "AdaptiveMatrix":
        return AdaptiveMatrix(moves, costs, weights, self._names)

    def initial(self) -> "AdaptiveMatrix":
        """Return the same rows with every weight reset to 1.0 (this matrix itself when they are: it is immutable)."""
        if bool(np.all(self._weights == 1.0)):
            return self
        return AdaptiveMatrix(self._moves, self._costs, None, self._names)

    def __eq__(self, other) -> bool:
        if not isinstance(other, AdaptiveMatrix):
            return NotImplemented
        return (self._names == other._names and np.array_equal(self._moves, other._moves)
                and np.array_equal(self._costs, other._costs)
                and np.array_equal(self._weights, other._weights))

    def __hash__(self):
        return hash((self._names, self._moves.tobytes(), self._costs.tobytes(), self._weights.tobytes()))

    def __repr__(self) -> str:
        rows = "; ".join(" ".join(f"{v:+.3g}" for v in row) for row in self.table())
        return f"AdaptiveMatrix(m={self.m}, k={self.k}, A=[{rows}])"
