"""Small worlds, a brute-force oracle and path checks shared by the core tests."""

from __future__ import annotations

import heapq
import math
from collections import deque

import numpy as np
from scipy.optimize import linprog

from aastar_ros.core import CONNECT
from aastar_ros.core.lattice import Lattice


class GridWorld:
    """Free unit cells inside a box; a state is valid when the cell nearest to it is free.

    Args:
        lo, hi: inclusive integer corners of the box of cells.
        blocked: cells (integer tuples) that are obstacles.
        free: if given, the only free cells (everything else in the box is blocked).
        sample: spacing of the samples the motion check takes along a segment (dimension units).
    """

    def __init__(self, lo, hi, blocked=(), free=None, sample=0.05):
        self.lo = np.asarray(lo, dtype=np.int64)
        self.hi = np.asarray(hi, dtype=np.int64)
        shape = tuple(int(v) for v in self.hi - self.lo + 1)
        if free is None:
            self.occupied = np.zeros(shape, dtype=bool)
            cells, value = blocked, True
        else:
            self.occupied = np.ones(shape, dtype=bool)
            cells, value = free, False
        for cell in cells:
            index = np.asarray(cell, dtype=np.int64) - self.lo
            if np.all(index >= 0) and np.all(index < shape):
                self.occupied[tuple(index)] = value
        self.sample = sample
        self.state_calls = 0
        self.motion_calls = 0

    def _free(self, points: np.ndarray) -> bool:
        index = np.floor(points + 0.5).astype(np.int64) - self.lo
        if np.any(index < 0) or np.any(index >= self.occupied.shape):
            return False
        return not self.occupied[tuple(index.T)].any()

    def cell_free(self, q) -> bool:
        return self._free(np.asarray(q, dtype=float)[None, :])

    def is_state_valid(self, q) -> bool:
        self.state_calls += 1
        return self.cell_free(q)

    def is_motion_valid(self, a, b) -> bool:
        self.motion_calls += 1
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        n = max(1, int(math.ceil(np.linalg.norm(b - a) / self.sample)))
        t = np.linspace(0.0, 1.0, n + 1)[:, None]
        return self._free(a + (b - a) * t)


def positively_spans(moves: np.ndarray) -> bool:
    """Return whether the rows positively span R^k, by the definition: every axis direction +e_j and -e_j is a
    non-negative combination of them.

    Independent of the core's test (rank k and one strictly positive combination that is 0).
    """
    moves = np.asarray(moves, dtype=float)
    m, k = moves.shape
    for d in np.vstack([np.eye(k), -np.eye(k)]):
        if linprog(np.zeros(m), A_eq=moves.T, b_eq=d, bounds=(0.0, None), method="highs").status != 0:
            return False
    return True


def lp_cost(moves, costs, d) -> float:
    """Return min c.n subject to moves^T n = d, n >= 0 (inf when infeasible)."""
    res = linprog(costs, A_eq=np.asarray(moves).T, b_eq=d, bounds=(0, None), method="highs")
    return float(res.fun) if res.status == 0 else math.inf


class Graph:
    """The search graph of one problem, built independently of the search code.

    Nodes are integer keys (start + key * quantum); row i adds lattice.steps[i]; a node whose key is the
    goal's lattice key is the goal; a node inside the goal region (connect_steps steps of the matrix per
    dimension) has a connect edge to the goal costing lattice.connect_cost. Lattice supplies only the rounding,
    the one-step goal region and the connect cost.
    """

    GOAL = "goal"

    def __init__(self, matrix, start, goal, state_ok, motion_ok, quantum=1e-6, connect_steps=1.0):
        self.lat = Lattice(matrix.moves, matrix.costs, quantum)
        self.region = goal_region(self.lat, connect_steps)
        self.q = quantum
        self.start = np.asarray(start, dtype=float)
        self.goal = np.asarray(goal, dtype=float)
        self.state_ok, self.motion_ok = state_ok, motion_ok
        off = (self.goal - self.start) / quantum
        key = np.rint(off)
        self.goal_off = off
        self.goal_key = tuple(int(v) for v in key) if np.all(np.abs(key - off) < 1e-6) else None
        self._state = {}

    def config(self, key):
        if key == self.GOAL:
            return self.goal
        return self.start + np.array(key, dtype=float) * self.q

    def valid(self, key) -> bool:
        if key == self.GOAL:
            return True
        if key not in self._state:
            self._state[key] = bool(self.state_ok(self.config(key)))
        return self._state[key]

    def edges(self, key):
        """Yield (successor, row, cost) of the valid edges out of a (valid, non-goal) node."""
        a = self.config(key)
        base = np.array(key, dtype=np.int64)
        for i, step in enumerate(self.lat.steps):
            succ = tuple(int(v) for v in base + step)
            if succ == self.goal_key:
                succ = self.GOAL
            if self.valid(succ) and self.motion_ok(a, self.config(succ)):
                yield succ, i, float(self.lat.costs[i])
        offset_q = self.goal_off - base
        lo, hi = self.region
        if np.all(offset_q >= lo - 1e-9) and np.all(offset_q <= hi + 1e-9) and self.motion_ok(a, self.goal):
            yield self.GOAL, CONNECT, self.lat.connect_cost(self.goal - a)

    def dijkstra(self):
        """Return the optimal cost to the goal (inf when unreachable)."""
        start = (0,) * len(self.start)
        dist = {start: 0.0}
        heap = [(0.0, 0, start)]
        tie = 0
        done = set()
        while heap:
            d, _, key = heapq.heappop(heap)
            if key in done:
                continue
            if key == self.GOAL:
                return d
            done.add(key)
            for succ, _row, c in self.edges(key):
                nd = d + c
                if nd < dist.get(succ, math.inf):
                    dist[succ] = nd
                    tie += 1
                    heapq.heappush(heap, (nd, tie, succ))
        return math.inf

    def fewest_steps(self):
        """Return the fewest steps to the goal (None when unreachable)."""
        start = (0,) * len(self.start)
        depth = {start: 0}
        queue = deque([start])
        while queue:
            key = queue.popleft()
            for succ, _row, _c in self.edges(key):
                if succ == self.GOAL:
                    return depth[key] + 1
                if succ not in depth:
                    depth[succ] = depth[key] + 1
                    queue.append(succ)
        return None


def goal_region(lat, connect_steps=1.0):
    """Return (lo, hi) offsets [quanta] from which a point may connect to the goal: connect_steps steps per dimension."""
    if math.isinf(connect_steps):
        return np.full(lat.k, -math.inf), np.full(lat.k, math.inf)
    return lat.reach_lo * connect_steps, lat.reach_hi * connect_steps


def check_path(result, matrix, start, goal, state_ok, motion_ok, quantum=1e-6, lat=None, connect_steps=1.0):
    """Assert the result's path is valid step by step and its cost is the sum of its step costs.

    The connect step is the last one, or the first one of an answer of the search from the goal
    (result.direction "reverse"); its offset lies in the same region either way.
    """
    lat = lat or Lattice(matrix.moves, matrix.costs, quantum)
    lo, hi = goal_region(lat, connect_steps)
    path = np.asarray(result.path)
    assert path.shape == (len(result.rows) + 1, matrix.k)
    assert result.path_points == len(path)
    assert np.array_equal(path[0], np.asarray(start, dtype=float))
    assert np.array_equal(path[-1], np.asarray(goal, dtype=float))
    total = 0.0
    for i, row in enumerate(result.rows):
        a, b = path[i], path[i + 1]
        assert state_ok(b), f"step {i} ends in an invalid state {b}"
        assert motion_ok(a, b), f"step {i} ({a} -> {b}) crosses an obstacle"
        if row == CONNECT:
            where = 0 if result.direction == "reverse" else len(result.rows) - 1
            assert i == where, f"only step {where} may be the connect step ({result.direction} search)"
            offset_q = (b - a) / quantum
            assert np.all(offset_q >= lo - 1e-6) and np.all(offset_q <= hi + 1e-6)
            total += lat.connect_cost(b - a)
        else:
            assert 0 <= row < matrix.m
            np.testing.assert_allclose(b - a, lat.moves[row], atol=1e-9)
            total += lat.costs[row]
    assert math.isclose(result.cost, total, rel_tol=1e-9, abs_tol=1e-9)
    return total
